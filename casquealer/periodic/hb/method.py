"""The harmonic-balance discretisation as a descriptor: its settings, its record, and how a
branch starts (``cq.continuation(model, "kx", start=hp, method=cq.HarmonicBalance([1, 3, 5]))``).

Starting at a Hopf point, the first orbit is ``start_amplitude * Re(phi e^{i omega t})`` (paper
eq. C.13), corrected with its amplitude (the cosine coefficient of the phase DOF) fixed and the
parameter free; from an orbit (simulated steady state, collocation, another branch's point) the
Fourier coefficients of its samples are the first guess, corrected with the parameter fixed.
The exact Jenkins closure (``forces="exact"``) starts from a point of an HB branch, whose
switching angles it computes, or from an exact-closure vector.

A model that is not a MechanicalModel (a FirstOrderSystem, any System) binds to
:class:`~casquealer.periodic.hb.first_order.FirstOrderHBEquations` (every state's Fourier
coefficients with the constant term, AFT only); its Hopf start is ``y_e + start_amplitude *
Re(v e^{i omega t})`` with v the eigenvector over the full state and y_e the Hopf point's
equilibrium state (``hp.state``; zeros where the Hopf point has none).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from casquealer.continuation.branch import Branch, PointOnBranch
from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.core.registry import DISCRETISATIONS
from casquealer.core.system import System
from casquealer.equilibria.hopf import HopfPoint
from casquealer.models.matrix_model import MatrixModel
from casquealer.models.mechanical import MechanicalModel
from casquealer.periodic.discretisation import Discretisation, StartPlan, orbit_samples, start_model
from casquealer.periodic.floquet import FloquetResult
from casquealer.periodic.hb.condensed import CondensedHBEquations, condense_above
from casquealer.periodic.hb.condensed_hill import condensed_point_floquet, condensed_stability_meta
from casquealer.periodic.hb.equations import HBEquations
from casquealer.periodic.hb.first_order import (
    FirstOrderHBEquations,
    first_order_point_floquet,
    first_order_stability_results,
)
from casquealer.periodic.hb.jenkins_exact import ExactJenkinsHB
from casquealer.periodic.hb.monodromy import multiplier_distance
from casquealer.periodic.hb.stability import hb_point_floquet, hb_stability_meta, hb_stability_results

__all__ = ["HarmonicBalance", "FORCES"]

def checked_harmonics(harmonics) -> tuple[int, ...]:
    """The harmonics as a tuple of integers: whole numbers >= 0, no repeats, 1 among them (the
    fundamental: the orbit's period is 2 pi / omega; without it the same orbits would be
    described at a multiple of their frequency)."""
    try:
        values = list(harmonics)
    except TypeError:
        raise ParameterError(f"harmonics must be a sequence of whole numbers, got {harmonics!r}") from None
    out = []
    for h in values:
        if isinstance(h, bool) or not isinstance(h, (int, np.integer, float, np.floating)) or float(h) != int(h) \
                or int(h) < 0:
            raise ParameterError(f"harmonics must be whole numbers >= 0, got {h!r} in {values!r}")
        out.append(int(h))
    if len(set(out)) != len(out):
        raise ParameterError(f"harmonics must not repeat, got {values!r}")
    if 1 not in out:
        raise ParameterError(f"harmonics must include 1, the fundamental (the orbit's period is 2 pi / omega), got "
                             f"{values!r}")
    return tuple(out)


#: how the joint forces' Fourier coefficients are computed (see :class:`HarmonicBalance`)
FORCES = ("aft", "describing", "exact")


@DISCRETISATIONS.register("hb")
@DISCRETISATIONS.register("hb-jenkins-exact")
@dataclass(frozen=True)
class HarmonicBalance(Discretisation):
    """Harmonic balance (paper eq. 4): Fourier coefficients of every DOF over a set of harmonics,
    unknown frequency, a phase condition; Floquet multipliers from the monodromy along the HB
    orbit with Hill's method alongside.

    Parameters
    ----------
    harmonics : sequence of int
        E.g. ``[1]`` (the paper), ``[1, 3, 5]``, ``range(0, 8)`` (0: the constant term).
    n_time : int, optional
        AFT samples per period (default: :func:`~casquealer.periodic.hb.equations.default_n_time`).
    constant : bool, optional
        Keep the constant term (default: when 0 is among the harmonics, a static load acts, or a
        joint is not odd).
    phase : {"integral", "dof"}
        Integral phase condition against the previous point (default), or the sine coefficient
        of the lowest harmonic of ``phase_dof`` set to zero.
    phase_dof : str or int, optional
        DOF of the phase condition and of the start's amplitude (default: the largest in the
        start).
    forces : {"aft", "describing", "exact"}
        Joint forces by AFT on ``n_time`` samples (default); by the joints' closed-form
        describing functions (the exact HB {1}); or by the exact single-loop closure of a
        Jenkins joint (:class:`~casquealer.periodic.hb.jenkins_exact.ExactJenkinsHB`, any
        harmonics; started from a point of an HB branch).
    condense : bool, optional
        For a :class:`~casquealer.models.matrix_model.MatrixModel`: eliminate the linear DOFs
        harmonic by harmonic and solve for the joints' coefficients only
        (:class:`~casquealer.periodic.hb.condensed.CondensedHBEquations`). Default: above
        :func:`~casquealer.periodic.hb.condensed.condense_above` DOFs.
    """

    harmonics: tuple = (1,)
    n_time: int | None = None
    constant: bool | None = None
    phase: str = "integral"
    phase_dof: Any = None
    forces: str = "aft"
    condense: bool | None = None

    def __post_init__(self):
        if isinstance(self.harmonics, System):
            raise ParameterError("HarmonicBalance(...) describes the discretisation only (harmonics, n_time, ...); "
                                 "pass the model to cq.continuation, or bind it: HarmonicBalance(...).bind(model)")
        object.__setattr__(self, "harmonics", checked_harmonics(self.harmonics))
        if self.forces not in FORCES:
            raise ParameterError(f"forces must be one of {', '.join(FORCES)}, got {self.forces!r}")

    @property
    def name(self) -> str:  # type: ignore[override]
        return "hb-jenkins-exact" if self.forces == "exact" else "hb"

    def label(self) -> str:
        return ("exact HB " if self.forces == "exact" else "HB ") + str(list(h for h in self.harmonics if h > 0))

    # -- record ---------------------------------------------------------------------------------
    def record(self) -> dict:
        return {"harmonics": list(self.harmonics), "constant": self.constant, "n_time": self.n_time,
                "phase_dof": self.phase_dof, "phase": self.phase, "forces": self.forces, "condense": self.condense}

    @classmethod
    def from_record(cls, record: dict) -> "HarmonicBalance":
        """The descriptor of a record (``branch.meta["options"]``); files saved before an option
        existed get its value of then (phase: the DOF condition, forces: AFT)."""
        forces = "exact" if "closure" in record else record.get("forces", "aft")
        return cls(tuple(record["harmonics"]), record.get("n_time"), record.get("constant"),
                   record.get("phase", "dof"), record.get("phase_dof"), forces, record.get("condense"))

    # -- binding ------------------------------------------------------------------------------------
    def bind(self, model: System, param: str | None = None, point: int | None = None,
             phase_dof: str | int | None = None) -> HBEquations | FirstOrderHBEquations:
        """The HB equations of ``model`` (free parameter ``param``): :class:`HBEquations` of a
        MechanicalModel, :class:`FirstOrderHBEquations` of any other System (AFT only)."""
        k = self.phase_dof if phase_dof is None else phase_dof
        if self.condensed(model):
            return CondensedHBEquations(model, self.harmonics, self.constant, self.n_time, 0 if k is None else int(k),
                                        self.phase, param=param, method=self)
        if not isinstance(model, MechanicalModel):
            return self._bind_first_order(model, param, 0 if k is None else k)
        if self.forces == "exact":
            return ExactJenkinsHB(model, self.harmonics, self.constant, phase_dof=0 if k is None else k,
                                  phase=self.phase, param=param, method=self)
        return HBEquations(model, self.harmonics, self.constant, self.n_time, 0 if k is None else k, self.phase,
                           self.forces, param=param, method=self)

    def condensed(self, model: System) -> bool:
        """Whether ``model`` is solved by the condensed HB (a matrix model, ``condense`` or its size)."""
        if not isinstance(model, MatrixModel):
            if self.condense:
                raise ParameterError(f"condense=True needs a matrix model (cq.MatrixModel); {model.describe()} is not one")
            return False
        use = model.n > condense_above(self.harmonics) if self.condense is None else bool(self.condense)
        if use and self.forces != "aft":
            raise ParameterError(f"the condensed HB computes the joint forces by AFT (forces='aft'), got "
                                 f"forces={self.forces!r}; or give condense=False")
        return use

    def branch_stability(self, equations: HBEquations | FirstOrderHBEquations, branch: Branch, datas: list):
        """Floquet multipliers along an HB branch (:func:`~casquealer.periodic.hb.stability.hb_branch_stability`;
        first-order systems: :func:`~casquealer.periodic.hb.first_order.first_order_stability_results`)."""
        if isinstance(equations, FirstOrderHBEquations):
            return first_order_stability_results(branch, equations)
        if isinstance(equations, CondensedHBEquations):
            import time

            t0 = time.perf_counter()
            res = [condensed_point_floquet(equations, x) for x in branch.x]
            return res, condensed_stability_meta(res, time.perf_counter() - t0)
        return hb_stability_results(branch, equations.model, equations)

    def point_floquet(self, equations: HBEquations | FirstOrderHBEquations, x: np.ndarray, data) -> FloquetResult:
        """Floquet multipliers of one HB point (:func:`~casquealer.periodic.hb.stability.hb_point_floquet`,
        :func:`~casquealer.periodic.hb.first_order.first_order_point_floquet`)."""
        if isinstance(equations, FirstOrderHBEquations):
            return first_order_point_floquet(equations, x)
        if isinstance(equations, CondensedHBEquations):
            return condensed_point_floquet(equations, x)
        if self.forces == "exact":
            raise CasquealerError("the exact Jenkins closure has no Floquet multipliers of its own")
        return hb_point_floquet(equations, x)

    def reference_multipliers(self, equations: HBEquations | FirstOrderHBEquations, x: np.ndarray,
                              multipliers: np.ndarray) -> dict | None:
        """At a located crossing: the multipliers of the HB orbit x again by CVODES (the independent
        reference of the Gauss scheme, :mod:`~casquealer.periodic.hb.monodromy`) and their largest
        distance to ``multipliers`` relative to max(1, |mu|); None for the exact closure and for
        models with hysteretic joints (event-driven multipliers, no Gauss scheme)."""
        if isinstance(equations, FirstOrderHBEquations):
            ref = first_order_point_floquet(equations, x, method="cvodes")
        elif self.forces == "exact" or equations.model.n_internal:
            return None
        else:
            ref = hb_point_floquet(equations, x, refine=False, method="cvodes")
        return {"method": "CVODES (rtol 1e-10) along the HB orbit",
                "multipliers_re": ref.multipliers.real.tolist(), "multipliers_im": ref.multipliers.imag.tolist(),
                "max_difference": multiplier_distance(np.asarray(multipliers, complex), ref.multipliers)}

    def stability_meta(self, equations, results: list, elapsed: float) -> dict:
        if isinstance(equations, CondensedHBEquations):
            return condensed_stability_meta(results, elapsed)
        nonsmooth = isinstance(equations.model, MechanicalModel) and bool(equations.model.n_internal)
        return hb_stability_meta(results, equations.model.n_states, elapsed, nonsmooth)

    def _bind_first_order(self, model: System, param: str | None, phase_dof: str | int) -> FirstOrderHBEquations:
        self._check_first_order(model)
        return FirstOrderHBEquations(model, self.harmonics, self.constant, self.n_time, phase_dof, self.phase,
                                     param=param, method=self)

    def _check_first_order(self, model: System) -> None:
        if self.forces != "aft":
            raise ParameterError(f"forces={self.forces!r} needs a MechanicalModel (joints with describing functions "
                                 f"or a Jenkins closure); {model.describe()} is not one: use forces='aft'")

    # -- starts ---------------------------------------------------------------------------------------
    def prepare(self, model: System, param: str, start: Any, options) -> StartPlan:
        model.param_index(param)
        if self.condensed(model):
            return self._prepare_condensed(model, param, start, options)
        if not isinstance(model, MechanicalModel):
            return self._prepare_first_order(model, param, start, options)
        if self.forces == "exact":
            return self._prepare_exact(model, param, start)
        base = start_model(model, start)
        if isinstance(start, HopfPoint):
            phi = start.eigenvector[: model.n_dof]
            k = self.phase_dof if self.phase_dof is not None else int(np.argmax(np.abs(phi)))
            E = self.bind(base, param, phase_dof=k)
            amp = 1e-3 if options.start_amplitude is None else float(options.start_amplitude)
            c0, omega0 = E.from_mode(phi, start.omega, amp), start.omega
        else:
            if hasattr(start, "branch") and hasattr(start, "index"):
                start = start.branch.orbit(start.index)
            E0 = self.bind(base, param, phase_dof=0)
            Y, omega0 = orbit_samples(start, max(256, 4 * E0.n_time))
            q = Y[:, : model.n_dof]
            k = self.phase_dof if self.phase_dof is not None else int(np.argmax(np.abs(np.fft.rfft(q, axis=0)[1])))
            E = self.bind(base, param, phase_dof=k)
            c0 = E.from_samples(q)
        return _coefficient_start(E, c0, omega0, base, param, isinstance(start, HopfPoint))

    def _prepare_condensed(self, model: MatrixModel, param: str, start: Any, options) -> StartPlan:
        """The start of a condensed branch: at a Hopf point, the joints' deflections of the mode
        (amplitude fixed, parameter free); from an orbit, the coefficients of its joint deflections."""
        base = start_model(model, start)
        A = model.connections
        if isinstance(start, HopfPoint):
            phi = np.asarray(start.eigenvector, complex)[: model.n_dof]
            u = np.asarray(A.T @ phi).ravel()
            k = self.phase_dof if isinstance(self.phase_dof, (int, np.integer)) else int(np.argmax(np.abs(u)))
            E = self.bind(base, param, phase_dof=k)
            amp = 1e-3 if options.start_amplitude is None else float(options.start_amplitude)
            c0, omega0 = E.from_mode(phi, amp), start.omega
        else:
            if isinstance(start, PointOnBranch):
                start = start.branch.orbit(start.index)
            E0 = self.bind(base, param, phase_dof=0)
            Y, omega0 = orbit_samples(start, max(256, 4 * E0.n_time))
            u = np.asarray(Y[:, : model.n_dof] @ A)
            k = self.phase_dof if isinstance(self.phase_dof, (int, np.integer)) else \
                int(np.argmax(np.abs(np.fft.rfft(u, axis=0)[1])))
            E = self.bind(base, param, phase_dof=k)
            c0 = E.from_samples(u)
        return _coefficient_start(E, c0, omega0, base, param, isinstance(start, HopfPoint))

    def _prepare_first_order(self, model: System, param: str, start: Any, options) -> StartPlan:
        """The start of a branch of a first-order system: from a Hopf point, the orbit y_e + amp Re(v
        e^{i omega t}) corrected with its amplitude fixed and the parameter free; from an orbit, a
        (t, Y) tuple or a point of another branch, its Fourier coefficients corrected at its
        parameter."""
        self._check_first_order(model)
        if isinstance(start, PointOnBranch):
            # a loaded branch of a model that cannot be rebuilt from its record takes the model given here
            own = None if start.branch.model is not None else model
            params = start.branch.model_at(start.index, own).params
            base = model.with_params(**{k: v for k, v in params.items() if k in model.param_names})
            start = start.branch.orbit(start.index, own)
        else:
            base = start_model(model, start)
        n = base.n_states
        if isinstance(start, HopfPoint):
            v = np.asarray(start.eigenvector, complex)
            if v.shape != (n,):
                raise ParameterError(f"the Hopf eigenvector has {v.size} components, the system {n} states")
            y_eq = getattr(start, "state", None)
            y_eq = np.zeros(n) if y_eq is None else np.asarray(y_eq, float)
            k = self.phase_dof if self.phase_dof is not None else int(np.argmax(np.abs(v)))
            E = self._bind_first_order(base, param, k)
            amp = 1e-3 if options.start_amplitude is None else float(options.start_amplitude)
            c0, omega0 = E.from_mode(v, amp, y_eq), start.omega
        else:
            E0 = self._bind_first_order(base, param, 0)
            Y, omega0 = orbit_samples(start, max(256, 4 * E0.n_time))
            if Y.shape[1] != n:
                raise ParameterError(f"the start orbit has {Y.shape[1]} states, the system {n}")
            k = self.phase_dof if self.phase_dof is not None else int(np.argmax(np.abs(np.fft.rfft(Y, axis=0)[1])))
            E = self._bind_first_order(base, param, k)
            c0 = E.from_samples(Y)
        x0 = np.concatenate([c0, [omega0, base.param(param)]])
        start_row = np.zeros(len(x0))
        start_row[E.coef_index("a", E.harmonics[0], E.phase_dof)] = 1.0
        size0 = E.orbit_size(x0)

        def start_check(x):
            if E.orbit_size(x) < 1e-6 * size0:
                return ("the start point collapsed to the equilibrium (constant solution): no periodic solution "
                        "near the guess")
            return None

        hopf = isinstance(start, HopfPoint)
        return StartPlan(E, x0, E.data_value(x0), base, hopf, start_row if hopf else None, start_check)

    def _prepare_exact(self, model: System, param: str, start: Any) -> StartPlan:
        """The exact Jenkins closure from a point of an HB branch or from an exact-closure vector."""
        if hasattr(start, "branch") and hasattr(start, "index"):
            branch, index = start.branch, start.index
            if not isinstance(branch.discretisation, HarmonicBalance):
                raise CasquealerError("start the exact closure from an HB branch")
            opts = branch.meta["options"]
            harmonics = self.harmonics
            phase_dof = opts["phase_dof"] if self.phase_dof is None else self.phase_dof
            base = model.with_params(**{k: v for k, v in branch.meta["params"].items() if k != param},
                                     **{param: float(branch.param[index])})
            src = ExactJenkinsHB(base, opts["harmonics"], opts["constant"], phase_dof=phase_dof)
            x_src = branch.x[index]
            if branch.discretisation.forces != "exact":  # an AFT or describing-function branch: no angles yet
                x_src = src.with_angles(x_src)
        elif isinstance(start, np.ndarray) or isinstance(start, (list, tuple)):
            harmonics, phase_dof, base, src = self.harmonics, self.phase_dof, model, None
            x_src = np.asarray(start, float)
        else:
            raise CasquealerError("the exact Jenkins closure starts from a point of an HB branch (branch.point(i)) or "
                                  "from an exact-closure vector")
        method = HarmonicBalance(tuple(harmonics), None, None, self.phase, phase_dof, "exact")
        E = method.bind(base, param, phase_dof=0 if phase_dof is None else phase_dof)
        if src is not None and src.basis_terms() != E.basis_terms():
            x_src = E.embed(x_src, src)
        if len(x_src) != E.layout.n_x + E.n_angles + 2:
            raise ParameterError(f"start vector has {len(x_src)} entries, the exact HB {list(E.harmonics)} needs "
                                 f"{E.layout.n_x + E.n_angles + 2}")
        base = base.with_params(**{param: float(x_src[-1])})
        E = method.bind(base, param, phase_dof=E.phase_dof)
        reason = E.admissible(x_src)
        if reason:
            raise CasquealerError(f"the start is outside the exact closure: {reason}")

        def slip_onset():
            def monitor(x, k):
                if E.slip_angle(x) < 1e-3:
                    return "slip onset (the joint sticks beyond: linear segment over the Hopf point)"
                return None
            return monitor

        return StartPlan(E, x_src, E.data_value(x_src), base, watch_equilibrium=False, monitors=[slip_onset],
                         accept=lambda xk, xn: E.admissible(xn) is None)


def _coefficient_start(E, c0: np.ndarray, omega0: float, base: System, param: str, hopf: bool) -> StartPlan:
    """The start plan from coefficients c0 at frequency omega0: x0 = [c0, omega0, parameter]; from a
    Hopf point the first harmonic's cosine at the phase DOF is held (its amplitude fixed, the parameter
    free); a start that collapses onto the equilibrium is refused."""
    x0 = np.concatenate([c0, [omega0, base.param(param)]])
    start_row = np.zeros(len(x0))
    start_row[E.coef_index("a", E.harmonics[0], E.phase_dof)] = 1.0
    size0 = np.linalg.norm(c0)

    def start_check(x):
        if np.linalg.norm(x[:-2]) < 1e-6 * size0:
            return ("the start point collapsed to the equilibrium (trivial solution q = 0): no periodic "
                    "solution near the guess")
        return None

    return StartPlan(E, x0, E.data_value(x0), base, hopf, start_row if hopf else None, start_check)
