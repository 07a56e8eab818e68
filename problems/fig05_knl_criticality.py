"""Paper Fig. 5: transition from supercritical to subcritical Hopf bifurcation triggered by knl.

Branches from the Hopf point at kx ~ 32.3 (HB {1}) for a degressive (knl < 0), linear (knl = 0) and
progressive (knl > 0) cubic joint. The paper: knl < 0 supercritical, knl = 0 unlimited amplitudes at
the Hopf point, knl > 0 subcritical.
"""

from casquealer import BrakeModel, continue_hb, hopf_points, sweep
from casquealer.plotting import plot_bifurcation, save_figure
from casquealer.study import Study, StudyResult

import matplotlib.pyplot as plt

KNL = (-5.0, 0.0, 5.0)
BOUNDS = (30.0, 35.0)


def compute(quick=False):
    out = {}
    for knl in KNL:
        model = BrakeModel.paper("polynomial", knl=knl)
        hp = [h for h in hopf_points(model, "kx", (3.0, 40.0)) if h.value > 20][0]
        out[knl] = (model, hp, continue_hb(model, "kx", hp, harmonics=[1], bounds=BOUNDS, amplitude_bound=3.0))
    return out


def run(out, quick=False):
    res = compute(quick)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    lines, files = [], []
    for ax, (knl, (model, hp, br)) in zip(axes, res.items()):
        plot_bifurcation([br], None, dof="x", equilibrium=sweep(model, "kx", BOUNDS, 101), xlim=BOUNDS, ylim=(0, 3),
                         title=f"knl = {knl:g}", ax=ax)
        crit = br.special[0].info.get("criticality")
        lines.append(f"knl = {knl:+g}: Hopf point kx = {hp.value:.4f}, {crit}; {br.summary().splitlines()[0]}")
        files.append(str(br.save(out / f"fig05_knl{knl:g}.json")))
        files.append(str(br.save(out / f"fig05_knl{knl:g}.csv")))
    files.insert(0, str(save_figure(fig, out / "fig05.png", pdf=True)))
    return StudyResult("fig05", files, [], "\n".join(lines))


PROBLEM = Study("fig05", "Fig. 5: super- to subcritical Hopf bifurcation with knl", run)
