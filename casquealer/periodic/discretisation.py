"""The one interface of periodic-orbit discretisations (harmonic balance, collocation).

A *discretisation* is a descriptor of its settings only (:class:`Discretisation`, e.g.
``Collocation(ntst=80, ncol=4)`` or ``HarmonicBalance(harmonics=[1, 3, 5])``); it binds to a
model and a free parameter into :class:`PeriodicEquations`, which know the unknowns' layout
(pack/unpack), the residual in the engine's form, the measures, the period, the phase reference
and the stability method. The branch runner (:mod:`casquealer.periodic.branches`), the
bifurcation tools and the reports use only this interface, and a saved branch rebuilds its
discretisation from the plain record ``record()`` through
:data:`casquealer.core.registry.DISCRETISATIONS`.

Unknowns of the continuation form: ``x = [orbit unknowns, (closure unknowns), period or omega,
param]``, the free parameter last.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from casquealer.continuation.problem import CasadiResidual
from casquealer.core.errors import CasquealerError
from casquealer.core.system import System
from casquealer.equilibria.equilibrium import equilibrium_inside
from casquealer.periodic.simulate import sample_period

__all__ = ["Discretisation", "PeriodicEquations", "StartPlan", "BranchSwitch", "start_model", "orbit_samples"]


class Discretisation:
    """A discretisation of periodic orbits by its settings (subclasses are frozen dataclasses).

    Subclasses set ``name`` (the registry key) and implement :meth:`record`,
    :meth:`from_record`, :meth:`bind` and :meth:`prepare`.
    """

    name: str = ""

    def record(self) -> dict:
        """Plain-data settings (JSON), from which :meth:`from_record` rebuilds the descriptor."""
        raise NotImplementedError

    @classmethod
    def from_record(cls, record: dict) -> "Discretisation":
        raise NotImplementedError

    def bind(self, model: System, param: str | None = None, point: int | None = None) -> "PeriodicEquations":
        """The equations of this discretisation for ``model`` with free parameter ``param``;
        ``point``: the branch point whose settings apply (a mesh that was re-adapted along a
        branch)."""
        raise NotImplementedError

    def point_floquet(self, equations: "PeriodicEquations", x: np.ndarray, data: Any):
        """The :class:`~casquealer.periodic.floquet.FloquetResult` of one point of a branch (x and the
        data of its residual), or None where it has none."""
        raise NotImplementedError

    def stability_meta(self, equations: "PeriodicEquations", results: list, elapsed: float) -> dict:
        """The stability metadata of a branch whose points have ``results``."""
        return {"floquet_time": elapsed}

    def reference_multipliers(self, equations: "PeriodicEquations", x: np.ndarray, multipliers: np.ndarray) -> dict | None:
        """The multipliers of the point x by an independent reference method, compared with
        ``multipliers`` (those of the branch), as a dict for the special point's ``info``; None
        where the discretisation has no separate reference (the default)."""
        return None

    def prepare(self, model: System, param: str, start: Any, options) -> "StartPlan":
        """Everything the branch runner needs to start a branch from ``start`` (a HopfPoint, a
        PeriodicOrbit, a (t, Y) tuple or a point of another branch)."""
        raise NotImplementedError

    def label(self) -> str:
        """A short description for progress lines and reports."""
        return self.name


class PeriodicEquations:
    """A discretisation bound to a model and a free parameter (see the module docstring)."""

    #: the descriptor this was bound from
    method: Discretisation
    model: System
    param: str | None

    def problem(self) -> CasadiResidual:
        """The residual in the form of the continuation engine (free parameter last in x)."""
        raise NotImplementedError

    def pack(self, orbit) -> np.ndarray:
        """Unknowns x of a :class:`~casquealer.periodic.orbit.PeriodicOrbit` (with the parameter
        of its system)."""
        raise NotImplementedError

    def orbit(self, x: np.ndarray):
        """The :class:`~casquealer.periodic.orbit.PeriodicOrbit` of x (full first-order state)."""
        raise NotImplementedError

    def omega(self, x: np.ndarray) -> float:
        """Angular frequency 2 pi / T of x."""
        raise NotImplementedError

    def measures(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(first-harmonic amplitude per DOF, half peak-to-peak per DOF, u_HB) of x."""
        raise NotImplementedError

    def measures_many(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`measures` of the points X (P, len(x)): arrays (P, n_dof), (P, n_dof), (P,)."""
        out = [self.measures(x) for x in X]
        return (np.array([o[0] for o in out]), np.array([o[1] for o in out]),
                np.array([o[2] for o in out], float))

    def data_value(self, x_ref: np.ndarray) -> np.ndarray:
        """The fixed data of the residual with the phase reference x_ref (the previous point)."""
        raise NotImplementedError

    def update_data(self, x: np.ndarray) -> np.ndarray:
        """New data after an accepted point x (the phase reference becomes x)."""
        return self.data_value(x)

    def weights(self, param_weight: float = 1.0) -> np.ndarray:
        """Arclength weights of x (the parameter's last)."""
        raise NotImplementedError

    def orbit_size(self, x: np.ndarray) -> float:
        """A size of the orbit, to recognise a collapse onto the equilibrium."""
        raise NotImplementedError

    def deviation(self, x: np.ndarray) -> np.ndarray:
        """The orbit's deviation from the equilibrium, as a vector (its sign flips beyond a Hopf
        point, where the branch continues as its half-period-shifted copy)."""
        raise NotImplementedError

    def rediscretise_monitor(self, min_steps: int = 12) -> Callable[[np.ndarray, int], bool] | None:
        """A monitor ``(x, k) -> bool`` that says when this discretisation has become too coarse for
        the orbit x (not within ``min_steps`` of its start); None: never refined along a branch."""
        return None

    def rediscretise(self, x: np.ndarray, tangent: np.ndarray) -> "tuple[PeriodicEquations, np.ndarray, np.ndarray] | None":
        """(new equations, x and the tangent carried onto them) refined for the orbit x, or None when
        the orbit cannot be carried over."""
        return None

    def equilibrium_of(self, x: np.ndarray, value: float | None = None) -> np.ndarray:
        """The equilibrium the orbit x surrounds (or shrinks onto), at the parameter ``value``
        (default x's): from the mean and size of 64 samples of the orbit
        (:func:`~casquealer.equilibria.equilibrium.equilibrium_inside`)."""
        _, Y = self.orbit(x).sample(64)
        system = self.model if self.param is None else self.model.with_params(
            **{self.param: float(x[-1]) if value is None else float(value)})
        return equilibrium_inside(system, self.param, Y.mean(axis=0), float(np.max(np.ptp(Y, axis=0))))

    def deviation_weights(self) -> np.ndarray:
        """Weights of :meth:`deviation` in the scalar product that compares two points."""
        raise NotImplementedError

    def max_abs(self, x: np.ndarray) -> float:
        """The largest orbit unknown in absolute value (the amplitude bound's measure)."""
        raise NotImplementedError

    def defect(self, x: np.ndarray) -> float:
        """An estimate of the discretisation error of x (collocation: the largest interval defect;
        HB: the relative size of the highest harmonic)."""
        return float("nan")

    def shape(self, x: np.ndarray) -> np.ndarray:
        """The orbit's variation about its mean (HB: its coefficients), whose sign flips when a curve
        of solutions passes through zero amplitude onto the half-period-shifted copy."""
        raise NotImplementedError

    #: False where the residual is only piecewise smooth (extended systems are refused)
    smooth_residual: bool = True

    def invariant(self, param_weight: float, x0: np.ndarray) -> Callable[[np.ndarray], np.ndarray] | None:
        """Time-shift-invariant features of x, to recognise a closed branch (orbit starts)."""
        return None

    def at_equilibrium(self, x: np.ndarray, value: float, omega: float) -> np.ndarray:
        """The unknowns of the equilibrium at a Hopf point (an end of a branch)."""
        raise NotImplementedError

    def branch_stability(self, branch, datas: list) -> tuple[list, dict]:
        """Floquet results per point (None where there is no orbit) and the stability metadata."""
        raise NotImplementedError

    def x_layout(self) -> str:
        """What the entries of x are (for the branch's metadata)."""
        raise NotImplementedError

    def describe(self) -> dict:
        """The settings as a plain record (the branch's ``meta["options"]``)."""
        raise NotImplementedError

    def describe_branch(self, point_equations: list | None) -> tuple[dict, dict]:
        """(record, further metadata) of a branch whose points have ``point_equations`` (None:
        all these)."""
        return self.describe(), {}

    def symbolic(self) -> tuple[Any, Any, Any]:
        """Symbols (x, data, residual) of the continuation form, for extended systems (fold curves)."""
        raise NotImplementedError

    def param_slots(self, names) -> list[int]:
        """Positions in the data vector of :meth:`symbolic` that hold the named parameters."""
        raise NotImplementedError

    def fold_measures(self) -> tuple[Callable | None, Callable | None]:
        """(meeting measure, admissibility check) of fold curves (None, None: the defaults)."""
        return None, None


@dataclass
class StartPlan:
    """How a branch starts (returned by :meth:`Discretisation.prepare`).

    Attributes
    ----------
    equations : PeriodicEquations
        Bound to the start's model.
    x0 : ndarray
        Unknowns of the start (corrected by the engine first).
    data0 : ndarray
        Data of the residual at the start.
    base : System
        The model of the branch (the start's parameters).
    from_hopf : bool
        The start is a Hopf point: corrected with ``start_row`` fixed, then growing along it.
    start_row : ndarray or None
        The linear functional held fixed while the start is corrected (a Hopf start's amplitude,
        a switched branch's component across its parent), whose growth orients the run; None:
        the start is corrected with the parameter fixed.
    start_check : callable or None
        ``start_check(x) -> reason or None`` on the corrected start.
    watch_equilibrium : bool
        Stop when the branch returns to the equilibrium, refuse steps onto the mirror copy.
    monitors : list of callables
        Further monitor factories ``() -> monitor(x, k) -> reason or None``.
    accept : callable or None
        ``accept(x_k, x_new) -> bool`` of the discretisation (admissibility of a closure).
    adaptive : bool
        Refine the discretisation along the branch where it asks for it
        (:meth:`PeriodicEquations.rediscretise_monitor`; collocation: the mesh re-adapted).
    meta : dict
        Metadata of the start (smoothing schedule, ...).
    """

    equations: PeriodicEquations
    x0: np.ndarray
    data0: np.ndarray
    base: System
    from_hopf: bool = False
    start_row: np.ndarray | None = None
    start_check: Callable | None = None
    watch_equilibrium: bool = True
    monitors: list = field(default_factory=list)
    accept: Callable | None = None
    adaptive: bool = False
    meta: dict = field(default_factory=dict)


@dataclass
class BranchSwitch:
    """The start of a branch that bifurcates from another (:func:`~casquealer.analysis.bifurcation.switch_branch`):
    an orbit near the bifurcation and the direction in which the new branch leaves it.

    The first point is corrected with the projection of the unknowns on ``direction`` held fixed
    (the hyperplane through the guess, across the new branch), which keeps Newton's method off
    the branch it bifurcates from; the run then grows along ``direction``.

    Attributes
    ----------
    orbit : PeriodicOrbit
        The first guess (the bifurcation orbit plus a step along the new branch's direction).
    direction : PeriodicOrbit
        The direction as an orbit-shaped perturbation delta(tau) (same system and period).
    origin : dict
        What it bifurcates from (kind, parameter value, step), stored in the new branch's meta.
    """

    orbit: Any
    direction: Any
    origin: dict = field(default_factory=dict)

    @property
    def system(self) -> System:
        return self.orbit.system


def start_model(model: System, start: Any) -> System:
    """The model with the start's parameter values: a Hopf point's, a branch point's, an orbit's
    system's (where it has the model's parameters)."""
    if hasattr(start, "param") and hasattr(start, "eigenvector") and hasattr(start, "model"):  # a HopfPoint
        return model.with_params(**start.model.params)
    if hasattr(start, "branch") and hasattr(start, "index"):
        params = start.branch.model_at(start.index).params
        return model.with_params(**{k: v for k, v in params.items() if k in model.param_names})
    system = getattr(start, "system", None)
    if isinstance(system, System) and system.param_names == model.param_names:
        return model.with_params(**system.params)
    return model


def orbit_samples(start: Any, n: int) -> tuple[np.ndarray, float]:
    """(samples (n, n_states or n_dof), omega) from an orbit-like start: a PeriodicOrbit, or (t, Y)
    samples of exactly one period (the samples close, Y[-1] ~ Y[0]: the period is t[-1] - t[0])
    or of a longer record (the period from its Poincare-section crossings,
    :func:`~casquealer.periodic.simulate.sample_period`)."""
    if hasattr(start, "sample") and hasattr(start, "period"):
        _, Y = start.sample(n)
        return Y, 2 * np.pi / start.period
    if isinstance(start, tuple) and len(start) == 2:
        from scipy.interpolate import CubicSpline

        t, Y = (np.asarray(v, float) for v in start)
        if Y.ndim == 1:
            Y = Y[:, None]
        t = t.ravel()
        if len(t) < 4 or len(t) != Y.shape[0] or not np.all(np.diff(t) > 0):
            raise CasquealerError("a (t, Y) start must cover one period with increasing t (one row of Y per time)")
        t_a, t_b, _ = sample_period(t, Y)
        tau = np.linspace(t_a, t_b, n, endpoint=False)
        return CubicSpline(t, Y, axis=0)(tau), 2 * np.pi / (t_b - t_a)
    raise CasquealerError(f"cannot start a branch from {type(start).__name__}: give a HopfPoint, a PeriodicOrbit "
                          f"or a (t, Y) tuple of one period")
