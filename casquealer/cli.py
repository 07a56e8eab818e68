"""Command-line interface: ``casquealer <command> [options]`` (``casquealer --help``).

Bad input ends with a one-line message on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
import traceback
from pathlib import Path

from casquealer.core import interrupt
from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.models.catalog import model_names, named_model

DEFAULT_OUT = Path("out")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, ``casquealer: error: ...``, exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        print(f"casquealer: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value

def make_model(name: str, settings: list[str] | None):
    """Model by CLI name (:data:`casquealer.models.catalog.MODELS`) with ``NAME=VALUE`` overrides."""
    return named_model(name).with_params(**_overrides(settings))


def _add_model_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="polynomial", choices=model_names(),
                   help="built-in model (default: the paper's brake model with polynomial joint)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[],
                   help="override a parameter (repeatable), e.g. --set kx=20")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: out/<command>)")


def cmd_stability(args) -> int:
    from casquealer.studies.workflows import stability_analysis

    model = make_model(args.model, args.set)
    out = check_output_folder(args.out or DEFAULT_OUT / "stability")
    res = stability_analysis(model, args.param, (args.start, args.stop), out, n=args.points, name=args.name)
    print(res.report())
    for f in res.files:
        print(f"wrote {f}")
    return 0


def cmd_hopf_curve(args) -> int:
    from casquealer.studies.workflows import hopf_curve_family

    model = make_model(args.model, args.set)
    p1, p2 = args.params
    if p1 == p2:
        raise ParameterError(f"--params: give two different parameters, got {p1} twice")
    for name in (p1, p2, args.family):
        model.param_index(name)
    if args.family in (p1, p2):
        raise ParameterError(f"--family {args.family}: must differ from the curve's parameters {p1}, {p2}")
    bounds = {p1: tuple(args.range1), p2: tuple(args.range2)}
    for name, (lo, hi) in bounds.items():
        if not lo < hi:
            raise ParameterError(f"range of {name!r} has no points: ({lo:g}, {hi:g})")
    out = check_output_folder(args.out or DEFAULT_OUT / "hopf-curve")
    values = args.values if args.values else [model.param(args.family)]
    curves, files = hopf_curve_family(model, (p1, p2), bounds, args.family, values, out, name=args.name)
    if not curves:
        print(f"no Hopf curve crosses {p1} in {bounds[p1]} or {p2} in {bounds[p2]} for {args.family} = {values}")
    for c in curves:
        print(f"{args.family} = {c.fixed[args.family]:g}: {len(c.p1)} points, {p1} in [{c.p1.min():.4f}, "
              f"{c.p1.max():.4f}], {p2} in [{c.p2.min():.4f}, {c.p2.max():.4f}], closed = {c.closed} ({c.stop_reason})")
    for f in files:
        print(f"wrote {f}")
    return 0


def cmd_branch(args) -> int:
    from casquealer.equilibria.hopf_search import hopf_points
    from casquealer.equilibria.linear import sweep
    from casquealer.front_door import continue_hb
    from casquealer.reports.plotting import plot_bifurcation

    model = make_model(args.model, args.set)
    lo, hi = args.range_
    if not lo < hi:
        raise ParameterError(f"range of {args.param!r} has no points: ({lo:g}, {hi:g})")
    if args.hopf != "all" and not args.hopf.isdigit():
        raise ParameterError(f"--hopf: {args.hopf!r} is neither 'all' nor the index of a Hopf point (0, 1, ...)")
    out = check_output_folder(args.out or DEFAULT_OUT / "branch")
    hps = hopf_points(model, args.param, (lo, hi))
    if not hps:
        print(f"no Hopf point for {args.param} in [{lo:g}, {hi:g}]: no branch starts from the equilibrium there")
        return 0
    wanted = range(len(hps)) if args.hopf == "all" else [int(args.hopf)]
    branches, done = [], []
    for i in wanted:
        if not 0 <= i < len(hps):
            raise ParameterError(f"--hopf {i}: there are {len(hps)} Hopf points (0..{len(hps) - 1})")
        hp = hps[i]
        if any(abs(hp.value - v) < 1e-6 * max(1.0, abs(v)) for v in done):
            print(f"Hopf point {i} ({args.param} = {hp.value:.6g}) lies on a branch already computed")
            continue
        br = continue_hb(model, args.param, hp, harmonics=args.harmonics, bounds=(lo, hi), max_steps=args.max_steps,
                         amplitude_bound=args.amplitude_bound, method=args.method, solver=args.solver)
        done += [s.value for s in br.special_points if s.kind == "hopf"]
        branches.append(br)
        print(br.summary())
        for ext in ("json", "csv"):
            print(f"wrote {br.save(out / f'{args.name}_{i}.{ext}')}")
    png = plot_bifurcation(branches, out / f"{args.name}.png", dof=args.dof, kind=args.kind,
                           equilibrium=sweep(model, args.param, (lo, hi), 301))
    print(f"wrote {png}")
    return 0


def _grid_arg(values: list[str], flag: str) -> tuple:
    name, lo, hi, n = values
    try:
        return name, float(lo), float(hi), int(n)
    except ValueError:
        raise ParameterError(f"{flag} NAME LO HI N: LO and HI numbers, N a whole number; got {' '.join(values)}") from None


def cmd_map(args) -> int:
    from casquealer.analysis.risk_map import MapProblem, risk_map

    if args.problem is not None:
        from casquealer.studies.study import load_map_problem

        problem = load_map_problem(args.problem)
        if args.p1 or args.p2 or args.set or args.model is not None:
            raise ParameterError("give either a problem or --model/--set/--p1/--p2, not both")
        name = args.name or Path(args.problem).stem
    else:
        if not (args.p1 and args.p2):
            raise ParameterError("give a problem (e.g. map_elasto_slip_kx_kt) or --p1 NAME LO HI N and --p2 NAME LO HI N")
        problem = MapProblem(make_model(args.model or "polynomial", args.set), _grid_arg(args.p1, "--p1"),
                             _grid_arg(args.p2, "--p2"))
        name = args.name or "risk_map"
    if args.n is not None:
        problem = problem.resized(*args.n)
    opts = dict(problem.options)
    for key in ("harmonics", "dof", "kind", "starts", "seed", "amplitude_bound"):
        if getattr(args, key) is not None:
            opts[key] = getattr(args, key)
    if args.probes is not None:
        opts["probes"] = None if args.probes == "all" else _positive_int_or_zero(args.probes)
    out = check_output_folder(args.out or DEFAULT_OUT / "map")
    scheduler = None if args.scheduler == "local" else args.scheduler
    res = risk_map(problem.model, problem.grid1, problem.grid2, scheduler=scheduler, workers=args.workers,
                   path=out / f"{name}.json", resume=not args.fresh, **opts)
    print(res.summary())
    for c in res.failures()[:10]:
        print(f"  failed: {res.params[0]} = {c[res.params[0]]:.6g}, {res.params[1]} = {c[res.params[1]]:.6g}: {c['error']}")
    files = [out / f"{name}.json", res.save(out / f"{name}.csv")]
    try:
        files.append(res.save(out / f"{name}.parquet"))
    except CasquealerError:
        pass  # no pyarrow: the CSV is the table
    import matplotlib

    matplotlib.use("Agg")
    res.plot(out / f"{name}.png")
    files.append(out / f"{name}.png")
    for f in files:
        print(f"wrote {f}")
    return 1 if res.failures() else 0


def _positive_int_or_zero(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise ParameterError(f"--probes: {text!r} is neither 'all' nor a whole number") from None
    if value < 0:
        raise ParameterError(f"--probes: must be at least 0, got {value}")
    return value


#: what a reproduce run writes into its folder besides the studies' own folders
RUN_FILES = ("report.md", "report.html", "summary.json", "log.txt")


def check_output_folder(out: Path) -> Path:
    """The output folder, created and checked writable before a long run starts."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".casquealer-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ParameterError(f"--out {out}: cannot write there ({exc.strerror or exc})") from None
    return out.resolve()


