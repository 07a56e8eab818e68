"""Branches of periodic solutions: the front doors over the continuation engine.

:func:`continue_hb` (harmonic balance) and :func:`continue_collocation` (orthogonal
collocation) discretise the periodic orbit, pick the start (a Hopf point, a simulated or
previously computed orbit), hand the residual to :func:`casquealer.continuation.continue_curve`
and return a :class:`~casquealer.branch.Branch` with the same amplitude measures (computed by
:func:`signal_measures` from uniform samples of the orbit), the joint strain u_HB, and
Floquet multipliers at every point.

Starting at a Hopf point: the trivial solution q = 0 solves both discretisations for every
parameter, and near the Hopf point the periodic branch is nearly vertical (p - p_H ~ c eps^2).
The first point is therefore corrected with an *amplitude* fixed (HB: the cosine coefficient
of the phase DOF; collocation: the projection of the orbit on the start orbit) and the
parameter free; pseudo-arclength then moves along the nontrivial branch. A branch that comes
back to the equilibrium is stopped there and the Hopf point it meets is located.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np

from .branch import Branch, BranchPoint
from .continuation import ContinuationOptions, continue_curve, join_runs
from .errors import CasquealerError, ParameterError
from .hb import HarmonicBalance
from .measures import amplitude_info, signal_measures
from .linear import HopfPoint
from .mechanical import MechanicalModel
from .system import System

if TYPE_CHECKING:  # pragma: no cover
    from .collocation import Collocation

__all__ = ["continue_hb", "continue_collocation", "hb_branch_stability", "signal_measures", "branch_orbit",
           "branch_model", "branch_collocation", "hb_orbit_state"]

def _check_bounds(param: str, bounds):
    if bounds is None:
        return None
    lo, hi = (float(b) for b in bounds)
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise ParameterError(f"bounds of {param!r} must be finite with lo < hi, got ({lo}, {hi})")
    return lo, hi


def _param_weight(bounds, base: System, param: str) -> float:
    """Arclength weight of the parameter: its whole range counts as an arclength of 10, so that
    step lengths mean the same for mu and for kx."""
    width = (bounds[1] - bounds[0]) if bounds else max(1.0, abs(base.param(param)))
    return (10.0 / width) ** 2


def _orbit_samples(start: Any, n: int):
    """(samples (n, n_states or n_dof), omega) from an orbit-like start: a PeriodicOrbit or (t, Y)."""
    if hasattr(start, "sample") and hasattr(start, "period"):
        _, Y = start.sample(n)
        return Y, 2 * np.pi / start.period
    if isinstance(start, tuple) and len(start) == 2:
        t, Y = (np.asarray(v, float) for v in start)
        if Y.ndim == 1:
            Y = Y[:, None]
        T = t[-1] - t[0]
        if T <= 0:
            raise CasquealerError("a (t, Y) start must cover one period with increasing t")
        tau = np.linspace(t[0], t[-1], n, endpoint=False)
        Yu = np.column_stack([np.interp(tau, t, Y[:, j]) for j in range(Y.shape[1])])
        return Yu, 2 * np.pi / T
    raise CasquealerError(f"cannot start a branch from {type(start).__name__}: give a HopfPoint, a PeriodicOrbit "
                          f"or a (t, Y) tuple of one period")


def _base_model(model: System, start: Any) -> System:
    if isinstance(start, HopfPoint):
        return model.with_params(**start.model.params)
    system = getattr(start, "system", None)
    if isinstance(system, System) and system.param_names == model.param_names:
        return model.with_params(**system.params)
    return model


def _mirror_guard(base: System, param: str, deviation, weights):
    """Step acceptance: a step whose orbit turns against the previous one (its deviation from the
    equilibrium anti-aligned) went through zero amplitude; that is genuine only across a Hopf
    point of the equilibrium. Without one in the step's bracket it is a jump onto the
    half-period-shifted copy of the branch, and the step is refused."""
    from .linear import hopf_points

    def accept(xk, xn):
        if np.dot(weights * deviation(xn), deviation(xk)) >= 0:
            return True
        lo, hi = sorted((float(xk[-1]), float(xn[-1])))
        pad = 1e-6 * max(1.0, abs(hi)) + (hi - lo)
        return bool(hopf_points(base, param, (lo - pad, hi + pad), n=21))
    return accept


def _weighted_invariant(hb: HarmonicBalance, x: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """HB time-shift invariant with omega and the parameter weighted as in the arclength norm."""
    v = hb.shift_invariant(x)
    v[-2:] *= np.sqrt(weights[-2:])
    return v


def _run(problem, x0, param_index, opt, weights, data, update_data, monitor, start_row, start_check,
         from_hopf, direction, accept=None, invariant=None):
    """One continuation from a Hopf point (amplitude-fixed start, growing), or one/two from an orbit."""
    if direction not in (+1, -1, "both"):
        raise ParameterError(f"direction must be +1, -1 or 'both', got {direction!r}")
    if from_hopf:
        return [continue_curve(problem, x0, param_index, direction=+1, options=opt, weights=weights, data=data,
                               update_data=update_data, monitor=monitor(), start_row=start_row,
                               start_check=start_check, accept=accept)]
    runs = []
    for d in ((+1, -1) if direction == "both" else (direction,)):
        runs.append(continue_curve(problem, x0, param_index, direction=d, options=opt, weights=weights, data=data,
                                   update_data=update_data, monitor=monitor(), start_check=start_check,
                                   accept=accept, invariant=invariant))
        if runs[-1].closed:
            break
    return runs


def _prepare(who: str, cls: type, model, param: str, bounds, start):
    """Checks shared by the branch front doors: the model's type, the parameter's name and the
    bounds. Returns (bounds, build start time, whether the start is a Hopf point)."""
    if not isinstance(model, cls):
        raise CasquealerError(f"{who} needs a {cls.__name__} (model)")
    model.param_index(param)
    return _check_bounds(param, bounds), time.perf_counter(), isinstance(start, HopfPoint)


def _merge(runs):
    """Points, stats, data and special points of one or two runs (the second reversed in front)."""
    j = join_runs(runs)
    special = [BranchPoint(s.kind, s.value, remap(s.index, s.kind == "fold"), s.x, s.info)
               for run, remap in j.parts for s in run.special]
    return j.x, j.stats, j.data, special, j.stop_reason, j.closed


def _returned_ends(runs) -> tuple[bool, bool]:
    """(first point, last point) of the merged branch of :func:`_merge`: whether the run that ends
    there stopped on its way back to the equilibrium."""
    back = "returned to the equilibrium" in runs[0].stop_reason
    front = len(runs) == 2 and "returned to the equilibrium" in runs[1].stop_reason
    return front, back


def _on_equilibrium(branch: Branch, i: int) -> bool:
    """Whether point i of a branch is the Hopf point where it met the equilibrium (no orbit)."""
    ends = branch.meta.get("ends_on_equilibrium", [False, False])
    ends = [False, bool(ends)] if isinstance(ends, bool) else ends  # files written before both ends were kept
    return (i == 0 and ends[0]) or (i == len(branch) - 1 and ends[1])


def _criticality(base: System, param: str, p_h: float, params: np.ndarray) -> str:
    """Super- or subcritical from the side of the Hopf point the branch grows into: a branch on
    the side where the equilibrium is unstable is supercritical (generic Hopf bifurcation)."""
    from .linear import eigenvalues

    off = params - p_h
    # excursions below 1e-6 relative are ignored: a friction joint's branch leaves the Hopf point
    # vertically (linear while stuck) and may turn by round-off-sized amounts where it starts to slip
    moved = np.nonzero(np.abs(off) > 1e-6 * max(1.0, abs(p_h)))[0]
    if len(moved) == 0:
        return "degenerate"
    probe = p_h + np.sign(off[moved[0]]) * 1e-4 * max(1.0, abs(p_h))
    return "supercritical" if eigenvalues(base, **{param: probe}).real.max() > 0 else "subcritical"


def _end_hopf_point(base, param, p_prev, p_end, omega_est):
    """The Hopf point where a branch met the equilibrium, located on the equilibrium by
    :func:`~casquealer.linear.hopf_points` in a small bracket around the branch's last step."""
    from .linear import hopf_points

    half = max(abs(p_end - p_prev), 1e-6 * max(1.0, abs(p_end)))
    mid = 0.5 * (p_prev + p_end)
    hps = hopf_points(base, param, (mid - 2 * half, mid + 2 * half), n=21)
    if hps:
        hp = min(hps, key=lambda h: abs(h.value - mid))
        return hp.value, hp.omega
    return mid, omega_est


