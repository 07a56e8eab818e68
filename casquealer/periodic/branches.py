"""Branches of periodic orbits: the one runner over the continuation engine, for every
discretisation.

:func:`continue_periodic` asks the discretisation (:class:`~casquealer.periodic.discretisation.Discretisation`)
for a start (a Hopf point, a simulated or previously computed orbit, a point of another branch),
hands the residual to :func:`casquealer.continuation.engine.continue_curve` and returns a
:class:`~casquealer.continuation.branch.Branch` with the same amplitude measures for every
method (from uniform samples of the orbit), the joint strain u_HB, and Floquet multipliers at
every point.

Starting at a Hopf point: the trivial solution q = 0 solves both discretisations for every
parameter, and near the Hopf point the periodic branch is nearly vertical (p - p_H ~ c eps^2).
The first point is therefore corrected with an *amplitude* fixed (HB: the cosine coefficient
of the phase DOF; collocation: the projection of the orbit on the start orbit) and the
parameter free; pseudo-arclength then moves along the nontrivial branch. A branch that comes
back to the equilibrium is stopped there and the Hopf point it meets is located.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable, Sequence

import numpy as np

from casquealer.continuation.branch import Branch
from casquealer.continuation.engine import continue_curve
from casquealer.continuation.events import returned_to_start
from casquealer.continuation.options import BRANCH_DEFAULTS, ContinuationOptions, param_weight
from casquealer.continuation.results import SpecialPoint, join_runs
from casquealer.continuation.spectral_events import ArcPoint, ArcSegment, Crossing, detect_crossings, index_after
from casquealer.core.errors import CasquealerError, ConvergenceError, ParameterError, warn_user
from casquealer.core.system import System
from casquealer.equilibria.complex_eigenvalues import band_around, cea_hopf_points, complex_eigenvalues, is_large
from casquealer.equilibria.hopf_search import hopf_points
from casquealer.equilibria.linear import eigenvalues
from casquealer.periodic.discretisation import Discretisation, PeriodicEquations, StartPlan
from casquealer.periodic.measures import amplitude_info
from casquealer.periodic.multiplier_events import CROSSING_KINDS, FloquetTests, floquet_spectrum
from casquealer.periodic.point_floquet import BranchFloquet

__all__ = ["continue_periodic", "check_bounds", "arclength_param_weight", "attach_stability", "on_equilibrium",
           "assemble_branch", "merge_runs"]


def check_bounds(param: str, bounds):
    """(lo, hi) as floats, finite and increasing, or None."""
    if bounds is None:
        return None
    lo, hi = (float(b) for b in bounds)
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise ParameterError(f"bounds of {param!r} must be finite with lo < hi, got ({lo}, {hi})")
    return lo, hi


def solution_scaled(weights: np.ndarray, n_orbit: int, size: Callable[[np.ndarray], float], reference: float):
    """``rescale(x)`` for the engine: the arclength weights with the orbit's unknowns (the first
    ``n_orbit``) divided by s(x)^2, s = max(1, size(x) / reference). An orbit larger than
    ``reference`` (ds_max / relative_step, see :class:`~casquealer.continuation.options.ContinuationOptions`)
    is measured relative to its size -- a step of ds_max changes it by about ``relative_step`` --
    so that the defaults follow a branch whose amplitude grows by orders of magnitude; smaller
    orbits keep the absolute norm."""
    base = np.asarray(weights, float)

    def rescale(x):
        w = base.copy()
        w[:n_orbit] /= max(1.0, float(size(x)) / reference) ** 2
        return w
    return rescale


def solution_scaled_invariant(invariant: Callable[[np.ndarray], np.ndarray] | None, reference: float):
    """The closed-curve invariant in the norm of :func:`solution_scaled`: the orbit's features (all
    but the last two entries, the period or frequency and the parameter) divided by
    max(1, their largest magnitude / reference), itself invariant under time shifts."""
    if invariant is None:
        return None

    def scaled(x):
        v = np.array(invariant(x), float)
        if len(v) > 2:
            v[:-2] /= max(1.0, float(np.max(np.abs(v[:-2]))) / reference)
        return v
    return scaled


def arclength_param_weight(bounds, base: System, param: str) -> float:
    """Arclength weight of the parameter (:func:`~casquealer.continuation.options.param_weight`)."""
    return param_weight(bounds, base.param(param))


# -- the run ------------------------------------------------------------------------------------
def continue_periodic(model: System, param: str, start: Any, method: Discretisation,
                      bounds: tuple[float, float] | None = None, options: ContinuationOptions | None = None,
                      monitors: Sequence[Callable] = ()) -> Branch:
    """Continue a branch of periodic orbits of ``model`` in ``param`` from ``start`` with the
    discretisation ``method`` (the engine of :func:`casquealer.continuation`); ``monitors``: further
    monitor factories ``() -> monitor(x, k) -> reason or None``."""
    t_build = time.perf_counter()
    bounds = check_bounds(param, bounds)
    opts = (options or ContinuationOptions()).resolved(BRANCH_DEFAULTS)
    if opts.direction not in (+1, -1, "both"):
        raise ParameterError(f"direction must be +1, -1 or 'both', got {opts.direction!r}")
    plan = method.prepare(model, param, start, opts)
    plan.monitors = list(plan.monitors) + list(monitors)
    E, base = plan.equations, plan.base
    problem = E.problem()
    build_time = time.perf_counter() - t_build
    x0 = plan.x0
    if plan.watch_equilibrium and bounds is not None and not bounds[0] <= x0[-1] <= bounds[1]:
        raise ParameterError(f"the start ({param} = {x0[-1]:g}) lies outside the bounds {bounds}")
    pw = arclength_param_weight(bounds, base, param)
    weights = E.weights(pw)
    label = opts.label if opts.label != "continuation" else f"{E.method.label()} in {param}"
    eng = opts.resolved(bounds=bounds, label=label)
    floquet = BranchFloquet(E, x0, plan.data0, opts.stability_workers) if opts.stability else None
    results, crossings, smeta = None, [], {}
    try:
        t0 = time.perf_counter()
        runs = _runs(plan, problem, eng, weights, pw, param, on_point=floquet.submit if floquet else None)
        elapsed = time.perf_counter() - t0
        X, stats, datas, special, stop, closed = merge_runs(runs)
        eq_list = point_equations(runs, X, E)
        returned = returned_ends(runs)
        if floquet is not None:
            t1 = time.perf_counter()
            results, pool_info = floquet.results(
                X, datas, eq_list, lambda i: (i == 0 and returned[0]) or (i == len(X) - 1 and returned[1]))
    finally:
        if floquet is not None:
            floquet.close()
    if floquet is not None:
        rescale = solution_scaled(weights, problem.orbit_size or len(weights) - 2, E.max_abs,
                                  eng.ds_max / eng.relative_step)
        X, stats, datas, results, eq_list, special, crossings = resolve_crossings(
            E.method, X, stats, datas, results, eq_list, special, rescale, eng)
        smeta = E.method.stability_meta(E, results, time.perf_counter() - t1)
        smeta["stability_workers"] = pool_info["workers"]
        smeta["stability_beside_continuation"] = pool_info.get("beside", False)
        smeta["stability_points_here"] = pool_info["serial"]  # the points evaluated in this process
    lookup = equations_lookup(X, eq_list, runs, E)
    record, extra = E.describe_branch(None if all(e is E for e in eq_list) else eq_list)
    meta = {"options": record, "build_time": build_time, "continuation_time": elapsed, "x_layout": E.x_layout(),
            **extra, **plan.meta}
    for st_, x, e in zip(stats, X, eq_list):
        st_["defect"] = e.defect(x)
    br = assemble_branch(E, param, base, X, stats, special, stop, closed, lookup, meta, plan.from_hopf, start, returned)
    if opts.stability:
        attach_stability(br, results, smeta, crossings)
        describe_crossings(br, lambda sp: eq_list[sp.index])
    if opts.record:
        _record(br, opts.record, lookup)
    br.datas = datas
    return br


def resolve_crossings(method: Discretisation, X, stats, datas, results, eq_list, special, rescale, options):
    """The spectral examination of a periodic branch (:func:`~casquealer.continuation.spectral_events.detect_crossings`
    with the Floquet tests of :mod:`casquealer.periodic.multiplier_events`): every step between two
    points with trusted multipliers is examined, steps with two crossings or a hidden pair are
    split by points corrected on the arc, and every crossing is located. Returns the points with
    the added ones inserted (X, stats, datas, results, equations, special points re-indexed) and
    the crossings."""
    def floquet_of(eqs):
        return lambda x, data: method.point_floquet(eqs, x, data)

    weights_of = [rescale(x) for x in X]
    s_pos = np.concatenate([[0.0], np.cumsum([math.sqrt(float(np.dot((b - a) * w, b - a)))
                                              for a, b, w in zip(X[:-1], X[1:], weights_of[:-1])])])
    points = [ArcPoint(np.asarray(x, float), float(sp), floquet_spectrum(r), d, False, dict(st))
              for x, sp, r, d, st in zip(X, s_pos, results, datas, stats)]

    tests = FloquetTests(floquet_of(eq_list[0]))

    def segment(a, b):
        """The arc from point a to point b, examined with a's equations (None across a change of mesh)."""
        ea, eb = eq_list[a], eq_list[b]
        if ea is not eb and (len(X[a]) != len(X[b]) or ea.describe() != eb.describe()):
            return None
        tests.floquet = floquet_of(ea)
        return ArcSegment(ea.problem(), datas[a], X[a], X[b], weights_of[a], options)

    out, crossings = detect_crossings(points, tests, segment,
                                      turning_points=[sp.x for sp in special if sp.kind == "fold"])
    original = [k for k, p in enumerate(out) if not p.inserted]
    owner, eqs_out, k_orig = [], [], -1
    for p in out:
        if not p.inserted:
            k_orig += 1
        owner.append(k_orig)
        eqs_out.append(eq_list[k_orig])
    special = [dataclasses.replace(sp, index=index_after(out, original, sp.index, sp.x)) for sp in special]
    results_out = [results[owner[k]] if not p.inserted else p.spectrum.payload for k, p in enumerate(out)]
    return ([p.x for p in out], [p.stats for p in out], [p.data for p in out], results_out, eqs_out, special,
            crossings)


