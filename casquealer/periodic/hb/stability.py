"""Floquet multipliers of harmonic-balance solutions, two ways, reported side by side: the
monodromy along the HB orbit (:mod:`.monodromy`) and Hill's method (:mod:`.hill`); and the
stability of HB branches of models with hysteretic joints, from event-driven shooting.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from casquealer.continuation.branch import Branch
from casquealer.core import interrupt
from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.core.system import System
from casquealer.models.joints.elasto_slip import slider_positions
from casquealer.models.mechanical import MechanicalModel
from casquealer.periodic.branches import attach_stability, on_equilibrium
from casquealer.periodic.collocation.equations import CollocationEquations
from casquealer.periodic.collocation.mesh import equidistributed_mesh, mesh_too_coarse, orbit_nodes
from casquealer.periodic.floquet import FloquetResult, max_nontrivial_abs
from casquealer.periodic.hb.equations import HBEquations
from casquealer.periodic.hb.hill import hill_exponents_from_samples, hill_order, hill_sample_count, sort_by_modulus
from casquealer.periodic.hb.monodromy import (
    GAUSS_STAGES,
    MONODROMY_METHODS,
    OrbitSampler,
    gauss_floquet,
    monodromy_along_hb_orbit,
    orbit_jacobians,
)
from casquealer.periodic.monodromy import floquet_multipliers
from casquealer.periodic.orbit import PeriodicOrbit
from casquealer.periodic.shooting.event_orbit import event_driven_orbit

#: collocation intervals of the orbit that decides an HB point its own multipliers cannot, tried in
#: turn while the collocation orbit's verdict is marginal (each mesh uniform, or equidistributed
#: where the orbit crowds it)
REFINE_NTST = (20, 40)
#: Newton iterations allowed to a refinement (from a converging HB start about 4; where the HB branch
#: strays from the true one, e.g. past the true fold, there is no orbit to converge to)
REFINE_MAX_ITER = 12
#: rises of the refinement's residual after which no orbit is taken to be near the HB orbit (where the
#: HB branch strays from the true one the iterates wander, 4.8e-3 -> 2.5e-2 -> 1.3e-2 -> 1.6e-1 ...,
#: while from a converging start the residual falls at every iteration)
REFINE_MAX_RISES = 2
#: the refinement's step test: converged when the Newton update is below this (1 + |x|) and the
#: residual within 1e3 of the tolerance (a large orbit's residual floor is near 1e-10)
REFINE_STEP_TOL = 1e-12
#: Gauss monodromy error estimate above which the multipliers are not trusted
GAUSS_TRUST = 1e-6


@dataclass
class HBFloquet:
    """Floquet multipliers of one HB point by both methods.

    Attributes
    ----------
    result : FloquetResult
        The multipliers from the variational equations along the HB orbit, with the stable /
        unstable / marginal verdict (``trivial_error``, ``stable`` and ``monodromy`` -- the
        multipliers, sorted by |.| desc -- read from it).
    hill : complex ndarray
        Multipliers exp(lambda T) from Hill's method (sorted by |.| desc).
    agree : bool
        The largest nontrivial |mu| of both methods agree within ``tol`` and give the same verdict.
    """

    result: FloquetResult = field(repr=False)
    hill: np.ndarray
    agree: bool
    info: dict = field(default_factory=dict)

    @property
    def monodromy(self) -> np.ndarray:
        return self.result.multipliers

    @property
    def trivial_error(self) -> float:
        """|mu_trivial - 1| of the monodromy multipliers (HB truncation indicator)."""
        return self.result.trivial_error

    @property
    def stable(self) -> bool:
        return self.result.stable

    @property
    def max_nontrivial_abs(self) -> float:
        return self.result.max_nontrivial_abs


def hb_orbit_floquet(hb: OrbitSampler, system: System, coeffs: np.ndarray, omega: float, pv: np.ndarray,
                     method: str = "gauss", cvodes: Callable[[], np.ndarray] | None = None, tol: float = 1e-3,
                     n_harmonics: int | None = None) -> HBFloquet:
    """Floquet multipliers of the HB orbit ``coeffs`` (frequency ``omega``) of ``system`` at the
    parameters ``pv``, by the monodromy along the HB orbit and by Hill's method, compared.

    ``method``: ``"gauss"`` (default; :func:`~casquealer.periodic.hb.monodromy.gauss_floquet`, J at
    the Gauss nodes and at Hill's uniform samples in one mapped call) or ``"cvodes"`` (the
    reference: ``cvodes()`` returns the CVODES monodromy matrix). Hill's method
    (:func:`~casquealer.periodic.hb.hill.hill_exponents_from_samples`, complete set 0..H,
    H = ``n_harmonics`` or the highest harmonic + 4) is computed alongside. The verdict is the
    monodromy's (:class:`~casquealer.periodic.floquet.FloquetResult`: every nontrivial |mu| inside
    the unit circle by a margin tied to the trivial multiplier's error, the HB truncation
    indicator; ``info["uncertain"]``: inside that margin). ``agree``: the largest nontrivial |mu|
    of both within ``tol`` relative, and no opposite verdicts outside the margin (one stable, the
    other unstable).
    """
    if method not in MONODROMY_METHODS:
        raise ParameterError(f"unknown HB monodromy method {method!r}; choose one of {', '.join(MONODROMY_METHODS)}")
    T = 2 * np.pi / float(omega)
    H = hill_order(hb.harmonics, n_harmonics)
    n_hill = hill_sample_count(hb.n_time, H)
    tau_hill = np.arange(n_hill) / n_hill
    info: dict = {"method": method}
    if method == "gauss":
        g, J_hill = gauss_floquet(hb, system, coeffs, omega, pv, extra_tau=tau_hill)
        notes = [g.info.message] if g.info.message else []
        if not g.error_estimate <= GAUSS_TRUST:
            notes.append(f"Gauss monodromy error estimate {g.error_estimate:.1e} after {g.steps} steps")
        res = FloquetResult.from_multipliers(
            g.multipliers, f"monodromy along the HB orbit (Gauss-Legendre, {GAUSS_STAGES} stages, {g.steps} steps)",
            log_abs=g.info.log_abs, monodromy=g.info.product, note="; ".join(notes),
            trusted=bool(g.info.safe and g.error_estimate <= GAUSS_TRUST))
        info.update(steps=g.steps, error_estimate=g.error_estimate)
    else:
        if cvodes is None:
            raise ParameterError("method='cvodes' needs the CVODES monodromy of this HB discretisation")
        res = FloquetResult.from_monodromy(cvodes(), "monodromy along the HB orbit (CVODES)")
        J_hill = orbit_jacobians(hb, system, coeffs, omega, pv, tau_hill)
    hill = sort_by_modulus(np.exp(hill_exponents_from_samples(J_hill, omega, H) * T))
    a_m, a_h = res.max_nontrivial_abs, max_nontrivial_abs(hill)
    band = res.tol
    close = abs(a_m - a_h) <= tol * max(1.0, a_m)
    opposite = (a_m < 1.0 - band and a_h > 1.0 + band) or (a_m > 1.0 + band and a_h < 1.0 - band)
    info.update(max_nontrivial_monodromy=a_m, max_nontrivial_hill=a_h, uncertain=res.marginal)
    return HBFloquet(res, hill, bool(close and not opposite), info)


def hb_floquet(hb: HBEquations, coeffs: np.ndarray, omega: float, model: MechanicalModel | None = None,
               tol: float = 1e-3, method: str = "gauss") -> HBFloquet:
    """Floquet multipliers of an HB point by the monodromy along the HB orbit and by Hill's method
    (:func:`hb_orbit_floquet`); ``model`` is the model at the point's parameters (default
    ``hb.model``), ``method`` ``"gauss"`` (default) or ``"cvodes"``."""
    model = model or hb.model
    return hb_orbit_floquet(hb, model, coeffs, omega, model.param_vector(), method,
                            lambda: monodromy_along_hb_orbit(hb, coeffs, omega, model), tol)


def hb_branch_stability(branch: Branch, model: MechanicalModel | None = None, hb: HBEquations | None = None,
                        method: str = "gauss") -> Branch:
    """Floquet multipliers at every point of an HB branch (in place; returns the branch).

    ``branch.multipliers`` come from the variational equations along the HB orbit (``method``:
    ``"gauss"``, the default, or the CVODES reference ``"cvodes"``, see :func:`hb_orbit_floquet`):
    they inherit the HB truncation error, measured by ``branch.trivial_error``, and a point whose
    verdict that error could overturn is listed in ``meta["marginal_points"]``. Hill's method is
    computed alongside: ``meta["hill_agree"]`` says per point whether the two agree (None: no
    orbit), ``meta["hill_disagreements"]`` lists the points where they do not (largest nontrivial
    modulus differing by more than 1e-3, or opposite verdicts). Models with hysteretic joints: the
    multipliers of the event-driven orbit shot from each HB point.
    """
    model = branch.base_model(model).with_params(**branch.meta["params"])
    hb = branch.equations(None, model) if hb is None else hb
    results, meta = hb_stability_results(branch, model, hb, method)
    return attach_stability(branch, results, meta)


def hb_point_floquet(hb: HBEquations, x: np.ndarray, model: MechanicalModel | None = None,
                     param: str | None = None, refine: bool = True, method: str = "gauss") -> FloquetResult:
    """Floquet multipliers of one HB point x of ``model`` (default ``hb.model``) with ``param``
    (default ``hb.param``) at x[-1]: the monodromy along the HB orbit (``method``, see
    :func:`hb_orbit_floquet`) with Hill's method alongside (:func:`point_details`); where they
    cannot decide (marginal) and ``refine``,
    those of the true orbit next to the HB orbit (:func:`_refined_floquet`); for models with
    hysteretic joints those of the event-driven orbit shot from it (:func:`_event_driven_floquet`)."""
    model = hb.model if model is None else model
    param = hb.param if param is None else param
    model = model if param is None else model.with_params(**{param: float(x[-1])})
    if model.n_internal:
        return _event_driven_floquet(hb, model, x)
    f = hb_floquet(hb, x[:hb.layout.n_x], x[-2], model, method=method)
    point_details(f)
    if f.result.marginal and refine:
        refined = _refined_floquet(hb, model, x, f.result)
        if refined is not None:
            f.result.details["decided_by"] = refined
    return f.result


def point_details(f: HBFloquet) -> FloquetResult:
    """The point's result with what HB adds in ``details``: ``hill`` (Hill's multipliers), ``agree``
    (Hill and the monodromy agree), ``monodromy_steps`` and ``monodromy_error`` (Gauss scheme: steps
    per period and the Richardson estimate of the multipliers' error; absent for CVODES)."""
    f.result.details.update(hill=f.hill, agree=f.agree)
    if "steps" in f.info:
        f.result.details.update(monodromy_steps=int(f.info["steps"]), monodromy_error=float(f.info["error_estimate"]))
    return f.result


def _refined_floquet(hb: HBEquations, model: MechanicalModel, x: np.ndarray, own: FloquetResult) -> FloquetResult | None:
    """Where the HB orbit's own multipliers cannot decide (the truncation error, seen in the
    trivial multiplier's |mu - 1|, exceeds a multiplier's distance to the unit circle), the true
    orbit next to it decides: the HB orbit corrected by collocation at the same parameters
    (Newton from the HB orbit on the meshes of :data:`REFINE_NTST` in turn, until the collocation
    orbit's verdict is not marginal; a uniform mesh, re-solved on the equidistributed mesh where
    :func:`~casquealer.periodic.collocation.mesh.mesh_too_coarse` says so; a solve that fails ends
    the refinement: a finer mesh from the same start does not make an orbit exist) and its
    multipliers by condensation. It decides the point's verdict (``details["decided_by"]`` of the HB result, see
    :func:`~casquealer.periodic.branches.attach_stability`); the HB multipliers stay those of the
    branch, whose test functions follow the HB orbits (their folds are the HB folds). None when
    the first collocation solve fails (the HB reading stays undecided)."""
    fl = None
    for ntst in REFINE_NTST:
        try:
            orbit = _refinement_solve(model, hb.orbit(x), ntst, None)
            nodes = orbit_nodes(orbit)
            if mesh_too_coarse(*nodes):
                orbit = _refinement_solve(model, orbit, ntst, equidistributed_mesh(*nodes))
            fl = floquet_multipliers(orbit)
        except CasquealerError:
            break
        fl.method = (f"collocation orbit from the HB point, NTST {ntst} (HB's own multipliers undecided, "
                     f"|mu_1 - 1| = {own.trivial_error:.1e})")
        fl.details.update(period=float(orbit.period), hb_period=float(2 * np.pi / x[-2]), ntst=ntst)
        if not fl.marginal:
            break
    return fl


def _refinement_solve(model: MechanicalModel, guess, ntst: int, mesh) -> PeriodicOrbit:
    """The collocation orbit (NCOL 4) at the model's parameters from ``guess``, Newton with the
    refinement's limits (:data:`REFINE_MAX_ITER`, :data:`REFINE_MAX_RISES`, :data:`REFINE_STEP_TOL`)
    and :func:`~casquealer.periodic.orbit_solver.periodic_orbit`'s tolerance."""
    return CollocationEquations(model, ntst, 4, mesh=mesh).solve(guess, max_iter=REFINE_MAX_ITER,
                                                                 step_tol=REFINE_STEP_TOL, max_rises=REFINE_MAX_RISES)


def hb_stability_meta(results: Sequence, n_states: int, elapsed: float, nonsmooth: bool) -> dict:
    """The stability metadata of an HB branch from its per-point results (:func:`hb_point_floquet`):
    Hill's multipliers and the points where they disagree with the monodromy; for hysteretic
    joints, the event-driven orbits' periods and amplitudes."""
    if nonsmooth:
        return {"stability_method": "Floquet multipliers of the event-driven orbit shot from each HB point (saltation "
                                    "matrices at stick/slip switches)",
                "event_driven": [None if r is None else r.details.get("event_driven") for r in results],
                "floquet_time": elapsed}
    hill = np.array([np.full(n_states, np.nan + 0j) if r is None or "hill" not in r.details else
                     np.asarray(r.details["hill"], complex) for r in results]).reshape(len(results), -1)
    agree = [None if r is None or "agree" not in r.details else bool(r.details["agree"]) for r in results]
    steps = [r.details.get("monodromy_steps") if r is not None else None for r in results]
    gauss = any(s is not None for s in steps)
    how = (f"Gauss-Legendre, {GAUSS_STAGES} stages, order {2 * GAUSS_STAGES}, steps by step doubling" if gauss
           else "CVODES")
    meta = {"stability_method": f"Floquet multipliers: monodromy along the HB orbit ({how}); Hill's method alongside",
            "hill_multipliers": {"re": hill.real.tolist(), "im": hill.imag.tolist()},
            "hill_agree": agree, "hill_disagreements": [i for i, a in enumerate(agree) if a is False],
            "floquet_time": elapsed}
    if gauss:
        meta.update(monodromy_steps=steps, monodromy_error=[r.details.get("monodromy_error") if r is not None else None
                                                            for r in results])
    return meta


def hb_stability_results(branch: Branch, model: MechanicalModel, hb: HBEquations,
                         method: str = "gauss") -> tuple[list, dict]:
    """(FloquetResult or None per point, stability metadata) of an HB branch (:func:`hb_branch_stability`)."""
    t0 = time.perf_counter()
    results = [None if on_equilibrium(branch, i) else hb_point_floquet(hb, x, model, branch.param_name, method=method)
               for i, x in enumerate(branch.x)]
    return results, hb_stability_meta(results, model.n_states, time.perf_counter() - t0, bool(model.n_internal))


def hb_orbit_state(hb: HBEquations, model: MechanicalModel, x: np.ndarray) -> np.ndarray:
    """State [q, q', w] at t = 0 of an HB orbit of a model with hysteretic joints: the slider
    positions from marching the joint over the HB deflection (as the AFT does)."""

    _, q = hb.time_samples(x, 2048)
    qd = hb.velocity_samples(x, x[-2], 2048)
    return np.concatenate([q[0], qd[0], slider_positions(model, q)[0]])


def _event_driven_floquet(hb: HBEquations, model: MechanicalModel, x: np.ndarray) -> FloquetResult:
    """Stability of an HB point of a model with hysteretic (Jenkins) joints.

    The vector field jumps where a joint starts to slip, so the variational equations along the
    HB orbit are not defined. The point's HB orbit is the start of an event-driven shooting
    (:func:`casquealer.periodic.shooting.event_orbit.event_driven_orbit`); the verdict is that of the
    true orbit it converges to, from the saltation-matrix monodromy. The x amplitude of that orbit
    and its period are kept in ``details["event_driven"]`` so the HB truncation error can be read
    off; a point whose shooting fails gets no verdict (nan multipliers, not trusted, the reason in
    ``note`` and ``details``).
    """
    try:
        orb = event_driven_orbit(model, hb_orbit_state(hb, model, x), 2 * np.pi / x[-2])
    except Exception as exc:  # noqa: BLE001 - reported per point, the branch keeps its HB data
        interrupt.check()
        reason = f"{type(exc).__name__}: {exc}"[:200]
        failed = FloquetResult.from_multipliers(np.full(model.n_states, np.nan), "event-driven saltation monodromy",
                                                note=f"event-driven shooting failed: {reason}")
        failed.details["event_driven"] = {"error": reason}
        return failed
    fl = orb.floquet  # saltation monodromy, neutral slider directions already set apart
    fl.details["event_driven"] = {"period": float(orb.T), "x_amp_peak": float(orb.amplitude("x")),
                                  "n_zero": int(fl.n_zero), "neutral": len(fl.neutral)}
    return fl
