"""Benchmark: matrix models -- how the cost of HB and CEA grows with the number of DOFs n.

Model: ``cq.BrakeModel.embedded(n, coupling=1e4)`` (the paper's module on a chain of n - 2 DOFs).
For n = 10, 100, 1 000, 10 000, 100 000 (``--quick``: up to 10 000) and HB {1}, {1, 3, 5}, condensed
and (while it fits: n <= 100) uncondensed, one run per cell in a fresh subprocess (peak memory is its
maximum resident set): build time (model + Hopf point by CEA + branch set-up), time per branch point of
a 30-step kx branch from the first Hopf point (no stability), and the CEA of the band 3..7 rad/s at
kx = 20. Cells are run twice, interleaved (A B A B), and the median is kept; the load average is
recorded. Exponents a of cost ~ n^a are least-squares slopes over n >= 1 000. The target run: n = 100 000,
a 100-point HB {1} branch with stability (condensed Hill), wall time and peak memory (of the process and
of its largest stability worker), three times with the default worker processes and twice serial,
interleaved.

    python benchmarks/bench_matrix_models.py [--quick] [--no-target | --target-only]

Writes ``out/bench_matrix_models/table.md`` and ``cost_vs_n.png`` (``--target-only``: ``target.md``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r'''
import json, resource, sys, time
import casquealer as cq
n, H, condense, steps, stability, tol, workers = json.loads(sys.argv[1])
t0 = time.perf_counter()
model = cq.BrakeModel.embedded(n=n, coupling=1e4)
t_model = time.perf_counter() - t0
t1 = time.perf_counter()
cea = cq.complex_eigenvalues(model, band=(3.0, 7.0), kx=20.0)
t_cea = time.perf_counter() - t1
hp = cq.cea_hopf_points(model, "kx", (7.5, 7.7), band=(3.0, 7.0), n=2)[0]
out = {"n": n, "model": t_model, "cea": t_cea, "cea_modes": len(cea.modes)}
if H:
    opts = cq.ContinuationOptions(max_steps=steps, progress=False, stability=stability, newton_tol=tol,
                                  stability_workers=workers)
    t2 = time.perf_counter()
    br = cq.continuation(model, "kx", start=hp, method=cq.HarmonicBalance(H, condense=condense), bounds=(3, 40),
                         options=opts)
    out.update(wall=time.perf_counter() - t2, points=len(br.param), build=br.meta["build_time"],
               per_point=br.meta["continuation_time"] / len(br.param), floquet=br.meta.get("floquet_time"),
               stop=br.meta["stop_reason"], folds=[f.value for f in br.folds],
               stability_workers=br.meta.get("stability_workers"))
out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
out["peak_worker_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
print(json.dumps(out))
'''


def child(n, H, condense, steps=30, stability=False, tol=1e-10, timeout=900, workers=None):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    try:
        r = subprocess.run([sys.executable, "-c", CHILD, json.dumps([n, H, condense, steps, stability, tol, workers])],
                           capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        return {"n": n, "error": "timeout"}
    if r.returncode:
        return {"n": n, "error": r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "failed"}
    return json.loads(r.stdout.strip().splitlines()[-1])


def slope(ns, ys):
    import numpy as np

    pts = [(n, y) for n, y in zip(ns, ys) if n >= 1000 and y and y > 0]
    if len(pts) < 2:
        return float("nan")
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-target", action="store_true")
    ap.add_argument("--target-only", action="store_true", help="only the n = 100 000 target run")
    args = ap.parse_args()
    ns = [] if args.target_only else [10, 100, 1000, 10000] if args.quick else [10, 100, 1000, 10000, 100000]
    out = Path("out/bench_matrix_models")
    out.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()
    cells = {}
    for n in ns:
        tol = 1e-9 if n >= 100000 else 1e-10  # the stiff chain at n = 100 000: see README, matrix models
        routes = [(H, True) for H in ([1], [1, 3, 5])] + ([(H, False) for H in ([1], [1, 3, 5])] if n <= 100 else [])
        for _rep in range(2):  # interleaved: every route once, then again
            for H, cond in routes:
                r = child(n, H, cond, tol=tol)
                cells.setdefault((n, str(H), cond), []).append(r)
                print(n, H, "condensed" if cond else "full", {k: r.get(k) for k in ("per_point", "peak_mb", "error")},
                      flush=True)
    lines = [f"load average before: {load0[0]:.2f}, after: {os.getloadavg()[0]:.2f}", "",
             "| n | HB | route | build [s] | CEA band [s] | per point [ms] | points | peak [MB] |",
             "|---|---|---|---|---|---|---|---|"]
    series = {}
    for (n, H, cond), runs in cells.items():
        ok = [r for r in runs if "error" not in r]
        if not ok:
            lines.append(f"| {n} | {H} | {'condensed' if cond else 'full'} | {runs[0]['error']} | | | | |")
            continue
        med = {k: statistics.median(r[k] for r in ok) for k in ("build", "cea", "per_point", "peak_mb", "model")}
        lines.append(f"| {n} | {H} | {'condensed' if cond else 'full'} | {med['model'] + med['build']:.3f} | "
                     f"{med['cea']:.3f} | {1e3 * med['per_point']:.2f} | {ok[0]['points']} | {med['peak_mb']:.0f} |")
        series.setdefault((H, cond), []).append((n, med["per_point"], med["cea"], med["peak_mb"]))
    lines.append("")
    for (H, cond), pts in series.items():
        if cond:
            lines.append(f"exponent a (per point ~ n^a, n >= 1000), HB {H} condensed: "
                         f"{slope([p[0] for p in pts], [p[1] for p in pts]):.2f}; CEA: "
                         f"{slope([p[0] for p in pts], [p[2] for p in pts]):.2f}; memory: "
                         f"{slope([p[0] for p in pts], [p[3] for p in pts]):.2f}")
    if not args.no_target and not args.quick:
        lines += ["", "target run, n = 100 000, HB {1} condensed, 100 steps with stability (wall: the continuation "
                      "call; the model and its Hopf point by CEA are built before it):"]
        runs = {"default workers": [], "serial": []}
        workers_of = {"default workers": None, "serial": 1}
        # interleaved: the default (worker processes for the stability) and serial, A B A B A
        for label in ("default workers", "serial", "default workers", "serial", "default workers"):
            t = child(100000, [1], True, steps=100, stability=True, tol=1e-9, timeout=1800, workers=workers_of[label])
            runs[label].append(t)
            lines.append(f"- {label}: " + json.dumps(t))
            print(lines[-1], flush=True)
        for label, rs in runs.items():
            ok = [r["wall"] for r in rs if "wall" in r]
            if ok:
                lines.append(f"- {label}: median wall {statistics.median(ok):.1f} s over {len(ok)} runs")
        lines.append(f"- load average after the target runs: {os.getloadavg()[0]:.2f}")
    (out / ("target.md" if args.target_only else "table.md")).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if args.target_only:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for (H, cond), pts in series.items():
        ax.loglog([p[0] for p in pts], [1e3 * p[1] for p in pts], "o-" if cond else "s--",
                  label=f"HB {H} {'condensed' if cond else 'full'}, per point")
        if cond and H == "[1]":
            ax.loglog([p[0] for p in pts], [1e3 * p[2] for p in pts], "^:", label="CEA of the band")
    ax.set_xlabel("n (DOFs)")
    ax.set_ylabel("time [ms]")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "cost_vs_n.png", dpi=120)
    print(f"wrote {out / 'table.md'} and {out / 'cost_vs_n.png'}")


if __name__ == "__main__":
    main()
