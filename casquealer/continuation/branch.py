"""Branches of periodic solutions as data: arrays along the branch plus metadata.

A :class:`Branch` is what every continuation of periodic orbits returns (HB or collocation):
per point the parameter, omega, the discretisation's unknowns, per-DOF amplitude measures,
the joint strain u_HB, solver statistics, and (once computed) Floquet multipliers and the
stability verdict; plus its special points (:class:`~casquealer.continuation.results.SpecialPoint`:
folds, branch points, period doublings, Neimark-Sacker points, Hopf end points, bounds).

A branch keeps its discretisation (a record of its settings, rebuilt through
:data:`casquealer.core.registry.DISCRETISATIONS`) and its model (rebuilt from its record by
:mod:`casquealer.models.catalog`), so a branch loaded from a file can be continued, located,
switched and reported without being told how it was computed. It saves to JSON (everything)
and CSV (the plotted columns) and loads back unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from casquealer.continuation.results import SpecialPoint
from casquealer.core.errors import CasquealerError
from casquealer.core.registry import DISCRETISATIONS
from casquealer.core.serialization import SavedResult, jsonable, write_csv
from casquealer.core.system import System
from casquealer.models.catalog import model_from_record
from casquealer.models.smoothing import is_nonsmooth, smoothed

__all__ = ["Branch", "PointOnBranch", "FORMAT", "check_branch_record"]

#: the format tag of branch files written by this version
FORMAT = "casquealer.Branch/2"
_FORMATS = ("casquealer.Branch/1", FORMAT)


def _numeric(name: str, value, rows: int | None = None) -> np.ndarray:
    """``value`` as a float array (rows checked), or a CasquealerError naming the field."""
    try:
        arr = np.asarray(value, float)
    except (TypeError, ValueError):
        raise CasquealerError(f"field {name!r} must hold numbers") from None
    if rows is not None and (arr.ndim == 0 or len(arr) != rows):
        raise CasquealerError(f"field {name!r} has {arr.shape[0] if arr.ndim else 0} entries, the branch {rows} points")
    if not np.all(np.isfinite(arr)) and name in ("param", "omega", "x"):
        raise CasquealerError(f"field {name!r} holds values that are not finite")
    return arr


def check_branch_record(d) -> None:
    """Check a branch record (``Branch.to_dict``, schema :data:`FORMAT`): its format tag, the
    required fields and their types, and that every per-point field has one entry per point.

    Raises
    ------
    CasquealerError
        Naming the first field that is missing, of the wrong type or length.
    """
    if not isinstance(d, dict):
        raise CasquealerError(f"a branch record is a JSON object, got {type(d).__name__}")
    if d.get("format") not in _FORMATS:
        raise CasquealerError(f"not a casquealer branch file (format {d.get('format')!r}; this version reads "
                              f"{', '.join(_FORMATS)})")
    for name, kind in (("param_name", str), ("param", list), ("omega", list), ("x", list), ("amplitudes", dict),
                       ("joint_strain", list), ("stats", list), ("meta", dict)):
        if name not in d:
            raise CasquealerError(f"field {name!r} is missing")
        if not isinstance(d[name], kind):
            raise CasquealerError(f"field {name!r} must be a {kind.__name__}, got {type(d[name]).__name__}")
    n = len(d["param"])
    _numeric("param", d["param"])
    for name in ("omega", "joint_strain", "stats"):
        if len(d[name]) != n:
            raise CasquealerError(f"field {name!r} has {len(d[name])} entries, the branch {n} points")
    _numeric("omega", d["omega"])
    x = _numeric("x", d["x"], n)
    if x.ndim != 2:
        raise CasquealerError("field 'x' must be one row of unknowns per point")
    for kind, amps in d["amplitudes"].items():
        if not isinstance(amps, dict):
            raise CasquealerError(f"field 'amplitudes.{kind}' must map DOFs to values")
        for dof, v in amps.items():
            _numeric(f"amplitudes.{kind}.{dof}", v, n)
    if "multipliers" in d:
        for part in ("re", "im"):
            _numeric(f"multipliers.{part}", d["multipliers"][part], n)
    for name in ("stable", "trivial_error"):
        if name in d:
            _numeric(name, d[name], n)
    for name in ("special_points",):
        if not isinstance(d.get(name, []), list):
            raise CasquealerError(f"field {name!r} must be a list")
    for k, sp in enumerate(d.get("special_points", [])):
        if not isinstance(sp, dict) or not {"kind", "value", "index", "x"} <= set(sp):
            raise CasquealerError(f"special point {k} lacks kind, value, index or x")
        if not 0 <= int(sp["index"]) < max(n, 1):
            raise CasquealerError(f"special point {k} refers to point {sp['index']} of a branch of {n} points")
    for name in ("method", "params", "options"):
        if name not in d["meta"]:
            raise CasquealerError(f"field 'meta.{name}' is missing")


@dataclass(frozen=True)
class PointOnBranch:
    """Point ``index`` of a branch, as the start of another continuation (``branch.point(i)``)."""

    branch: "Branch"
    index: int

    @property
    def x(self) -> np.ndarray:
        return self.branch.x[self.index]

    @property
    def value(self) -> float:
        return float(self.branch.param[self.index])


@dataclass
class Branch(SavedResult):
    """A branch of periodic solutions.

    Attributes
    ----------
    param_name : str
    param, omega : ndarray (n,)
    x : ndarray (n, n_x)
        The discretisation's unknowns at each point (HB coefficients + omega + param, or a
        collocation mesh + period + param); :attr:`discretisation` says which.
    amplitudes : dict
        ``amplitudes[kind][dof]`` -> ndarray (n,), kind "first" (first-harmonic amplitude) or
        "peak" (half peak-to-peak of the reconstructed signal).
    joint_strain : ndarray (n,)
        u_HB (paper eq. 6), first-harmonic joint deflection per unit displacement amplitude.
    stats : list of dict
        Solver statistics per point (``converged``, ``iterations``, ``residual``, step, time).
    special_points : list of SpecialPoint
        Folds, branch points, period doublings, Neimark-Sacker points, Hopf end points, bounds.
    meta : dict
        Model record and parameter values, the discretisation (``method``, ``options``), stop
        reason, timings.
    multipliers : ndarray (n, m) complex or None
        Floquet multipliers per point, sorted by modulus (descending), once computed.
    stable : ndarray (n,) bool or None
    trivial_error : ndarray (n,) or None
        |mu_trivial - 1| per point, the accuracy of the multipliers.
    model : System or None
        The model of the branch (its fixed parameters; the continuation parameter at the start
        value); not saved, rebuilt from ``meta["model_record"]`` when needed.
    recorded : dict
        The user's quantities recorded at every point (``ContinuationOptions.record``), name ->
        ndarray (n,).
    datas : list or None
        The residual's data of every point (its phase reference) from the run; not saved.
    """

    _what = "branch"

    param_name: str
    param: np.ndarray
    omega: np.ndarray
    x: np.ndarray
    amplitudes: dict
    joint_strain: np.ndarray
    stats: list
    special_points: list
    meta: dict
    multipliers: np.ndarray | None = None
    stable: np.ndarray | None = None
    trivial_error: np.ndarray | None = None
    model: Any = field(default=None, repr=False, compare=False)
    recorded: dict = field(default_factory=dict)
    datas: list | None = field(default=None, repr=False, compare=False)

    # -- views ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.param)

    @property
    def period(self) -> np.ndarray:
        return 2 * np.pi / self.omega

    @property
    def dofs(self) -> list[str]:
        return list(self.amplitudes["first"])

    @property
    def residuals(self) -> np.ndarray:
        """Corrector residual |F|_inf of every point."""
        return np.array([float(s.get("residual", np.nan)) for s in self.stats])

    @property
    def defects(self) -> np.ndarray:
        """The discretisation's error estimate of every point (collocation: the largest interval
        defect h^{m+1} |y^{(m+1)}|; HB: the relative size of the highest harmonic)."""
        return np.array([float(s.get("defect", np.nan)) for s in self.stats])

    @property
    def status(self) -> str:
        """"ok" when the run ended where it should (a bound, back at its start, at the
        equilibrium, a stop criterion), else why it ended early ("max_steps", "step_size",
        "unresolved": the orbits outgrew the collocation mesh)."""
        reasons = self.stop_reason.split(" / ")
        bad = [r.split(":")[0] for r in reasons if r in ("max_steps", "step_size") or r.startswith("unresolved:")]
        return bad[0] if bad else "ok"

    @property
    def message(self) -> str:
        """How the run ended, in words."""
        words = {"max_steps": "stopped at the largest number of steps (options.max_steps)",
                 "step_size": "the step fell below ds_min: the corrector failed to continue",
                 "bounds": "reached a parameter bound", "closed": "the branch closed on itself"}
        return "; ".join(words.get(r, r.replace("monitor: ", "")) for r in self.stop_reason.split(" / "))

    def amplitude(self, dof: str, kind: str = "first") -> np.ndarray:
        """Amplitude of a DOF along the branch: ``kind="first"`` the first-harmonic amplitude,
        ``kind="peak"`` half the peak-to-peak of the reconstructed signal."""
        if kind not in self.amplitudes:
            raise CasquealerError(f"unknown amplitude kind {kind!r}; choose one of {', '.join(self.amplitudes)}")
        if dof not in self.amplitudes[kind]:
            raise CasquealerError(f"unknown DOF {dof!r}; choose one of {', '.join(self.amplitudes[kind])}")
        return self.amplitudes[kind][dof]

    @property
    def folds(self) -> list[SpecialPoint]:
        """The folds among :attr:`special_points`."""
        return [s for s in self.special_points if s.kind == "fold"]

    def points_of_kind(self, *kinds: str) -> list[SpecialPoint]:
        """The special points of the given kinds, in branch order."""
        return [s for s in self.special_points if s.kind in kinds]

    @property
    def stability_changes(self) -> list[SpecialPoint]:
        """The special points where the Floquet verdict changes (``info["stability_change"]``):
        folds with a real multiplier through +1, branch points, period doublings, Neimark-Sacker
        points -- located, or bracketed between two points (``located=False``)."""
        return [s for s in self.special_points if "stability_change" in s.info]

    @property
    def stability(self) -> np.ndarray:
        """The Floquet reading of every point, three-valued: ``"stable"``, ``"unstable"`` or
        ``"undecided"`` (:attr:`stability_reasons` says why). ``branch.stable`` is True only where
        this is "stable"; it cannot tell unstable from undecided."""
        stable = self.stable if self.stable is not None else np.zeros(len(self), bool)
        return np.array(["undecided" if why else ("stable" if stable[i] else "unstable")
                         for i, why in enumerate(self.stability_reasons)], dtype=object)

    @property
    def stability_reasons(self) -> list[str]:
        """Why a point is undecided ("" where it is decided): ``"not computed"`` (a branch continued
        with ``stability=False``), ``"no orbit"`` (the equilibrium point where the branch ends on a
        Hopf point), ``"multipliers untrustworthy: ..."`` (they could not be computed: the note
        says why), ``"marginal"`` (a nontrivial multiplier within the accuracy band of the unit
        circle: the multipliers cannot decide at the discretisation's accuracy)."""
        n = len(self)
        if self.stable is None or self.multipliers is None:
            return ["not computed"] * n
        marginal = {int(i) for i in self.meta.get("marginal_points", [])}
        notes = {int(k): v for k, v in self.meta.get("untrusted_notes", {}).items()}
        ends = self.meta.get("ends_on_equilibrium", [False, False])
        ends = [False, bool(ends)] if isinstance(ends, bool) else ends
        out = []
        for i in range(n):
            if (i == 0 and ends[0]) or (i == n - 1 and ends[1]):
                out.append("no orbit")
            elif not np.all(np.isfinite(self.multipliers[i])):
                out.append("multipliers untrustworthy: " + notes.get(i, "not computed or not finite"))
            elif i in marginal:
                out.append("marginal")
            else:
                out.append("")
        return out

    @property
    def closed(self) -> bool:
        """True when the continuation returned to its start point (a closed branch, e.g. an isola)."""
        return bool(self.meta.get("closed", False))

    @property
    def stop_reason(self) -> str:
        return self.meta.get("stop_reason", "")

    def summary(self) -> str:
        m = self.meta
        lines = [f"{m.get('method', '?')} branch in {self.param_name}: {len(self)} points, "
                 f"{self.param_name} in [{self.param.min():.6g}, {self.param.max():.6g}], "
                 f"stop: {self.stop_reason}{', closed' if self.closed else ''}"]
        for s in self.special_points:
            where = f"(after point {s.index})" if s.located else f"(between points {s.between[0]} and {s.between[1]})"
            lines.append(f"  {s.kind:>8} at {self.param_name} = {s.value:.8g} {where}"
                         + (f" {s.info['note']}" if "note" in s.info else ""))
        return "\n".join(lines)

    # -- the model and the discretisation ----------------------------------------------------
    def base_model(self, model: System | None = None) -> System:
        """The model of the branch: ``model`` if given (smoothed as the branch was, when it is the
        non-smooth original), else :attr:`model`, rebuilt from the file's record if needed."""
        if model is None:
            if self.model is None:
                self.model = model_from_record(self.meta.get("model_record"))
            return self.model
        smoothing = self.meta.get("smoothing")
        if smoothing is not None and is_nonsmooth(model):
            model = smoothed(model, smoothing["eps"])
        return model

    def model_at(self, i: int | None = None, model: System | None = None) -> System:
        """The model with the branch's fixed parameters and the continuation parameter at point
        ``i`` (None: at its value in ``meta["params"]``)."""
        pars = dict(self.meta["params"])
        if i is not None:
            pars[self.param_name] = float(self.param[i])
        return self.base_model(model).with_params(**pars)

    @property
    def discretisation(self):
        """The discretisation descriptor of the branch (e.g. ``Collocation(ntst=40, ncol=4)``),
        rebuilt from its record."""
        return DISCRETISATIONS.get(self.meta["method"]).from_record(self.meta["options"])

    def equations(self, i: int | None = None, model: System | None = None):
        """The discretisation bound to the branch's model at point ``i`` (its mesh, for
        collocation branches re-meshed along the way), free parameter: the branch's."""
        return self.discretisation.bind(self.model_at(i, model), self.param_name, point=i)

    def head(self, n: int, reason: str | None = None) -> "Branch":
        """The branch cut after its first ``n`` points (special points beyond dropped; ``reason``
        appended to the stop reason)."""
        n = int(n)
        cut = slice(0, n)
        meta = dict(self.meta)
        if reason:
            meta["stop_reason"] = reason
        if n < len(self):
            meta["closed"] = False
        for key in ("max_nontrivial_abs",):
            if isinstance(meta.get(key), list):
                meta[key] = meta[key][:n]
        if "marginal_points" in meta:
            meta["marginal_points"] = [i for i in meta["marginal_points"] if i < n]
        opts = dict(meta.get("options", {}))
        if "mesh_index" in opts:
            opts["mesh_index"] = opts["mesh_index"][:n]
            meta["options"] = opts
        return Branch(self.param_name, self.param[cut].copy(), self.omega[cut].copy(), self.x[cut].copy(),
                      {k: {d: v[cut].copy() for d, v in a.items()} for k, a in self.amplitudes.items()},
                      self.joint_strain[cut].copy(), self.stats[:n],
                      [s for s in self.special_points if s.index < n - 1 or (s.index == n - 1 and s.kind != "bound")],
                      meta, None if self.multipliers is None else self.multipliers[cut].copy(),
                      None if self.stable is None else self.stable[cut].copy(),
                      None if self.trivial_error is None else self.trivial_error[cut].copy(), self.model,
                      {k: np.asarray(v)[cut].copy() for k, v in self.recorded.items()},
                      None if self.datas is None else self.datas[:n])

    def point(self, i: int) -> PointOnBranch:
        """Point ``i`` as a start: ``cq.continuation(model, "mu", start=branch.point(i), ...)``."""
        if not -len(self) <= int(i) < len(self):
            raise CasquealerError(f"the branch has {len(self)} points, no point {i}")
        return PointOnBranch(self, int(i) % len(self))

    def orbit(self, i: int, model: System | None = None):
        """The periodic orbit at point ``i`` as a :class:`~casquealer.periodic.orbit.PeriodicOrbit`
        (full first-order state; an HB orbit is its Fourier series, evaluated exactly)."""
        return self.equations(i, model).orbit(self.x[i])

    # -- persistence -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "format": FORMAT,
            "param_name": self.param_name,
            "param": self.param.tolist(),
            "omega": self.omega.tolist(),
            "x": self.x.tolist(),
            "amplitudes": {k: {dof: v.tolist() for dof, v in a.items()} for k, a in self.amplitudes.items()},
            "joint_strain": self.joint_strain.tolist(),
            "stats": jsonable(self.stats),
            "special_points": [s.to_dict() for s in self.special_points],
            "meta": jsonable(self.meta),
        }
        if self.multipliers is not None:
            d["multipliers"] = {"re": self.multipliers.real.tolist(), "im": self.multipliers.imag.tolist()}
        if self.stable is not None:
            d["stable"] = [bool(v) for v in self.stable]
            d["stability"] = [str(v) for v in self.stability]  # three-valued, for readers of the file
        if self.trivial_error is not None:
            d["trivial_error"] = self.trivial_error.tolist()
        if self.recorded:
            d["recorded"] = {k: np.asarray(v, float).tolist() for k, v in self.recorded.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Branch":
        check_branch_record(d)
        mult = d.get("multipliers")
        special = d.get("special_points", d.get("special", []))
        return cls(
            d["param_name"], np.asarray(d["param"], float), np.asarray(d["omega"], float),
            np.asarray(d["x"], float),
            {k: {dof: np.asarray(v, float) for dof, v in a.items()} for k, a in d["amplitudes"].items()},
            np.asarray(d["joint_strain"], float), d["stats"], [SpecialPoint.from_dict(s) for s in special],
            d["meta"],
            None if mult is None else np.asarray(mult["re"], float) + 1j * np.asarray(mult["im"], float),
            None if "stable" not in d else np.asarray(d["stable"], bool),
            None if "trivial_error" not in d else np.asarray(d["trivial_error"], float),
            recorded={k: np.asarray(v, float) for k, v in d.get("recorded", {}).items()},
        )

    def to_csv(self, path: str | Path) -> Path:
        cols = {self.param_name: self.param, "omega": self.omega}
        for kind, amps in self.amplitudes.items():
            for dof, v in amps.items():
                cols[f"{dof}_amp_{kind}"] = v
        cols["u_hb"] = self.joint_strain
        if self.stable is not None:  # 1 stable, 0 unstable, nan undecided (stability_reasons says why)
            reading = self.stability
            cols["stable"] = np.where(reading == "stable", 1.0, np.where(reading == "unstable", 0.0, np.nan))
        if self.multipliers is not None and self.trivial_error is not None:
            cols["max_nontrivial_abs_multiplier"] = self.meta.get("max_nontrivial_abs", np.full(len(self), np.nan))
            cols["trivial_multiplier_error"] = self.trivial_error
        m = self.meta
        comment = f"{m.get('method')} branch of {m.get('model')} ({m.get('options')}); stop: {self.stop_reason}"
        return write_csv(path, cols, comment=comment)
