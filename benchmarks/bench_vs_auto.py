"""Benchmark: casquealer against AUTO-07p, side by side in the same run, on the paper's kx family.

The family: polynomial joint, Table B.1, from the lower Hopf point kx = 7.6088 over the folds at
7.00216 and 32.99657 back to the upper Hopf point, kx bounds (3, 40), Floquet multipliers at every
point. Three measurements, each repeated ``--repeat`` times, interleaved (for each repeat, every
configuration in turn: casquealer, AUTO, casquealer, AUTO, ...), medians over the repeats, the
1-, 5- and 15-minute load averages (``os.getloadavg()``) recorded before every run:

1. Collocation against NTST (default 20, 40, 80, 160, 320; NCOL 4), cost per point:
   - casquealer at its defaults (``continue_collocation``, ds_max 2), end-to-end wall time of the
     branch divided by its points, in the same process after one untimed run at that NTST (the
     CasADi functions are built once per model structure and mesh, as a user's second run finds
     them), and the part spent in continuation + Floquet (``meta``);
   - casquealer at equal work: ds_max and relative_step scaled by one factor, calibrated once
     (at the first NTST) so that the branch has as many points as AUTO's (745);
   - AUTO-07p at DSMAX 2, NMX 745 (one pass over the family), the time of its periodic run.
   The figure to report is the ratio casquealer / AUTO of the time per point (at defaults and at
   equal points): these machines are shared and noisy, a ratio measured in one window is stable,
   absolute times are not.
2. Harmonic balance against the number of harmonics: the odd sets {1}, {1, 3}, ..., {1, 3, ..., H}
   for the odd H of ``--harmonics`` (default 1, 3, ..., 15), ``HarmonicBalance`` at its defaults,
   stability included (monodromy along the HB orbit and Hill's method at every point), end-to-end
   wall per point after one untimed run, and the ratio to AUTO's collocation point at NTST 80
   (the NTST of the AUTO file; the nearest measured NTST if 80 is not in the sweep).

Without AUTO-07p (not built and not buildable: see ``benchmarks/auto07p.py``) casquealer is timed
alone and the output says that the comparison was skipped. The output states which collocation
path of casquealer ran (:func:`collocation_path`).

Writes ``results.md`` (tables), ``results.json`` (every run), ``cost_vs_ntst.png`` and
``cost_vs_harmonics.png`` (log-log) to ``--out`` (default ``out/bench_vs_auto``, ignored by git).

    python benchmarks/bench_vs_auto.py --quick             # NTST 20, 80; harmonics 1, 3, 5; 1 repeat
    python benchmarks/bench_vs_auto.py                     # the full sweep, 3 repeats
    python benchmarks/bench_vs_auto.py --ntst 80 160 --harmonics 1 3 --repeat 5 --out /tmp/b
    python benchmarks/bench_vs_auto.py --no-auto           # casquealer alone
    python benchmarks/bench_vs_auto.py --predictor quadratic   # the second-order predictor
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import auto07p  # noqa: E402

BOUNDS = (3.0, 40.0)
NCOL = 4
DS_MAX = 2.0  # casquealer's default and AUTO's DSMAX here
AUTO_POINTS = auto07p.ONE_PASS_NMX_DSMAX_2
#: AUTO-07p runs on one core: casquealer's Floquet multipliers too (its default may share long
#: branches' points among worker processes, ContinuationOptions.stability_workers)
SINGLE_CORE = 1


def collocation_path() -> str:
    """Which path casquealer's collocation kernels run on (:func:`casquealer.core.kernels.kernel_path`)
    and how its point functions are evaluated (:func:`casquealer.core.evaluation.point_function_path`)."""
    from casquealer.core.evaluation import point_function_path
    from casquealer.core.kernels import kernel_path

    return f"{kernel_path()}; point functions: {point_function_path()}"


def _load() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def _cpu_probe() -> float:
    """Milliseconds of a fixed pure-Python loop, timed just before a run: the host's speed at that
    moment (a shared virtual machine can run at half speed without the load average showing it)."""
    t0 = time.perf_counter()
    s = 0
    for i in range(200_000):
        s += i
    return 1e3 * (time.perf_counter() - t0)


class Casquealer:
    """The model, its Hopf point and the timed casquealer runs (in this process)."""

    def __init__(self, predictor: str | None = None):
        import casquealer as cq

        self.cq = cq
        #: options every casquealer run gets beyond the benchmark's (the predictor, when asked for)
        self.extra = {} if predictor is None else {"predictor": predictor}
        self.model = cq.BrakeModel.paper("polynomial")
        self.hopf = cq.hopf_points(self.model, "kx", BOUNDS)[0]
        self.warm: set = set()

    def collocation(self, ntst: int, k: float = 1.0, stability: bool = True, timed: bool = True) -> dict:
        """The branch at ds_max = 2 k, relative_step = 0.05 k (k = 1: the defaults)."""
        cq = self.cq
        key = ("col", ntst, k, stability)
        if timed and key not in self.warm:
            self.collocation(ntst, k, stability, timed=False)
            self.warm.add(key)
        opts = cq.ContinuationOptions(ds_max=DS_MAX * k, relative_step=0.05 * k, stability=stability,
                                      progress=False, stability_workers=SINGLE_CORE, **self.extra)
        load = _load()
        t0 = time.perf_counter()
        br = cq.continuation(self.model, "kx", start=self.hopf, method=cq.Collocation(ntst=ntst, ncol=NCOL),
                             bounds=BOUNDS, options=opts)
        wall = time.perf_counter() - t0
        return self._row(br, wall, load, ntst=ntst, k=k)

    def hb(self, harmonics: tuple[int, ...]) -> dict:
        key = ("hb", harmonics)
        if key not in self.warm:
            self._hb(harmonics)
            self.warm.add(key)
        return self._hb(harmonics)

    def _hb(self, harmonics):
        load = _load()
        t0 = time.perf_counter()
        opts = self.cq.ContinuationOptions(progress=False, stability=True, stability_workers=SINGLE_CORE, **self.extra)
        br = self.cq.continuation(self.model, "kx", start=self.hopf, method=self.cq.HarmonicBalance(list(harmonics)),
                                  bounds=BOUNDS, options=opts)
        wall = time.perf_counter() - t0
        return self._row(br, wall, load, harmonics=list(harmonics))

    @staticmethod
    def _row(br, wall, load, **what) -> dict:
        n = len(br)
        its = [s.get("iterations", 0) for s in br.stats[1:]]
        cont, floq = br.meta.get("continuation_time", float("nan")), br.meta.get("floquet_time", float("nan"))
        return dict(what, points=n, wall=wall, ms_per_point=1e3 * wall / n, cont_floq_ms=1e3 * (cont + floq) / n,
                    floquet_ms=1e3 * floq / n, newton_per_point=sum(its) / max(1, len(its)),
                    folds=sorted(f.value for f in br.folds), loadavg_before=load)


def calibrate_equal_points(cqr: Casquealer, ntst: int, target: int, log) -> float:
    """The factor k of ds_max and relative_step that gives ``target`` points (within 3 %): a secant
    on log(points) against log(k), branches with Floquet multipliers (the points that locate
    stability changes count too)."""
    ks, ps = [1.0], [cqr.collocation(ntst, 1.0, timed=False)["points"]]
    k = ps[0] / target  # first guess: points ~ 1 / k
    for _ in range(5):
        p = cqr.collocation(ntst, k, timed=False)["points"]
        log(f"  calibration at NTST {ntst}: k = {k:.4g} -> {p} points (target {target})")
        ks.append(k)
        ps.append(p)
        if abs(p - target) <= 0.03 * target:
            return k
        slope = (math.log(ps[-1]) - math.log(ps[-2])) / (math.log(ks[-1]) - math.log(ks[-2]))
        if not math.isfinite(slope) or slope >= -0.05:
            slope = -0.5
        k = k * (target / p) ** (1.0 / slope)
    return min(zip(ks, ps), key=lambda kp: abs(kp[1] - target))[0]


def _median(rows: list[dict], key: str) -> float:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return statistics.median(vals) if vals else float("nan")


def _loads(rows: list[dict]) -> str:
    return "; ".join("/".join(f"{v:.2f}" for v in r["loadavg_before"]) for r in rows)


def _line(rep: int, what: str, r: dict) -> str:
    load = "/".join(f"{v:.2f}" for v in r["loadavg_before"])
    return (f"rep {rep} {what} {r['points']:4d} points {r['ms_per_point']:7.2f} ms/point  load {load}"
            f"  probe {r.get('probe_ms', float('nan')):.1f} ms")


def run(ntsts, harmonic_sets, repeat, use_auto, log=print, predictor: str | None = None) -> dict:
    info = {"collocation_path": collocation_path(), "repeat": repeat, "ntst": list(ntsts),
            "predictor": predictor or "the default (tangent)",
            "harmonic_sets": [list(h) for h in harmonic_sets], "started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
            "cpus": os.cpu_count(), "loadavg_start": _load()}
    auto_dir = auto07p.ensure_built(log) if use_auto else None
    info["auto"] = auto_dir or ("not requested (--no-auto)" if not use_auto else "AUTO-07p not available")
    log(f"collocation path: {info['collocation_path']}; AUTO-07p: {info['auto']}")
    cqr = Casquealer(predictor)
    k_eq = calibrate_equal_points(cqr, ntsts[0], AUTO_POINTS, log) if ntsts else 1.0
    info["equal_points_factor"] = k_eq
    runs: dict = {"cq": {n: [] for n in ntsts}, "cq_eq": {n: [] for n in ntsts}, "auto": {n: [] for n in ntsts},
                  "hb": {str(h): [] for h in harmonic_sets}}
    for rep in range(repeat):
        for n in ntsts:  # A B A' interleaved: casquealer, AUTO, casquealer at equal points
            p = _cpu_probe()
            r = dict(cqr.collocation(n), probe_ms=p)
            runs["cq"][n].append(r)
            log(_line(rep, f"NTST {n:3d} casquealer    ", r))
            if auto_dir:
                p = _cpu_probe()
                a = auto07p.run_kx(n, DS_MAX, AUTO_POINTS)
                a.update(ms_per_point=1e3 * a["wall"] / a["points"], probe_ms=p)
                runs["auto"][n].append(a)
                log(_line(rep, f"NTST {n:3d} AUTO-07p      ", a))
            p = _cpu_probe()
            r = dict(cqr.collocation(n, k_eq), probe_ms=p)
            runs["cq_eq"][n].append(r)
            log(_line(rep, f"NTST {n:3d} casquealer (=)", r))
        for h in harmonic_sets:
            p = _cpu_probe()
            r = dict(cqr.hb(h), probe_ms=p)
            runs["hb"][str(h)].append(r)
            log(_line(rep, f"HB {list(h)}", r))
    info["finished"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    return {"info": info, "runs": runs}


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}" if b and math.isfinite(a) and math.isfinite(b) else "-"


def _probe_summary(runs: dict) -> str:
    """One line on the CPU probe times before the runs (:func:`_cpu_probe`): the host's speed."""
    probes = [r["probe_ms"] for group in runs.values() for rows in group.values() for r in rows if "probe_ms" in r]
    if not probes:
        return "CPU probe: not recorded"
    return (f"CPU probe before each run (a fixed pure-Python loop; the host's speed, which the load average does "
            f"not show): median {statistics.median(probes):.1f} ms, range {min(probes):.1f}-{max(probes):.1f} ms "
            f"over {len(probes)} runs")


