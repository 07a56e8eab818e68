"""Squeal-risk maps: linear stability against the existence of stable limit cycles over a parameter plane.

The paper's conclusion (Sec. 4) is that with joints the linear stability border can be nearly
meaningless: subcritical Hopf points, bifurcations from infinity and isolas put stable limit cycles
where every eigenvalue has a negative real part. :func:`risk_map` shows that over a grid of two
parameters ``p1`` (columns) and ``p2`` (rows). For every cell:

* the linear verdict: ``max_real``, the largest real part of the eigenvalues of the equilibrium;
* the stable limit cycles known there and the largest amplitude among them (``amplitude``, NaN when
  none), with how they were found (``found_by``): HB continuation in ``p1`` through the row, started
  from the row's Hopf points and from the periodic states that simulations from random initial
  conditions reach at "probe" cells (isolas have no Hopf point), the Floquet verdict of the branch
  deciding stability; or the simulation itself (what a simulation settles on is stable);
* its class: ``"linearly_unstable"`` (max_real > 0), ``"hidden_squeal"`` (linearly stable, but a
  stable limit cycle coexists), ``"quiet"`` (linearly stable, no stable limit cycle found; ``found_by``
  says what was tried) or ``"failed"`` (``error`` says why).

A row is one task: continuation through the row reuses every point as the start of the next, so a map
costs one branch per row, not one solve per cell. Tasks run on Dask (``dask.distributed``, the
optional extra ``casquealer[map]``): an embedded local cluster with one single-threaded worker per
core by default, an existing cluster with ``scheduler="tcp://host:port"``, or in-process without
Dask with ``scheduler="serial"``. With ``path=`` the map is written atomically after every finished
row and a run started again with the same settings computes only the rows not yet there.
"""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from casquealer.core import interrupt
from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.core.serialization import jsonable
from casquealer.core.system import System

#: the cell classes, in the order of their colours in :meth:`RiskMap.plot`
CLASSES = ("linearly_unstable", "hidden_squeal", "quiet", "failed")
FORMAT = "casquealer.RiskMap/1"
#: the columns of the cell table besides the two parameters
COLUMNS = ("i", "j", "max_real", "amplitude", "n_stable_cycles", "class", "found_by", "error")
EXTRA = "casquealer[map]"
#: the environment of a local cluster's workers: one BLAS thread (casquealer's many small solves) and
#: no statistical profiler (its stack sampling every 10 ms slows these single-threaded tasks down)
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}


@dataclass(frozen=True)
class Grid:
    """``n`` equally spaced values of ``param`` from ``lo`` to ``hi`` (both included; one value, ``lo``,
    when ``n = 1``)."""

    param: str
    lo: float
    hi: float
    n: int

    @classmethod
    def parse(cls, spec: Any) -> "Grid":
        if isinstance(spec, Grid):
            return spec
        try:
            param, lo, hi, n = spec
        except (TypeError, ValueError):
            raise ParameterError(f"a grid is (name, lo, hi, n), e.g. ('kx', 3, 50, 40); got {spec!r}") from None
        try:
            lo, hi = float(lo), float(hi)
        except (TypeError, ValueError):
            raise ParameterError(f"grid of {param!r}: lo and hi must be numbers, got {spec!r}") from None
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise ParameterError(f"grid of {param!r}: lo and hi must be finite, got ({lo:g}, {hi:g})")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"grid of {param!r}: n must be a whole number >= 1, got {n!r}")
        if n > 1 and not lo < hi:
            raise ParameterError(f"grid of {param!r}: needs lo < hi for n > 1, got ({lo:g}, {hi:g})")
        return cls(str(param), lo, hi, int(n))

    @property
    def values(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.n) if self.n > 1 else np.array([self.lo])


