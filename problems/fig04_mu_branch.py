"""Paper Fig. 4: periodic solutions bifurcating from the Hopf point in mu (Table B.1, polynomial joint).

HB with the first harmonic {1} (the paper's choice for the rest of the study) and with the first
three odd harmonics {1, 3, 5}, from mu_HP ~ 0.45 up to mu = 1. The paper: near the Hopf point the
methods agree; with growing distance HB {1} diverges from the others.
"""

import numpy as np

from casquealer import BrakeModel, continue_hb, hopf_points, sweep
from casquealer.plotting import plot_bifurcation
from casquealer.study import Comparison, Study, StudyResult

BOUNDS = (0.4, 1.0)


def compute(quick=False):
    model = BrakeModel.paper("polynomial")
    hp = hopf_points(model, "mu", (0.0, 1.2))[0]
    branches = {str(h): continue_hb(model, "mu", hp, harmonics=h, bounds=BOUNDS) for h in ([1], [1, 3, 5])}
    return model, hp, branches


def run(out, quick=False):
    model, hp, branches = compute(quick)
    files = []
    eq = sweep(model, "mu", BOUNDS, 121)
    labels = [f"HB {k}" for k in branches]
    for dof in ("x", "y", "z"):
        files.append(str(plot_bifurcation(list(branches.values()), out / f"fig04_{dof}.png", dof=dof, labels=labels,
                                          equilibrium=eq, title=f"Fig. 4: {dof} amplitude vs mu", pdf=True)))
    files.append(str(plot_bifurcation(list(branches.values()), out / "fig04b.png", dof="x", labels=labels,
                                      xlim=(0.8, 1.0), title="Fig. 4b: detail at higher mu", pdf=True)))
    for k, br in branches.items():
        tag = k.strip("[]").replace(", ", "_")
        files.append(str(br.save(out / f"fig04_hb{tag}.json")))
        files.append(str(br.save(out / f"fig04_hb{tag}.csv")))
    b1, b135 = branches["[1]"], branches["[1, 3, 5]"]
    lines = [b1.summary(), b135.summary(), "", "relative x-amplitude difference HB{1} vs HB{1,3,5}:"]
    for mu in (0.46, 0.5, 0.6, 0.8, 1.0):
        a1 = np.interp(mu, b1.param, b1.amplitude("x"))
        a3 = np.interp(mu, b135.param, b135.amplitude("x"))
        lines.append(f"  mu = {mu:.2f}: x_amp HB{{1}} = {a1:.5f}, HB{{1,3,5}} = {a3:.5f}, rel. diff = {abs(a1 - a3) / a3:.2e}")
    comps = [Comparison("Hopf point mu_HP (start of the branch)", 0.45, hp.value, 0.005, "linear stability")]
    return StudyResult("fig04", files, comps, "\n".join(lines))


PROBLEM = Study("fig04", "Fig. 4: branch from the Hopf point in mu, HB {1} vs {1,3,5}", run)
