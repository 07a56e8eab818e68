#!/usr/bin/env python3
"""Measure the timings the README states and write them into it, with the machine and its load.

Runs, each in a fresh process: the quick reproduction (``casquealer reproduce --quick``), the default
test suite (``python -m pytest -q``) and the README's first worked example; records the wall time and
the load average before and after, and replaces the README's paragraph between the markers
``<!-- timings -->`` and ``<!-- /timings -->``.

    python scripts/measure_timings.py [--readme README.md] [--no-tests]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def timed(cmd: list[str], cwd: Path) -> tuple[float, tuple[float, float]]:
    """(wall time, 1-minute load average before and after) of a command, which must succeed."""
    before = os.getloadavg()[0]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=dict(os.environ, MPLBACKEND="Agg"))
    if done.returncode:  # show why before giving up: the end of its output
        sys.stderr.write("\n".join(done.stdout.splitlines()[-60:]) + "\n")
        raise subprocess.CalledProcessError(done.returncode, cmd)
    return time.perf_counter() - t0, (before, os.getloadavg()[0])


def first_example(readme: Path) -> str:
    return re.findall(r"```python\n(.*?)```", readme.read_text(), re.S)[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    ap.add_argument("--no-tests", action="store_true", help="skip timing the test suite")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        quick, load_q = timed([sys.executable, "-m", "casquealer", "reproduce", "--quick", "--out", str(work / "q")], work)
        script = work / "example.py"
        script.write_text(first_example(args.readme))
        example, load_e = timed([sys.executable, str(script)], work)
        tests, load_t = (None, None) if args.no_tests else timed([sys.executable, "-m", "pytest", "-q", "-p",
                                                                   "no:cacheprovider"], ROOT)
    cores = os.cpu_count()
    parts = [f"`casquealer reproduce --quick` took {quick:.0f} s (load average {load_q[0]:.2f} before, "
             f"{load_q[1]:.2f} after)", f"the first worked example {example:.0f} s (load {load_e[0]:.2f})"]
    if tests is not None:
        parts.append(f"the default test suite {tests:.0f} s (load {load_t[0]:.2f})")
    text = (f"<!-- timings -->\nMeasured by `scripts/measure_timings.py` on {time.strftime('%Y-%m-%d')} on this "
            f"{cores}-core machine: " + "; ".join(parts) + ". Timings on a loaded or slower machine scale with "
            "its speed.\n<!-- /timings -->")
    readme = args.readme.read_text()
    if "<!-- timings -->" not in readme:
        raise SystemExit("the README has no <!-- timings --> ... <!-- /timings --> paragraph")
    args.readme.write_text(re.sub(r"<!-- timings -->.*?<!-- /timings -->", text, readme, flags=re.S))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
