"""Studies ("problems"): a model, a parameter range and method options that produce files.

A problem module (the paper's: :mod:`casquealer.studies.paper`) defines ``PROBLEM = Study(name, title, run)`` where
``run(out_dir, quick) -> StudyResult``. The CLI runs one with ``casquealer run FILE`` and all
paper studies with ``casquealer reproduce``. A study result lists the files it wrote and the
numbers it compares with the paper (:class:`Comparison` rows), so a report can be generated
from results alone.
"""

from __future__ import annotations

import importlib.util
import json
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from casquealer.core import interrupt
from casquealer.core.errors import CasquealerError


@dataclass
class Comparison:
    """One number the paper states next to the one computed.

    ``tolerance`` is absolute and reflects how precisely the paper states the value
    ("around 4" is not "4.00")."""

    quantity: str
    paper: float
    computed: float
    tolerance: float
    method: str
    note: str = ""

    @property
    def difference(self) -> float:
        return self.computed - self.paper

    @property
    def ok(self) -> bool:
        return abs(self.difference) <= self.tolerance


@dataclass
class StudyResult:
    """Files written and numbers computed by one study."""

    name: str
    files: list[str] = field(default_factory=list)
    comparisons: list[Comparison] = field(default_factory=list)
    summary: str = ""
    elapsed: float = 0.0
    error: str | None = None

    def to_json(self) -> dict:
        d = asdict(self)
        d["comparisons"] = [dict(asdict(c), computed=float(c.computed), difference=float(c.difference), ok=bool(c.ok))
                             for c in self.comparisons]
        return d

    @classmethod
    def from_json(cls, d: dict) -> "StudyResult":
        """Inverse of :meth:`to_json` (the derived ``difference`` and ``ok`` are recomputed)."""
        fields = {f: d[f] for f in ("name", "files", "summary", "elapsed", "error") if f in d}
        comps = [Comparison(**{k: c[k] for k in ("quantity", "paper", "computed", "tolerance", "method", "note") if k in c})
                 for c in d.get("comparisons", [])]
        return cls(comparisons=comps, **fields)


@dataclass
class Study:
    """A named study: ``run(out_dir: Path, quick: bool) -> StudyResult``."""

    name: str
    title: str
    run: Callable[[Path, bool], StudyResult]
    paper: bool = True

    def execute(self, out: Path, quick: bool = False, catch: bool = True) -> StudyResult:
        """Run into ``out``, timing it; with ``catch`` an exception becomes ``result.error``."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        try:
            res = self.run(out, quick)
        except Exception as exc:  # a failing study is reported, the others still run
            interrupt.check()  # Ctrl-C that a solver reported as its own failure is still Ctrl-C
            if not catch:
                raise
            res = StudyResult(self.name, error=f"{type(exc).__name__}: {exc}")
            res.summary = traceback.format_exc(limit=3)
        res.elapsed = time.perf_counter() - t0
        (out / f"{self.name}.json").write_text(json.dumps(res.to_json(), indent=2))
        return res


def problems_dir() -> Path:
    """The folder of the paper's studies, inside the package (:mod:`casquealer.studies.paper`)."""
    return Path(__file__).resolve().parent / "paper"


def import_problem(path: str | Path):
    """Import a problem file (a path, or the name of a module of :mod:`casquealer.studies.paper`, e.g.
    ``"fig02_eigenvalues"``) and return the module.

    Raises
    ------
    CasquealerError
        No such file or study, or a file that does not import (a syntax error, an import error: the
        message says which line).
    """
    path = Path(path)
    if not path.is_file():
        cand = problems_dir() / (path.name if path.suffix == ".py" else f"{path.name}.py")
        if not cand.is_file():
            known = ", ".join(p.stem for p in sorted(problems_dir().glob("*.py")) if not p.stem.startswith("_"))
            raise CasquealerError(f"no problem file {str(path)!r} and no paper study of that name (known: {known})")
        path = cand
    spec = importlib.util.spec_from_file_location(f"casquealer_problem_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise CasquealerError(f"{path} is not a Python file")
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except SyntaxError as exc:
        raise CasquealerError(f"{path}:{exc.lineno}: syntax error: {exc.msg}") from None
    except ImportError as exc:
        interrupt.check()  # Ctrl-C during an extension module's initialisation surfaces as an ImportError
        raise CasquealerError(f"{path}: cannot import: {exc}") from None
    mod.__problem_path__ = path
    return mod


def load_study(path: str | Path) -> Study:
    """Import a problem file (:func:`import_problem`) and return its ``PROBLEM``.

    Raises
    ------
    CasquealerError
        As :func:`import_problem`, or a file that defines no ``PROBLEM = Study(...)``.
    """
    mod = import_problem(path)
    if not isinstance(getattr(mod, "PROBLEM", None), Study):
        raise CasquealerError(f"{mod.__problem_path__} defines no PROBLEM = Study(...)")
    return mod.PROBLEM


def load_map_problem(path: str | Path):
    """Import a risk-map problem file (:func:`import_problem`; the paper's: ``map_*.py``) and return
    its ``MAP`` (a :class:`~casquealer.analysis.risk_map.MapProblem`).

    Raises
    ------
    CasquealerError
        As :func:`import_problem`, or a file that defines no ``MAP = MapProblem(...)``.
    """
    from casquealer.analysis.risk_map import MapProblem

    mod = import_problem(path)
    if not isinstance(getattr(mod, "MAP", None), MapProblem):
        maps = ", ".join(p.stem for p in sorted(problems_dir().glob("map_*.py")))
        raise CasquealerError(f"{mod.__problem_path__} defines no MAP = MapProblem(...) (risk-map problems: {maps})")
    return mod.MAP


def map_study(name: str, title: str, problem) -> Study:
    """The study of a risk-map problem (:class:`~casquealer.analysis.risk_map.MapProblem`): the map
    into the study's folder (``risk_map.json``, resumable; ``.csv``; ``.png``), quick: 8 x 8 cells."""

    def run(out: Path, quick: bool = False) -> StudyResult:
        from casquealer.analysis.risk_map import risk_map

        mp = problem.resized(8, 8) if quick else problem
        res = risk_map(mp.model, mp.grid1, mp.grid2, path=out / "risk_map.json", **mp.options)
        res.plot(out / "risk_map.png")
        files = [str(out / "risk_map.json"), str(res.save(out / "risk_map.csv")), str(out / "risk_map.png")]
        return StudyResult(name, files, [], res.summary())

    return Study(name, title, run, paper=False)


def paper_studies() -> list[Study]:
    """All problems of the paper (modules ``casquealer/studies/paper/figNN_*.py``), in figure order.

    Raises
    ------
    CasquealerError
        None found (an installation without the studies).
    """
    studies = [s for s in (load_study(p) for p in sorted(problems_dir().glob("fig*.py"))) if s.paper]
    if not studies:
        raise CasquealerError(f"no paper study found in {problems_dir()}: the installation lacks "
                              f"casquealer/studies/paper")
    return studies