@dataclass(frozen=True)
class MapSettings:
    """How each row is analysed (see :func:`risk_map`)."""

    harmonics: tuple[int, ...] = (1,)
    dof: str | int = 0
    kind: str = "peak"
    starts: int = 3
    probes: int | None = 6
    seed: int = 0
    amplitude_bound: float | None = None
    max_steps: int = 2000
    hopf_resolution: int = 401
    extend: float = 0.5

    def to_dict(self) -> dict:
        return jsonable(asdict(self))

    def continuation_range(self, grid: Grid) -> tuple[float, float]:
        """Where the row's branches are continued and its Hopf points searched: the grid's range
        extended by ``extend`` times its width on both sides (a fold just outside the grid turns a
        branch back into it), not across zero (a positive stiffness stays positive)."""
        w = self.extend * (grid.hi - grid.lo)
        lo, hi = grid.lo - w, grid.hi + w
        if grid.lo > 0:
            lo = max(lo, 0.5 * grid.lo)
        if grid.hi < 0:
            hi = min(hi, 0.5 * grid.hi)
        return lo, hi


@dataclass
class MapProblem:
    """A risk map to compute: the model, the two grids and the :func:`risk_map` keywords; a problem
    file (``casquealer/studies/paper/map_*.py``) defines one as ``MAP``."""

    model: System
    grid1: tuple
    grid2: tuple
    options: dict = field(default_factory=dict)

    def resized(self, n1: int | None = None, n2: int | None = None) -> "MapProblem":
        """The same map on a grid of ``n1`` x ``n2`` cells."""
        g1, g2 = Grid.parse(self.grid1), Grid.parse(self.grid2)
        return MapProblem(self.model, (g1.param, g1.lo, g1.hi, n1 or g1.n), (g2.param, g2.lo, g2.hi, n2 or g2.n),
                          dict(self.options))


@dataclass
class RowSpec:
    """Everything one row task needs (pickled to the Dask workers)."""

    model: System
    grid1: Grid
    grid2: Grid
    settings: MapSettings
    #: the map's identity: a worker keeps the first model it unpickles for it, so that the rows it
    #: runs share one structure cache (CasADi functions and integrators built once per worker)
    token: str = ""


#: token -> the model of the map a worker process is computing
_WORKER_MODELS: dict[str, System] = {}


def _shared_model(spec: RowSpec) -> System:
    if not spec.token:
        return spec.model
    model = _WORKER_MODELS.get(spec.token)
    if model is None:
        _WORKER_MODELS.clear()
        model = _WORKER_MODELS[spec.token] = spec.model
    return model


# -- one row --------------------------------------------------------------------------------------
def _error_text(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}"


def _dof_name(model: System, dof: str | int) -> str:
    names = list(getattr(model, "dof_names", None) or model.state_names)
    if isinstance(dof, (int, np.integer)):
        if not 0 <= dof < len(names):
            raise ParameterError(f"dof={dof}: the model has {len(names)} DOFs ({', '.join(names)})")
        return names[int(dof)]
    if dof not in names:
        raise ParameterError(f"dof={dof!r}: not a DOF of the model ({', '.join(names)})")
    return dof


def _stable_on_branch(br, dof: str, kind: str, values: np.ndarray) -> list[float | None]:
    """Per value of ``values``: the largest amplitude of the branch's stable points there (linear
    interpolation between the two branch points that bracket it, stable by the Floquet verdict of the
    nearer one), None where the branch has no stable point at that value."""
    p, a, st = np.asarray(br.param, float), np.asarray(br.amplitude(dof, kind), float), br.stability
    out: list[float | None] = []
    for v in values:
        best = None
        for k in range(len(p) - 1):
            lo, hi = min(p[k], p[k + 1]), max(p[k], p[k + 1])
            if not lo <= v <= hi:
                continue
            t = 0.5 if hi == lo else (v - p[k]) / (p[k + 1] - p[k])
            near = k if t <= 0.5 else k + 1
            if st[near] != "stable":
                continue
            amp = float(a[k] + t * (a[k + 1] - a[k]))
            best = amp if best is None else max(best, amp)
        out.append(best)
    return out


