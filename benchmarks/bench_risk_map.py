"""Benchmark: a squeal-risk map serially vs on a local Dask cluster (issue 15).

Wall time of an N x N map (default 40 x 40, the paper's polynomial joint over kx and knl,
``casquealer/studies/paper/map_polynomial_kx_knl.py``) computed in-process (``scheduler="serial"``)
and on a local cluster of W single-threaded worker processes (default 2), interleaved
serial, cluster, serial, cluster, ... (``--repeat`` pairs), each run in a fresh Python process
(cold CasADi caches on both sides: what a user pays); medians, the speed-up serial / cluster,
the rows' own times summed (the work: equal on both sides when a worker adds no overhead; a wall
time well above work / W means the workers did not get W cores), the cluster start-up time, the
peak memory (max RSS) of the serial process and of every worker, and the load average before each
run (the machine is shared: read the speed-up next to it). The reference is the machine's own
parallel capacity in the same window: W serial maps run at once as W plain processes
(speed-up W x one serial run / their wall time).

    python benchmarks/bench_risk_map.py                      # 40 x 40, 2 workers, 2 pairs
    python benchmarks/bench_risk_map.py --n 10 --repeat 2    # a smaller grid
    python benchmarks/bench_risk_map.py --problem map_elasto_slip_kx_kt --n 8
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time


def one_run(problem: str, n: int, mode: str, workers: int) -> dict:
    """One map in this process; a JSON line with wall time and memory."""
    import casquealer as cq
    from casquealer.studies.study import load_map_problem

    mp = load_map_problem(problem).resized(n, n)
    load = os.getloadavg()
    if mode == "serial":
        t0 = time.perf_counter()
        res = cq.risk_map(mp.model, mp.grid1, mp.grid2, scheduler="serial", progress=False, **mp.options)
        wall = time.perf_counter() - t0
        return {"mode": mode, "wall": wall, "startup": 0.0, "load": load, "counts": res.counts(),
                "work": sum(res.meta["row_seconds"].values()),
                "rss_mib": [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024]}
    import logging

    from dask.distributed import Client, LocalCluster

    from casquealer.analysis.risk_map import WORKER_ENV

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.ERROR, env=WORKER_ENV)
    client = Client(cluster)
    client.wait_for_workers(workers)
    startup = time.perf_counter() - t0
    try:
        t1 = time.perf_counter()
        res = cq.risk_map(mp.model, mp.grid1, mp.grid2, scheduler=client, progress=False, **mp.options)
        wall = time.perf_counter() - t1
        rss = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    finally:
        client.close()
        cluster.close()
    return {"mode": mode, "wall": wall + startup, "startup": startup, "load": load, "counts": res.counts(),
            "work": sum(res.meta["row_seconds"].values()),
            "rss_mib": sorted(rss.values())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="map_polynomial_kx_knl")
    ap.add_argument("--n", type=int, default=40, help="cells per side (default 40)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2, help="serial/cluster pairs (default 2)")
    ap.add_argument("--one", choices=("serial", "cluster"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one_run(args.problem, args.n, args.one, args.workers)))
        return
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    runs: dict[str, list[dict]] = {"serial": [], "cluster": [], "reference": []}
    cmd = [sys.executable, __file__, "--problem", args.problem, "--n", str(args.n), "--workers", str(args.workers),
           "--one"]
    for k in range(args.repeat):
        for mode in ("serial", "cluster", "reference"):
            if mode == "reference":
                # the machine's own parallel capacity: W serial maps at once in W plain processes; with W free
                # cores each takes as long as one alone
                t0 = time.perf_counter()
                procs = [subprocess.Popen(cmd + ["serial"], stdout=subprocess.PIPE, text=True, env=env)
                         for _ in range(args.workers)]
                outs = [p.communicate()[0] for p in procs]
                rs = [json.loads(o.strip().splitlines()[-1]) for o in outs]
                r = dict(rs[0], mode=mode, wall=time.perf_counter() - t0, rss_mib=[m for x in rs for m in x["rss_mib"]])
                r["speedup"] = args.workers * runs["serial"][-1]["wall"] / r["wall"]
                runs[mode].append(r)
                print(f"pair {k + 1}, reference ({args.workers} serial maps at once in plain processes): "
                      f"{r['wall']:.1f} s, i.e. the machine gives a speed-up of {r['speedup']:.2f}", flush=True)
                continue
            out = subprocess.run(cmd + [mode], capture_output=True, text=True, env=env, check=True).stdout
            r = json.loads(out.strip().splitlines()[-1])
            runs[mode].append(r)
            print(f"pair {k + 1}, {mode}: {r['wall']:.1f} s (start-up {r['startup']:.1f} s, rows' own time summed "
                  f"{r['work']:.1f} s), load average "
                  f"{r['load'][0]:.2f}, max RSS {', '.join(f'{m:.0f}' for m in r['rss_mib'])} MiB", flush=True)
    ser = statistics.median(r["wall"] for r in runs["serial"])
    clu = statistics.median(r["wall"] for r in runs["cluster"])
    same = all(r["counts"] == runs["serial"][0]["counts"] for m in runs.values() for r in m)
    print(f"\n{args.problem}, {args.n} x {args.n} cells, {os.cpu_count()} cores; medians of {args.repeat}:")
    print("| run | wall [s] | rows' own time summed [s] | cluster start-up [s] | max RSS per process [MiB] "
          "| load average (1 min) before |")
    print("|---|---|---|---|---|---|")
    for mode, label in (("serial", "serial (in-process)"), ("cluster", f"local cluster, {args.workers} workers")):
        rs = runs[mode]
        print(f"| {label} | {statistics.median(r['wall'] for r in rs):.1f} | {statistics.median(r['work'] for r in rs):.1f} | "
              f"{statistics.median(r['startup'] for r in rs):.1f} | "
              f"{statistics.median(max(r['rss_mib']) for r in rs):.0f} | "
              f"{', '.join(format(r['load'][0], '.2f') for r in rs)} |")
    ref = statistics.median(r["speedup"] for r in runs["reference"])
    print(f"\nspeed-up serial / cluster: {ser / clu:.2f} (ideal {args.workers}; the machine's own, {args.workers} "
          f"plain processes at once: {ref:.2f}); class counts identical in every run: {same} {runs['serial'][0]['counts']}")


if __name__ == "__main__":
    main()