def _execute_atomically(st, out: Path, quick: bool):
    """Run one study into a temporary folder next to ``out / name`` and move it into place when it
    has finished (failed studies included); an interrupt removes the half-written folder."""
    final, tmp = out / st.name, out / f".{st.name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        res = st.execute(tmp, quick)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    shutil.rmtree(final, ignore_errors=True)
    tmp.replace(final)
    res.files = [str(final / Path(f).relative_to(tmp)) if Path(f).is_relative_to(tmp) else f for f in res.files]
    (final / f"{st.name}.json").write_text(json.dumps(res.to_json(), indent=2))
    return res


def _run_studies(studies, out: Path, quick: bool, report: bool = False) -> int:
    if not studies:
        raise ParameterError("no study to run")
    out = check_output_folder(out)  # files are recorded with absolute paths: the summary is usable from anywhere
    if report:  # a report of an earlier run must not stand beside this run's results
        for name in RUN_FILES:
            (out / name).unlink(missing_ok=True)
    failed = 0
    t_all = time.perf_counter()
    results, log, left = [], [], [st.name for st in studies]
    try:
        for st in studies:
            print(f"[{st.name}] {st.title} ...", flush=True)
            res = _execute_atomically(st, out, quick)
            results.append(res)
            left.remove(st.name)
            status = "FAILED: " + res.error if res.error else "ok"
            line = f"[{st.name}] {status} ({res.elapsed:.1f} s)"
            print(line, flush=True)
            log.append(line)
            if report:
                from casquealer.studies.reproduction import solver_statistics

                log.extend(solver_statistics(res))
            if res.error:
                failed += 1
                continue
            for c in res.comparisons:
                flag = "ok " if c.ok else "OFF"
                print(f"    {flag} {c.quantity}: paper {c.paper:g}, computed {c.computed:.6g} "
                      f"(diff {c.difference:+.3g}, tol {c.tolerance:g})")
    except KeyboardInterrupt:
        if report:
            _write_run_report(studies, results, out, quick, time.perf_counter() - t_all, log, left)
        raise
    wall = time.perf_counter() - t_all
    print(f"{len(studies) - failed}/{len(studies)} studies succeeded in {wall:.1f} s; results in {out}")
    if report:
        md, html_path = _write_run_report(studies, results, out, quick, wall, log, [])
        print(f"report: {md} and {html_path}")
    return 1 if failed else 0


