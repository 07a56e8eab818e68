"""Branches of equilibria: pseudo-arclength continuation of f(y, p) = 0 in one parameter, with
folds, branch points and Hopf points found by their test functions.

The unknowns are x = (y, p). The engine (:func:`~casquealer.continuation.engine.continue_curve`)
follows the curve and locates folds (LP) by the tangent's parameter component; the spectral test
functions of :mod:`casquealer.equilibria.eigenvalue_events` then examine every step: a real
eigenvalue through 0 is the fold where the parameter turns, else a branch point (BP); a complex
pair through the imaginary axis is a Hopf point (HP), refined by Newton's method on the Hopf
system (:mod:`casquealer.equilibria.hopf`). Steps over which two crossings happen, or over which
a test function's parabola hides a pair, are split until each crossing is located.

For models whose origin is always the equilibrium the branch is the trivial one, y = 0, with the
model's own linearisation (a stuck friction joint's sticking stiffness): the same machinery,
stepping the parameter.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import casadi as ca
import numpy as np

from casquealer.continuation.engine import continue_curve
from casquealer.continuation.options import EQUILIBRIUM_DEFAULTS, ContinuationOptions, param_weight
from casquealer.continuation.problem import CasadiResidual
from casquealer.continuation.results import SpecialPoint, join_runs
from casquealer.continuation.spectral_events import ArcPoint, ArcSegment, detect_crossings, index_after
from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.core.serialization import SavedResult, jsonable, write_csv
from casquealer.core.system import System
from casquealer.equilibria.eigenvalue_events import EigenvalueTests
from casquealer.equilibria.equilibrium import Equilibrium, at_origin, equilibrium, jacobian_at
from casquealer.equilibria.hopf import HopfPoint, hopf_point
from casquealer.models.catalog import model_from_record

__all__ = ["EquilibriumBranch", "continue_equilibrium", "equilibrium_problem"]

FORMAT = "casquealer.EquilibriumBranch/1"


@dataclass
class EquilibriumBranch(SavedResult):
    """A branch of equilibria y_e(p).

    Attributes
    ----------
    param_name : str
    param : ndarray (n,)
    states : ndarray (n, n_states)
    eigenvalues : ndarray (n, m), complex
        Eigenvalues of the linearisation at each point, sorted by real part (descending).
    special_points : list of SpecialPoint
        Folds ("fold"), branch points ("branch_point"), Hopf points ("hopf"; ``info`` holds omega,
        the eigenvector, the crossing speed), bounds.
    stats : list of dict
        Corrector statistics per point.
    meta : dict
        Model record and parameters, stop reason, options.
    model : System or None
        The model at the branch's fixed parameters (not saved).
    """

    _what = "equilibrium branch"

    param_name: str
    param: np.ndarray
    states: np.ndarray
    eigenvalues: np.ndarray
    special_points: list
    stats: list
    meta: dict
    model: Any = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.param)

    @property
    def x(self) -> np.ndarray:
        """Unknowns (y, p) at every point."""
        return np.column_stack([self.states, self.param])

    @property
    def stable(self) -> np.ndarray:
        """Every eigenvalue in the left half-plane, per point."""
        return self.eigenvalues.real.max(axis=1) < 0

    @property
    def stop_reason(self) -> str:
        return self.meta.get("stop_reason", "")

    def points_of_kind(self, *kinds: str) -> list[SpecialPoint]:
        return [s for s in self.special_points if s.kind in kinds]

    @property
    def folds(self) -> list[SpecialPoint]:
        return self.points_of_kind("fold")

    @property
    def branch_points(self) -> list[SpecialPoint]:
        return self.points_of_kind("branch_point")

    def base_model(self, model: System | None = None) -> System:
        if model is not None:
            return model
        if self.model is None:
            self.model = model_from_record(self.meta.get("model_record"))
        return self.model

    def point(self, i: int, model: System | None = None) -> Equilibrium:
        """Point i as an :class:`~casquealer.equilibria.equilibrium.Equilibrium` (a start of another continuation)."""
        m = self.base_model(model).with_params(**{**self.meta["params"], self.param_name: float(self.param[i])})
        return Equilibrium(m, self.states[i].copy(), float(self.stats[i].get("residual", 0.0)))

    @property
    def hopf_points(self) -> list[HopfPoint]:
        """The located Hopf points as :class:`~casquealer.equilibria.hopf.HopfPoint` s (starts of periodic branches)."""
        base = self.base_model()
        out = []
        for s in self.points_of_kind("hopf"):
            if not s.located:
                continue
            i = s.info
            v = np.asarray(i["eigenvector_re"]) + 1j * np.asarray(i["eigenvector_im"])
            m = base.with_params(**{**self.meta["params"], self.param_name: s.value})
            out.append(HopfPoint(self.param_name, s.value, i["omega"], v, int(i["direction"]), i["crossing_speed"], m,
                                 s.residual, np.asarray(s.x[:-1], float)))
        return out

    def summary(self) -> str:
        lines = [f"equilibrium branch in {self.param_name}: {len(self)} points, {self.param_name} in "
                 f"[{self.param.min():.6g}, {self.param.max():.6g}], stop: {self.stop_reason}"]
        for s in self.special_points:
            extra = f" omega = {s.info['omega']:.8g}" if s.kind == "hopf" and "omega" in s.info else ""
            lines.append(f"  {s.kind:>12} at {self.param_name} = {s.value:.10g}{extra}"
                         + ("" if s.located else " (bracketed only)"))
        return "\n".join(lines)

    # -- persistence -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"format": FORMAT, "param_name": self.param_name, "param": self.param.tolist(),
                "states": self.states.tolist(),
                "eigenvalues": {"re": self.eigenvalues.real.tolist(), "im": self.eigenvalues.imag.tolist()},
                "special_points": [s.to_dict() for s in self.special_points], "stats": jsonable(self.stats),
                "meta": jsonable(self.meta)}

    @classmethod
    def from_dict(cls, d: dict) -> "EquilibriumBranch":
        if d.get("format") != FORMAT:
            raise CasquealerError("not a casquealer equilibrium branch file")
        ev = np.asarray(d["eigenvalues"]["re"], float) + 1j * np.asarray(d["eigenvalues"]["im"], float)
        return cls(d["param_name"], np.asarray(d["param"], float), np.asarray(d["states"], float), ev,
                   [SpecialPoint.from_dict(s) for s in d["special_points"]], d["stats"], d["meta"])

    def to_csv(self, path: str | Path) -> Path:
        cols = {self.param_name: self.param}
        names = list(self.meta.get("state_names", [f"y{k}" for k in range(self.states.shape[1])]))
        for k, name in enumerate(names):
            cols[name] = self.states[:, k]
        cols["max_real_eigenvalue"] = self.eigenvalues.real.max(axis=1)
        cols["stable"] = self.stable.astype(float)
        return write_csv(path, cols, comment=f"equilibrium branch of {self.meta.get('model')}; stop: {self.stop_reason}")


def equilibrium_problem(model: System, param: str, trivial: bool) -> CasadiResidual:
    """The residual of the equilibrium curve in x = (y, p): f(y, p) with the other parameters as
    data; y itself for the trivial branch y = 0 (``trivial``, see
    :func:`~casquealer.equilibria.equilibrium.at_origin`)."""
    key = ("equilibrium_problem", param, bool(trivial))
    cache = model.structure_cache
    if key not in cache:
        idx = model.param_index(param)
        x = ca.SX.sym("x", model.n_states + 1)
        pv = ca.SX.sym("pv", len(model.param_names))
        p = ca.SX(pv)
        p[idx] = x[-1]
        y = x[:-1]
        if trivial:
            res = y
        else:
            res = ca.substitute(model.rhs_expr, ca.vertcat(model.y, model.p), ca.vertcat(y, p))
        cache[key] = CasadiResidual(x, res, pv, sparse=model.n_states > 200)
    return cache[key]


def continue_equilibrium(model: System, param: str, start: Equilibrium | None = None,
                         bounds: tuple[float, float] | None = None, options: ContinuationOptions | None = None,
                         y0: Sequence[float] | None = None) -> EquilibriumBranch:
    """Continue the equilibrium of ``model`` in ``param`` from ``start`` (default: solved from ``y0``).

    Parameters
    ----------
    model : System
    param : str
    start : Equilibrium, optional
        The start (its parameters are the branch's); default ``equilibrium(model, y0)``.
    bounds : (lo, hi), optional
        Range of the parameter; the branch stops on its edges.
    options : ContinuationOptions, optional
        Defaults :data:`~casquealer.continuation.options.EQUILIBRIUM_DEFAULTS`; ``direction``
        +1, -1 or "both".

    Returns
    -------
    EquilibriumBranch
        With folds, branch points and Hopf points located (module docstring).
    """
    if start is None:
        start = equilibrium(model, y0)
    elif not isinstance(start, Equilibrium):
        raise ParameterError(f"start an equilibrium branch from an Equilibrium (cq.equilibrium(model, y0=...)), "
                             f"got {type(start).__name__}")
    base = model.with_params(**start.model.params)
    idx = base.param_index(param)
    if bounds is not None:
        lo, hi = (float(b) for b in bounds)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ParameterError(f"bounds of {param!r} must be finite with lo < hi, got {bounds}")
        bounds = (lo, hi)
    opts = (options or ContinuationOptions()).resolved(EQUILIBRIUM_DEFAULTS)
    opts = dataclasses.replace(opts, bounds=bounds, label=opts.label if opts.label != "continuation"
                               else f"equilibria in {param}")
    if opts.direction not in (+1, -1, "both"):
        raise ParameterError(f"direction must be +1, -1 or 'both', got {opts.direction!r}")
    trivial = at_origin(base, start.state, param)
    problem = equilibrium_problem(base, param, trivial)
    pv = base.param_vector()
    x0 = np.append(start.state, pv[idx])
    w = np.ones(len(x0))
    w[-1] = param_weight(bounds, pv[idx])
    runs = []
    for d in ((+1, -1) if opts.direction == "both" else (opts.direction,)):
        runs.append(continue_curve(problem, x0, len(x0) - 1, direction=d, options=opts, weights=w, data=pv))
        if runs[-1].closed:
            break
    joined = join_runs(runs)
    special = [dataclasses.replace(s, index=remap(s.index, s.kind == "fold")) for run, remap in joined.parts
               for s in run.special]
    tests = EigenvalueTests(base, param, trivial)
    X = np.asarray(joined.x)
    s_pos = np.concatenate([[0.0], np.cumsum(np.sqrt(np.sum(np.diff(X, axis=0) ** 2 * w, axis=1)))])
    points = [ArcPoint(x, float(s), tests.spectrum(x), pv, False, st) for x, s, st in zip(X, s_pos, joined.stats)]
    points, crossings = _detect(points, tests, problem, pv, w, opts, [s.x for s in special if s.kind == "fold"])
    special = _remap_special(special, points)
    for cr in crossings:
        sp = _special_point(cr, base, param, special, trivial)
        if sp is not None:
            special.append(sp)
    special.sort(key=lambda s: (s.index, s.value))
    Xn = np.array([p.x for p in points])
    lam = np.array([p.spectrum.payload[np.lexsort((-p.spectrum.payload.imag, -p.spectrum.payload.real))]
                    for p in points])
    meta = {"model": base.describe(), "model_record": base.record(), "model_class": type(base).__name__,
            "params": base.params, "state_names": list(base.state_names), "stop_reason": joined.stop_reason,
            "closed": joined.closed, "trivial": trivial,
            "options": {"ds_max": opts.ds_max, "max_steps": opts.max_steps, "bounds": bounds}}
    return EquilibriumBranch(param, Xn[:, -1].copy(), Xn[:, :-1].copy(), lam, special,
                             [dict(p.stats) for p in points], meta, model=base)


def _detect(points, tests, problem, pv, w, opts, folds):
    """Crossings of the eigenvalue test functions on every step (arc segments between stored points)."""
    xs = [p.x for p in points]
    return detect_crossings(points, tests, lambda a, b: ArcSegment(problem, pv, xs[a], xs[b], w, opts),
                            turning_points=folds)


def _remap_special(special: list[SpecialPoint], points: list[ArcPoint]) -> list[SpecialPoint]:
    """Special points of the engine re-indexed into the list with the inserted points."""
    original = [k for k, p in enumerate(points) if not p.inserted]
    return [dataclasses.replace(s, index=index_after(points, original, s.index, s.x)) for s in special]


def _special_point(cr, base: System, param: str, special: list[SpecialPoint], trivial: bool) -> SpecialPoint | None:
    """The special point of an eigenvalue crossing: a branch point, or a Hopf point (refined on the
    Hopf system); None for the real crossing at a fold the engine located (the fold is annotated)."""
    lo, hi = cr.between
    x = np.asarray(cr.x, float)
    folds = [f for f in special if f.kind == "fold" and lo <= f.index < hi]
    if cr.kind == "real" and folds and (cr.located or cr.at_fold):
        folds[0].info.update(eigenvalue_crossing="a real eigenvalue through 0",
                             crossing="out" if cr.direction > 0 else "in")
        return None
    if not cr.located:
        kind = "hopf" if cr.kind == "complex" else "branch_point"
        return SpecialPoint(kind, float(x[-1]), lo, x, {"note": cr.message}, located=False, between=(lo, hi),
                            status="bracketed", message=cr.message)
    lam = np.asarray(cr.spectrum.payload, complex)
    info: dict = {"crossing": "out" if cr.direction > 0 else "in"}
    if cr.kind == "real":
        return SpecialPoint("branch_point", float(x[-1]), lo, x, dict(info, eigenvalue=cr.spectrum.tests["real"]),
                            between=(lo, hi), test_values=dict(cr.spectrum.tests), residual=cr.residual)
    m = base.with_params(**{param: float(x[-1])})
    A_lam = lam[lam.imag > 0]
    k = int(np.argmin(np.abs(A_lam.real)))
    pv = m.param_vector()
    A = jacobian_at(m, x[:-1], pv, trivial)
    ev, V = np.linalg.eig(A)
    j = int(np.argmin(np.abs(ev - A_lam[k])))
    hp = hopf_point(base, param, x[:-1], float(x[-1]), ev[j], V[:, j], trivial)
    info.update(omega=hp.omega, eigenvector_re=hp.eigenvector.real.tolist(), eigenvector_im=hp.eigenvector.imag.tolist(),
                direction=hp.direction, crossing_speed=hp.crossing_speed)
    return SpecialPoint("hopf", hp.value, lo, np.append(hp.state, hp.value), info, between=(lo, hi),
                        test_values=dict(cr.spectrum.tests), residual=hp.residual)