def _runs(plan: StartPlan, problem, opt: ContinuationOptions, weights: np.ndarray, param_weight: float, param: str,
          on_point: Callable[[PeriodicEquations, np.ndarray], None] | None = None):
    """The engine runs of a branch: one from a Hopf point (amplitude-fixed start, growing), or one
    or two from an orbit (``opt.direction``). Each run is continued in segments: a segment ends
    where the discretisation asks to be refined for the current orbit
    (:meth:`~casquealer.periodic.discretisation.PeriodicEquations.rediscretise`, collocation: the
    mesh re-adapted by equidistribution); the orbit and the tangent are carried over and the run
    goes on. Returns pseudo-runs for :func:`merge_runs` with the equations of every point."""
    reference = opt.ds_max / opt.relative_step
    directions = (+1,) if plan.from_hopf else ((+1, -1) if opt.direction == "both" else (opt.direction,))
    runs = []
    for d in directions:
        run = _SegmentedRun(plan, opt, param_weight, param, reference, on_point)
        runs.append(run.go(d))
        if runs[-1].closed:
            break
    return runs


class _SegmentedRun:
    """One direction of a periodic branch, in segments of one discretisation each (:func:`_runs`)."""

    def __init__(self, plan: StartPlan, opt: ContinuationOptions, param_weight: float, param: str, reference: float,
                 on_point: Callable[[PeriodicEquations, np.ndarray], None] | None = None):
        self.plan, self.opt, self.pw, self.param, self.reference = plan, opt, param_weight, param, reference
        self.on_point = on_point  # told of every point the engine goes on from (the stability beside the run)
        self.E0 = plan.equations
        self.monitors = []
        if plan.watch_equilibrium:
            self.monitors.append(returned_monitor(self.E0.deviation, self.E0.deviation_weights(), opt.amplitude_bound,
                                                  self.E0.max_abs, self.E0.orbit_size))
        self.monitors += list(plan.monitors)
        self.monitors.append(lambda: homoclinic_monitor(self.E0.omega, len(plan.x0) - 1))
        if plan.from_hopf:
            self.monitors.append(vertical_monitor(self.E0.orbit_size, len(plan.x0) - 1, opt.amplitude_bound))
        # closure of an orbit start, compared by time-shift-invariant features across segments
        self.inv0 = None if plan.from_hopf else self.E0.invariant(param_weight, plan.x0)

    def go(self, direction):
        import types

        opt, plan = self.opt, self.plan
        E, x_start, data, tangent, ds, left = self.E0, plan.x0, plan.data0, None, opt.ds, opt.max_steps
        made = [m() for m in self.monitors]
        closure = self._closure() if self.inv0 is not None else None
        X, stats, datas, eqs, special, spcols = [], [], [], [], [], {}
        stop, closed, first_segment, failed, previous = "max_steps", False, True, 0, None
        while True:
            if not first_segment:  # the monitors that compare points restart on the new equations
                for m in made:
                    getattr(m, "new_segment", lambda *_: None)(E, x_start)
            problem = E.problem()
            w = E.weights(self.pw)
            rescale = solution_scaled(w, problem.orbit_size or len(w) - 2, E.max_abs, self.reference)
            adapt = E.rediscretise_monitor(6 * 2 ** failed) if self._adaptive() else None
            monitor = self._monitor(made, closure, E, adapt)
            kw = dict(options=dataclasses.replace(opt, ds=ds, max_steps=left), weights=w, data=data,
                      update_data=E.update_data, monitor=monitor, accept=self._accept(E), rescale=rescale)
            if first_segment:
                r = continue_curve(problem, x_start, len(x_start) - 1, direction=direction, start_row=plan.start_row,
                                   start_check=plan.start_check, **kw)
            else:
                try:
                    r = continue_curve(problem, x_start, len(x_start) - 1, tangent=tangent, **kw)
                except ConvergenceError:
                    if previous is None:
                        raise
                    # the orbit carried onto the new discretisation does not converge there: go on with
                    # the previous one from where it stopped, and ask again later
                    E, x_start, tangent = previous
                    data, failed, previous = E.update_data(x_start), failed + 1, None
                    continue
            off, skip = (len(X) - 1, 1) if X else (0, 0)
            X.extend(r.x[skip:])
            stats.extend(r.stats[skip:])
            datas.extend(r.data[skip:])
            eqs.extend([E] * (len(r.x) - skip))
            special += [dataclasses.replace(sp, index=sp.index + off) for sp in r.special]
            spcols.update({id(sp.x): E for sp in r.special})
            left -= len(r.x) - 1
            stop = r.stop_reason
            if stop == "monitor: closed" or r.closed:
                closed, stop = True, "closed"
                break
            if stop != "monitor: rediscretise" or left <= 1:
                break
            x_end, t_end = r.x[-1], r.tangents[-1]
            ds = float(r.stats[-1].get("ds", opt.ds)) or opt.ds
            moved = E.rediscretise(x_end, t_end)
            previous = (E, x_end, t_end)
            if moved is None:  # could not be carried over: unless the orbit is not resolved any more (the
                # branch would go on with artefacts of the mesh), go on with this discretisation and try later
                reason = E.unresolved(x_end)
                if reason:
                    stop = reason
                    break
                x_start, data, tangent = x_end, E.update_data(x_end), t_end
                failed, previous = failed + 1, None
            else:
                E, x_start, tangent = moved
                data = E.data_value(x_start)
            first_segment = False
        return types.SimpleNamespace(x=np.array(X), stats=stats, data=datas, special=special, equations=eqs,
                                     special_equations=spcols, stop_reason=stop, closed=closed,
                                     remeshes=len({id(e) for e in eqs}) - 1, failed_remeshes=failed)

    def _adaptive(self) -> bool:
        return bool(getattr(self.plan, "adaptive", False))

    def _accept(self, E):
        base, param = self.plan.base, self.param

        def admissible(xk, xn):  # a parameter value the model accepts (a stiffness stays positive, ...)
            try:
                base.with_params(**{param: float(xn[-1])})
            except ParameterError:
                return False
            return True

        accepts = [a for a in (admissible, (mirror_guard(base, param, E.deviation, E.deviation_weights(), E.equilibrium_of,
                                                         E.omega) if self.plan.watch_equilibrium else None),
                               self.plan.accept) if a is not None]
        return lambda xk, xn: all(a(xk, xn) for a in accepts)

    def _monitor(self, made, closure, E, adapt):
        def monitor(x, k):
            for m in made:
                reason = m(x, k)
                if reason:
                    return reason
            if closure is not None and closure(E, x):
                return "closed"
            if adapt is not None and adapt(x, k):
                return "rediscretise"
            if self.on_point is not None:
                self.on_point(E, x)
            return None
        return monitor

    def _closure(self):
        """closure(E, x): back at the branch's start, by the scaled invariant features (the start
        re-expressed in E's discretisation, so that orbits on other meshes compare)."""
        orbit0 = self.E0.orbit(self.plan.x0)
        state = {"count": 0, "max": 0.0, "prev": None, "d_prev": None, "E": None, "inv": None, "f0": None}

        def closure(E, x):
            if state["E"] is not E:  # a new segment: the start re-expressed in its discretisation
                x0_here = E.pack(orbit0) if E is not self.E0 else self.plan.x0
                state["E"], state["inv"] = E, solution_scaled_invariant(E.invariant(self.pw, x0_here), self.reference)
                state["f0"], state["prev"] = state["inv"](x0_here), None
            state["count"] += 1
            dist = float(np.linalg.norm(state["inv"](x) - state["f0"]))
            prev, state["prev"] = state["prev"], x
            w = solution_scaled(E.weights(self.pw), E.problem().orbit_size or len(x) - 2, E.max_abs, self.reference)(x)
            step = math.sqrt(float(np.dot(w * (x - prev), x - prev))) if prev is not None else 0.0
            d_prev, state["d_prev"] = (state["d_prev"] if prev is not None else None), dist
            state["max"] = max(state["max"], dist)
            return returned_to_start(dist, d_prev, step, state["count"], state["max"], self.opt.close_tol)
        return closure