def _write_run_report(studies, results, out, quick, wall, log, not_run):
    from casquealer.studies.reproduction import write_atomically, write_report, write_summary

    done = [st for st in studies if st.name not in not_run]
    tail = [f"interrupted: not run {', '.join(not_run)}"] if not_run else []
    write_atomically(out / "log.txt", "\n".join(log + tail + [f"total {wall:.1f} s"]) + "\n")
    write_summary(results, out, quick, wall, not_run)
    return write_report(done, results, out, quick, wall, not_run)


def _overrides(settings: list[str] | None) -> dict[str, float]:
    """The ``--set NAME=VALUE`` items as a dict of floats."""
    out = {}
    for item in settings or []:
        if "=" not in item:
            raise ParameterError(f"--set expects NAME=VALUE, got {item!r}")
        key, val = item.split("=", 1)
        try:
            out[key.strip()] = float(val)
        except ValueError:
            raise ParameterError(f"--set {key}: {val!r} is not a number") from None
    return out


def cmd_cea(args) -> int:
    """Complex eigenvalue analysis of a matrix model given as files (a JSON manifest)."""
    from casquealer.equilibria.complex_eigenvalues import cea_hopf_points, complex_eigenvalues
    from casquealer.models.matrix_model import MatrixModel

    model = MatrixModel.load(args.model).with_params(**_overrides(args.set))
    band = None if args.band is None else tuple(args.band)
    res = complex_eigenvalues(model, band, k=args.k, shifts=args.shifts)
    print(f"{model.describe()}: {len(res.modes)} modes, {len(res.unstable)} unstable")
    print(res.table())
    if args.hopf:
        param, lo, hi = args.hopf
        try:
            bounds = (float(lo), float(hi))
        except ValueError:
            raise ParameterError(f"--hopf expects PARAM LO HI, got {' '.join(args.hopf)}") from None
        for hp in cea_hopf_points(model, param, bounds, band, n=args.points, k=args.k):
            print(hp)
    if args.out is not None:
        out = check_output_folder(args.out)
        print(f"wrote {res.to_csv(out / 'cea_modes.csv')}")
    return 0


