"""Paper Fig. 6: bifurcation diagram in kx (polynomial joint, knl = 5, HB {1} and {1, 3, 5}).

The paper: Hopf points near kx = 7.6 and 32.3, subcritical at both; a fold near kx = 33 and one near
kx = 7 at a very large x amplitude; one stable branch in between joining the two folds.
"""

import numpy as np

from casquealer import BrakeModel, hopf_points, sweep
from casquealer.plotting import plot_bifurcation, save_figure
from casquealer.study import Comparison, Study, StudyResult
from casquealer.workflows import branches_from_hopf_points

import matplotlib.pyplot as plt

BOUNDS = (3.0, 40.0)


def compute(harmonics=(1,)):
    model = BrakeModel.paper("polynomial")
    return model, branches_from_hopf_points(model, "kx", BOUNDS, harmonics=harmonics)


def run(out, quick=False):
    model, brs1 = compute([1])
    _, brs135 = compute([1, 3, 5])
    eq = sweep(model, "kx", BOUNDS, 371)
    files = []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    views = [((6.9, 7.8), None, "a) near kx = 7"), ((3.0, 40.0), None, "b) whole range"), ((31.5, 33.5), (0, 2.5), "c) near kx = 33")]
    for ax, (xl, yl, t) in zip(axes, views):
        plot_bifurcation(brs1 + brs135, None, dof="x", labels=["HB {1}"] * len(brs1) + ["HB {1,3,5}"] * len(brs135),
                         equilibrium=eq, xlim=xl, ylim=yl, title=t, ax=ax)
    axes[1].set_yscale("log")
    axes[1].set_ylim(1e-3, 300)
    files.append(str(save_figure(fig, out / "fig06.png", pdf=True)))
    for tag, brs in (("hb1", brs1), ("hb135", brs135)):
        for i, br in enumerate(brs):
            files.append(str(br.save(out / f"fig06_{tag}_{i}.json")))
            files.append(str(br.save(out / f"fig06_{tag}_{i}.csv")))
    hps = hopf_points(model, "kx", BOUNDS)
    comps = [Comparison("Hopf point kx (lower)", 7.6, hps[0].value, 0.05, "linear stability"),
             Comparison("Hopf point kx (upper)", 32.3, hps[1].value, 0.05, "linear stability")]
    lines = []
    for tag, brs in (("HB {1}", brs1), ("HB {1,3,5}", brs135)):
        for br in brs:
            lines.append(f"{tag}: " + br.summary())
            folds = sorted(f.value for f in br.folds)
            crit = [s.info.get("criticality") for s in br.special if s.kind == "hopf" and "criticality" in s.info]
            lines.append(f"   folds: {folds}; criticality at start: {crit}")
            imax = int(np.argmax(br.amplitude("x")))
            lines.append(f"   largest x amplitude {br.amplitude('x')[imax]:.4g} mm at kx = {br.param[imax]:.5f}")
            for f in br.folds:
                paper = 7.0 if f.value < 20 else 33.0
                comps.append(Comparison(f"fold point kx ({'lower' if paper < 20 else 'upper'}), {tag}", paper, f.value,
                                        0.5, "HB pseudo-arclength, fold located", "paper: 'at around'"))
    return StudyResult("fig06", files, comps, "\n".join(lines))


PROBLEM = Study("fig06", "Fig. 6: bifurcation diagram in kx, polynomial joint", run)