def mirror_guard(base: System, param: str, deviation, weights, equilibrium_of, omega):
    """Step acceptance: a step whose orbit turns against the previous one (its deviation from the
    equilibrium anti-aligned) went through zero amplitude; that is genuine only across a Hopf
    point of the equilibrium (``equilibrium_of(x)``: the equilibrium the orbit x surrounds; a large
    matrix model's Hopf points by CEA in the band around the orbit's frequency ``omega(x)``).
    Without one in the step's bracket it is a jump onto the half-period-shifted copy of the
    branch, and the step is refused."""
    last: list = []  # (x, deviation(x)) of the last two points asked about: a step's start was the previous step's end

    def deviation_of(x):
        for xx, d in last:
            if xx is x:
                return d
        d = deviation(x)
        last[:] = [*last[-1:], (x, d)]
        return d

    def accept(xk, xn):
        if np.dot(weights * deviation_of(xn), deviation_of(xk)) >= 0:
            return True
        lo, hi = sorted((float(xk[-1]), float(xn[-1])))
        pad = 1e-6 * max(1.0, abs(hi)) + (hi - lo)
        try:
            return bool(_hopf_points_in(base, param, (lo - pad, hi + pad), float(omega(xk)),
                                        lambda: equilibrium_of(xk, lo - pad)))
        except (ConvergenceError, ParameterError):  # no equilibrium near the orbit (or the bracket leaves
            return False                             # the parameter's range): no Hopf point to pass through
    return accept


