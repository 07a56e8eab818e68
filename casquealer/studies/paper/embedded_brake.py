"""The paper's brake module embedded in a large flexible structure (issue 14): CEA, Hopf points and
the condensed HB {1} branch in kx of ``BrakeModel.embedded(n, coupling=1e4)``.

The substructure z of the 3-DOF model becomes a chain of n - 2 DOFs of end-to-end stiffness
``coupling``; its compliance shifts the standalone results by O(1/coupling) (about 3e-3 in kx at
coupling 1e4), so the paper's values are recovered: the fold of the subcritical branch near kx = 7
(Fig. 6) and the standalone model's Hopf points. Not part of ``casquealer reproduce`` (no figure of
the paper); ``casquealer run embedded_brake [--quick]`` (n = 100 000, quick: 2 000).
"""

import numpy as np

from casquealer.continuation.options import ContinuationOptions
from casquealer.equilibria.complex_eigenvalues import cea_hopf_points, complex_eigenvalues
from casquealer.equilibria.hopf_search import hopf_points
from casquealer.front_door import continuation
from casquealer.models.brake import BrakeModel
from casquealer.periodic.hb.method import HarmonicBalance
from casquealer.reports.plotting import plot_bifurcation
from casquealer.studies.study import Comparison, Study, StudyResult

BAND = (3.0, 7.0)  # rad/s, around the squeal mode (4.3 .. 5.6 rad/s along kx in 3 .. 40)


def run(out, quick=False):
    n = 2000 if quick else 100_000
    model = BrakeModel.embedded(n=n, coupling=1e4)
    standalone = hopf_points(BrakeModel.paper("polynomial"), "kx", (3, 40))
    cea = complex_eigenvalues(model, BAND, kx=20.0)
    hps = cea_hopf_points(model, "kx", (3, 40), BAND, n=8)
    br = continuation(model, "kx", start=hps[0], method=HarmonicBalance([1]), bounds=(3, 40),
                      options=ContinuationOptions(max_steps=100, progress=False,
                                                  newton_tol=1e-9 if n >= 100_000 else 1e-10))  # README: stiff chains
    files = [str(plot_bifurcation([br], out / "embedded_brake_x.png", dof="x", labels=[f"HB {{1}}, n = {n}"],
                                  title=f"Embedded brake module (n = {n}): x amplitude vs kx")),
             str(br.save(out / "embedded_brake_hb1.json")), str(cea.to_csv(out / "embedded_brake_cea.csv"))]
    lines = [f"{model.describe()}", "CEA at kx = 20, band 3..7 rad/s:", cea.table(), "",
             "Hopf points from the CEA: " + "; ".join(f"kx = {h.value:.6f} (omega {h.omega:.5f})" for h in hps),
             "standalone 3-DOF model: " + "; ".join(f"kx = {h.value:.6f}" for h in standalone), br.summary(),
             f"build {br.meta['build_time']:.2f} s, continuation {br.meta['continuation_time']:.2f} s, "
             f"stability {br.meta.get('floquet_time', float('nan')):.2f} s"]
    comps = [Comparison(f"Hopf point {i + 1} in kx (standalone model)", float(s.value), float(h.value), 0.01,
                        "CEA of the embedded model", "reference: dense eigenvalues of the 3-DOF model; O(1/coupling)")
             for i, (s, h) in enumerate(zip(standalone, hps))]
    if br.folds:
        comps.append(Comparison("fold point kx (lower), condensed HB {1}", 7.0, float(np.min([f.value for f in br.folds])),
                                0.5, "condensed HB {1}", "paper Fig. 6: 'at around' 7"))
    return StudyResult("embedded_brake", files, comps, "\n".join(lines))


PROBLEM = Study("embedded_brake", "The brake module embedded in n structural DOFs: CEA and condensed HB", run,
                paper=False)