def _pick_probes(candidates: list[int], probes: int | None) -> list[int]:
    """Up to ``probes`` cells spread evenly over ``candidates`` (all of them for None), middle first."""
    if probes is None or probes >= len(candidates):
        chosen = list(candidates)
    elif probes <= 0:
        return []
    else:
        idx = np.unique(np.round(np.linspace(0, len(candidates) - 1, probes + 2)[1:-1]).astype(int))
        chosen = [candidates[k] for k in idx]
    mid = (len(chosen) - 1) / 2
    return sorted(chosen, key=lambda c: (abs(chosen.index(c) - mid), c))


def map_row(spec: RowSpec, j: int) -> list[dict]:
    """The cells of row ``j`` (``p2`` = its ``j``-th value): linear verdict per cell, HB branches in
    ``p1`` from the row's Hopf points and from the periodic states simulations reach at probe cells,
    the stable cycles found and the class. Errors are recorded in the cells, not raised."""
    from casquealer.equilibria.hopf_search import hopf_points
    from casquealer.equilibria.linear import eigenvalues
    from casquealer.front_door import continue_hb
    from casquealer.periodic.discovery import find_periodic_orbits

    g1, g2, s = spec.grid1, spec.grid2, spec.settings
    v1, v2 = g1.values, float(g2.values[j])
    n = len(v1)
    model = _shared_model(spec).with_params(**{g2.param: v2})
    dof = _dof_name(model, s.dof)
    max_real = np.full(n, np.nan)
    errors = [""] * n
    for i, v in enumerate(v1):
        try:
            max_real[i] = float(np.max(eigenvalues(model.with_params(**{g1.param: float(v)})).real))
        except Exception as exc:  # noqa: BLE001 -- recorded in the cell
            interrupt.check()
            errors[i] = "linear analysis: " + _error_text(exc)
    stable: list[list[float]] = [[] for _ in range(n)]
    how: list[list[str]] = [[] for _ in range(n)]
    row_error = ""
    bounds = s.continuation_range(g1) if n > 1 else None
    hb: dict[str, Any] = dict(harmonics=list(s.harmonics), bounds=bounds, progress=False, stability=True, max_steps=s.max_steps,
              amplitude_bound=s.amplitude_bound)

    def add_branch(br, source: str) -> None:
        for i, amp in enumerate(_stable_on_branch(br, dof, s.kind, v1)):
            if amp is not None:
                stable[i].append(amp)
                if source not in how[i]:
                    how[i].append(source)

    simulated = [0] * n
    try:
        if bounds is not None:
            done: list[float] = []
            for hp in hopf_points(model, g1.param, bounds, n=s.hopf_resolution):
                if any(abs(hp.value - d) <= 1e-6 * max(1.0, abs(d)) for d in done):
                    continue  # the end of a branch already computed from another Hopf point
                br = continue_hb(model, g1.param, hp, **hb)
                done += [sp.value for sp in br.special_points if sp.kind == "hopf"]
                add_branch(br, f"HB from the Hopf point at {g1.param} = {hp.value:.6g}")
        candidates = [i for i in range(n) if np.isfinite(max_real[i]) and max_real[i] <= 0.0]
        for i in _pick_probes(candidates, s.probes) if s.starts > 0 else []:
            if stable[i]:
                continue  # a branch continued from an earlier probe reached it
            cell = model.with_params(**{g1.param: float(v1[i])})
            orbits = find_periodic_orbits(cell, n_starts=s.starts, seed=s.seed + 7919 * j + i)
            simulated[i] = s.starts
            for o in orbits:
                stable[i].append(float(o.amplitude(dof, s.kind)))
                how[i].append(f"simulation from {s.starts} initial conditions")
                if n > 1:
                    br = continue_hb(cell, g1.param, o, direction="both", **hb)
                    add_branch(br, f"HB from a simulated periodic state at {g1.param} = {v1[i]:.6g}")
    except Exception as exc:  # noqa: BLE001 -- recorded in the cells, the map goes on
        interrupt.check()
        row_error = "periodic analysis: " + _error_text(exc)
    cells = []
    for i in range(n):
        amps = sorted(stable[i], reverse=True)
        distinct = [a for k, a in enumerate(amps) if k == 0 or abs(a - amps[k - 1]) > 1e-3 * max(abs(a), 1e-12)]
        amp = amps[0] if amps else float("nan")
        err = "; ".join(e for e in (errors[i], row_error) if e)
        if not np.isfinite(max_real[i]):
            cls = "failed"
        elif max_real[i] > 0.0:
            cls = "linearly_unstable"
        elif amps:
            cls = "hidden_squeal"
        elif row_error:
            cls = "failed"
        else:
            cls = "quiet"
        found = "; ".join(how[i])
        if not amps:
            found = (f"none (no stable cycle on the row's branches; simulation from {simulated[i]} initial "
                     f"conditions reached none)" if simulated[i] else "none (no stable cycle on the row's branches; "
                     "not simulated)")
        cells.append({g1.param: float(v1[i]), g2.param: v2, "i": i, "j": int(j), "max_real": float(max_real[i]),
                      "amplitude": amp, "n_stable_cycles": len(distinct), "class": cls, "found_by": found, "error": err})
    return cells