def returned_monitor(deviation: Callable[[np.ndarray], np.ndarray], weights: np.ndarray, amplitude_bound,
                     max_coef, size: Callable[[np.ndarray], float] | None = None):
    """Monitor factory: stop when the branch has gone through the equilibrium -- the orbit's
    deviation from the equilibrium turns against the previous point's (beyond a Hopf point lies
    the half-period-shifted copy of the same branch), or the orbit has shrunk onto it (its size
    below 1e-6 of the largest on the branch and falling) -- or exceeds an amplitude bound.

    The deviations compared are those of one discretisation: when the branch goes on with other
    equations (a re-adapted collocation mesh, whose nodes sit at other times of the period), the
    monitor's ``new_segment(E, x_start)`` restarts the comparison from the carried-over start on E
    (node values on two meshes are not comparable: after a large re-adaptation their scalar product
    can be negative for the same orbit)."""
    def make():
        state = {"prev": None, "max": 0.0, "last": None, "deviation": deviation, "weights": weights}

        def monitor(x, k):
            d = state["deviation"](x)
            if state["prev"] is not None and np.dot(state["weights"] * d, state["prev"]) < 0:
                return "returned to the equilibrium (Hopf point)"
            state["prev"] = d
            if size is not None:
                sz = float(size(x))
                last, state["last"] = state["last"], sz
                state["max"] = max(state["max"], sz)
                if last is not None and sz < last and sz < 1e-6 * state["max"]:
                    return "returned to the equilibrium (Hopf point): the orbit shrank onto it"
            if amplitude_bound is not None and max_coef(x) > amplitude_bound:
                return f"amplitude above {amplitude_bound:g}"
            return None

        def new_segment(E, x_start):
            state["deviation"], state["weights"] = E.deviation, E.deviation_weights()
            state["prev"] = E.deviation(x_start)
        monitor.new_segment = new_segment  # type: ignore[attr-defined]
        return monitor
    return make


def homoclinic_monitor(omega: Callable[[np.ndarray], float], param_index: int, window: int = 6,
                       decay: float = 1.5, settle: float = 1e-7, growth: float = 3.0, fit: float = 0.05):
    """Monitor: stop at the approach to a homoclinic orbit -- the period growing without bound
    while the parameter converges. Near a homoclinic orbit of a saddle with leading stable
    eigenvalue -lambda, p - p_hom ~ C exp(-lambda T), so over the last ``window`` points (period
    increasing, parameter monotone) log|dp/dT| falls linearly in T: a least-squares line explains
    it to ``fit`` of its range, with slope -lambda < 0 and a fall lambda (T_last - T_first) >=
    ``decay`` (near a fold dp/dT also vanishes, but its logarithm is not linear in T); the period
    is at least ``growth`` times the branch's first; and the extrapolated distance to p_hom,
    |dp/dT| / lambda, is below ``settle`` (relative to max(1, |p|))."""
    state: dict = {"T": [], "p": []}

    def monitor(x, k):
        T, p = 2 * np.pi / float(omega(x)), float(x[param_index])
        state["T"].append(T)
        state["p"].append(p)
        Ts, ps = np.array(state["T"][-window - 1:]), np.array(state["p"][-window - 1:])
        if len(Ts) <= window or not np.all(np.diff(Ts) > 0) or Ts[-1] < growth * state["T"][0]:
            return None
        dT, dp = np.diff(Ts), np.diff(ps)
        if np.any(dp == 0) or not (np.all(dp > 0) or np.all(dp < 0)):
            return None
        q, tm = np.log(np.abs(dp / dT)), 0.5 * (Ts[1:] + Ts[:-1])
        slope, icpt = np.polyfit(tm, q, 1)
        resid = q - (slope * tm + icpt)
        lam = -slope
        if lam <= 0 or lam * (tm[-1] - tm[0]) < decay or np.max(np.abs(resid)) > fit * (q.max() - q.min()):
            return None
        rest = abs(dp[-1] / dT[-1]) / lam
        if rest > settle * max(1.0, abs(p)):
            return None
        p_hom = p + np.sign(dp[-1]) * rest
        return (f"approach to a homoclinic orbit near {p_hom:.10g} (period {T:.6g} growing without bound, "
                f"p - p_hom ~ exp(-{lam:.4g} T))")
    return monitor


