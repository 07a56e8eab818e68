"""Branches of periodic solutions as data: arrays along the branch plus metadata.

A :class:`Branch` is what every continuation of periodic orbits returns (HB or collocation):
per point the parameter, omega, the discretisation's unknowns, per-DOF amplitude measures,
the joint strain u_HB, solver statistics, and (once computed) Floquet multipliers and the
stability verdict; plus the special points located on it. It saves to JSON (everything) and
CSV (the plotted columns) and loads back unchanged.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CasquealerError
from .io import write_csv

__all__ = ["Branch", "BranchPoint"]


@dataclass
class BranchPoint:
    """A located special point on a branch (fold, branch point, Hopf end, bound, ...)."""

    kind: str
    value: float
    index: int
    x: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "value": self.value, "index": self.index, "x": self.x.tolist(),
                "info": _jsonable(self.info)}

    @classmethod
    def from_dict(cls, d: dict) -> "BranchPoint":
        return cls(d["kind"], float(d["value"]), int(d["index"]), np.asarray(d["x"], float), d.get("info", {}))


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    if isinstance(obj, (int, float, str, bool)) or obj is None:
        return obj
    return repr(obj)


class SavedResult:
    """Save/load of a result class with ``to_dict``, ``from_dict`` and ``to_csv``: ``.json`` keeps
    everything (loads back unchanged), ``.csv`` the plotted columns."""

    _what = "result"

    def save(self, path: str | Path) -> Path:
        """Save to ``.json`` (everything, loads back unchanged) or ``.csv`` (plotted columns)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".csv":
            return self.to_csv(path)
        path.write_text(json.dumps(self.to_dict()))
        return path

    @classmethod
    def load(cls, path: str | Path):
        """Load what :meth:`save` wrote as JSON."""
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError, KeyError) as exc:
            raise CasquealerError(f"cannot load {cls._what} from {path}: {exc}") from None


@dataclass
class Branch(SavedResult):
    """A branch of periodic solutions.

    Attributes
    ----------
    param_name : str
    param, omega : ndarray (n,)
    x : ndarray (n, n_x)
        The discretisation's unknowns at each point (HB coefficients + omega + param, or a
        collocation mesh + period + param); ``meta["method"]`` says which.
    amplitudes : dict
        ``amplitudes[kind][dof]`` -> ndarray (n,), kind "first" (first-harmonic amplitude) or
        "peak" (half peak-to-peak of the reconstructed signal).
    joint_strain : ndarray (n,)
        u_HB (paper eq. 6), first-harmonic joint deflection per unit displacement amplitude.
    stats : list of dict
        Solver statistics per point (iterations, residual, time).
    special : list of BranchPoint
    meta : dict
        Model description and parameter values, method and its options, stop reason, timings.
    multipliers : ndarray (n, m) complex or None
        Floquet multipliers per point, sorted by modulus (descending), once computed.
    stable : ndarray (n,) bool or None
    """

    _what = "branch"

    param_name: str
    param: np.ndarray
    omega: np.ndarray
    x: np.ndarray
    amplitudes: dict
    joint_strain: np.ndarray
    stats: list
    special: list
    meta: dict
    multipliers: np.ndarray | None = None
    stable: np.ndarray | None = None
    trivial_error: np.ndarray | None = None

    # -- views ---------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.param)

    @property
    def period(self) -> np.ndarray:
        return 2 * np.pi / self.omega

    @property
    def dofs(self) -> list[str]:
        return list(self.amplitudes["first"])

    def amplitude(self, dof: str, kind: str = "first") -> np.ndarray:
        """Amplitude of a DOF along the branch: ``kind="first"`` the first-harmonic amplitude,
        ``kind="peak"`` half the peak-to-peak of the reconstructed signal."""
        if kind not in self.amplitudes:
            raise CasquealerError(f"unknown amplitude kind {kind!r}; choose one of {', '.join(self.amplitudes)}")
        if dof not in self.amplitudes[kind]:
            raise CasquealerError(f"unknown DOF {dof!r}; choose one of {', '.join(self.amplitudes[kind])}")
        return self.amplitudes[kind][dof]

    def orbit(self, i: int, model):
        """The periodic orbit at point ``i`` (:func:`casquealer.periodic.branch_orbit`)."""
        from .periodic import branch_orbit

        return branch_orbit(self, model, i)

    @property
    def folds(self) -> list[BranchPoint]:
        return [s for s in self.special if s.kind == "fold"]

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
        for s in self.special:
            lines.append(f"  {s.kind:>8} at {self.param_name} = {s.value:.8g} (after point {s.index})"
                         + (f" {s.info['note']}" if "note" in s.info else ""))
        return "\n".join(lines)

    # -- persistence -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "format": "casquealer.Branch/1",
            "param_name": self.param_name,
            "param": self.param.tolist(),
            "omega": self.omega.tolist(),
            "x": self.x.tolist(),
            "amplitudes": {k: {dof: v.tolist() for dof, v in a.items()} for k, a in self.amplitudes.items()},
            "joint_strain": self.joint_strain.tolist(),
            "stats": _jsonable(self.stats),
            "special": [s.to_dict() for s in self.special],
            "meta": _jsonable(self.meta),
        }
        if self.multipliers is not None:
            d["multipliers"] = {"re": self.multipliers.real.tolist(), "im": self.multipliers.imag.tolist()}
        if self.stable is not None:
            d["stable"] = [bool(v) for v in self.stable]
        if self.trivial_error is not None:
            d["trivial_error"] = self.trivial_error.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Branch":
        if d.get("format") != "casquealer.Branch/1":
            raise CasquealerError("not a casquealer branch file")
        mult = d.get("multipliers")
        return cls(
            d["param_name"], np.asarray(d["param"], float), np.asarray(d["omega"], float),
            np.asarray(d["x"], float),
            {k: {dof: np.asarray(v, float) for dof, v in a.items()} for k, a in d["amplitudes"].items()},
            np.asarray(d["joint_strain"], float), d["stats"], [BranchPoint.from_dict(s) for s in d["special"]],
            d["meta"],
            None if mult is None else np.asarray(mult["re"], float) + 1j * np.asarray(mult["im"], float),
            None if "stable" not in d else np.asarray(d["stable"], bool),
            None if "trivial_error" not in d else np.asarray(d["trivial_error"], float),
        )

    def to_csv(self, path: str | Path) -> Path:
        cols = {self.param_name: self.param, "omega": self.omega}
        for kind, amps in self.amplitudes.items():
            for dof, v in amps.items():
                cols[f"{dof}_amp_{kind}"] = v
        cols["u_hb"] = self.joint_strain
        if self.stable is not None:
            cols["stable"] = self.stable.astype(float)
        if self.multipliers is not None and self.trivial_error is not None:
            cols["max_nontrivial_abs_multiplier"] = self.meta.get("max_nontrivial_abs", np.full(len(self), np.nan))
            cols["trivial_multiplier_error"] = self.trivial_error
        m = self.meta
        comment = f"{m.get('method')} branch of {m.get('model')} ({m.get('options')}); stop: {self.stop_reason}"
        return write_csv(path, cols, comment=comment)