def _assemble(method: str, param: str, base: System, X, stats, datas, special, stop, closed, measure,
              omega_of, meta_extra: dict, from_hopf: bool, start, returned: tuple[bool, bool], at_equilibrium) -> Branch:
    """Branch from the merged continuation output; ``measure(x) -> (first, peak, strain)``;
    ``at_equilibrium(x, value, omega)`` writes the unknowns of the equilibrium at a Hopf point."""
    X = np.array(X, float)
    # an end point that is (next to, or just past) the equilibrium becomes the Hopf point it meets;
    # ``returned`` = (first point, last point), see :func:`_returned_ends`
    for end, inner in ((0, 1), (-1, -2)):
        if not returned[end]:
            continue
        value, om = _end_hopf_point(base, param, X[inner, -1], X[end, -1], omega_of(X[end]))
        X[end] = at_equilibrium(X[end], value, om)
        bp = BranchPoint("hopf", float(value), len(X) - 1 if end else 0, X[end],
                         {"omega": float(om), "note": "branch ends on the equilibrium"})
        special.append(bp) if end else special.insert(0, bp)
        stats[end] = dict(stats[end], note="replaced by the Hopf point on the equilibrium")
    params = X[:, -1].copy()
    omega = np.array([omega_of(x) for x in X])
    if from_hopf:
        p_h = float(start.value if start.param == param else base.param(param))
        special.insert(0, BranchPoint("hopf", p_h, 0, X[0], {"omega": float(start.omega),
                                                            "criticality": _criticality(base, param, p_h, params),
                                                            "note": "branch starts at this Hopf point"}))
    dofs = list(getattr(base, "dof_names", base.state_names))
    amps = {"first": {d: np.empty(len(X)) for d in dofs}, "peak": {d: np.empty(len(X)) for d in dofs}}
    strain = np.empty(len(X))
    for i, x in enumerate(X):
        f, pk, strain[i] = measure(x)
        for j, d in enumerate(dofs):
            amps["first"][d][i], amps["peak"][d][i] = f[j], pk[j]
    # a "fold" at zero amplitude next to a Hopf point is the vertex of the branch's parabola
    # p - p_H ~ c eps^2 there, i.e. the Hopf point itself: not a fold of periodic orbits
    hopf_values = [s.value for s in special if s.kind == "hopf"]
    first = np.column_stack([amps["first"][d] for d in dofs])
    amp_max = float(np.max(np.abs(first[:: max(1, len(X) // 20)]))) if len(X) else 1.0
    kept = []
    for s in special:
        f, pk, _ = measure(s.x)
        if s.kind == "fold" and any(abs(s.value - v) < 1e-6 * max(1.0, abs(v)) for v in hopf_values) and \
                float(np.max(np.abs(f))) < 1e-2 * amp_max:
            continue
        s.info["amplitudes"] = amplitude_info(dofs, f, pk)
        if s.kind == "hopf":
            s.info["amplitudes"] = {k: {d: 0.0 for d in dofs} for k in ("first", "peak")}
        kept.append(s)
    special = kept
    meta = {"method": method, "model": base.describe(), "model_class": type(base).__name__,
            "joints": [j.describe() for j in getattr(base, "joints", [])], "params": base.params,
            "stop_reason": stop, "closed": closed, "ends_on_equilibrium": [bool(r) for r in returned]}
    meta.update(meta_extra)
    clean = [{k: v for k, v in s.items() if k != "residual_history"} for s in stats]
    br = Branch(param, params, omega, X, amps, strain, clean, special, meta)
    br._datas = datas  # continuation data per point (phase references), not saved
    return br


def _attach_stability(branch: Branch, results: list, extra: dict) -> Branch:
    """Store per-point :class:`~casquealer.floquet.FloquetResult` s (None where there is no orbit)
    on the branch and classify the changes of stability between neighbours."""
    from .floquet import classify_multiplier_crossing

    n = len(branch)
    ns = max((len(r.multipliers) for r in results if r is not None), default=0)
    mult = np.full((n, ns), np.nan + 0j)
    stable = np.zeros(n, bool)
    triv = np.full(n, np.nan)
    maxabs = np.full(n, np.nan)
    marginal = []
    for i, r in enumerate(results):
        if r is None:
            continue
        mult[i], stable[i], triv[i], maxabs[i] = r.multipliers, r.stable, r.trivial_error, r.max_nontrivial_abs
        if r.marginal:
            marginal.append(i)
    branch.multipliers, branch.stable, branch.trivial_error = mult, stable, triv
    branch.meta.update(extra)
    branch.meta.update({"max_nontrivial_abs": maxabs.tolist(), "marginal_points": marginal})
    changes = []
    valid = [i for i, r in enumerate(results) if r is not None and not r.marginal]
    for i, j in zip(valid[:-1], valid[1:]):
        if stable[i] == stable[j]:
            continue
        c = classify_multiplier_crossing(mult[i], mult[j])
        kind = "unclassified" if c is None else c.kind
        folds_in = [f for f in branch.folds if i - 1 <= f.index <= j]
        name = {"+1": "fold" if folds_in else "branch_point",
                "-1": "period_doubling", "complex": "neimark_sacker"}.get(kind, "unclassified")
        # across a fold the parameter turns: the change sits at the fold, not at the midpoint of the
        # bracket's parameter values (which can lie far inside when points near the fold have no verdict)
        where = folds_in[0].value if (name == "fold" and folds_in) else 0.5 * (branch.param[i] + branch.param[j])
        changes.append({"between": [int(i), int(j)], "param": float(where),
                        "bracket": [float(branch.param[i]), float(branch.param[j])],
                        "crossing": kind, "kind": name, "from": "stable" if stable[i] else "unstable",
                        "at": [float(c.at.real), float(c.at.imag)] if c is not None else None})
    branch.meta["stability_changes"] = changes
    return branch


def _returned_monitor(deviation: Callable[[np.ndarray], np.ndarray], weights: np.ndarray, amplitude_bound,
                      max_coef):
    """Monitor factory for orbits started at a Hopf point: stop when the branch has gone through
    the equilibrium -- the orbit's deviation from the equilibrium turns against the previous
    point's (beyond a Hopf point lies the half-period-shifted copy of the same branch) -- or
    exceeds an amplitude bound."""
    def make():
        state = {"prev": None}

        def monitor(x, k):
            d = deviation(x)
            if state["prev"] is not None and np.dot(weights * d, state["prev"]) < 0:
                return "returned to the equilibrium (Hopf point)"
            state["prev"] = d
            if amplitude_bound is not None and max_coef(x) > amplitude_bound:
                return f"amplitude above {amplitude_bound:g}"
            return None
        return monitor
    return make


def branch_model(branch: Branch, model: System, i: int | None = None) -> System:
    """The model a branch was computed for: ``model`` with the branch's fixed parameters, smoothed
    as the branch was (a collocation branch of a non-smooth model, ``meta["smoothing"]``), and the
    continuation parameter at point ``i`` (None: its value in ``meta["params"]``)."""
    if "smoothing" in branch.meta:
        from .smoothing import smoothed

        model = smoothed(model, branch.meta["smoothing"]["eps"])
    pars = dict(branch.meta["params"])
    if i is not None:
        pars[branch.param_name] = float(branch.param[i])
    return model.with_params(**pars)


def branch_collocation(branch: Branch, model: System, i: int | None = None, ntst: int | None = None) -> "Collocation":
    """The :class:`~casquealer.collocation.Collocation` (free parameter: the branch's) of a collocation
    branch at point ``i``: its model (:func:`branch_model`) and its mesh, which differs from point to
    point where the mesh was re-adapted along the branch (i = None: the first point's). ``ntst``:
    another number of intervals, on a uniform mesh."""
    from .collocation import Collocation

    if branch.meta.get("method") != "collocation":
        raise CasquealerError(f"not a collocation branch ({branch.meta.get('method')!r})")
    opts = branch.meta["options"]
    k = 0 if i is None else i
    mesh = opts["meshes"][opts["mesh_index"][k]] if "mesh_index" in opts else opts.get("mesh")
    if ntst is not None and ntst != opts["ntst"]:
        mesh = None
    return Collocation(branch_model(branch, model, i), int(ntst or opts["ntst"]), int(opts["ncol"]),
                       opts.get("scheme", "gauss"), param=branch.param_name, mesh=mesh)


def branch_orbit(branch: Branch, model: System, i: int):
    """The periodic orbit at point ``i`` of a branch as a :class:`~casquealer.orbit.PeriodicOrbit`
    (full first-order state; an HB orbit is its Fourier series, evaluated exactly), e.g. to start
    collocation from an HB solution or to simulate from it."""
    from .orbit import PeriodicOrbit

    x = branch.x[i]
    if branch.meta["method"] == "collocation":
        return branch_collocation(branch, model, i).orbit(x)
    m = branch_model(branch, model, i)
    opts = branch.meta["options"]
    hb = HarmonicBalance.from_options(m, opts)
    omega = float(x[-2])

    def state(tau):
        tau = np.atleast_1d(np.asarray(tau, float))
        th = 2 * np.pi * tau
        X = hb.coefficients(x)
        q = np.tile(X[0], (len(tau), 1)) if hb.constant else np.zeros((len(tau), m.n_dof))
        qd = np.zeros_like(q)
        j = 1 if hb.constant else 0
        for h in hb.harmonics:
            c, s_ = np.cos(h * th)[:, None], np.sin(h * th)[:, None]
            q = q + c * X[j] + s_ * X[j + 1]
            qd = qd + h * omega * (-s_ * X[j] + c * X[j + 1])
            j += 2
        extra = np.zeros((len(tau), m.n_states - 2 * m.n_dof))
        return np.hstack([q, qd, extra])

    tau = np.linspace(0.0, 1.0, 257)
    return PeriodicOrbit(m, tau, state(tau), 2 * np.pi / omega, "hb", {"harmonics": list(hb.harmonics)},
                         interpolant=lambda t: state(t) if np.ndim(t) else state(t)[0])


# -- harmonic balance -------------------------------------------------------------------------------
def continue_hb(model: MechanicalModel, param: str, start: Any, harmonics: Sequence[int] = (1,),
                bounds: tuple[float, float] | None = None, *, n_time: int | None = None,
                constant: bool | None = None, phase_dof: str | None = None, phase: str = "integral",
                forces: str = "aft", direction: int | str = +1,
                ds: float = 0.02, ds_max: float = 2.0, max_steps: int = 2000, amplitude_bound: float | None = None,
                start_amplitude: float = 1e-3, method: str = "arclength", solver: str = "newton",
                tol: float = 1e-10, progress: bool | None = None, stability: bool = True) -> Branch:
    """Continue a branch of periodic solutions in ``param`` by harmonic balance.

    Parameters
    ----------
    model : MechanicalModel
        The model; its parameters (other than ``param``) are held fixed.
    param : str
        Continuation parameter.
    start : HopfPoint, PeriodicOrbit or (t, Y)
        Where the branch starts. At a Hopf point the first point is the orbit
        ``start_amplitude * Re(phi e^{i omega t})`` (paper eq. C.13) corrected with its amplitude
        fixed and the parameter free; the branch then grows away from the equilibrium. From an
        orbit (simulated steady state, collocation, another branch's point), the Fourier
        coefficients of its samples are the first guess, corrected with the parameter fixed.
    harmonics : sequence of int
        E.g. ``[1]`` (the paper), ``[1, 3, 5]``, ``range(0, 8)``.
    bounds : (lo, hi), optional
        Parameter interval; the branch stops on its edges.
    phase_dof, phase : optional
        Phase condition (see :class:`~casquealer.hb.HarmonicBalance`): ``"integral"`` (default,
        orthogonal to the previous point's time shift) or ``"dof"`` (sine coefficient of the
        lowest harmonic of ``phase_dof`` = 0; default DOF: the largest one in the start).
    forces : {"aft", "describing"}
        Joint forces by AFT on ``n_time`` samples (default) or, for HB {1}, by the joints'
        closed-form describing functions (exact HB {1}, smooth for the elasto-slip joint).
    direction : +1, -1 or "both"
        For starts that are not Hopf points: direction of the parameter; "both" continues each
        way and joins the two halves (a closed branch is recognised either way).
    amplitude_bound : float, optional
        Stop when the largest displacement coefficient exceeds this.
    method : {"arclength", "natural"}
        Pseudo-arclength (default; passes folds) or natural-parameter continuation (paper
        Fig. C.11; stops at the first fold, ``stop_reason == "fold"``).
    solver : {"newton", "ipopt"}
        Corrector, see :class:`~casquealer.continuation.ContinuationOptions`.
    stability : bool
        Compute Floquet multipliers at every point (:func:`hb_branch_stability`): monodromy along
        the HB orbit, with Hill's method alongside; sets ``branch.multipliers``, ``branch.stable``.

    Returns
    -------
    Branch
        With amplitudes, u_HB, folds (``branch.folds``), the stop reason and timings.
    """
    bounds, t_build, from_hopf = _prepare("continue_hb", MechanicalModel, model, param, bounds, start)
    base = _base_model(model, start)
    if from_hopf:
        phi = start.eigenvector[: model.n_dof]
        k = phase_dof if phase_dof is not None else int(np.argmax(np.abs(phi)))
        hb = HarmonicBalance(base, harmonics, constant, n_time, k, phase, forces)
        c0 = hb.from_mode(phi, start.omega, start_amplitude)
        omega0 = start.omega
    else:
        hb0 = HarmonicBalance(base, harmonics, constant, n_time, 0, forces=forces)
        Y, omega0 = _orbit_samples(start, max(256, 4 * hb0.n_time))
        q = Y[:, : model.n_dof]
        k = phase_dof if phase_dof is not None else int(np.argmax(np.abs(np.fft.rfft(q, axis=0)[1])))
        hb = HarmonicBalance(base, harmonics, constant, n_time, k, phase, forces)
        c0 = hb.from_samples(q)
    problem = hb.continuation_problem(param)
    build_time = time.perf_counter() - t_build

    x0 = np.concatenate([c0, [omega0, base.param(param)]])
    if bounds is not None and not bounds[0] <= x0[-1] <= bounds[1]:
        raise ParameterError(f"the start ({param} = {x0[-1]:g}) lies outside the bounds {bounds}")
    n_x = len(x0)
    weights = np.ones(n_x)
    weights[-1] = _param_weight(bounds, base, param)
    i_amp = hb.coef_index("a", hb.harmonics[0], hb.phase_dof)
    start_row = np.zeros(n_x)
    start_row[i_amp] = 1.0
    guess_norm = np.linalg.norm(c0)

    def start_check(x):
        if np.linalg.norm(x[:-2]) < 1e-6 * guess_norm:
            return ("the start point collapsed to the equilibrium (trivial solution q = 0): no periodic "
                    "solution near the guess")
        return None

    # beyond a Hopf point lies the half-period-shifted copy of the branch: the coefficients turn
    # against the previous point's
    monitor_factory = _returned_monitor(lambda x: x[:-2], np.ones(n_x - 2), amplitude_bound,
                                        lambda x: np.max(np.abs(x[:-2])))
    pv = base.param_vector()

    opt = ContinuationOptions(ds=ds, ds_max=ds_max, ds_min=1e-7, max_steps=max_steps, bounds=bounds, newton_tol=tol,
                              method=method, solver=solver, progress=progress, label=f"HB {list(hb.harmonics)} in {param}",
                              close_tol=1e-4)
    t0 = time.perf_counter()
    runs = _run(problem, x0, n_x - 1, opt, weights, hb.data_value(pv, x0), lambda x: hb.data_value(pv, x),
                monitor_factory, start_row, start_check, from_hopf, direction,
                _mirror_guard(base, param, lambda x: x[:-2], np.ones(n_x - 2)),
                lambda x: _weighted_invariant(hb, x, weights))
    elapsed = time.perf_counter() - t0
    X, stats, datas, special, stop, closed = _merge(runs)
    returned = _returned_ends(runs)
    measure = hb.measures

    meta = {"options": hb.describe(), "build_time": build_time, "continuation_time": elapsed,
            "x_layout": f"HB coefficients ({hb.layout.n_coef} x {hb.layout.n_dof}, row-major: c0?, a_h, b_h per "
                        f"harmonic), omega, {param}"}
    def hb_equilibrium(x, value, om):
        x = np.zeros_like(x)
        x[-2:] = om, value
        return x

    br = _assemble("hb", param, base, X, stats, datas, special, stop, closed, measure, lambda x: x[-2], meta,
                   from_hopf, start, returned, hb_equilibrium)
    if stability:
        hb_branch_stability(br, base, hb)
    return br


def hb_branch_stability(branch: Branch, model: MechanicalModel, hb: HarmonicBalance | None = None) -> Branch:
    """Floquet multipliers at every point of an HB branch (in place; returns the branch).

    ``branch.multipliers`` come from the variational equations along the HB orbit: they inherit
    the HB truncation error, measured by ``branch.trivial_error``, and a point whose verdict that
    error could overturn is listed in ``meta["marginal_points"]``. Hill's method is computed
    alongside; ``meta["hill_disagreements"]`` lists the points where the two differ in the
    largest nontrivial modulus (by more than 1e-3) or in the verdict.
    """
    from .hb_floquet import hb_floquet

    t0 = time.perf_counter()
    opts = branch.meta["options"]
    if hb is None:
        hb = HarmonicBalance.from_options(model, opts)
    if model.n_internal:
        return _hb_branch_stability_nonsmooth(branch, model, hb, t0)
    results, hill, disagree = [], [], []
    for i, x in enumerate(branch.x):
        if _on_equilibrium(branch, i):
            results.append(None)  # the Hopf end point: the equilibrium, no orbit
            hill.append(np.full(model.n_states, np.nan + 0j))
            continue
        f = hb_floquet(hb, x[:-2], x[-2], model.with_params(**{branch.param_name: x[-1]}))
        results.append(f.result)
        hill.append(f.hill)
        if not f.agree:
            disagree.append(i)
    hill = np.array(hill)
    return _attach_stability(branch, results, {
        "stability_method": "Floquet multipliers: monodromy along the HB orbit (CVODES); Hill's method alongside",
        "hill_multipliers": {"re": hill.real.tolist(), "im": hill.imag.tolist()},
        "hill_disagreements": disagree, "floquet_time": time.perf_counter() - t0})


def hb_orbit_state(hb: HarmonicBalance, model: MechanicalModel, x: np.ndarray) -> np.ndarray:
    """State [q, q', w] at t = 0 of an HB orbit of a model with hysteretic joints: the slider
    positions from marching the joint over the HB deflection (as the AFT does)."""
    from .jenkins import slider_positions

    _, q = hb.time_samples(x, 2048)
    qd = hb.velocity_samples(x, x[-2], 2048)
    return np.concatenate([q[0], qd[0], slider_positions(model, q)[0]])


def _hb_branch_stability_nonsmooth(branch: Branch, model: MechanicalModel, hb: HarmonicBalance, t0: float) -> Branch:
    """Stability of an HB branch of a model with hysteretic (Jenkins) joints.

    The vector field jumps where a joint starts to slip, so the variational equations along the
    HB orbit are not defined. Each point's HB orbit is the start of an event-driven shooting
    (:func:`casquealer.jenkins.event_driven_orbit`); the verdict is that of the true orbit it
    converges to, from the saltation-matrix monodromy. The x amplitude of that orbit and its
    period are stored beside the HB values (``meta["event_driven"]``) so the HB truncation
    error can be read off; a point whose shooting fails gets no verdict.
    """
    from .jenkins import event_driven_orbit

    results, ed = [], []
    for i, x in enumerate(branch.x):
        if _on_equilibrium(branch, i):
            results.append(None)
            ed.append(None)
            continue
        m = model.with_params(**{branch.param_name: x[-1]})
        try:
            orb = event_driven_orbit(m, hb_orbit_state(hb, m, x), 2 * np.pi / x[-2])
        except Exception as exc:  # noqa: BLE001 - reported per point, the branch keeps its HB data
            results.append(None)
            ed.append({"error": f"{type(exc).__name__}: {exc}"[:200]})
            continue
        results.append(orb.floquet)  # saltation monodromy, neutral slider directions already set apart
        ed.append({"period": float(orb.T), "x_amp_peak": float(orb.amplitude("x")),
                   "n_zero": int(orb.floquet.n_zero), "neutral": len(orb.floquet.neutral)})
    return _attach_stability(branch, results, {
        "stability_method": "Floquet multipliers of the event-driven orbit shot from each HB point (saltation "
                            "matrices at stick/slip switches)",
        "event_driven": ed, "floquet_time": time.perf_counter() - t0})


# -- collocation ------------------------------------------------------------------------------------
def continue_collocation(model: System, param: str, start: Any, ntst: int | None = None, ncol: int = 4,
                         bounds: tuple[float, float] | None = None, *, scheme: str = "gauss",
                         direction: int | str = +1, ds: float = 0.02, ds_max: float = 2.0, max_steps: int = 2000,
                         amplitude_bound: float | None = None, start_amplitude: float = 1e-2,
                         method: str = "arclength", solver: str = "newton", tol: float = 1e-10,
                         progress: bool | None = None, stability: bool = True, smoothing: float | None = None,
                         eps_start: float | None = None, mesh: Sequence[float] | None = None,
                         adapt: int | None = None, remesh: bool | None = None) -> Branch:
    """Continue a branch of periodic orbits in ``param`` by orthogonal collocation.

    The orbit y(tau), tau in [0, 1], of y' = T f(y, p) is a piecewise polynomial of degree
    ``ncol`` on ``ntst`` mesh intervals (Gauss-Legendre points, or ``scheme="radau"``), periodic,
    with AUTO's integral phase condition against the previous point; the period T is unknown.
    The continuation engine, options and the returned :class:`~casquealer.branch.Branch` are
    the same as for :func:`continue_hb`; ``start`` is a HopfPoint (first orbit of amplitude
    ``start_amplitude`` from the eigenvector), a PeriodicOrbit (from HB, simulation, ...) or
    a (t, Y) tuple of one period of the full state. Floquet multipliers come from the
    monodromy matrix of the collocation equations by condensation, at no extra solve.

    Models with non-smooth joints (the hysteretic elasto-slip element) are smoothed
    automatically (:func:`casquealer.smoothing.smoothed`: the Bouc--Wen-type law
    w' = u' H(u' f) |f|^(2 + 1/eps), f = kt (u - w) / FR, whose eps -> 0 limit is the Jenkins
    element). A start orbit of the non-smooth model is carried to the target eps by the eps
    homotopy :func:`casquealer.smoothing.epsilon_homotopy` (corrected collocation solutions at
    eps = eps_start, eps_start/5, ... down to the target, the mesh re-adapted at each), and
    the branch is continued in ``param`` at the target eps on the final adapted mesh. A Hopf
    start needs no homotopy (near the Hopf point the joint sticks and the smoothed model is
    the linear one). ``branch.meta["smoothing"]`` records the eps schedule and the final eps;
    the branch's model is the smoothed one (``branch.meta["params"]["eps"]``).

    Parameters
    ----------
    ntst : int, optional
        Mesh intervals; default 40, or 160 for a model with non-smooth joints (the rounded
        stick-to-slip corners need a fine adapted mesh at small eps).
    smoothing : float, optional
        Target eps of the smoothing (only for models with non-smooth or smoothed joints);
        default :data:`casquealer.joints.DEFAULT_EPS` = 1e-2. The smoothing error is O(eps^2):
        against the event-driven Jenkins orbits at kt = 60 (convergence table of
        :mod:`casquealer.smoothing`), eps = 1e-2 gives folds within 5e-5, periods within 2e-6 and
        amplitudes within 4e-4 relative (the small unstable orbit; 2e-7 for the large stable
        one); eps = 1e-3 gives 3e-6, 2e-8 and 4e-6 but needs ~5 x more continuation steps (the
        sharper corners cost Newton iterations, which keeps the steps short).
    eps_start : float, optional
        First eps of the homotopy (default :data:`casquealer.smoothing.EPS_START` = 0.05).
    mesh : array (ntst + 1,), optional
        Collocation mesh (default uniform; for smoothed models, the mesh adapted by the homotopy).
    adapt : int, optional
        Mesh-adaptation passes on the start orbit (:func:`~casquealer.collocation.adapt_mesh`;
        per eps in the homotopy). Default 0, and 1 for non-smooth models.
    remesh : bool, optional
        Re-adapt the mesh along the branch (orbit starts only; default: True for models with
        non-smooth joints, whose stick-to-slip corners move along the orbit and sharpen with the
        amplitude, False otherwise). The branch is continued in segments; a segment ends when the
        mesh :func:`~casquealer.collocation.adapt_mesh` would make for the current orbit puts 3 or
        more points into one interval of the current one, and the next starts from the last orbit
        on that new mesh. ``meta["options"]["meshes"]`` and ``["mesh_index"]`` give every point's
        mesh (``branch.x`` holds node values on it); ``meta["remeshes"]`` counts the re-meshings.

    Raises
    ------
    ParameterError
        Bad parameter names or bounds, ``smoothing`` for a model without non-smooth joints,
        eps <= 0.
    ConvergenceError
        The start or the eps homotopy does not converge.
    """
    from .collocation import Collocation, adapt_mesh, periodic_orbit
    from .simulate import orbit_from_samples
    from .remeshing import collocation_invariant, leading_state, point_discretisations, run_remeshed
    from .smoothing import DEFAULT_EPS, EPS_START, epsilon_homotopy, is_nonsmooth, is_smoothed, smoothed

    bounds, t_build, from_hopf = _prepare("continue_collocation", System, model, param, bounds, start)
    nonsmooth = is_nonsmooth(model) or is_smoothed(model)
    if not nonsmooth and (smoothing is not None or eps_start is not None):
        raise ParameterError(f"smoothing/eps_start apply to models with non-smooth joints; {model.describe()} has none")
    if nonsmooth and param == "eps":
        raise ParameterError("continuation in the smoothing parameter eps itself: use "
                             "casquealer.smoothing.epsilon_homotopy")
    ntst = int(ntst) if ntst is not None else (160 if nonsmooth else 40)
    adapt = int(adapt) if adapt is not None else (1 if nonsmooth else 0)
    base = _base_model(model, start)
    smoothing_meta = None
    if nonsmooth:
        from .joints import check_eps

        eps_t = check_eps(DEFAULT_EPS if smoothing is None else smoothing)
        if from_hopf:
            base = smoothed(base, eps_t)  # the Hopf mode gets zero slider components (hopf_state_vector)
            smoothing_meta = {"eps": eps_t, "schedule": [], "note": "started at a Hopf point: no homotopy needed"}
    if from_hopf:
        orbit0 = periodic_orbit(base, start, ntst=ntst, ncol=ncol, scheme=scheme, mesh=mesh,
                                amplitude=start_amplitude, tol=tol)
        base = base.with_params(**{param: orbit0.system.param(param)}) if start.param == param else base
    elif isinstance(start, tuple):
        orbit0 = orbit_from_samples(base, start[0], start[1])
    elif hasattr(start, "sample") and hasattr(start, "period"):
        orbit0 = start
    else:
        raise CasquealerError(f"cannot start a branch from {type(start).__name__}: give a HopfPoint, a "
                              f"PeriodicOrbit or a (t, Y) tuple of one period")
    if nonsmooth and not from_hopf:
        hom = epsilon_homotopy(base, orbit0, eps_t, eps_start=EPS_START if eps_start is None else eps_start,
                               ntst=ntst, ncol=ncol, scheme=scheme, mesh=mesh, adapt=adapt)
        orbit0, base, mesh = hom.orbit, hom.model, hom.mesh
        smoothing_meta = hom.meta()
    elif adapt:
        for _ in range(adapt):
            if orbit0.method != "collocation":
                orbit0 = periodic_orbit(base, orbit0, ntst=ntst, ncol=ncol, scheme=scheme, mesh=mesh, tol=tol)
            mesh = adapt_mesh(orbit0)
            orbit0 = periodic_orbit(base, orbit0, ntst=ntst, ncol=ncol, scheme=scheme, mesh=mesh, tol=tol)
    if orbit0.n_states != base.n_states:
        raise ParameterError(f"the start orbit has {orbit0.n_states} states, the model {base.n_states}")
    col = Collocation(base, ntst, ncol, scheme, param=param, mesh=mesh)
    problem = col.problem()
    build_time = time.perf_counter() - t_build
    x0 = col.pack(orbit0)  # with the parameter of the orbit's system
    if bounds is not None and not bounds[0] <= x0[-1] <= bounds[1]:
        raise ParameterError(f"the start ({param} = {x0[-1]:g}) lies outside the bounds {bounds}")
    n_x = len(x0)
    weights = col.weights(_param_weight(bounds, base, param))
    nY = col.n_y
    yeq = base.equilibrium() if from_hopf else None
    # amplitude-like coordinate: projection of the orbit's deviation on the start orbit's deviation
    ref = x0[:nY] - (np.tile(yeq, nY // base.n_states) if yeq is not None else 0.0)
    start_row = np.zeros(n_x)
    start_row[:nY] = weights[:nY] * ref / max(np.sqrt(np.dot(weights[:nY] * ref, ref)), 1e-300)
    nst = base.n_states

    def spread(x):
        Y = x[:nY].reshape(-1, nst)
        return float(np.max(Y.max(axis=0) - Y.min(axis=0)))

    eps = spread(x0)

    def start_check(x):
        if spread(x) < 1e-6 * max(eps, 1e-300):
            return "the start orbit collapsed to the equilibrium (trivial solution rejected)"
        return None

    eq_cache: dict = {}

    def deviation(x):
        pval = float(x[-1])
        yeq_x = eq_cache.get(pval)
        if yeq_x is None:
            if len(eq_cache) > 8:
                eq_cache.clear()
            yeq_x = eq_cache[pval] = base.with_params(**{param: pval}).equilibrium()
        return (x[:nY].reshape(-1, nst) - yeq_x).ravel()

    invariant = None if from_hopf else collocation_invariant(col, weights[-1], leading_state(col, x0))
    remesh = (nonsmooth and not from_hopf) if remesh is None else bool(remesh)
    if remesh and from_hopf:
        raise ParameterError("remesh=True needs an orbit start (a Hopf start keeps its mesh)")
    # a branch from an orbit may run into a Hopf point too (e.g. the kt branch of Fig. 8a continued
    # from a simulated orbit): the return to the equilibrium is watched for every start
    monitor_factory = _returned_monitor(deviation, weights[:nY], amplitude_bound, lambda x: np.max(np.abs(x[:nY])))
    opt = ContinuationOptions(ds=ds, ds_max=ds_max, ds_min=1e-7, max_steps=max_steps, bounds=bounds, newton_tol=tol,
                              method=method, solver=solver, progress=progress,
                              label=f"collocation N={ntst} m={ncol} in {param}", close_tol=1e-4)
    t0 = time.perf_counter()
    if remesh:
        runs = run_remeshed(problem, col, x0, col.data_value(orbit0), opt, weights[-1], direction, start_check,
                             monitor_factory)
    else:
        runs = _run(problem, x0, col.param_index, opt, weights, col.data_value(orbit0), col.update_data,
                    monitor_factory, start_row if from_hopf else None, start_check, from_hopf, direction,
                    _mirror_guard(base, param, deviation, weights[:nY]), invariant)
    elapsed = time.perf_counter() - t0
    X, stats, datas, special, stop, closed = _merge(runs)
    returned = _returned_ends(runs)
    col_of = point_discretisations(runs, X, special, col)

    def measure(x):
        return col_of(x).measures(x)

    meta = {"options": {"ntst": ntst, "ncol": ncol, "scheme": scheme, "mesh": col.mesh.tolist(), "adapt": adapt,
                        "remesh": remesh},
            "build_time": build_time,
            "continuation_time": elapsed,
            "x_layout": f"collocation node values (N={ntst} intervals x {ncol + 1} nodes x {nst} states), T, {param}"}
    if smoothing_meta is not None:
        meta["smoothing"] = smoothing_meta
    if remesh:  # the mesh of every point (x holds node values on that point's mesh)
        meshes, index = [], []
        for xi in X:
            m_i = col_of(xi).mesh
            k = next((j for j, mj in enumerate(meshes) if mj is m_i), None)
            if k is None:
                meshes.append(m_i)
                k = len(meshes) - 1
            index.append(k)
        meta["options"]["meshes"] = [mj.tolist() for mj in meshes]
        meta["options"]["mesh_index"] = index
        meta["remeshes"] = len(meshes) - 1
    def col_equilibrium(x, value, om):
        x = x.copy()
        x[:nY] = np.tile(base.with_params(**{param: value}).equilibrium(), nY // nst)
        x[nY], x[-1] = 2 * np.pi / om, value
        return x

    br = _assemble("collocation", param, base, X, stats, datas, special, stop, closed, measure,
                   lambda x: 2 * np.pi / x[nY], meta, from_hopf, start, returned, col_equilibrium)
    if stability:
        how = "Floquet multipliers: monodromy of the collocation equations by condensation"
        if smoothing_meta is not None:
            how += f" (smoothed joint, eps = {smoothing_meta['eps']:g})"
        collocation_stability(br, problem, datas, how)
    return br


def collocation_stability(branch: Branch, problem, datas, how: str) -> Branch:
    """Floquet multipliers at every point of a collocation branch (in place): the monodromy of
    the collocation equations by condensation, free where the point's tangent solve made it
    (:meth:`~casquealer.collocation.CollocationProblem.monodromy_at`); none at a Hopf end point."""
    from .floquet import FloquetResult

    t1 = time.perf_counter()
    results = [None if _on_equilibrium(branch, i) else
               FloquetResult.from_monodromy(problem.monodromy_at(x, d), "condensation")
               for i, (x, d) in enumerate(zip(branch.x, datas))]
    return _attach_stability(branch, results, {"stability_method": how, "floquet_time": time.perf_counter() - t1})