def vertical_monitor(size: Callable[[np.ndarray], float], param_index: int, amplitude_bound: float | None,
                     warn_growth: float = 100.0, stop_growth: float = 1e6):
    """Monitor of a branch from a Hopf point: a vertical branch -- the parameter does not move (to
    1e-9 relative) while the orbit grows -- is a continuum of orbits at one parameter value. At a
    growth by ``warn_growth`` it is reported with a warning (a linear model there: a degenerate Hopf
    point with zero first Lyapunov coefficient, or a friction joint that sticks along the whole
    orbit, whose branch turns where the joint starts to slip); at ``stop_growth`` the branch is
    stopped there (it would grow without bound), unless an ``amplitude_bound`` is set."""
    state: dict = {"p0": None, "s0": None, "warned": False}

    def monitor(x, k):
        p = float(x[param_index])
        if state["p0"] is None:
            state["p0"], state["s0"] = p, float(size(x))
            return None
        if abs(p - state["p0"]) > 1e-9 * max(1.0, abs(state["p0"])):
            state["p0"] = None  # it moved: not (or no longer) vertical
            return None
        growth = float(size(x)) / max(state["s0"], 1e-300)
        if growth >= warn_growth and not state["warned"]:
            state["warned"] = True
            warn_user(f"vertical branch: the orbit grows by {growth:.3g}x at the parameter value {p:.10g} -- a "
                          f"continuum of orbits (a degenerate Hopf point with zero first Lyapunov coefficient, or a "
                          f"joint that sticks along the whole orbit)")
        if growth >= stop_growth and amplitude_bound is None:
            return "vertical branch: a continuum of orbits at one parameter value (degenerate Hopf point)"
        return None
    return lambda: monitor


# -- joining, the ends, the branch ----------------------------------------------------------------
def merge_runs(runs):
    """Points, stats, data and special points of one or two runs (the second reversed in front)."""
    j = join_runs(runs)
    special = [dataclasses.replace(s, index=remap(s.index, s.kind == "fold")) for run, remap in j.parts
               for s in run.special]
    return j.x, j.stats, j.data, special, j.stop_reason, j.closed


def point_equations(runs, X, E) -> list:
    """The equations (mesh) each point of the merged branch lives on: ``E`` for every point, or, for
    runs that change their discretisation along the way, their ``equations`` lists."""
    if not all(hasattr(r, "equations") for r in runs):
        return [E] * len(X)
    return runs[1].equations[::-1] + runs[0].equations[1:] if len(runs) == 2 else list(runs[0].equations)


def equations_lookup(X, eq_list, runs, E):
    """``eqs(x)``: the equations of a point x of the branch or of one of its special points (the
    runs' ``special_equations``), ``E`` for any other x."""
    table = {np.asarray(x, float).tobytes(): c for x, c in zip(X, eq_list)}
    for r in runs:
        for sp in r.special:
            table[np.asarray(sp.x, float).tobytes()] = getattr(r, "special_equations", {}).get(id(sp.x), E)
    return lambda x: table.get(np.asarray(x, float).tobytes(), E)


def returned_ends(runs) -> tuple[bool, bool]:
    """(first point, last point) of the merged branch of :func:`merge_runs`: whether the run that ends
    there stopped on its way back to the equilibrium."""
    back = "returned to the equilibrium" in runs[0].stop_reason
    front = len(runs) == 2 and "returned to the equilibrium" in runs[1].stop_reason
    return front, back


def on_equilibrium(branch: Branch, i: int) -> bool:
    """Whether point i of a branch is the Hopf point where it met the equilibrium (no orbit)."""
    ends = branch.meta.get("ends_on_equilibrium", [False, False])
    ends = [False, bool(ends)] if isinstance(ends, bool) else ends  # files written before both ends were kept
    return (i == 0 and ends[0]) or (i == len(branch) - 1 and ends[1])


def _criticality(base: System, param: str, p_h: float, params: np.ndarray, state: np.ndarray,
                 omega: float | None = None) -> str:
    """Super- or subcritical from the side of the Hopf point the branch grows into: a branch on
    the side where the equilibrium (``state`` at the Hopf point) is unstable is supercritical
    (generic Hopf bifurcation)."""
    off = params - p_h
    # excursions below 1e-6 relative are ignored: a friction joint's branch leaves the Hopf point
    # vertically (linear while stuck) and may turn by round-off-sized amounts where it starts to slip
    moved = np.nonzero(np.abs(off) > 1e-6 * max(1.0, abs(p_h)))[0]
    if len(moved) == 0:
        return "degenerate"
    probe = p_h + np.sign(off[moved[0]]) * 1e-4 * max(1.0, abs(p_h))
    y0 = state if np.any(state) else None
    if is_large(base) and omega is not None:  # a large matrix model: its modes near the Hopf frequency
        top = max(m.growth_rate for m in complex_eigenvalues(base, band_around(omega), **{param: probe}).modes)
    else:
        top = eigenvalues(base, y0, **{param: probe}).real.max()
    return "supercritical" if top > 0 else "subcritical"


