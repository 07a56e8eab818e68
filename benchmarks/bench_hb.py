"""Benchmark: harmonic balance on the Fig. 6 kx branch (polynomial joint, Table B.1).

Part 1 (branch): for HB {1} and HB {1, 3, 5}, the time to build the CasADi functions (residual
and exact Jacobian), the continuation wall time of the branch (it joins both Hopf points, so it
is the whole Fig. 6 study), time and Newton iterations per converged point, peak memory; Newton
vs IPOPT as corrector.

Part 2 (stability per point, issue 13): on every point of the same branches, interleaved
A B A B rounds (medians of ``ROUNDS``, the load average recorded) of

* the monodromy along the HB orbit: Gauss-Legendre (``gauss_floquet``, the default) vs an
  adaptive CVODES run (``monodromy_along_hb_orbit``, the reference);
* the whole HB stability of a point (``hb_floquet``: monodromy + Hill's method + the verdict),
  ``method="gauss"`` vs ``method="cvodes"``;
* the continuation alone per point (``stability=False``) and the front door with stability
  (``cq.continue_hb``: stability of every point, the true-orbit refinement of the points HB cannot
  decide, crossings located), with the number of refined points.

Accuracy: the largest distance of the Gauss multipliers to CVODES at rtol 1e-13 over the branch,
and the largest Richardson estimate of the scheme.

    python benchmarks/bench_hb.py            # prints Markdown tables
"""

from __future__ import annotations

import os
import resource
import statistics
import time
import tracemalloc

import numpy as np

import casquealer as cq
from casquealer.periodic.hb.equations import HBEquations
from casquealer.periodic.hb.monodromy import gauss_floquet, monodromy_along_hb_orbit, multiplier_distance
from casquealer.periodic.hb.stability import hb_floquet

ROUNDS = 5


def fig6(model, harmonics, solver="newton", repeat=3):
    hps = cq.hopf_points(model, "kx", (3.0, 40.0))
    times, br = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        br = cq.continue_hb(model, "kx", hps[0], harmonics=harmonics, bounds=(3.0, 40.0), solver=solver, progress=False,
                            stability=False)
        times.append(time.perf_counter() - t0)
    return br, min(times)


def branch_table():
    rows = []
    for H in ([1], [1, 3, 5]):
        model = cq.BrakeModel.paper("polynomial")            # fresh model: empty function cache
        t0 = time.perf_counter()
        hb = HBEquations(model, H, phase_dof=0)
        hb.continuation_problem("kx")
        build = time.perf_counter() - t0
        # the branch run builds the functions for its own phase DOF once; do it before timing
        cq.continue_hb(model, "kx", cq.hopf_points(model, "kx", (3.0, 40.0))[0], harmonics=H, bounds=(3.0, 40.0),
                       max_steps=3, progress=False, stability=False)
        br, wall = fig6(model, H)
        tracemalloc.start()  # memory in a separate run: tracing slows Python down
        fig6(model, H, repeat=1)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        its = [s["iterations"] for s in br.stats[1:]]
        rows.append((f"HB {H}", "newton", build, wall, len(br), wall / len(br) * 1e3, statistics.mean(its), peak / 2**20,
                     sorted(f.value for f in br.folds)))
        if H == [1]:
            bri, walli = fig6(model, H, solver="ipopt", repeat=3)
            itsi = [s["iterations"] for s in bri.stats[1:]]
            rows.append((f"HB {H}", "ipopt", build, walli, len(bri), walli / len(bri) * 1e3, statistics.mean(itsi),
                         float("nan"), sorted(f.value for f in bri.folds)))
    print("| discretisation | corrector | build [s] | Fig. 6 branch [s] | points | per point [ms] | iterations/point "
          "| peak traced memory [MiB] | folds kx |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:.3f} | {r[3]:.3f} | {r[4]} | {r[5]:.2f} | {r[6]:.2f} | {r[7]:.1f} | "
              + ", ".join(f"{v:.5f}" for v in r[8]) + " |")


def stability_table():
    model = cq.BrakeModel.paper("polynomial")
    hp = cq.hopf_points(model, "kx", (3.0, 40.0))[0]
    print(f"\nload average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {ROUNDS} interleaved rounds, "
          "medians, ms per point\n")
    print("| HB | points | continuation alone | Gauss monodromy | CVODES monodromy | ratio | stability (Gauss) "
          "| stability (CVODES) | ratio | branch with stability | refined points | max dist. to CVODES 1e-13 "
          "| max Richardson est. |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for H in ((1,), (1, 3, 5)):
        def branch(stability):
            return cq.continue_hb(model, "kx", hp, harmonics=H, bounds=(3.0, 40.0), progress=False, stability=stability)
        br = branch(False)
        hb = br.equations(0)
        pts = [(x[:hb.layout.n_x], float(x[-2]), model.with_params(kx=float(x[-1]))) for x in br.x[1:-1]]

        def gauss():
            for c, w, m in pts:
                gauss_floquet(hb, m, c, w, m.param_vector())

        def cvodes():
            for c, w, m in pts:
                monodromy_along_hb_orbit(hb, c, w, m)

        def stab(method):
            def run():
                for c, w, m in pts:
                    hb_floquet(hb, c, w, m, method=method)
            return run

        def timed(f, n):
            t0 = time.perf_counter()
            f()
            return (time.perf_counter() - t0) / n * 1e3

        for f in (gauss, cvodes, stab("gauss"), stab("cvodes")):   # warm caches (integrator, mapped functions)
            f()
        full = branch(True)
        t = {k: [] for k in ("cont", "gauss", "cvodes", "sg", "sc", "full")}
        for _ in range(ROUNDS):
            t["cont"].append(timed(lambda: branch(False), len(br)))
            t["gauss"].append(timed(gauss, len(pts)))
            t["cvodes"].append(timed(cvodes, len(pts)))
            t["sg"].append(timed(stab("gauss"), len(pts)))
            t["sc"].append(timed(stab("cvodes"), len(pts)))
            t["full"].append(timed(lambda: branch(True), len(full)))
        med = {k: statistics.median(v) for k, v in t.items()}
        dist, est = 0.0, 0.0
        for c, w, m in pts[::5]:
            g, _ = gauss_floquet(hb, m, c, w, m.param_vector())
            ref = np.linalg.eigvals(monodromy_along_hb_orbit(hb, c, w, m, rtol=1e-13))
            dist, est = max(dist, multiplier_distance(g.multipliers, ref)), max(est, g.error_estimate)
        refined = len(full.meta.get("decided_by", {}))
        print(f"| {list(H)} | {len(br)} | {med['cont']:.2f} | {med['gauss']:.2f} | {med['cvodes']:.2f} | "
              f"{med['cvodes'] / med['gauss']:.1f} | {med['sg']:.2f} | {med['sc']:.2f} | {med['sc'] / med['sg']:.1f} | "
              f"{med['full']:.2f} | {refined} of {len(full)} | {dist:.1e} | {est:.1e} |")
    print(f"\nload average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def main():
    branch_table()
    stability_table()
    print(f"\nprocess max RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
