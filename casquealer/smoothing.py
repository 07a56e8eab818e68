"""Smoothed versions of models with non-smooth joints, and the epsilon homotopy of an orbit.

Collocation and its condensation monodromy need a right-hand side that is smooth along the
orbit; the hysteretic Jenkins joint has a vector field that jumps at stick-to-slip. Here:

* :func:`smoothed` maps a model to the same model with every non-smooth joint replaced by its
  smoothed law (:meth:`casquealer.joints.Joint.smoothed`; the hysteretic elasto-slip element
  becomes the Bouc--Wen-type law of :class:`~casquealer.joints.ElastoSlipJoint` with
  ``law="smoothed"``), polynomial joints untouched, all parameter values kept and the new
  parameter ``eps`` added;
* :func:`epsilon_homotopy` carries a periodic orbit of the non-smooth model (event-driven,
  simulated or HB) to a collocation orbit of the smoothed model at a small target eps, through
  a sequence of corrected collocation solutions at decreasing eps, re-adapting the mesh to the
  sharpening stick-to-slip corners at each step.

:func:`casquealer.continue_collocation` uses both when it is given a model with non-smooth
joints, and re-adapts the mesh along the branch.

Convergence (``python -m casquealer.smoothing``, :func:`convergence_study`; kt = 60, ntst = 160,
ncol = 4; references: event-driven Jenkins orbits with saltation multipliers). Relative errors
of the period T and the x amplitude (half peak-to-peak) at kx = 11, and the isola's folds in kx:

    =========  =================  ==================  ===================  ===================
    eps        stable orbit       unstable orbit      lower fold           upper fold
               (72.66 mm) T, x    (1.049 mm) T, x     (event-d. 7.182703)  (event-d. 32.802667)
    =========  =================  ==================  ===================  ===================
    0.05       1e-7, 4e-6         3e-5, 8e-3
    0.02       4e-7, 3e-7         7e-6, 1.3e-3
    0.01       5e-9, 2e-7         2e-6, 3.5e-4        7.182695             32.802675
    0.005      1e-9, 5e-8         5e-7, 9e-5          7.182700             32.802668
    0.002      2e-10, 8e-9        1e-7, 1.4e-5        7.182702             32.802663
    0.001      1e-10, 3e-9        2e-8, 3.6e-6        7.182701             32.802666
    0.0005     1e-10, 3e-11       1e-9, 1.2e-6        7.182703             32.802666
    HB {1}     3e-5, 4e-4         4e-4, 9.4e-2        7.150242             32.817346
    HB {1,3,5} 5e-6, 6e-5         6e-6, 4.7e-4        7.183223             32.802320
    =========  =================  ==================  ===================  ===================

The smoothing error falls like eps^2 (the corners of the force-deflection loop are O(eps) wide
and deep, so the loop area -- the dissipation -- is off by O(eps^2)); on the large orbit, which
slips 98 % of the period, it is below the discretisation error from eps = 1e-3 on. The nontrivial
multipliers of the unstable orbit approach the saltation ones (1.462221, -0.5017 +- 0.6622i,
0.2218 +- 0.2365i, 0): largest distance 0.22 at eps = 0.05, 4e-3 at 0.01, ~1e-3 below (mesh
limited: the trivial multiplier's error is 1e-5..6e-5 at ntst = 160). Along the isola the largest
nontrivial |mu| from collocation (eps = 0.01, mesh re-adapted) agrees with the event-driven one to
~1e-4 and every checked verdict agrees (see :func:`convergence_study`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .errors import ConvergenceError, ParameterError
from .joints import DEFAULT_EPS, check_eps
from .orbit import PeriodicOrbit
from .system import System

__all__ = ["smoothed", "is_nonsmooth", "is_smoothed", "epsilon_homotopy", "HomotopyResult", "EPS_START",
           "DEFAULT_EPS", "with_slider_states", "project_sliders", "transfer_to_mesh", "convergence_study",
           "format_study"]

#: eps at which the homotopy starts (the corners are rounded over ~5 % of FR)
EPS_START = 0.05


def is_nonsmooth(model: System) -> bool:
    """True when some joint of the model has a non-smooth force law (needs smoothing for collocation)."""
    return any(not j.smooth for j in getattr(model, "joints", []))


def is_smoothed(model: System) -> bool:
    """True when the model carries the smoothing parameter ``eps`` of a smoothed joint law."""
    return any(getattr(j, "law", None) == "smoothed" for j in getattr(model, "joints", []))


def smoothed(model: System, eps: float = DEFAULT_EPS) -> System:
    """The model with every non-smooth joint replaced by its smoothed law, sharpness ``eps``.

    Parameters
    ----------
    model : System
        Any model; a :class:`~casquealer.mechanical.MechanicalModel` with joints has its
        non-smooth joints smoothed (:meth:`~casquealer.joints.Joint.smoothed`), smooth joints
        (polynomial) are kept as they are. A model without non-smooth joints is returned
        unchanged (an already smoothed one with ``eps`` set to the new value).
    eps : float
        Smoothing parameter (positive), a model parameter named ``eps`` of the result.

    Returns
    -------
    System
        Same class, same parameter values (plus ``eps``), same state vector [q, q', w].

    Raises
    ------
    ParameterError
        eps <= 0 or not finite, or a non-smooth joint without a smoothed form.

    Notes
    -----
    The new model is re-initialised through ``MechanicalModel.__init__`` with the smoothed
    attachments, so parameter defaults, positivity rules and state names are derived exactly as
    for a model built with those joints; it has its own symbolic caches.
    """
    eps = check_eps(eps)
    if is_smoothed(model) and not is_nonsmooth(model):
        return model.with_params(eps=eps)
    if not is_nonsmooth(model):
        return model
    from .mechanical import JointAttachment, MechanicalModel

    if not isinstance(model, MechanicalModel):  # pragma: no cover - only mechanical models have joints
        raise ParameterError(f"cannot smooth {type(model).__name__}: not a MechanicalModel")
    new_atts = [JointAttachment(att.joint.smoothed(eps), att.direction, att.name) if not att.joint.smooth else att
                for att in model.attachments]
    new = object.__new__(type(model))
    new.__dict__.update({k: v for k, v in model.__dict__.items() if not k.startswith("_")})
    if getattr(model, "joint", None) is not None and len(new_atts) == 1:  # BrakeModel keeps its joint as .joint
        new.joint = new_atts[0].joint
    new._attachments = lambda: new_atts
    MechanicalModel.__init__(new, **model.params)
    return new


def unsmoothed_params(model: System) -> dict[str, float]:
    """The parameter values of a (smoothed) model without ``eps``."""
    return {k: v for k, v in model.params.items() if k != "eps"}


def with_slider_states(model: System, orbit: PeriodicOrbit, n: int = 2048) -> PeriodicOrbit:
    """The orbit with the slider positions w of its hysteretic joints filled in, if missing.

    Harmonic-balance orbits carry only [q, q'] (w = 0). The slider of a Jenkins element is a
    function of the deflection history: along u(t) = a . q(t) the element's periodic steady
    state is the exact return mapping marched over two periods
    (:func:`casquealer.jenkins.jenkins_force_samples`), and w = u - F / kt. Orbits whose w
    columns are not identically zero are returned unchanged.
    """
    from .jenkins import jenkins_force_samples

    joints = list(getattr(model, "joints", []))
    n_dof = getattr(model, "n_dof", None)
    if not joints or n_dof is None or model.n_internal == 0 or orbit.n_states != model.n_states:
        return orbit
    _, Y = orbit.sample(n)
    if np.any(Y[:, 2 * n_dof:] != 0.0):
        return orbit
    a = model.numeric_matrices()["a"]
    Y = Y.copy()
    k = 2 * n_dof
    for j, joint in enumerate(joints):
        if joint.n_internal == 0:
            continue
        if getattr(joint, "law", None) not in ("hysteretic", "smoothed"):  # pragma: no cover - no other joints
            raise ParameterError(f"cannot reconstruct the internal state of {joint.describe()}")
        u = Y[:, :n_dof] @ a[:, j]
        kt, FR = model.param("kt"), model.param("FR")
        Y[:, k] = u - jenkins_force_samples(u, kt, FR) / kt
        k += 1
    tau = np.r_[np.arange(n) / n, 1.0]
    info = dict(orbit.info, slider_reconstructed=True)
    return PeriodicOrbit(orbit.system, tau, np.vstack([Y, Y[:1]]), orbit.period, orbit.method, info)


def project_sliders(model: System, Y: np.ndarray) -> np.ndarray:
    """States Y (..., n_states) with the slider of every elasto-slip joint moved so that
    |F| = |kt (u - w)| <= FR (u = a . q), others unchanged.

    The smoothed law keeps |F| <= FR invariant and its creep rate |F/FR|^n explodes beyond it
    (n = 2 + 1/eps); orbits interpolated onto another mesh -- between the collocation points a
    polynomial of the stiff slip phase can overshoot -- are projected back before Newton starts.
    """
    joints = list(getattr(model, "joints", []))
    if not any(getattr(j, "law", None) in ("hysteretic", "smoothed") for j in joints):
        return Y
    Y = np.array(Y, float, copy=True)
    n_dof = model.n_dof
    a = model.numeric_matrices()["a"]
    kt, FR = model.param("kt"), model.param("FR")
    k = 2 * n_dof
    for j, joint in enumerate(joints):
        if getattr(joint, "law", None) in ("hysteretic", "smoothed"):
            u = Y[..., :n_dof] @ a[:, j]
            F = np.clip(kt * (u - Y[..., k]), -FR, FR)
            Y[..., k] = u - F / kt
        k += joint.n_internal
    return Y


def transfer_to_mesh(col, orbit: PeriodicOrbit, tol: float = 1e-9, max_iter: int = 40) -> PeriodicOrbit:
    """The orbit re-solved on the discretisation ``col`` (fixed parameters of ``orbit.system``):
    interpolated at the new nodes, sliders projected (:func:`project_sliders`), Newton.

    Raises ConvergenceError when Newton fails.
    """
    from .collocation import Collocation

    system = orbit.system
    fixed = Collocation(system, col.ntst, col.ncol, col.scheme, mesh=col.mesh)
    Y = project_sliders(system, fixed.nodes_of(orbit))
    guess = fixed.orbit(np.r_[Y.ravel(), orbit.period])
    return fixed.solve(guess, tol=tol * max(1.0, float(np.max(np.abs(orbit.y)))), max_iter=max_iter)


@dataclass
class HomotopyResult:
    """The outcome of :func:`epsilon_homotopy`.

    Attributes
    ----------
    orbit : PeriodicOrbit
        Collocation orbit of the smoothed model at the final eps (its ``system`` has ``eps``).
    model : System
        The smoothed model at the final eps (parameters of the start orbit).
    mesh : ndarray
        The adapted mesh of the final orbit.
    schedule : list of dict
        One entry per accepted eps: ``eps``, ``period``, ``x_amp`` (half peak-to-peak of the
        first DOF), Newton ``iterations`` (summed over the mesh passes), ``trivial_error`` of the
        collocation monodromy, ``time`` [s]; rejected steps are listed in ``rejected``.
    rejected : list of float
        eps values whose solve failed (the step was then shortened).
    time : float
        Wall time [s].
    """

    orbit: PeriodicOrbit
    model: System
    mesh: np.ndarray
    schedule: list = field(default_factory=list)
    rejected: list = field(default_factory=list)
    time: float = 0.0

    @property
    def eps(self) -> float:
        return float(self.schedule[-1]["eps"])

    def meta(self) -> dict:
        """Plain-data record (for ``branch.meta["smoothing"]``)."""
        return {"law": "Bouc-Wen-type smoothed Jenkins element, w' = u' H(u' f) |f|^(2 + 1/eps)",
                "eps": self.eps, "schedule": [dict(s) for s in self.schedule], "rejected": list(self.rejected),
                "time": self.time}


def _round(eps: float) -> float:
    """eps to 10 significant digits (a schedule of 0.05 * 0.2^k reads 0.01, 0.002, ...)."""
    return float(f"{eps:.10g}")


def _solve_adapted(model: System, guess: PeriodicOrbit, ntst: int, ncol: int, scheme: str, mesh, adapt: int,
                   tol: float, max_iter: int) -> tuple[PeriodicOrbit, int]:
    """Collocation solve on ``mesh`` followed by ``adapt`` passes of mesh adaptation (each a new
    solve from the previous orbit); returns the orbit and the summed Newton iterations."""
    from .collocation import Collocation, adapt_mesh

    orbit = Collocation(model, ntst, ncol, scheme, mesh=mesh).solve(guess, tol=tol, max_iter=max_iter)
    its = int(orbit.info.get("iterations", 0))
    for _ in range(int(adapt)):
        orbit = Collocation(model, ntst, ncol, scheme, mesh=adapt_mesh(orbit)).solve(orbit, tol=tol,
                                                                                   max_iter=max_iter)
        its += int(orbit.info.get("iterations", 0))
    return orbit, its


def epsilon_homotopy(model: System, start: PeriodicOrbit, eps_target: float = DEFAULT_EPS, *,
                     eps_start: float = EPS_START, ntst: int = 160, ncol: int = 4, scheme: str = "gauss",
                     mesh: Sequence[float] | None = None, adapt: int = 1, ratio: float = 0.2,
                     tol: float = 1e-9, max_iter: int = 40, max_steps: int = 60) -> HomotopyResult:
    """Carry a periodic orbit of a non-smooth model to a collocation orbit of its smoothed version.

    The eps homotopy is a sequence of corrected collocation solutions of the smoothed model
    (:func:`smoothed`) at

        eps_0 = max(eps_start, eps_target),  eps_{k+1} = max(r_k eps_k, eps_target),

    each started from the previous orbit on the previous (adapted) mesh, then re-solved on the
    mesh :func:`~casquealer.collocation.adapt_mesh` makes from it (``adapt`` passes): the rounded
    stick-to-slip corners sharpen like eps and the mesh has to follow them, which a
    pseudo-arclength continuation in eps on one fixed mesh could not do. A failed solve
    shortens the step in log(eps) (r -> sqrt(r)) and retries from the last accepted orbit; a
    successful one lengthens it again (up to ``ratio``). The first solve starts from ``start``
    itself (event-driven, simulated, HB or collocation orbit of the non-smooth model; missing
    slider states are reconstructed by :func:`with_slider_states`).

    Parameters
    ----------
    model : System
        The model (non-smooth, or already smoothed); parameter values are taken from
        ``start.system`` where it has the same parameters (eps excepted).
    start : PeriodicOrbit
        Full state [q, q', w] (or [q, q'] with w = 0, e.g. from HB).
    eps_target, eps_start : float
        Final and first eps (positive).
    ntst, ncol, scheme, mesh :
        Collocation discretisation (``mesh``: initial mesh, default uniform).
    adapt : int
        Mesh-adaptation passes per eps.
    ratio : float
        Largest eps reduction factor per step, in (0, 1).
    tol, max_iter :
        Newton tolerance on |F|_inf, relative to max(1, max |y|) of the start orbit, and
        iteration limit per solve.
    max_steps : int
        Largest number of solves (accepted + rejected).

    Returns
    -------
    HomotopyResult

    Raises
    ------
    ParameterError
        eps_target or eps_start not positive, ratio outside (0, 1), states do not match.
    ConvergenceError
        The first solve fails, or the step in eps shrinks below a factor 0.98 or the step budget
        is used up before eps_target is reached.
    """
    from .floquet import floquet_multipliers

    t0 = time.perf_counter()
    eps_target, eps_start = check_eps(eps_target), check_eps(eps_start)
    if not 0.0 < float(ratio) < 1.0:
        raise ParameterError(f"ratio must lie in (0, 1), got {ratio!r}")
    system = getattr(start, "system", None)
    base = model
    if isinstance(system, System):
        same = [k for k in unsmoothed_params(system) if k in model.param_names]
        base = model.with_params(**{k: system.param(k) for k in same})
    start = with_slider_states(base, start)
    if start.n_states != base.n_states:
        raise ParameterError(f"the start orbit has {start.n_states} states, the model {base.n_states}")
    tol = float(tol) * max(1.0, float(np.max(np.abs(start.y))))  # |F|_inf scales with the orbit
    eps = max(eps_start, eps_target)
    if isinstance(system, System) and is_smoothed(system) and "eps" in system.param_names:
        eps = max(min(eps, system.param("eps")), eps_target)  # an orbit of the smoothed model: go on from its eps
    ms = smoothed(base, eps)
    r_max = float(ratio)
    r = r_max
    guess, cur_mesh = start, (None if mesh is None else np.asarray(mesh, float))
    schedule: list[dict] = []
    rejected: list[float] = []
    for _ in range(int(max_steps)):
        t1 = time.perf_counter()
        try:
            orbit, its = _solve_adapted(ms.with_params(eps=eps), guess, ntst, ncol, scheme, cur_mesh, adapt, tol,
                                        max_iter)
        except ConvergenceError as exc:
            if not schedule:
                raise ConvergenceError(f"eps homotopy: the first collocation solve of the smoothed model "
                                       f"(eps = {eps:.3g}) from the {start.method} orbit failed: {exc}") from None
            rejected.append(eps)
            r = math.sqrt(r)
            if r > 0.98:
                raise ConvergenceError(f"eps homotopy stalled at eps = {schedule[-1]['eps']:.3g} (target "
                                       f"{eps_target:.3g}): collocation fails for any smaller eps; refine the mesh "
                                       f"(ntst) or stop at a larger eps") from None
            eps = max(_round(schedule[-1]["eps"] * r), eps_target)
            continue
        fl = floquet_multipliers(orbit)
        schedule.append({"eps": eps, "period": orbit.period, "x_amp": orbit.amplitude(0, "peak"),
                         "iterations": its, "trivial_error": fl.trivial_error, "time": time.perf_counter() - t1})
        guess, cur_mesh = orbit, np.asarray(orbit.info["mesh"], float)
        if eps <= eps_target:
            return HomotopyResult(orbit, orbit.system, cur_mesh, schedule, rejected, time.perf_counter() - t0)
        r = max(r * r, r_max)  # lengthen the step again after a success
        eps = max(_round(eps * r), eps_target)
    raise ConvergenceError(f"eps homotopy: step budget ({max_steps} solves) used up at eps = "
                           f"{schedule[-1]['eps'] if schedule else eps:.3g}, target {eps_target:.3g}")


# ------------------------------------------------------------------------------------------
# convergence study (python -m casquealer.smoothing)
# ------------------------------------------------------------------------------------------
#: Newton guesses (y0, T) of the event-driven Jenkins orbits at kt = 60, kx = 11 (Table B.1 otherwise)
KT60_ORBIT_GUESSES = {
    "stable": ([-72.63, 50.27, -0.000702, 9.655, -2.535, 0.1537, -15.77], 1.4051),
    "unstable": ([-0.1433, 0.2039, -0.00948, 4.958, -6.189, 0.2711, 0.00697], 1.3055),
}


def _event_orbit_as_periodic(model: System, ed) -> PeriodicOrbit:
    tr = ed.trajectory
    return PeriodicOrbit(model, (tr.times - tr.times[0]) / ed.T, tr.states, ed.T, "event-driven")


def _matched_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between two multiplier sets matched by minimal total distance."""
    from scipy.optimize import linear_sum_assignment

    a, b = np.asarray(a, complex), np.asarray(b, complex)
    i, j = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    return float(np.max(np.abs(a[i] - b[j])))


def _fold_multiplier(result) -> complex:
    """The nontrivial multiplier closest to 1 (the one that crosses +1 at a fold)."""
    nt = np.asarray(result.nontrivial, complex)
    return complex(nt[int(np.argmin(np.abs(nt - 1.0)))])


def _event_driven_fold(model: System, branch, fold_index: int, n_side: int = 6) -> dict:
    """Event-driven check of a fold of a smoothed collocation branch: Jenkins orbits are shot
    (:func:`casquealer.jenkins.event_driven_orbit`) from the branch's orbits nearest the fold on both
    sides; near the fold kx is a smooth function of the fold multiplier mu, with mu = 1 at the fold,
    so a quadratic fit kx(mu) evaluated at mu = 1 estimates the Jenkins model's fold."""
    from .jenkins import event_driven_orbit
    from .periodic import branch_orbit

    idx = [i for i in range(fold_index - n_side, fold_index + n_side + 2) if 0 <= i < len(branch)]
    pts = []
    for i in idx:
        o = branch_orbit(branch, model, i)
        m_i = model.with_params(**{branch.param_name: float(branch.param[i])})
        try:
            ed = event_driven_orbit(m_i, o(0.0), o.period)
        except ConvergenceError:
            continue
        pts.append((float(branch.param[i]), _fold_multiplier(ed.floquet).real))
    if len(pts) < 3:
        return {"value": float("nan"), "n": len(pts)}
    p, mu = np.array(pts).T
    c = np.polyfit(mu - 1.0, p, 2)
    return {"value": float(c[-1]), "n": len(pts), "extreme_shot": float(p.max() if c[0] < 0 else p.min()),
            "mu_range": [float(mu.min()), float(mu.max())]}


def convergence_study(eps_values: Sequence[float] = (0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 0.0005),
                      fold_eps: Sequence[float] = (0.01, 0.005, 0.002, 0.001, 0.0005), ntst: int = 160,
                      folds: bool = True, n_check: int = 16, progress: bool = True) -> dict:
    """Smoothed collocation against the event-driven Jenkins orbits and HB, as eps -> 0 (kt = 60).

    1. ``orbits``: the stable (x amplitude 72.7 mm) and unstable (1.05 mm) orbits at kx = 11: period,
       x amplitude (half peak-to-peak), largest nontrivial |mu|, the largest distance of the
       collocation multipliers from the saltation multipliers (matched sets), and the trivial
       multiplier error, per eps (chained :func:`epsilon_homotopy`, ``ntst`` intervals, mesh
       adapted at each eps); HB {1} and HB {1,3,5} rows for comparison.
    2. ``folds`` (``folds=True``): the isola in kx is continued at eps = ``fold_eps[0]``
       (:func:`casquealer.continue_collocation`); each of its folds is then re-located at every eps
       of ``fold_eps`` by a short local continuation started near the previous eps's fold (eps
       homotopy, new adapted mesh); the event-driven fold is estimated from Jenkins orbits shot
       from the orbits of the smallest-eps local branch (:func:`_event_driven_fold`); HB {1} and
       HB {1,3,5} isolas give theirs. At ``n_check`` points spread over the isola, the collocation
       multipliers are compared with those of the Jenkins orbit shot from the point's orbit.

    Returns a dict of plain rows (see :func:`format_study`).
    """
    import casquealer as cq

    from .floquet import floquet_multipliers
    from .jenkins import event_driven_orbit
    from .periodic import branch_orbit

    def say(msg):
        if progress:
            print(msg, flush=True)

    t_all = time.perf_counter()
    m = cq.BrakeModel.paper("elasto-slip").with_params(kt=60.0)
    out: dict = {"ntst": ntst, "ncol": 4, "orbits": [], "folds": [], "isola": {}}
    for which, guess in KT60_ORBIT_GUESSES.items():
        ed = event_driven_orbit(m, *guess)
        ref = {"orbit": which, "method": "event-driven", "eps": 0.0, "period": ed.T, "x_amp": ed.amplitude("x"),
               "mu_max": ed.floquet.max_nontrivial_abs, "mu_fold": _fold_multiplier(ed.floquet).real,
               "trivial_error": ed.floquet.trivial_error}
        out["orbits"].append(ref)
        start = _event_orbit_as_periodic(m, ed)
        mesh = None
        for eps in eps_values:
            t0 = time.perf_counter()
            h = epsilon_homotopy(m, start, eps, ntst=ntst, mesh=mesh)
            fl = floquet_multipliers(h.orbit)
            out["orbits"].append({"orbit": which, "method": "collocation", "eps": eps, "period": h.orbit.period,
                                  "x_amp": h.orbit.amplitude("x", "peak"), "mu_max": fl.max_nontrivial_abs,
                                  "mu_dist": _matched_distance(fl.nontrivial, ed.floquet.nontrivial),
                                  "trivial_error": fl.trivial_error, "time": time.perf_counter() - t0})
            start, mesh = h.orbit, h.mesh
        t0 = time.perf_counter()
        halved = np.sort(np.r_[mesh, 0.5 * (mesh[1:] + mesh[:-1])])  # every interval split in two
        h = epsilon_homotopy(m, start, eps_values[-1], ntst=2 * ntst, mesh=halved)
        fl = floquet_multipliers(h.orbit)
        out["orbits"].append({"orbit": which, "method": f"collocation, ntst = {2 * ntst}", "eps": eps_values[-1],
                              "period": h.orbit.period, "x_amp": h.orbit.amplitude("x", "peak"),
                              "mu_max": fl.max_nontrivial_abs,
                              "mu_dist": _matched_distance(fl.nontrivial, ed.floquet.nontrivial),
                              "trivial_error": fl.trivial_error, "time": time.perf_counter() - t0})
        for H in ([1], [1, 3, 5]):
            br = cq.continue_hb(m, "kx", _event_orbit_as_periodic(m, ed), harmonics=H, bounds=(10.0, 12.0),
                                max_steps=1, stability=False)
            out["orbits"].append({"orbit": which, "method": f"HB {H}", "eps": float("nan"),
                                  "period": 2 * np.pi / br.omega[0], "x_amp": br.amplitude("x", "peak")[0]})
        say(f"orbit table ({which}) done")
    if folds:
        ed = event_driven_orbit(m, *KT60_ORBIT_GUESSES["stable"])
        start = _event_orbit_as_periodic(m, ed)
        for H in ([1], [1, 3, 5]):
            t0 = time.perf_counter()
            br = cq.continue_hb(m, "kx", start, harmonics=H, bounds=(3.0, 50.0), ds_max=50.0, max_steps=3000,
                                stability=False)
            for k, f in enumerate(sorted(br.folds, key=lambda f: f.value)):
                out["folds"].append({"fold": ("lower", "upper")[k], "method": f"HB {H}", "eps": float("nan"),
                                     "kx": f.value, "x_amp": f.info["amplitudes"]["peak"]["x"],
                                     "closed": br.closed, "time": time.perf_counter() - t0})
        t0 = time.perf_counter()
        iso = cq.continue_collocation(m, "kx", start, bounds=(3.0, 50.0), smoothing=fold_eps[0], ntst=ntst,
                                      ds_max=50.0, max_steps=3000)
        dt = time.perf_counter() - t0
        out["isola"] = {"eps": fold_eps[0], "points": len(iso), "closed": iso.closed, "time": dt,
                        "time_per_point": dt / len(iso), "folds": sorted(f.value for f in iso.folds),
                        "stability_changes": iso.meta["stability_changes"],
                        "max_trivial_error": float(np.nanmax(iso.trivial_error)),
                        "median_trivial_error": float(np.nanmedian(iso.trivial_error)),
                        "marginal_points": len(iso.meta["marginal_points"]), "remeshes": iso.meta.get("remeshes", 0)}
        say(f"isola at eps = {fold_eps[0]}: {len(iso)} points, {dt:.1f} s, folds {out['isola']['folds']}")
        # multipliers along the isola (one mesh for the whole branch) against event-driven shooting
        checks = []
        for i in np.linspace(0, len(iso) - 1, n_check).astype(int):
            o = branch_orbit(iso, m, int(i))
            try:
                e = event_driven_orbit(m.with_params(kx=float(iso.param[i])), o(0.0), o.period)
            except ConvergenceError:
                continue
            checks.append({"index": int(i), "kx": float(iso.param[i]), "x_amp": float(iso.amplitude("x", "peak")[i]),
                           "col_mu_max": float(iso.meta["max_nontrivial_abs"][i]),
                           "col_trivial_error": float(iso.trivial_error[i]),
                           "col_verdict": ("marginal" if int(i) in iso.meta["marginal_points"] else
                                           ("stable" if iso.stable[i] else "unstable")),
                           "ed_mu_max": e.floquet.max_nontrivial_abs,
                           "ed_verdict": "stable" if e.floquet.stable else "unstable",
                           "ed_x_amp": e.amplitude("x")})
        out["isola"]["checks"] = checks
        for k, f in enumerate(sorted(iso.folds[:2], key=lambda f: f.value)):
            name = ("lower", "upper")[k]
            o = branch_orbit(iso, m, max(f.index - 3, 0))
            kf = f.value
            local = None
            for eps in fold_eps:
                k0 = o.system.param("kx")
                lo, hi = min(k0, kf) - 0.05, max(k0, kf) + 0.05
                t0 = time.perf_counter()
                local = cq.continue_collocation(m, "kx", o, bounds=(lo, hi), smoothing=eps, ntst=ntst,
                                                direction="both", ds_max=0.5, max_steps=80)
                if not local.folds:
                    say(f"  {name} fold at eps = {eps}: not found ({local.meta['stop_reason']})")
                    break
                lf = local.folds[0]
                near = [i for i in (lf.index - 1, lf.index, lf.index + 1) if 0 <= i < len(local)]
                out["folds"].append({"fold": name, "method": "collocation", "eps": eps, "kx": lf.value,
                                     "x_amp": lf.info["amplitudes"]["peak"]["x"],
                                     "trivial_error": float(np.nanmax(local.trivial_error[near])),
                                     "time": time.perf_counter() - t0})
                kf, o = lf.value, branch_orbit(local, m, max(lf.index - 3, 0))
                say(f"  {name} fold at eps = {eps}: kx = {lf.value:.7f}")
            if local is not None and local.folds:
                t0 = time.perf_counter()
                e = _event_driven_fold(m, local, local.folds[0].index)
                out["folds"].append({"fold": name, "method": "event-driven", "eps": 0.0, "kx": e["value"],
                                     "x_amp": float("nan"), "shots": e["n"], "extreme_shot": e.get("extreme_shot"),
                                     "mu_range": e.get("mu_range"), "time": time.perf_counter() - t0})
                say(f"  {name} fold, event-driven estimate: kx = {e['value']:.7f} ({e['n']} shots)")
    out["time"] = time.perf_counter() - t_all
    return out


def _fmt(v, spec: str) -> str:
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def format_study(study: dict) -> str:
    """Markdown tables of :func:`convergence_study`."""
    lines = [f"Smoothed collocation (ntst = {study['ntst']}, ncol = {study['ncol']}, mesh adapted at each eps) vs "
             f"event-driven Jenkins orbits and HB, kt = 60, kx = 11. x_amp: half peak-to-peak [mm]; errors relative "
             f"to the event-driven orbit; |mu - mu_salt|: largest distance between the matched multiplier sets.", ""]
    for which in ("stable", "unstable"):
        rows = [r for r in study["orbits"] if r["orbit"] == which]
        ref = next(r for r in rows if r["method"] == "event-driven")
        lines += [f"**{which} orbit** (event-driven: T = {ref['period']:.9f}, x_amp = {ref['x_amp']:.7f}, "
                  f"max |mu| = {ref['mu_max']:.6f}, trivial error {ref['trivial_error']:.1e})", "",
                  "| method | eps | T | rel. err T | x_amp | rel. err x_amp | max nontrivial abs(mu) | "
                  "abs(mu - mu_salt) | trivial error |", "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["method"] == "event-driven":
                continue
            lines.append(f"| {r['method']} | {_fmt(r['eps'], 'g')} | {r['period']:.9f} | "
                         f"{abs(r['period'] / ref['period'] - 1):.1e} | {r['x_amp']:.7f} | "
                         f"{abs(r['x_amp'] / ref['x_amp'] - 1):.1e} | {_fmt(r.get('mu_max'), '.6f')} | "
                         f"{_fmt(r.get('mu_dist'), '.1e')} | {_fmt(r.get('trivial_error'), '.1e')} |")
        lines.append("")
    if study.get("folds"):
        iso = study["isola"]
        lines += [f"**Isola folds in kx** (kt = 60). Collocation: the whole isola at eps = {iso['eps']:g} "
                  f"({iso['points']} points, closed: {iso['closed']}, {iso['time']:.1f} s = "
                  f"{iso['time_per_point'] * 1e3:.1f} ms per point incl. Floquet; folds "
                  f"{', '.join(f'{v:.6f}' for v in iso['folds'])}), then each fold re-located at every eps by a local "
                  f"continuation on a freshly adapted mesh. Event-driven: Jenkins orbits shot from the smallest-eps "
                  f"local branch, kx(mu) fitted and evaluated at mu = 1.", "",
                  "| method | eps | lower fold kx | x_amp there | upper fold kx | x_amp there |", "|---|---|---|---|---|---|"]
        def key(r):
            return r["method"], _fmt(r["eps"], "g")

        keys = list(dict.fromkeys(key(r) for r in study["folds"]))
        for meth, eps in keys:
            lo = next((r for r in study["folds"] if key(r) == (meth, eps) and r["fold"] == "lower"), {})
            up = next((r for r in study["folds"] if key(r) == (meth, eps) and r["fold"] == "upper"), {})
            e = "0 (exact)" if meth == "event-driven" else eps
            lines.append(f"| {meth} | {e} | {_fmt(lo.get('kx'), '.6f')} | {_fmt(lo.get('x_amp'), '.4f')} | "
                         f"{_fmt(up.get('kx'), '.6f')} | {_fmt(up.get('x_amp'), '.4f')} |")
        lines += ["", f"Collocation isola at eps = {iso['eps']:g}: trivial multiplier error median "
                  f"{iso['median_trivial_error']:.1e}, max {iso['max_trivial_error']:.1e} (mesh re-adapted "
                  f"{iso['remeshes']} times along the branch); {iso['marginal_points']} of {iso['points']} points marginal; stability changes: "
                  + "; ".join(f"{c['kind']} at kx = {c['param']:.6f}" for c in iso["stability_changes"]), ""]
        if iso.get("checks"):
            lines += ["Multipliers along that isola vs the Jenkins orbit shot from each point (event-driven, "
                      "saltation):", "",
                      "| point | kx | x_amp | collocation max abs(mu) | trivial error | verdict | event-driven max "
                      "abs(mu) | verdict |", "|---|---|---|---|---|---|---|---|"]
            for c in iso["checks"]:
                lines.append(f"| {c['index']} | {c['kx']:.4f} | {c['x_amp']:.4g} | {c['col_mu_max']:.6f} | "
                             f"{c['col_trivial_error']:.1e} | {c['col_verdict']} | {c['ed_mu_max']:.6f} | "
                             f"{c['ed_verdict']} |")
            lines.append("")
    lines.append(f"(study wall time {study['time']:.0f} s)")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - the study behind the README table
    import json
    import sys

    res = convergence_study(folds="--no-folds" not in sys.argv)
    print(format_study(res))
    if "--json" in sys.argv:
        print(json.dumps(res, default=float, indent=1))