def _end_hopf_point(base, param, p_prev, p_end, omega_est, y_guess):
    """The Hopf point where a branch met the equilibrium, located on the equilibrium (near the
    state ``y_guess``) by :func:`~casquealer.equilibria.hopf_search.hopf_points` in a small bracket
    around the branch's last step."""
    half = max(abs(p_end - p_prev), 1e-6 * max(1.0, abs(p_end)))
    mid = 0.5 * (p_prev + p_end)
    try:
        hps = _hopf_points_in(base, param, (mid - 2 * half, mid + 2 * half), omega_est, lambda: y_guess)
    except ConvergenceError:
        hps = []
    if hps:
        hp = min(hps, key=lambda h: abs(h.value - mid))
        return hp.value, hp.omega
    return mid, omega_est


def _hopf_points_in(base: System, param: str, bracket: tuple[float, float], omega: float,
                    equilibrium: Callable[[], np.ndarray]) -> list:
    """The Hopf points of ``base`` in a small parameter bracket next to an orbit of frequency
    ``omega``: a large matrix model's by CEA in the band around omega, else by the dense search from
    the equilibrium ``equilibrium()`` (only asked for then; all zeros: the search's own start)."""
    if is_large(base):
        return cea_hopf_points(base, param, bracket, band_around(omega), n=3)
    y0 = equilibrium()
    return hopf_points(base, param, bracket, n=21, y0=y0 if np.any(y0) else None)


def assemble_branch(E, param: str, base: System, X, stats, special, stop, closed, equations_of, meta_extra: dict,
                    from_hopf: bool, start, returned: tuple[bool, bool]) -> Branch:
    """Branch from the merged continuation output of the equations ``E``; ``equations_of(x)``: the
    equations a point x was computed on (its amplitude measures come from them)."""
    X = np.array(X, float)
    # an end point that is (next to, or just past) the equilibrium becomes the Hopf point it meets;
    # ``returned`` = (first point, last point), see :func:`returned_ends`
    for end, inner in ((0, 1), (-1, -2)):
        if not returned[end]:
            continue
        lo_end = min(X[inner, -1], X[end, -1]) - abs(X[end, -1] - X[inner, -1])
        value, om = _end_hopf_point(base, param, X[inner, -1], X[end, -1], E.omega(X[end]),
                                    E.equilibrium_of(X[inner], lo_end))
        X[end] = E.at_equilibrium(X[end], value, om)
        bp = SpecialPoint("hopf", float(value), len(X) - 1 if end else 0, X[end],
                          {"omega": float(om), "note": "branch ends on the equilibrium"})
        special.append(bp) if end else special.insert(0, bp)
        stats[end] = dict(stats[end], note="replaced by the Hopf point on the equilibrium")
    params = X[:, -1].copy()
    omega = np.array([E.omega(x) for x in X])
    if from_hopf:
        p_h = float(start.value if start.param == param else base.param(param))
        special.insert(0, SpecialPoint("hopf", p_h, 0, X[0], {"omega": float(start.omega),
                                                             "criticality": _criticality(base, param, p_h, params,
                                                                                         start.state, start.omega),
                                                             "note": "branch starts at this Hopf point"}))
    measure, dofs = measured_dofs(base, lambda x: equations_of(x).measures(x))
    first, peak, strain = _measures_of_points(X, equations_of)
    first, peak = _restricted(base, first), _restricted(base, peak)
    amps = {"first": {d: first[:, j].copy() if len(X) else np.empty(0) for j, d in enumerate(dofs)},
            "peak": {d: peak[:, j].copy() if len(X) else np.empty(0) for j, d in enumerate(dofs)}}
    special = _kept_special_points(special, measure, E.omega, dofs, amps, len(X))
    meta = {"method": E.method.name, "model": base.describe(), "model_record": base.record(),
            "model_class": type(base).__name__, "joints": [j.describe() for j in getattr(base, "joints", [])],
            "params": base.params, "stop_reason": stop, "closed": closed,
            "ends_on_equilibrium": [bool(r) for r in returned]}
    meta.update(meta_extra)
    clean = [{k: v for k, v in s.items() if k != "residual_history"} for s in stats]
    return Branch(param, params, omega, X, amps, strain, clean, special, meta, model=base)


def _measures_of_points(X: np.ndarray, equations_of) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(first, peak, strain) of every point of X, by the ``measures_many`` of the equations each was
    computed on (the points of one set of equations at once)."""
    groups: dict = {}
    for i, x in enumerate(X):
        e = equations_of(x)
        groups.setdefault(id(e), (e, []))[1].append(i)
    out: tuple = (np.zeros((0, 0)), np.zeros((0, 0)), np.zeros(0))
    for k, (e, idx) in enumerate(groups.values()):
        parts = e.measures_many(X[idx])
        if k == 0:
            out = tuple(np.empty((len(X),) + p.shape[1:]) for p in parts)
        for o, p in zip(out, parts):
            o[idx] = p
    return out


def _dof_restriction(base: System) -> tuple[list[str], list[str], np.ndarray | None]:
    """(DOF names, measured DOF names, their indices or None when they are all)."""
    names = list(getattr(base, "dof_names", base.state_names))
    keep = list(getattr(base, "measured_dofs", names))
    if keep == names:
        return names, keep, None
    position = {d: i for i, d in enumerate(names)}
    return names, keep, np.array([position[d] for d in keep], int)


def _restricted(base: System, values: np.ndarray) -> np.ndarray:
    """Per-DOF measures (..., n) restricted to the model's measured DOFs where they give every DOF."""
    names, _, idx = _dof_restriction(base)
    return values[..., idx] if idx is not None and values.shape[-1] == len(names) else values