def cmd_run(args) -> int:
    from casquealer.studies.study import load_study

    study = load_study(args.problem)
    out = args.out or DEFAULT_OUT / "run"
    return _run_studies([study], out, args.quick)


def cmd_reproduce(args) -> int:
    from casquealer.studies.study import paper_studies

    studies = paper_studies()
    if args.only is not None:
        wanted = {s.strip() for s in args.only.split(",") if s.strip()}
        if not wanted:
            raise ParameterError("--only: give study names, e.g. --only fig02,fig03")
        unknown = wanted - {s.name for s in studies}
        if unknown:
            raise CasquealerError(f"unknown study {', '.join(sorted(unknown))}; known: "
                                  f"{', '.join(s.name for s in studies)}")
        studies = [s for s in studies if s.name in wanted]
    out = args.out or DEFAULT_OUT / "reproduce"
    return _run_studies(studies, out, args.quick, report=True)


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="casquealer", description=__doc__.splitlines()[0])
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("stability", help="eigenvalues and Hopf points along a parameter sweep (Fig. 2 style)")
    _add_model_args(p)
    p.add_argument("--param", default="mu", help="parameter to sweep (default mu)")
    p.add_argument("--range", dest="range_", nargs=2, type=_finite_float, metavar=("START", "STOP"), default=(0.0, 1.2))
    p.add_argument("--points", type=_positive_int, default=401, help="sweep points (default 401)")
    p.add_argument("--name", default="stability", help="file name stem")
    p.set_defaults(func=cmd_stability)

    p = sub.add_parser("hopf-curve", help="Hopf curves in a two-parameter plane (Fig. 3 style)")
    _add_model_args(p)
    p.add_argument("--params", nargs=2, default=("kx", "kln"), metavar=("P1", "P2"))
    p.add_argument("--range1", nargs=2, type=_finite_float, default=(0.0, 60.0), metavar=("LO", "HI"))
    p.add_argument("--range2", nargs=2, type=_finite_float, default=(0.0, 60.0), metavar=("LO", "HI"))
    p.add_argument("--family", default="mu", help="third parameter, one curve family per value (default mu)")
    p.add_argument("--values", nargs="*", type=_finite_float, default=[0.5, 0.65, 0.8, 1.0])
    p.add_argument("--name", default="hopf_curves", help="file name stem")
    p.set_defaults(func=cmd_hopf_curve)

    p = sub.add_parser("branch", help="harmonic-balance branches of periodic solutions from Hopf points")
    _add_model_args(p)
    p.add_argument("--param", default="kx", help="continuation parameter (default kx)")
    p.add_argument("--range", dest="range_", nargs=2, type=_finite_float, metavar=("LO", "HI"), default=(3.0, 40.0))
    p.add_argument("--harmonics", nargs="+", type=int, default=[1], help="harmonics, e.g. 1 3 5 (default 1)")
    p.add_argument("--hopf", default="all", help="index of the Hopf point to start from, or 'all' (default)")
    p.add_argument("--method", default="arclength", choices=("arclength", "natural"))
    p.add_argument("--solver", default="newton", choices=("newton", "ipopt"))
    p.add_argument("--max-steps", type=_positive_int, default=2000)
    p.add_argument("--amplitude-bound", type=_positive_float, default=None)
    p.add_argument("--dof", default="x", help="DOF plotted (default x)")
    p.add_argument("--kind", default="first", choices=("first", "peak"), help="amplitude measure plotted")
    p.add_argument("--name", default="branch", help="file name stem")
    p.set_defaults(func=cmd_branch)

    p = sub.add_parser("map", help="squeal-risk map over two parameters: linear stability vs stable limit cycles (on Dask)")
    p.add_argument("problem", nargs="?", default=None,
                   help="a risk-map problem (map_elasto_slip_kx_kt, map_polynomial_kx_knl or your file defining MAP)")
    p.add_argument("--model", default=None, choices=model_names(), help="built-in model when no problem is given")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[], help="override a parameter (repeatable)")
    p.add_argument("--p1", nargs=4, metavar=("NAME", "LO", "HI", "N"), help="the map's columns, e.g. --p1 kx 3 50 40")
    p.add_argument("--p2", nargs=4, metavar=("NAME", "LO", "HI", "N"), help="the map's rows, e.g. --p2 kt 2.5 100 40")
    p.add_argument("--n", nargs=2, type=_positive_int, metavar=("N1", "N2"), default=None,
                   help="the problem's grid resized to N1 x N2 cells")
    p.add_argument("--scheduler", default="local",
                   help="'local' (default: a local Dask cluster, one worker per core), 'serial' (this process, "
                        "no Dask) or the address of a Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--workers", type=_positive_int, default=None, help="workers of the local cluster (default: cores)")
    p.add_argument("--harmonics", nargs="+", type=int, default=None, help="HB harmonics (default 1)")
    p.add_argument("--dof", default=None, help="DOF whose amplitude is mapped (default the first)")
    p.add_argument("--kind", default=None, choices=("peak", "first"), help="amplitude measure (default peak)")
    p.add_argument("--starts", type=int, default=None, help="initial conditions per simulated cell (default 3; 0: none)")
    p.add_argument("--probes", default=None, help="cells simulated per row, or 'all' (default 6)")
    p.add_argument("--seed", type=int, default=None, help="seed of the initial conditions (default 0)")
    p.add_argument("--amplitude-bound", type=_positive_float, default=None)
    p.add_argument("--fresh", action="store_true", help="start again instead of resuming the map file in --out")
    p.add_argument("--out", type=Path, default=None, help="output folder (default out/map)")
    p.add_argument("--name", default=None, help="file name stem (default: the problem's name, or risk_map)")
    p.set_defaults(func=cmd_map)

    p = sub.add_parser("cea", help="complex eigenvalue analysis of a matrix model given as files (JSON manifest)")
    p.add_argument("model", help="JSON manifest naming the M, K, D, G, N files (.mtx or .npz) and the joints")
    p.add_argument("--band", nargs=2, type=_finite_float, metavar=("LO", "HI"), default=None,
                   help="angular-frequency band in rad/s (default: the modes nearest zero frequency)")
    p.add_argument("--k", type=_positive_int, default=8, help="modes per shift (default 8)")
    p.add_argument("--shifts", type=_positive_int, default=1, help="shifts across the band (default 1)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[], help="override a parameter")
    p.add_argument("--hopf", nargs=3, metavar=("PARAM", "LO", "HI"), default=None,
                   help="also the Hopf points of the band's modes in PARAM on [LO, HI]")
    p.add_argument("--points", type=_positive_int, default=21, help="grid of the Hopf search (default 21)")
    p.add_argument("--out", type=Path, default=None, help="write cea_modes.csv into this folder")
    p.set_defaults(func=cmd_cea)

    p = sub.add_parser("run", help="run one study: a paper study by name (e.g. fig02_eigenvalues) or your own file")
    p.add_argument("problem", help="name of a paper study (casquealer/studies/paper) or path of a problem file")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--quick", action="store_true", help="coarser settings, for a fast look")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("reproduce", help="run every paper study and compare with the paper")
    p.add_argument("--out", type=Path, default=None, help="output folder (default out/reproduce)")
    p.add_argument("--quick", action="store_true", help="coarser settings, for a fast look")
    p.add_argument("--only", default=None, help="comma-separated study names, e.g. fig02,fig03")
    p.set_defaults(func=cmd_reproduce)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "range_", None) is not None and args.command == "stability":
        args.start, args.stop = args.range_
    try:
        with interrupt.installed():
            return args.func(args)
    except KeyboardInterrupt:
        print("casquealer: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 -- a failure of the computation, or of the input
        if interrupt.requested():  # Ctrl-C turned into another exception on its way (a library that
            print("casquealer: interrupted", file=sys.stderr)  # catches BaseException, a solver failure)
            return 130
        if args.debug:
            traceback.print_exc()
        if isinstance(exc, CasquealerError):
            print(f"casquealer: error: {exc}", file=sys.stderr)
            return 2
        print(f"casquealer: failed: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''} "
              f"(--debug shows the traceback)", file=sys.stderr)
        return 1
    finally:
        interrupt.reset()  # answered: a later call in this process (a notebook, a test) starts afresh


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