def tables(res: dict) -> str:
    info, runs = res["info"], res["runs"]
    ntsts = info["ntst"]
    have_auto = any(runs["auto"][n] for n in ntsts)
    lines = [f"# casquealer vs AUTO-07p, kx family (polynomial joint, Table B.1), {info['started']}", "",
             f"- casquealer collocation path: **{info['collocation_path']}**",
             f"- AUTO-07p: {info['auto'] if have_auto else 'the comparison was skipped: ' + str(info['auto'])}",
             f"- casquealer's predictor: {info.get('predictor', 'the default (tangent)')}",
             f"- {info['repeat']} repeat(s), interleaved, medians; {info['cpus']} CPUs; load averages (1/5/15 min) "
             "before each run in the last column, one group per repeat",
             f"- equal points: casquealer with ds_max = {DS_MAX * info['equal_points_factor']:.3g} and relative_step = "
             f"{0.05 * info['equal_points_factor']:.3g} (one factor, calibrated to AUTO's {AUTO_POINTS} points at "
             f"NTST {ntsts[0] if ntsts else '-'})", f"- {_probe_summary(runs)}", ""]
    if ntsts:
        lines += ["## Collocation, cost per point against NTST (NCOL 4, Floquet multipliers at every point)", "",
                  "| NTST | casquealer points | ms/point | of which continuation + Floquet | Newton it./point | "
                  "casquealer (equal points) points | ms/point | AUTO-07p points | ms/point | AUTO Newton it./point | "
                  "ratio cq/AUTO per point, defaults | ratio per point, equal points | load averages (cq; AUTO; cq =) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for n in ntsts:
            c, e, a = runs["cq"][n], runs["cq_eq"][n], runs["auto"][n]
            cm, em = _median(c, "ms_per_point"), _median(e, "ms_per_point")
            am = _median(a, "ms_per_point") if a else float("nan")
            lines.append(
                f"| {n} | {c[0]['points']} | {cm:.2f} | {_median(c, 'cont_floq_ms'):.2f} | {_median(c, 'newton_per_point'):.2f} "
                f"| {e[0]['points']} | {em:.2f} | {a[0]['points'] if a else '-'} | {am:.2f} | "
                f"{_median(a, 'newton_per_point') if a else float('nan'):.2f} | {_ratio(cm, am)} | {_ratio(em, am)} | "
                f"{_loads(c)}; {_loads(a) if a else '-'}; {_loads(e)} |")
        lines += ["", "Folds (kx): " + "; ".join(
            f"NTST {n}: casquealer " + ", ".join(f"{v:.10f}" for v in runs["cq"][n][0]["folds"])
            + (", AUTO " + ", ".join(f"{v:.11g}" for v in runs["auto"][n][0]["folds"]) if runs["auto"][n] else "")
            for n in ntsts), ""]
    hb = runs["hb"]
    if hb:
        ref_n, ref = _auto_reference(res)
        lines += ["## Harmonic balance, cost per point against the number of harmonics (stability included)", "",
                  f"| harmonics | count | points | ms/point | of which Floquet | Newton it./point | ratio to AUTO's "
                  f"collocation point (NTST {ref_n if ref_n else '-'}) | load averages |", "|---|---|---|---|---|---|---|---|"]
        for rows in hb.values():
            if not rows:
                continue
            m = _median(rows, "ms_per_point")
            lines.append(f"| {{{', '.join(map(str, rows[0]['harmonics']))}}} | {len(rows[0]['harmonics'])} | {rows[0]['points']} "
                         f"| {m:.2f} | {_median(rows, 'floquet_ms'):.2f} | {_median(rows, 'newton_per_point'):.2f} | "
                         f"{_ratio(m, ref) if ref else '-'} | {_loads(rows)} |")
    return "\n".join(lines) + "\n"


def _auto_reference(res: dict):
    """(NTST, AUTO ms per point) at NTST 80 or the nearest measured NTST; (None, None) without AUTO."""
    measured = [n for n, rows in res["runs"]["auto"].items() if rows]
    if not measured:
        return None, None
    n = min(measured, key=lambda v: abs(math.log(int(v) / 80)))
    return n, _median(res["runs"]["auto"][n], "ms_per_point")


def plots(res: dict, out: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs, ntsts, files = res["runs"], res["info"]["ntst"], []
    if ntsts:
        fig, ax = plt.subplots(figsize=(6, 4.2))
        for key, label, style in (("cq", "casquealer, defaults", "o-"), ("cq_eq", "casquealer, equal points", "s--"),
                                  ("auto", "AUTO-07p, DSMAX 2", "^-")):
            xs = [n for n in ntsts if runs[key][n]]
            if xs:
                ax.loglog(xs, [_median(runs[key][n], "ms_per_point") for n in xs], style, label=label)
        ax.set_title("kx family, Floquet at every point\n" + res["info"]["collocation_path"].replace("; ", "\n"),
                     fontsize=8)
        files.append(_save_loglog(fig, ax, ntsts, "NTST (mesh intervals, NCOL 4)", os.path.join(out, "cost_vs_ntst.png")))
    hb = [rows for rows in runs["hb"].values() if rows]
    if hb:
        fig, ax = plt.subplots(figsize=(6, 4.2))
        xs = [len(rows[0]["harmonics"]) for rows in hb]
        ax.loglog(xs, [_median(rows, "ms_per_point") for rows in hb], "o-", label="HB, stability included")
        ax.loglog(xs, [_median(rows, "floquet_ms") for rows in hb], "s--", label="of which stability")
        ref_n, ref = _auto_reference(res)
        if ref:
            ax.axhline(ref, color="k", ls=":", label=f"AUTO-07p collocation point, NTST {ref_n}")
        files.append(_save_loglog(fig, ax, xs, "number of harmonics (odd sets {1, 3, ..., H})",
                                  os.path.join(out, "cost_vs_harmonics.png")))
    return files


def _save_loglog(fig, ax, xs: list, xlabel: str, path: str) -> str:
    """Ticks at the measured xs, labels, grid and legend of a cost-per-point plot; written to path."""
    import matplotlib.pyplot as plt

    ax.set_xticks(xs, [str(x) for x in xs])
    ax.minorticks_off()
    ax.set_xlabel(xlabel)
    ax.set_ylabel("wall time per point [ms]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="NTST 20, 80; harmonics 1, 3, 5; one repeat")
    ap.add_argument("--repeat", type=int, default=None, help="repeats of every run (default 3, --quick 1)")
    ap.add_argument("--ntst", type=int, nargs="*", default=None, help="default 20 40 80 160 320")
    ap.add_argument("--harmonics", type=int, nargs="*", default=None,
                    help="odd H of the sets {1, 3, ..., H} (default 1 3 ... 15)")
    ap.add_argument("--no-auto", action="store_true", help="casquealer alone")
    ap.add_argument("--predictor", choices=("tangent", "quadratic"), default=None,
                    help="casquealer's pseudo-arclength predictor (default: the library's)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "out", "bench_vs_auto"))
    a = ap.parse_args(argv)
    ntsts = a.ntst if a.ntst is not None else ([20, 80] if a.quick else [20, 40, 80, 160, 320])
    hs = a.harmonics if a.harmonics is not None else ([1, 3, 5] if a.quick else list(range(1, 16, 2)))
    if any(h < 1 or h % 2 == 0 for h in hs) or any(n < 2 for n in ntsts):
        ap.error("--harmonics takes odd H >= 1, --ntst values >= 2")
    repeat = a.repeat if a.repeat is not None else (1 if a.quick else 3)
    sets = [tuple(range(1, h + 1, 2)) for h in hs]
    out = os.path.abspath(a.out)
    os.makedirs(out, exist_ok=True)
    res = run(ntsts, sets, repeat, not a.no_auto, predictor=a.predictor)
    md = tables(res)
    with open(os.path.join(out, "results.md"), "w") as f:
        f.write(md)
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(res, f, indent=1, default=str)
    files = plots(res, out)
    print()
    print(md)
    print("written: " + ", ".join([os.path.join(out, "results.md"), os.path.join(out, "results.json")] + files))
    return 0


if __name__ == "__main__":
    sys.exit(main())