def measured_dofs(base: System, measure):
    """(measure, DOF names) of a branch: the model's ``measured_dofs`` where it names some (a large
    matrix model: its joints' DOFs), the measure then restricted to them where it gives every DOF."""
    _, keep, idx = _dof_restriction(base)
    if idx is None:
        return measure, keep

    def restricted(x):
        f, pk, strain = measure(x)
        return _restricted(base, f), _restricted(base, pk), strain
    return restricted, keep


def _kept_special_points(special, measure, omega_of, dofs, amps, n):
    """The special points with their amplitudes; a "fold" at zero amplitude next to a Hopf point is
    the vertex of the branch's parabola p - p_H ~ c eps^2 there, i.e. the Hopf point itself: not a
    fold of periodic orbits, dropped."""
    hopf_values = [s.value for s in special if s.kind == "hopf"]
    first = np.column_stack([amps["first"][d] for d in dofs])
    amp_max = float(np.max(np.abs(first[:: max(1, n // 20)]))) if n else 1.0
    kept = []
    for s in special:
        f, pk, _ = measure(s.x)
        if s.kind == "fold" and any(abs(s.value - v) < 1e-6 * max(1.0, abs(v)) for v in hopf_values) and \
                float(np.max(np.abs(f))) < 1e-2 * amp_max:
            continue
        s.info["amplitudes"] = amplitude_info(dofs, f, pk)
        s.info.setdefault("omega", float(omega_of(s.x)))
        if s.kind == "hopf":
            s.info["amplitudes"] = {k: {d: 0.0 for d in dofs} for k in ("first", "peak")}
        kept.append(s)
    return kept


def _record(branch: Branch, record: dict, eqs: Callable) -> None:
    """The user's quantities at every point (``options.record``), into ``branch.recorded``."""
    out = {name: np.full(len(branch), np.nan) for name in record}
    for i, x in enumerate(branch.x):
        if on_equilibrium(branch, i):
            continue
        orbit = eqs(x).orbit(x)
        for name, fun in record.items():
            out[name][i] = float(fun(orbit))
    branch.recorded.update(out)


# -- stability ----------------------------------------------------------------------------------------
def attach_stability(branch: Branch, results: Sequence, extra: dict, crossings: list[Crossing] | None = None) -> Branch:
    """Store per-point :class:`~casquealer.periodic.floquet.FloquetResult` s (None where there is
    no orbit) on the branch, and its crossings of the unit circle as special points.

    ``crossings`` are those :func:`resolve_crossings` located; without them, every change of the
    counts of multipliers outside the unit circle between neighbouring points with trusted
    multipliers is a bracketed (``located=False``) crossing (``locate_stability_changes`` locates
    them). A real crossing through +1 in a step that holds a fold annotates the fold; the others
    are branch points, period doublings and Neimark-Sacker points
    (:data:`~casquealer.periodic.multiplier_events.CROSSING_KINDS`). Where the Floquet verdict
    changes across a crossing, ``info["stability_change"]`` says so."""
    n = len(branch)
    ns = max((len(r.multipliers) for r in results if r is not None), default=0)
    # a point whose own multipliers cannot decide may be decided by the true orbit next to it (HB:
    # ``details["decided_by"]``): its verdict, not its multipliers, which stay the branch's own
    mult = np.full((n, ns), np.nan + 0j)
    stable = np.zeros(n, bool)
    triv = np.full(n, np.nan)
    maxabs = np.full(n, np.nan)
    marginal, decided = [], {}
    for i, r in enumerate(results):
        if r is None:
            continue
        mult[i], stable[i], triv[i], maxabs[i] = r.multipliers, r.stable, r.trivial_error, r.max_nontrivial_abs
        judge = r.details.get("decided_by") if r.marginal else None  # the true orbit next to an undecided point
        if judge is not None and not judge.marginal:
            stable[i] = judge.stable
            decided[str(i)] = {"stable": bool(judge.stable), "max_nontrivial_abs": float(judge.max_nontrivial_abs),
                               "method": judge.method}
        elif r.marginal:
            marginal.append(i)
    branch.multipliers, branch.stable, branch.trivial_error = mult, stable, triv
    branch.meta.update(extra)
    branch.meta.update({"max_nontrivial_abs": maxabs.tolist(), "marginal_points": marginal, "decided_by": decided,
                        "untrusted_notes": {str(i): r.note for i, r in enumerate(results)
                                            if r is not None and not getattr(r, "trusted", True) and r.note}})
    branch.special_points = [s for s in branch.special_points  # crossings of an earlier attachment go
                             if not (s.kind in CROSSING_KINDS.values() and "crossing" in s.info)
                             and not ("stability_change" in s.info and not s.located)]
    for s in branch.special_points:
        s.info.pop("stability_change", None)
        s.info.pop("crossing", None)
    if crossings is None:
        points = [ArcPoint(np.asarray(x, float), float(i), floquet_spectrum(r)) for i, (x, r) in
                  enumerate(zip(branch.x, results))]
        _, crossings = detect_crossings(points, FloquetTests(lambda x, d: None), lambda a, b: None)
    for cr in crossings:
        point = _crossing_point(branch, cr)
        if point is not None:
            at = next((k for k, s in enumerate(branch.special_points) if s.index > point.index),
                      len(branch.special_points))
            branch.special_points.insert(at, point)
    return branch


def _crossing_point(branch: Branch, cr: Crossing) -> SpecialPoint | None:
    """The special point of one crossing (None: the crossing of a fold, which is annotated)."""
    lo, hi = (int(v) for v in cr.between)
    change = None
    if branch.stable is not None and len(branch.stable) > hi:
        reading = branch.stability
        if {reading[lo], reading[hi]} == {"stable", "unstable"}:
            change = {"from": reading[lo], "to": reading[hi], "crossing": cr.kind, "between": [lo, hi]}
    crossing = {"kind": cr.kind, "direction": "out" if cr.direction > 0 else "in", "between": [lo, hi]}
    if cr.kind == "+1":
        folds_in = [f for f in branch.folds if lo <= f.index < hi]
        if folds_in:  # across a fold the parameter turns: the crossing is the fold
            folds_in[0].info["crossing"] = crossing
            if change is not None:
                folds_in[0].info["stability_change"] = change
            return None
    info: dict = {"crossing": crossing, "bracket": [float(branch.param[lo]), float(branch.param[hi])]}
    if change is not None:
        info["stability_change"] = change
    x = np.asarray(cr.x, float)
    if not cr.located:
        info["note"] = (cr.message or "bracketed by the change of the multiplier counts") + \
            "; locate it with locate_stability_changes"
        return SpecialPoint(CROSSING_KINDS[cr.kind], float(0.5 * (branch.param[lo] + branch.param[hi])), lo,
                            np.asarray(branch.x[lo]).copy(), info, located=False, between=(lo, hi),
                            status="bracketed", message=info["note"])
    fl = cr.spectrum.payload
    if change is not None:
        crit = _critical_multiplier(fl, cr.kind)
        change["at"] = [float(crit.real), float(crit.imag)]
    return SpecialPoint(CROSSING_KINDS[cr.kind], float(x[-1]), lo, x, info, located=True, between=(lo, hi),
                        multipliers=np.asarray(fl.multipliers), test_values=dict(cr.spectrum.tests),
                        residual=float(cr.residual))


def describe_crossings(branch: Branch, equations_of: Callable[[SpecialPoint], PeriodicEquations]) -> None:
    """Frequency and amplitudes of the located crossing points (as the other special points have),
    the multipliers and test functions at the folds, and at the located crossings the check of
    their multipliers by the discretisation's reference method where it has one
    (:meth:`~casquealer.periodic.discretisation.Discretisation.reference_multipliers`, in
    ``info["reference_check"]``); ``equations_of(point)``: the discretisation its x lives on (that
    of the point before it)."""
    dofs = branch.dofs
    method = branch.discretisation
    for sp in branch.special_points:
        if sp.kind in CROSSING_KINDS.values() and sp.located and "omega" not in sp.info:
            E = equations_of(sp)
            first, peak, _ = E.measures(sp.x)
            sp.info["omega"] = float(E.omega(sp.x))
            sp.info["amplitudes"] = amplitude_info(dofs, first, peak)
        elif sp.kind == "fold" and sp.multipliers is None:
            E = equations_of(sp)
            try:
                spec = floquet_spectrum(method.point_floquet(E, sp.x, E.data_value(sp.x)))
            except (NotImplementedError, CasquealerError):
                continue
            if spec is not None:
                sp.multipliers, sp.test_values = np.asarray(spec.payload.multipliers), dict(spec.tests)
    for sp in branch.special_points:
        if sp.kind in CROSSING_KINDS.values() and sp.located and sp.multipliers is not None \
                and "reference_check" not in sp.info:
            check = method.reference_multipliers(equations_of(sp), sp.x, np.asarray(sp.multipliers))
            if check is not None:
                sp.info["reference_check"] = check


def locate_bracketed(branch: Branch, model: System | None = None) -> list[SpecialPoint]:
    """Locate on their arcs the crossings of ``branch`` that are only bracketed (``located=False``:
    multipliers attached after the continuation, a file of an earlier version), replacing the
    brackets in ``branch.special_points``; returns the newly located points. The arc between the
    two bracketing points is corrected on the discretisation of the first (the second re-expressed
    on it when the mesh changed between them)."""
    method = branch.discretisation
    located = []
    for sp in [s for s in branch.special_points if s.kind in CROSSING_KINDS.values() and not s.located and s.between]:
        lo, hi = (int(v) for v in sp.between)
        E = branch.equations(lo, model)
        xa = np.asarray(branch.x[lo], float)
        xb = np.asarray(branch.x[hi], float)
        if branch.equations(hi, model).describe() != E.describe():  # another mesh: point hi re-expressed on lo's
            xb = E.pack(branch.orbit(hi, model))
        data = E.data_value(xa)
        pw = param_weight(None, float(np.ptp(branch.param)) or 1.0)
        weights = E.weights(pw)
        tests = FloquetTests(lambda x, d, E=E: method.point_floquet(E, x, d))
        points = [ArcPoint(xa, 0.0, tests.spectrum(xa, data), data), ArcPoint(xb, 1.0, tests.spectrum(xb, data), data)]
        if any(p.spectrum is None for p in points):
            continue
        opt = ContinuationOptions(newton_tol=1e-10)
        _, crossings = detect_crossings(points, tests, lambda a, b: ArcSegment(E.problem(), data, xa, xb, weights, opt))
        new = []
        for cr in crossings:
            if not cr.located:
                continue
            point = _crossing_point(branch, dataclasses.replace(cr, between=(lo, hi)))
            if point is not None:
                new.append(point)
        if new:
            k = branch.special_points.index(sp)
            branch.special_points[k:k + 1] = new
            located += new
    describe_crossings(branch, lambda sp: branch.equations(sp.index, model))
    return located


def _critical_multiplier(fl, kind: str) -> complex:
    """The nontrivial multiplier of the crossing's kind nearest the unit circle."""
    mu = np.asarray(fl.nontrivial, complex)
    real = np.abs(mu.imag) <= 1e-10 * np.maximum(1.0, np.abs(mu))
    mask = {"+1": real & (mu.real > 0), "-1": real & (mu.real < 0), "complex": ~real}[kind]
    cand = mu[mask] if np.any(mask) else mu
    return complex(cand[np.argmin(np.abs(np.log(np.abs(cand))))])
