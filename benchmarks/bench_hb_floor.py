"""Benchmark: what an HB point of the paper's kx family costs at least, against AUTO-07p's
collocation point in the same window (issue 13's target: the HB {1} point, stability included, at
most 0.05x AUTO's point at NTST 80).

The HB stability that issue 13 asks for has two parts at every point: the monodromy along the HB
orbit and Hill's method beside it. This measures, on the points of the HB branches (polynomial
joint, Table B.1, kx bounds (3, 40)), each part alone and the continuation without stability,
against AUTO-07p's NTST-80 point, interleaved (each round: AUTO, then every casquealer
measurement in turn; medians over ``--rounds``; the load average and a CPU probe recorded):

* ``continuation``: the HB branch without stability (``stability=False``), wall per point;
* ``Hill eig``: LAPACK's dgeev (``numpy.linalg.eig``, eigenvalues and right eigenvectors, which
  the rule for the physical exponents reads) of the point's Hill matrix, built beforehand
  (:func:`~casquealer.periodic.hb.hill.hill_matrix`, the basis
  :func:`~casquealer.periodic.hb.hill.hill_basis`): the dense eigensolve alone, no bookkeeping;
* ``Hill eigvals``: the same without eigenvectors (``numpy.linalg.eigvals``), a bound below any
  rule that reads eigenvectors;
* ``Gauss monodromy``: :func:`~casquealer.periodic.hb.monodromy.gauss_floquet` per point;
* ``branch``: the front door with stability at its defaults (everything, refinement included).

Each is a lower bound of the HB point with stability only where it is a part of it; their sum
(continuation + Hill eig + Gauss) is what remains without any bookkeeping, and the table gives
every figure as a ratio to AUTO's point and says whether it fits in 0.05x.

    python benchmarks/bench_hb_floor.py                       # HB {1}, {1, 3, 5}, {1..15}; 5 rounds
    python benchmarks/bench_hb_floor.py --harmonics 1 --rounds 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import auto07p  # noqa: E402
from bench_vs_auto import BOUNDS, _cpu_probe  # noqa: E402

import casquealer as cq  # noqa: E402
from casquealer.periodic.hb.hill import hill_basis, hill_matrix, hill_order, hill_sample_count  # noqa: E402
from casquealer.periodic.hb.monodromy import gauss_floquet, orbit_jacobians  # noqa: E402

AUTO_NTST = 80
TARGET = 0.05


def hb_points(model, hopf, harmonics):
    """The points of the HB branch (no stability) as (coefficients, omega, model), the HB
    discretisation, and the Hill matrices at the points."""
    br = cq.continuation(model, "kx", start=hopf, method=cq.HarmonicBalance(list(harmonics)), bounds=BOUNDS,
                         options=cq.ContinuationOptions(progress=False, stability=False))
    hb = br.equations(0)
    pts = [(x[:hb.layout.n_x], float(x[-2]), model.with_params(kx=float(x[-1]))) for x in br.x[1:-1]]
    H = hill_order(hb.harmonics)
    n_samples = hill_sample_count(hb.n_time, H)
    tau = np.arange(n_samples) / n_samples
    mats = []
    for c, w, m in pts:
        J = orbit_jacobians(hb, m, c, w, m.param_vector(), tau)
        mats.append(hill_matrix(J, w, hill_basis(J, H)))
    return hb, pts, mats


def per_point(f, n: int) -> float:
    t0 = time.perf_counter()
    f()
    return 1e3 * (time.perf_counter() - t0) / n


def measure(harmonic_sets, rounds: int, use_auto: bool, log=print) -> dict:
    model = cq.BrakeModel.paper("polynomial")
    hopf = cq.hopf_points(model, "kx", BOUNDS)[0]
    auto_dir = auto07p.ensure_built(log) if use_auto else None
    sets = {}
    for h in harmonic_sets:
        hb, pts, mats = hb_points(model, hopf, h)
        sets[h] = dict(hb=hb, pts=pts, mats=mats, size=mats[0].shape[0])

    def branch(h, stability):
        opts = cq.ContinuationOptions(progress=False, stability=stability, stability_workers=1)
        return cq.continuation(model, "kx", start=hopf, method=cq.HarmonicBalance(list(h)), bounds=BOUNDS, options=opts)

    def timers(h):
        s = sets[h]
        n_full = len(branch(h, True))   # warm: CasADi functions, refinement meshes
        n_cont = len(branch(h, False))
        return {
            "continuation": lambda: per_point(lambda: branch(h, False), n_cont),
            "Hill eig": lambda: per_point(lambda: [np.linalg.eig(a) for a in s["mats"]], len(s["mats"])),
            "Hill eigvals": lambda: per_point(lambda: [np.linalg.eigvals(a) for a in s["mats"]], len(s["mats"])),
            "Gauss monodromy": lambda: per_point(lambda: [gauss_floquet(s["hb"], m, c, w, m.param_vector())
                                                          for c, w, m in s["pts"]], len(s["pts"])),
            "branch": lambda: per_point(lambda: branch(h, True), n_full),
        }

    timer = {h: timers(h) for h in harmonic_sets}
    runs: dict = {"auto": [], "probe": [], "load": [], **{str(h): {k: [] for k in timer[h]} for h in harmonic_sets}}
    for r in range(rounds):
        runs["load"].append(os.getloadavg())
        runs["probe"].append(_cpu_probe())
        if auto_dir:
            a = auto07p.run_kx(AUTO_NTST)
            runs["auto"].append(1e3 * a["wall"] / a["points"])
            log(f"round {r}: AUTO-07p NTST {AUTO_NTST} {runs['auto'][-1]:.3f} ms/point")
        for h in harmonic_sets:
            for k, f in timer[h].items():
                runs[str(h)][k].append(f())
            log(f"round {r}: HB {list(h)} " + ", ".join(f"{k} {v[-1]:.3f}" for k, v in runs[str(h)].items()) + " ms/point")
    return {"runs": runs, "sizes": {str(h): sets[h]["size"] for h in harmonic_sets},
            "points": {str(h): len(sets[h]["pts"]) for h in harmonic_sets}, "auto": auto_dir}


def table(res: dict, harmonic_sets) -> str:
    runs = res["runs"]
    auto = statistics.median(runs["auto"]) if runs["auto"] else float("nan")
    lines = [f"AUTO-07p NTST {AUTO_NTST}: {auto:.3f} ms per point (median of {len(runs['auto'])}); target "
             f"{TARGET} x = {TARGET * auto:.3f} ms" if runs["auto"] else "AUTO-07p not available: ratios skipped",
             f"load averages before the rounds: {'; '.join('/'.join(f'{v:.2f}' for v in ld) for ld in runs['load'])}; "
             f"CPU probe {min(runs['probe']):.1f}-{max(runs['probe']):.1f} ms", "",
             "| HB | Hill matrix | measurement | ms per point | ratio to AUTO's point | within 0.05x |",
             "|---|---|---|---|---|---|"]
    for h in harmonic_sets:
        med = {k: statistics.median(v) for k, v in runs[str(h)].items()}
        med["continuation + Hill eig + Gauss"] = med["continuation"] + med["Hill eig"] + med["Gauss monodromy"]
        for k, v in med.items():
            ratio = v / auto
            lines.append(f"| {{{', '.join(map(str, h))}}} | {res['sizes'][str(h)]} | {k} | {v:.3f} | {ratio:.3f} | "
                         f"{'yes' if ratio <= TARGET else 'no'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--harmonics", type=int, nargs="*", default=[1, 5, 15],
                    help="odd H: the sets {1, 3, ..., H} (default 1 5 15)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--no-auto", action="store_true")
    ap.add_argument("--out", default=os.path.join("out", "bench_hb_floor"))
    a = ap.parse_args(argv)
    sets = [tuple(range(1, H + 1, 2)) for H in a.harmonics]
    res = measure(sets, a.rounds, not a.no_auto)
    text = table(res, sets)
    print("\n" + text)
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "results.md"), "w") as f:
        f.write(text + "\n")
    with open(os.path.join(a.out, "results.json"), "w") as f:
        json.dump({"runs": res["runs"], "sizes": res["sizes"], "points": res["points"]}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
