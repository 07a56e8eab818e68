"""AUTO-07p as the reference of the speed benchmarks: find (or build) it, and time its run of the
paper's kx family of periodic orbits in a subprocess.

Standard library only; never needed by the package or its tests. The material lives in
``$CASQUEALER_AUTO_BENCH`` (default ``/work/shared/bench/auto07p``): a source snapshot of
AUTO-07p, ``build.sh``, the model as an AUTO equation file (``brake.f90``, ``c.brake``: polynomial
joint, Table B.1, NTST 80, NCOL 4, tolerances 1e-10) and ``run_kx.py DSMAX NMX NTST`` (the kx
family from the upper Hopf point, Floquet multipliers at every point, one JSON line). The build
is in ``$AUTO_BUILD`` (default ``~/.cache/casquealer-auto07p``, as ``build.sh`` uses).

    import auto07p
    if auto07p.available():                      # or auto07p.ensure_built() to build if missing
        r = auto07p.run_kx(ntst=80, dsmax=2.0, nmx=745)
        r["points"], r["wall"], r["ms_per_point"], r["folds"], r["newton_per_point"]

``wall`` is run_kx.py's timer around the periodic-orbit run only (the equilibrium run and the
compilation of the equation file are excluded). AUTO does not stop at the lower Hopf point: it
goes through zero amplitude and back along the same family, so NMX must be one pass (745 at
DSMAX 2 for NTST 20 to 320, 4533 at DSMAX 0.3, NTST 80); ``one_pass_end`` is the point where the
pass ends, to check that.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

#: NMX of one pass over the family at DSMAX 2 (every NTST from 20 to 320)
ONE_PASS_NMX_DSMAX_2 = 745
#: AUTO's lower Hopf point of the family (b.eq_kx), where one pass ends
KX_HOPF_LOW = 7.6087895405


def bench_dir() -> str:
    """The folder of the AUTO-07p material (source snapshot, build script, model, runner)."""
    return os.environ.get("CASQUEALER_AUTO_BENCH", "/work/shared/bench/auto07p")


def build_dir() -> str:
    """The AUTO-07p build folder: ``$AUTO_BUILD`` or ``~/.cache/casquealer-auto07p``."""
    return os.environ.get("AUTO_BUILD") or os.path.join(os.path.expanduser("~"), ".cache", "casquealer-auto07p")


def available() -> str | None:
    """The build folder if a completed build is there (and the runner exists), else None."""
    d = build_dir()
    ok = (os.path.isfile(os.path.join(d, ".built")) and os.path.isdir(os.path.join(d, "python"))
          and os.path.isfile(os.path.join(d, "bin", "auto"))
          and os.path.isfile(os.path.join(bench_dir(), "run_kx.py")))
    return os.path.abspath(d) if ok else None


def ensure_built(log=print) -> str | None:
    """The build folder, building it with ``build.sh`` first if needed and possible (gfortran and
    make present); None, with the reason logged, if AUTO-07p cannot be had."""
    d = available()
    if d is not None:
        return d
    script = os.path.join(bench_dir(), "build.sh")
    if not os.path.isfile(script):
        log(f"AUTO-07p: no build and no build script at {script}")
        return None
    if shutil.which("gfortran") is None or shutil.which("make") is None:
        log("AUTO-07p: not built, and gfortran/make are missing to build it (apt-get install -y gfortran make)")
        return None
    log(f"AUTO-07p: building into {build_dir()} (about 20 s) ...")
    p = subprocess.run(["bash", script], capture_output=True, text=True, env=dict(os.environ, AUTO_BUILD=build_dir()))
    if p.returncode != 0:
        log(f"AUTO-07p: build failed: {(p.stderr or p.stdout).strip()[-500:]}")
        return None
    return available()


def _env(build: str) -> dict:
    env = dict(os.environ)
    env["AUTO_DIR"] = build
    env["PATH"] = os.pathsep.join([os.path.join(build, "cmds"), os.path.join(build, "bin"), env.get("PATH", "")])
    env["PYTHONPATH"] = os.path.join(build, "python")
    env["OMP_NUM_THREADS"] = "1"
    return env


_NEWTON = re.compile(r"^\s*-?\d+\s+-?\d+\s+(\d+)\s+\S+E[-+]\d+\s+\S+E[-+]\d+\s*$")


def _newton_total(path: str) -> int | None:
    """All corrector iterations AUTO logged in its diagnostic file (accepted steps, retries,
    special-point location)."""
    if not os.path.exists(path):
        return None
    n = 0
    with open(path, errors="replace") as f:
        for line in f:
            m = _NEWTON.match(line)
            if m and int(m.group(1)) >= 1:
                n += 1
    return n


def _points(path: str) -> list[tuple[float, float]]:
    """(kx, L2-norm) of every point of an AUTO b-file."""
    pts = []
    if os.path.exists(path):
        with open(path, errors="replace") as f:
            for line in f:
                s = line.split()
                if len(s) < 6 or s[0] == "0":
                    continue
                try:
                    int(s[1])
                    pts.append((float(s[4]), float(s[5])))
                except ValueError:
                    continue
    return pts


def _one_pass_end(pts: list[tuple[float, float]]) -> int | None:
    """1-based index of the first local minimum of the amplitude next to the lower Hopf point."""
    for i, (kx, l2) in enumerate(pts):
        if abs(kx - KX_HOPF_LOW) < 0.5 and (i == 0 or pts[i - 1][1] > l2) and (i + 1 == len(pts) or pts[i + 1][1] > l2):
            return i + 1
    return None


def run_kx(ntst: int, dsmax: float = 2.0, nmx: int = ONE_PASS_NMX_DSMAX_2, workdir: str | None = None, *,
           timeout: float = 1800.0) -> dict:
    """One timed AUTO-07p run of the kx family (``run_kx.py DSMAX NMX NTST``) in a fresh folder.

    Returns run_kx.py's JSON (points, wall, ms_per_point, folds) plus ``newton_per_point``,
    ``one_pass_end``, ``loadavg_before`` (os.getloadavg() just before) and ``subprocess_wall``.
    Raises RuntimeError if AUTO-07p is not built or the run fails."""
    build = available()
    if build is None:
        raise RuntimeError(f"AUTO-07p is not built (run {os.path.join(bench_dir(), 'build.sh')})")
    tmp = tempfile.TemporaryDirectory(prefix="auto-kx-") if workdir is None else None
    wd = tmp.name if tmp is not None else workdir
    os.makedirs(wd, exist_ok=True)
    try:
        load = os.getloadavg()
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, os.path.join(bench_dir(), "run_kx.py"), repr(float(dsmax)), str(int(nmx)),
                            str(int(ntst))], cwd=wd, env=_env(build), capture_output=True, text=True, timeout=timeout)
        total = time.perf_counter() - t0
        lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
        if p.returncode != 0 or not lines:
            raise RuntimeError(f"run_kx.py failed (exit {p.returncode}): {(p.stderr or p.stdout)[-1500:]}")
        res = json.loads(lines[-1])
        res.update(loadavg_before=list(load), subprocess_wall=total)
        nt = _newton_total(os.path.join(wd, "d.po_kx"))
        res["newton_per_point"] = nt / res["points"] if nt is not None and res["points"] else None
        res["one_pass_end"] = _one_pass_end(_points(os.path.join(wd, "b.po_kx")))
        return res
    finally:
        if tmp is not None:
            tmp.cleanup()


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="one timed AUTO-07p run of the kx family (prints JSON)")
    ap.add_argument("--ntst", type=int, default=80)
    ap.add_argument("--dsmax", type=float, default=2.0)
    ap.add_argument("--nmx", type=int, default=ONE_PASS_NMX_DSMAX_2)
    ap.add_argument("--build", action="store_true", help="build AUTO-07p first if it is missing")
    a = ap.parse_args()
    if (ensure_built(lambda m: print(m, file=sys.stderr)) if a.build else available()) is None:
        print(json.dumps({"tool": "AUTO-07p", "skipped": "not built"}))
        sys.exit(0)
    print(json.dumps(run_kx(a.ntst, a.dsmax, a.nmx)))