def _failed_row(spec: RowSpec, j: int, error: str) -> list[dict]:
    g1, g2 = spec.grid1, spec.grid2
    return [{g1.param: float(v), g2.param: float(g2.values[j]), "i": i, "j": int(j), "max_real": float("nan"),
             "amplitude": float("nan"), "n_stable_cycles": 0, "class": "failed", "found_by": "none (the task failed)",
             "error": error} for i, v in enumerate(g1.values)]


# -- the result -----------------------------------------------------------------------------------
class RiskMap:
    """A squeal-risk map: the cell table (:attr:`table`, one row per cell, columns ``p1``, ``p2``,
    ``i``, ``j``, ``max_real``, ``amplitude``, ``n_stable_cycles``, ``class``, ``found_by``, ``error``),
    grids, model and settings; ``save``/``load`` (JSON keeps everything; CSV and Parquet are the tidy
    table), ``plot``."""

    def __init__(self, grid1: Grid, grid2: Grid, rows: dict[int, list[dict]], model_record: dict | None = None,
                 model_description: str = "", settings: dict | None = None, meta: dict | None = None):
        self.grid1, self.grid2 = grid1, grid2
        self.rows = {int(k): v for k, v in rows.items()}
        self.model_record = model_record
        self.model_description = model_description
        self.settings = settings or {}
        self.meta = meta or {}

    # -- the table
    @property
    def params(self) -> tuple[str, str]:
        return self.grid1.param, self.grid2.param

    @property
    def complete(self) -> bool:
        """Every row computed (a failed row counts: its cells say why)."""
        return all(j in self.rows for j in range(self.grid2.n))

    @property
    def cells(self) -> list[dict]:
        """The computed cells, row by row."""
        return [c for j in sorted(self.rows) for c in self.rows[j]]

    @property
    def table(self) -> dict[str, np.ndarray]:
        """The cell table as columns."""
        names = [*self.params, *COLUMNS]
        cells = self.cells
        return {k: np.array([c[k] for c in cells], dtype=object if k in ("class", "found_by", "error") else float
                            if k in (*self.params, "max_real", "amplitude") else int) for k in names}

    def grid(self, column: str) -> np.ndarray:
        """A column as an (n2, n1) array over the grid (row j = j-th value of p2); NaN / "" where not computed."""
        text = column in ("class", "found_by", "error")
        out = np.full((self.grid2.n, self.grid1.n), "" if text else np.nan, dtype=object if text else float)
        for c in self.cells:
            out[c["j"], c["i"]] = c[column]
        return out

    def counts(self) -> dict[str, int]:
        """Number of cells of every class."""
        cls = [c["class"] for c in self.cells]
        return {k: cls.count(k) for k in CLASSES}

    def cell(self, **values: float) -> dict:
        """The cell nearest to ``p1=..., p2=...`` (both given by name)."""
        p1, p2 = self.params
        if set(values) != {p1, p2}:
            raise ParameterError(f"cell(): give {p1}=... and {p2}=..., got {', '.join(values) or 'nothing'}")
        i = int(np.argmin(np.abs(self.grid1.values - values[p1])))
        j = int(np.argmin(np.abs(self.grid2.values - values[p2])))
        if j not in self.rows:
            raise CasquealerError(f"row {j} ({p2} = {self.grid2.values[j]:g}) is not computed")
        return self.rows[j][i]

    def failures(self) -> list[dict]:
        return [c for c in self.cells if c["class"] == "failed"]

    def summary(self) -> str:
        g1, g2 = self.grid1, self.grid2
        cnt = self.counts()
        done = sum(len(r) for r in self.rows.values())
        return (f"risk map {g1.param} x {g2.param}: {g1.n} x {g2.n} cells ({done} computed), "
                + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in cnt.items()))

    # -- save / load
    def to_dict(self) -> dict:
        return {"format": FORMAT, "grid1": asdict(self.grid1), "grid2": asdict(self.grid2),
                "model": self.model_record, "model_description": self.model_description, "settings": self.settings,
                "meta": jsonable(self.meta), "rows": {str(j): self.rows[j] for j in sorted(self.rows)}}

    @classmethod
    def from_dict(cls, d: dict) -> "RiskMap":
        if d.get("format") != FORMAT:
            raise CasquealerError(f"not a risk map (format {d.get('format')!r}, expected {FORMAT!r})")
        rows = {int(j): [dict(c, amplitude=float("nan") if c["amplitude"] is None else c["amplitude"],
                              max_real=float("nan") if c["max_real"] is None else c["max_real"]) for c in r]
                for j, r in d["rows"].items()}
        return cls(Grid(**d["grid1"]), Grid(**d["grid2"]), rows, d.get("model"), d.get("model_description", ""),
                   d.get("settings", {}), d.get("meta", {}))

    def save(self, path: str | Path) -> Path:
        """``.json``: everything (loads back); ``.csv`` / ``.parquet`` (needs pyarrow): the tidy cell table.
        Written to a temporary file and moved into place."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            if path.suffix == ".json":
                tmp.write_text(json.dumps(_nan_to_none(self.to_dict())))
            elif path.suffix == ".csv":
                self._write_csv(tmp)
            elif path.suffix == ".parquet":
                self._write_parquet(tmp)
            else:
                raise ParameterError(f"{path}: save a risk map as .json, .csv or .parquet")
            tmp.replace(path)
        finally:
            tmp.unlink(missing_ok=True)
        return path

    def _write_csv(self, path: Path) -> None:
        names = [*self.params, *COLUMNS]
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            for c in self.cells:
                w.writerow([repr(float(c[k])) if isinstance(c[k], float) else c[k] for k in names])

    def _write_parquet(self, path: Path) -> None:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise CasquealerError("saving as .parquet needs pyarrow (pip install pyarrow); .csv needs nothing") from None
        t = self.table
        pq.write_table(pa.table({k: (v.tolist() if v.dtype == object else v) for k, v in t.items()}), str(path))

    @classmethod
    def load(cls, path: str | Path) -> "RiskMap":
        """Load what :meth:`save` wrote as ``.json``."""
        path = Path(path)
        if path.suffix != ".json":
            raise CasquealerError(f"{path}: a risk map loads from its .json file (CSV and Parquet hold the table only)")
        try:
            doc = json.loads(path.read_text())
            return cls.from_dict(doc)
        except CasquealerError as exc:
            raise CasquealerError(f"cannot load a risk map from {path}: {exc}") from None
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise CasquealerError(f"cannot load a risk map from {path}: {type(exc).__name__}: {exc}") from None

    def model(self) -> System:
        """The model the map was computed for, rebuilt from its record."""
        from casquealer.models.catalog import model_from_record

        return model_from_record(self.model_record)

    # -- the picture
    def plot(self, path: str | Path | None = None, ax=None, title: str | None = None):
        """The engineer's picture: the stable-cycle amplitude as a colour map (log scale; white where
        there is none), the linear stability border max_real = 0 drawn over it (black line; hatched:
        linearly unstable), hidden-squeal cells marked with a cross, failed cells with a red square.
        Returns the figure; saved to ``path`` (PNG/PDF by suffix) if given."""
        import matplotlib.pyplot as plt
        from matplotlib.colors import LogNorm

        g1, g2 = self.grid1, self.grid2
        x, y = g1.values, g2.values
        amp, mr, cls = self.grid("amplitude"), self.grid("max_real"), self.grid("class")
        fig = ax.figure if ax is not None else plt.figure(figsize=(7.5, 5.5))
        ax = ax if ax is not None else fig.add_subplot(111)
        pos = amp[np.isfinite(amp) & (amp > 0)]
        if pos.size:
            norm = LogNorm(vmin=pos.min(), vmax=max(pos.max(), pos.min() * 1.0001))
            mesh = ax.pcolormesh(x, y, np.where(np.isfinite(amp) & (amp > 0), amp, np.nan), shading="nearest",
                                 cmap="viridis", norm=norm)
            fig.colorbar(mesh, ax=ax, label=f"stable limit-cycle amplitude ({self.settings.get('kind', 'peak')}, "
                         f"DOF {self.settings.get('dof_name', self.settings.get('dof', ''))})")
        if g1.n > 1 and g2.n > 1 and np.isfinite(mr).any():
            ax.contourf(x, y, np.where(np.isfinite(mr), mr, np.nan), levels=[0.0, np.inf], colors="none",
                        hatches=["//"])
            ax.contour(x, y, np.where(np.isfinite(mr), mr, np.nan), levels=[0.0], colors="k", linewidths=1.8)
        elif g1.n > 1:  # one row: the border is where max_real changes sign
            for k in np.nonzero(np.diff(np.sign(mr[0])) != 0)[0]:
                ax.axvline(x[k] - mr[0, k] * (x[k + 1] - x[k]) / (mr[0, k + 1] - mr[0, k]), color="k")
        jj, ii = np.nonzero(cls == "hidden_squeal")
        ax.plot(x[ii], y[jj], "x", color="red", ms=7, mew=1.8, label="hidden squeal (linearly stable, stable cycle)")
        jj, ii = np.nonzero(cls == "failed")
        if jj.size:
            ax.plot(x[ii], y[jj], "s", mfc="none", color="magenta", ms=8, label="failed")
        ax.plot([], [], "k-", label="linear stability border (max Re = 0; hatched: unstable)")
        ax.set_xlabel(g1.param)
        ax.set_ylabel(g2.param)
        ax.set_xlim(x[0] - 0.5 * (x[1] - x[0]) if g1.n > 1 else x[0] - 0.5, x[-1] + 0.5 * (x[1] - x[0]) if g1.n > 1
                    else x[0] + 0.5)
        ax.set_title(title or self.summary().replace(", ", "\n", 1), fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
        if path is not None:
            fig.savefig(path, dpi=130, bbox_inches="tight")
        return fig


def _nan_to_none(obj):
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_nan_to_none(v) for v in obj]
    return obj


# -- scheduling -----------------------------------------------------------------------------------
def _dask_client(scheduler: Any, workers: int | None):
    """(client, cluster to close or None, description) for ``scheduler``."""
    if not (scheduler is None or scheduler == "local" or (isinstance(scheduler, str) and "://" in scheduler)
            or (not isinstance(scheduler, str) and hasattr(scheduler, "submit"))):
        raise ParameterError(f"scheduler={scheduler!r}: use 'serial', 'local' (default), a Dask scheduler address "
                             f"'tcp://HOST:PORT' or a dask.distributed Client")
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise CasquealerError(f"scheduler={scheduler!r} needs Dask: pip install '{EXTRA}' "
                              f"(or scheduler='serial' to run in this process without it)") from None
    if isinstance(scheduler, Client):
        return scheduler, None, f"the Dask client {scheduler.scheduler.address if scheduler.scheduler else ''}"
    if scheduler is None or scheduler == "local":
        import logging

        n = workers or os.cpu_count() or 1
        try:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR, env=WORKER_ENV)
        except RuntimeError as exc:  # typically a script without a main guard: the spawned workers re-run it
            raise CasquealerError(f"could not start a local Dask cluster ({exc}): in a script, call risk_map under "
                                  f"'if __name__ == \"__main__\":' (Dask's workers are new Python processes that "
                                  f"import the script), or use scheduler='serial'") from None
        return Client(cluster), cluster, f"a local Dask cluster of {n} worker(s)"
    if isinstance(scheduler, str) and "://" in scheduler:
        try:
            return Client(scheduler, timeout=20), None, f"the Dask scheduler at {scheduler}"
        except OSError as exc:
            raise CasquealerError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    raise ParameterError(f"scheduler={scheduler!r} is not a dask.distributed Client")


def _say(progress: bool | Callable[[str], None], text: str) -> None:
    if callable(progress):
        progress(text)
    elif progress:
        print(text, flush=True)


def risk_map(model: System, grid1: tuple, grid2: tuple, *, scheduler: Any = None, workers: int | None = None,
             path: str | Path | None = None, resume: bool = True, harmonics: Sequence[int] = (1,),
             dof: str | int = 0, kind: str = "peak", starts: int = 3, probes: int | None = 6, seed: int = 0,
             amplitude_bound: float | None = None, max_steps: int = 2000, hopf_resolution: int = 401,
             extend: float = 0.5, progress: bool | Callable[[str], None] = True) -> RiskMap:
    """Squeal-risk map of ``model`` over ``grid1 = (p1, lo, hi, n1)`` x ``grid2 = (p2, lo, hi, n2)``.

    Per cell the largest real part of the equilibrium's eigenvalues and the stable limit cycles
    (module docstring); per row (p2 fixed) one task: HB continuation in p1 (``harmonics``, default the
    paper's HB {1}) from every Hopf point of the row, Floquet stability along the branch; then at up to
    ``probes`` linearly stable cells of the row without a known stable cycle (spread evenly; None: all)
    a simulation from ``starts`` random initial conditions (:func:`~casquealer.find_periodic_orbits`,
    seeded per cell: the map is reproducible), each periodic state reached continued both ways through
    the row (isolas). Amplitude: ``kind`` ("peak": half peak-to-peak, or "first": first harmonic) of DOF
    ``dof`` (name or index, default the first). The branches run over the grid's range extended by
    ``extend`` times its width on both sides (not across zero), so that a fold just outside the grid
    still turns a branch back into it; ``max_steps`` and ``amplitude_bound`` limit each branch,
    ``hopf_resolution`` is the Hopf search's (:func:`~casquealer.hopf_points`).

    Parameters
    ----------
    scheduler : None/"local", "serial", "tcp://HOST:PORT" or a ``dask.distributed.Client``
        Where the row tasks run: a local Dask cluster of ``workers`` processes (default: one per
        core), in this process without Dask, or an existing Dask cluster.
    path : str or Path, optional
        A ``.json`` file written atomically after every finished row; with ``resume`` an existing file
        of the same map (model, grids, settings) is continued: its rows are not recomputed.
    progress : bool or callable
        One line per finished row (printed, or passed to the callable).

    Returns
    -------
    RiskMap
        Complete; rows whose task failed have class "failed" cells with the error.
    """
    if not isinstance(model, System):
        raise ParameterError(f"risk_map: model must be a casquealer System, got {type(model).__name__}")
    g1, g2 = Grid.parse(grid1), Grid.parse(grid2)
    if g1.param == g2.param:
        raise ParameterError(f"risk_map: give two different parameters, got {g1.param} twice")
    for p in (g1.param, g2.param):
        model.param_index(p)
    if kind not in ("peak", "first"):
        raise ParameterError(f"kind={kind!r}: 'peak' or 'first'")
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 0:
        raise ParameterError(f"starts={starts!r}: a whole number >= 0")
    if not (isinstance(extend, (int, float)) and extend >= 0):
        raise ParameterError(f"extend={extend!r}: a number >= 0 (the continuation range beyond the grid, in grid widths)")
    if probes is not None and (isinstance(probes, bool) or not isinstance(probes, int) or probes < 0):
        raise ParameterError(f"probes={probes!r}: a whole number >= 0 or None (every cell)")
    settings = MapSettings(tuple(int(h) for h in harmonics), dof, kind, starts, probes, int(seed),
                           amplitude_bound, int(max_steps), int(hopf_resolution), float(extend))
    spec = RowSpec(model, g1, g2, settings, os.urandom(8).hex())
    sdict = dict(settings.to_dict(), dof_name=_dof_name(model, dof))
    record = model.record() if hasattr(model, "record") else None
    result = RiskMap(g1, g2, {}, record, model.describe() if hasattr(model, "describe") else repr(model), sdict,
                     {"row_seconds": {}})
    path = Path(path) if path is not None else None
    if path is not None:
        if path.suffix != ".json":
            raise ParameterError(f"path={str(path)!r}: the incremental file of a risk map is a .json file")
        if resume and path.exists():
            old = RiskMap.load(path)
            same = (old.grid1 == g1 and old.grid2 == g2 and old.settings == jsonable(sdict)
                    and old.model_description == result.model_description and old.model_record == jsonable(record))
            if not same:
                raise CasquealerError(f"{path} holds a different map (model, grids or settings differ): "
                                      f"choose another path or resume=False to start again")
            result.rows = {j: r for j, r in old.rows.items() if not any(c["error"].startswith("task:") for c in r)}
            result.meta = old.meta
            result.meta.setdefault("row_seconds", {})
    todo = [j for j in range(g2.n) if j not in result.rows]
    t0 = time.perf_counter()
    if result.rows:
        _say(progress, f"resuming {path}: {len(result.rows)} of {g2.n} rows already computed")

    def finished(j: int, cells: list[dict], seconds: float | None) -> None:
        result.rows[j] = cells
        if seconds is not None:
            result.meta["row_seconds"][str(j)] = seconds
        if path is not None:
            result.save(path)
        cnt = [c["class"] for c in cells]
        bad = [c["error"] for c in cells if c["class"] == "failed"]
        _say(progress, f"row {len(result.rows)}/{g2.n} done ({g2.param} = {g2.values[j]:.6g}): "
                       f"{cnt.count('linearly_unstable')} linearly unstable, {cnt.count('hidden_squeal')} hidden squeal, "
                       f"{cnt.count('quiet')} quiet, {len(bad)} failed" + (f" ({bad[0]})" if bad else "")
                       + f" [{time.perf_counter() - t0:.1f} s]")

    if scheduler == "serial":
        result.meta["scheduler"] = "serial"
        for j in todo:
            interrupt.check()
            ts = time.perf_counter()
            try:
                cells = map_row(spec, j)
            except Exception as exc:  # noqa: BLE001 -- the map is still written
                interrupt.check()
                cells = _failed_row(spec, j, "task: " + _error_text(exc))
            finished(j, cells, time.perf_counter() - ts)
    elif todo:
        client, cluster, what = _dask_client(scheduler, workers)
        result.meta["scheduler"] = what
        _say(progress, f"{len(todo)} row tasks on {what}")
        futures = {}
        try:
            from dask.distributed import as_completed

            futures = {client.submit(_timed_row, spec, j, pure=False, key=f"risk-map-row-{j}-{os.urandom(4).hex()}"): j
                       for j in todo}
            for fut in as_completed(list(futures)):
                j = futures[fut]
                try:
                    cells, seconds = fut.result()
                except Exception as exc:  # noqa: BLE001 -- a lost or failed task: reported, the map still written
                    cells, seconds = _failed_row(spec, j, "task: " + _error_text(exc)), None
                finished(j, cells, seconds)
                interrupt.check()
        finally:
            for fut in futures:
                fut.cancel()
            if cluster is not None:
                client.close()
                cluster.close()
            elif client is not scheduler:
                client.close()
    result.meta["wall_seconds"] = result.meta.get("wall_seconds", 0.0) + time.perf_counter() - t0
    if path is not None:
        result.save(path)
    return result


def _timed_row(spec: RowSpec, j: int) -> tuple[list[dict], float]:
    t = time.perf_counter()
    cells = map_row(spec, j)
    return cells, time.perf_counter() - t
