"""Solver-agnostic continuation of one-dimensional solution curves F(x) = 0, F: R^n -> R^(n-1).

The unknown vector x holds the state of the discretisation (HB coefficients, a collocation
mesh, a Hopf eigenvector, ...) and the continuation parameter(s). The engine knows nothing
of what x means: it needs the residual and its Jacobian (exact, from CasADi), the index of
the parameter in x, and optionally per-component weights for the arclength norm.

Pseudo-arclength (Keller): from a point x_k with unit tangent t_k, predict
x_p = x_k + ds t_k and correct with Newton's method on

    F(x) = 0,      t_k . W (x - x_p) = 0,

then take the new tangent as the null vector of dF/dx oriented along t_k. The step length
adapts to the Newton iteration count and to the angle between successive tangents. A fold
(turning point in the parameter) is a sign change of the parameter component of the tangent;
it is located by a secant iteration on that component along the curve.

Natural-parameter continuation (paper Fig. C.11) is available with ``method="natural"``:
the parameter is stepped and fixed, the rest solved by Newton from the previous point
(tangent predictor); it stops with ``stop_reason="fold"`` when the curve turns back.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import ConvergenceError

__all__ = ["CasadiResidual", "ContinuationOptions", "SpecialPoint", "ContinuationResult", "continue_curve", "newton"]


class CasadiResidual:
    """Residual r(x, data) and its exact Jacobian from one CasADi expression.

    Parameters
    ----------
    x : SX or MX
        Unknowns, a column of length n.
    residual : SX or MX
        Residual expression, a column of length n - 1 (on a curve) or n (a single solve).
    data : SX or MX, optional
        Fixed data the residual depends on (reference orbit of a phase condition, ...).
    sparse : bool
        Return the Jacobian as a scipy CSC matrix (large systems) instead of a dense array.
    orbit_size : int
        Number of leading unknowns that carry the orbit (Fourier coefficients, node values),
        in whose units the residual is: the corrector tolerance is scaled by their size
        (:meth:`tolerance_scale`). 0 (default): absolute tolerance.
    blocks : sequence of SX or MX, optional
        Row blocks whose concatenation is ``residual``, differentiated one by one (a dense row,
        e.g. a phase condition, then does not spoil the sparsity colouring of the other blocks).
    """

    #: leading unknowns whose size scales the corrector tolerance (0: absolute tolerance)
    orbit_size: int = 0

    def __init__(self, x, residual, data=None, sparse: bool | None = None, orbit_size: int = 0,
                 blocks=None):
        ins = [x] if data is None else [x, data]
        self.n = x.numel()
        self.m = residual.numel()
        self.has_data = data is not None
        J = ca.jacobian(residual, x) if blocks is None else ca.vertcat(*[ca.jacobian(b, x) for b in blocks])
        self.fun = ca.Function("F", ins, [residual, J])
        self.res_fun = ca.Function("r", ins, [residual])
        self.sparse = (self.n > 200) if sparse is None else sparse
        self._pattern = J.sparsity()
        self._symbols = (x, residual, data)
        self._ipopt = None
        self.orbit_size = orbit_size

    def solve_bordered(self, J, extra_rows: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve [J; extra_rows] dx = rhs (one dense extra row). Discretisations with structure
        (collocation) override this with a faster solver."""
        return _solve(_append_row(J, np.ravel(extra_rows)), rhs)

    def _build_ipopt(self, tol: float):
        """The IPOPT feasibility solver of :meth:`ipopt_correct` (p = [data, c, beta])."""
        x, res, dat = self._symbols
        cs = ca.SX.sym("c", self.n) if isinstance(x, ca.SX) else ca.MX.sym("c", self.n)
        bs = ca.SX.sym("beta") if isinstance(x, ca.SX) else ca.MX.sym("beta")
        pars = ca.vertcat(cs, bs) if dat is None else ca.vertcat(dat, cs, bs)
        g = ca.vertcat(res, ca.dot(cs, x) - bs)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
                "ipopt.constr_viol_tol": tol, "ipopt.max_iter": 100}
        return ca.nlpsol("corrector", "ipopt", {"x": x, "p": pars, "f": 0, "g": g}, opts)

    def ipopt_correct(self, x_guess: np.ndarray, data, c: np.ndarray, beta: float, tol: float):
        """Solve [F(x, data); c . x - beta] = 0 with IPOPT (feasibility problem, zero objective)."""
        if self._ipopt is None:
            self._ipopt = self._build_ipopt(tol)
        pv = np.concatenate([c, [beta]]) if data is None else np.concatenate([np.ravel(data), c, [beta]])
        sol = self._ipopt(x0=x_guess, p=pv, lbg=0, ubg=0)
        st = self._ipopt.stats()
        xs = np.asarray(sol["x"]).ravel()
        r = np.append(self.residual(xs, data), np.dot(c, xs) - beta)
        res_norm = float(np.linalg.norm(r, np.inf))
        return xs, {"iterations": int(st.get("iter_count", -1)), "residual": res_norm,
                    "converged": bool(st.get("success", False)) and res_norm <= 10 * tol, "solver": "ipopt"}

    def tolerance_scale(self, x: np.ndarray) -> float:
        """Scale s(x) = max(1, |x[:orbit_size]|_inf) of the corrector tolerance |F|_inf <= tol * s(x):
        residuals in the units of an orbit's unknowns get a tolerance relative to the orbit's
        size, so that large orbits are not solved to more digits than small ones."""
        if not self.orbit_size:
            return 1.0
        return max(1.0, float(np.max(np.abs(x[:self.orbit_size]))))

    def _args(self, x, data):
        return (x,) if not self.has_data else (x, data)

    def residual(self, x: np.ndarray, data=None) -> np.ndarray:
        return np.asarray(self.res_fun(*self._args(x, data))).ravel()

    def evaluate(self, x: np.ndarray, data=None):
        """(r, J) at x; J dense ndarray or scipy CSC."""
        r, J = self.fun(*self._args(x, data))
        r = np.asarray(r).ravel()
        if self.sparse:
            J = J.tocsc() if hasattr(J, "tocsc") else _dm_to_csc(J)
        else:
            J = np.asarray(ca.densify(J)) if isinstance(J, ca.DM) else np.asarray(J)
        return r, J


def _dm_to_csc(J: ca.DM) -> sp.csc_matrix:
    sparsity = J.sparsity()
    colind = np.asarray(sparsity.colind())
    row = np.asarray(sparsity.row())
    return sp.csc_matrix((np.asarray(J.nonzeros()), row, colind), shape=J.shape)


def _solve(J, b):
    if sp.issparse(J):
        lu = spla.splu(sp.csc_matrix(J))
        return lu.solve(b)
    return np.linalg.solve(J, b)


def _append_row(J, row):
    if sp.issparse(J):
        return sp.vstack([J, sp.csr_matrix(row[None, :])], format="csc")
    return np.vstack([J, row[None, :]])


def newton(fun: Callable[[np.ndarray], tuple[np.ndarray, Any]], x0: np.ndarray, tol: float = 1e-10,
           max_iter: int = 20, step_tol: float = 1e-12,
           solve: Callable[[Any, np.ndarray], np.ndarray] | None = None) -> tuple[np.ndarray, dict]:
    """Newton's method on a square system; ``fun(x) -> (r, J)``, ``solve(J, b)`` the linear
    solver (default: dense or sparse LU of J). Returns (x, stats).

    Converged when |r|_inf <= tol or the update is below ``step_tol`` relative to |x|
    (with a residual that is no worse than 1e3 tol). Raises nothing: ``stats["converged"]``
    tells.
    """
    return _newton(fun, x0, tol, max_iter, step_tol, solve)[:2]


def _newton(fun, x0, tol, max_iter, step_tol, solve):
    """:func:`newton`, also returning the Jacobian at the returned point (for the tangent there)."""
    x = np.array(x0, float)
    r, J = fun(x)
    norms = [float(np.linalg.norm(r, np.inf))]
    converged = norms[-1] <= tol
    it = 0
    while not converged and it < max_iter and np.isfinite(norms[-1]):
        try:
            dx = (solve or _solve)(J, -r)
        except (np.linalg.LinAlgError, RuntimeError):
            break
        x = x + dx
        it += 1
        r, J = fun(x)
        norms.append(float(np.linalg.norm(r, np.inf)))
        small_step = np.linalg.norm(dx, np.inf) <= step_tol * (1.0 + np.linalg.norm(x, np.inf))
        converged = norms[-1] <= tol or (small_step and norms[-1] <= 1e3 * tol)
        if it >= 3 and norms[-1] > 1e2 * norms[0]:
            break  # diverging
    return x, {"iterations": it, "residual": norms[-1], "converged": bool(converged), "residual_history": norms}, J


@dataclass
class ContinuationOptions:
    """Step control and stop criteria of :func:`continue_curve`.

    Attributes
    ----------
    ds, ds_min, ds_max : float
        Initial, smallest and largest (weighted) arclength step.
    max_steps : int
        Largest number of accepted points (including the start point).
    bounds : (float, float) or None
        Stop when the parameter leaves this interval (the last point is placed on the bound).
    newton_tol, newton_max_iter : float, int
        Corrector tolerance and iteration limit: |F|_inf <= newton_tol * s(x) with the scale
        s = ``problem.tolerance_scale(x)`` (1 by default, i.e. absolute; HB and collocation:
        max(1, size of the orbit's unknowns), as their residuals are in those units).
    max_angle : float
        Largest angle (radians) between successive tangents before the step is refused.
    corner_ds : float
        Below ``corner_ds * ds_max`` a step that turns more than ``max_angle`` is accepted and
        recorded as a "corner" (the curve is not smooth there).
    detect_folds : bool
        Detect and locate turning points in the parameter.
    close_tol : float
        A point that comes within this (weighted) distance of the start, after the curve has
        gone at least 10 * close_tol away, closes the curve (an isola or a closed Hopf curve).
    method : {"arclength", "natural"}
        Pseudo-arclength (default) or natural-parameter continuation (paper Fig. C.11).
    solver : {"newton", "ipopt"}
        Corrector: Newton's method on the exact Jacobian (default, chosen by measurement:
        see ``benchmarks/``) or IPOPT on the same equations as a feasibility problem.
    progress : bool or None
        Show a progress line on stderr (default: when stderr is a terminal).
    """

    ds: float = 0.05
    ds_min: float = 1e-6
    ds_max: float = 0.5
    max_steps: int = 500
    bounds: tuple[float, float] | None = None
    newton_tol: float = 1e-10
    newton_max_iter: int = 12
    max_angle: float = 0.3
    corner_ds: float = 1e-4
    detect_folds: bool = True
    close_tol: float = 1e-3
    method: str = "arclength"
    solver: str = "newton"
    progress: bool | None = None
    label: str = "continuation"


@dataclass
class SpecialPoint:
    """A located special point on a curve: ``kind`` ("fold", "bound", ...), the parameter value,
    the index of the stored point just before it, and the located unknowns ``x``."""

    kind: str
    value: float
    index: int
    x: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict)


@dataclass
class ContinuationResult:
    """Points of a continued curve with the solver statistics of each point.

    Attributes
    ----------
    x : ndarray (n_points, n)
        Unknowns at each accepted point.
    tangents : ndarray (n_points, n)
    stats : list of dict
        Per point: Newton iterations, residual norm, step length, wall time.
    special : list of SpecialPoint
        Located folds, bound crossings.
    stop_reason : str
        Why the run ended: "bounds", "max_steps", "closed", "step_size", "fold" (natural
        continuation), "monitor: ..." (a user stop criterion).
    closed : bool
        The curve returned to its start point.
    """

    x: np.ndarray
    tangents: np.ndarray
    stats: list
    special: list
    stop_reason: str
    closed: bool
    param_index: int
    data: list = field(default_factory=list, repr=False)

    @property
    def param(self) -> np.ndarray:
        return self.x[:, self.param_index]

    @property
    def folds(self) -> list:
        return [s for s in self.special if s.kind == "fold"]


class _Progress:
    def __init__(self, label: str, total: int, enabled: bool | None):
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.label, self.total, self.t0, self.last = label, total, time.perf_counter(), 0.0

    def update(self, k: int, value: float, ds: float, force: bool = False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < 0.2:
            return
        self.last = now
        frac = min(1.0, k / max(1, self.total))
        bar = "#" * int(20 * frac) + "." * (20 - int(20 * frac))
        sys.stderr.write(f"\r{self.label} [{bar}] {k:4d} pts  param={value:.6g}  ds={ds:.2e}  {now - self.t0:6.1f}s")
        sys.stderr.flush()

    def close(self, reason: str):
        if self.enabled:
            sys.stderr.write(f"  ({reason})\n")
            sys.stderr.flush()


def _null_tangent(J, t_prev, w, problem: CasadiResidual | None = None):
    """Unit tangent: solve [J; t_prev^T W] t = [0; 1], normalise in the weighted norm."""
    rhs = np.zeros(J.shape[0] + 1)
    rhs[-1] = 1.0
    t = problem.solve_bordered(J, t_prev * w, rhs) if problem is not None else _solve(_append_row(J, t_prev * w), rhs)
    return t / math.sqrt(np.dot(t * w, t))


def initial_tangent(J, param_index: int, direction: float, w, problem: CasadiResidual | None = None) -> np.ndarray:
    """Tangent at a start point: the null vector of J with parameter component of sign ``direction``.

    Uses the unit vector of the parameter as the bordering row; if that is singular (the start
    is a fold), a least-squares null vector from the SVD (dense) is used instead.
    """
    n = J.shape[1]
    e = np.zeros(n)
    e[param_index] = 1.0
    try:
        t = _null_tangent(J, e / np.maximum(w, 1e-300), w, problem)
        if not np.all(np.isfinite(t)):
            raise np.linalg.LinAlgError
    except (np.linalg.LinAlgError, RuntimeError):
        Jd = J.toarray() if sp.issparse(J) else J
        t = np.linalg.svd(Jd)[2][-1]
        t = t / math.sqrt(np.dot(t * w, t))
    if t[param_index] * direction < 0 or (t[param_index] == 0 and direction < 0):
        t = -t
    return t


def _correct(problem: CasadiResidual, data, x_guess: np.ndarray, c: np.ndarray, beta: float,
             opt: ContinuationOptions, max_iter: int | None = None):
    """Solve the bordered system [F(x); c . x - beta] = 0 from ``x_guess`` with the chosen solver.
    Returns (x, stats, J at x or None: IPOPT does not give it)."""
    if opt.solver == "ipopt":
        return (*problem.ipopt_correct(x_guess, data, c, beta, opt.newton_tol), None)

    def system(xx):
        r, J = problem.evaluate(xx, data)
        return np.append(r, np.dot(c, xx) - beta), J

    return _newton(system, x_guess, opt.newton_tol * problem.tolerance_scale(x_guess),
                   max_iter or opt.newton_max_iter, 1e-12, lambda J, b: problem.solve_bordered(J, c, b))


def continue_curve(problem: CasadiResidual, x0: np.ndarray, param_index: int, *, direction: float = 1.0,
                   tangent: np.ndarray | None = None, options: ContinuationOptions | None = None,
                   weights: np.ndarray | None = None, data: Any = None,
                   update_data: Callable[[np.ndarray], Any] | None = None,
                   monitor: Callable[[np.ndarray, int], str | None] | None = None,
                   start_index: int | None = None, start_row: np.ndarray | None = None,
                   start_check: Callable[[np.ndarray], str | None] | None = None,
                   accept: Callable[[np.ndarray, np.ndarray], bool] | None = None,
                   invariant: Callable[[np.ndarray], np.ndarray] | None = None) -> ContinuationResult:
    """Continue the curve F(x) = 0 from ``x0`` (an approximate solution, corrected first).

    Parameters
    ----------
    problem : CasadiResidual
        Residual with n - 1 equations in n unknowns.
    x0 : ndarray
        Start point; it is corrected with component ``start_index`` fixed before continuation.
    param_index : int
        Position of the continuation parameter in x.
    direction : float
        Initial direction (+1 or -1) of component ``start_index`` (default: the parameter),
        used when no ``tangent`` is given.
    tangent : ndarray, optional
        Initial tangent (e.g. the direction of the branch at a Hopf point).
    weights : ndarray, optional
        Per-component weights W of the arclength norm (default ones).
    data, update_data : optional
        Fixed data passed to the residual, and a function giving new data from each accepted
        point (moving phase conditions, eigenvector normalisations).
    monitor : callable, optional
        ``monitor(x, k) -> reason or None``; a string stops the run with that reason.
    start_index : int, optional
        Component held fixed while the start point is corrected and whose sign orients the
        first tangent (default ``param_index``; an amplitude when starting at a Hopf point).
    start_row : ndarray, optional
        A linear functional c held fixed (c . x = c . x0) while the start is corrected, and
        whose growth orients the first tangent; generalises ``start_index`` (e.g. the
        projection of an orbit on the start orbit, an amplitude measure).
    start_check : callable, optional
        ``start_check(x) -> reason or None`` on the corrected start; a reason raises
        :class:`~casquealer.errors.ConvergenceError` (e.g. the start collapsed to a trivial solution).
    accept : callable, optional
        ``accept(x_k, x_new) -> bool``: a converged step that fails it is refused and retried
        with half the step (e.g. a jump onto a symmetric copy of the branch).
    invariant : callable, optional
        ``invariant(x) -> vector`` used to recognise the return to the start point of a closed
        curve (default: x in the weighted norm). Periodic orbits need a time-shift invariant
        one: the same orbit comes back with another phase.
    """
    opt = options or ContinuationOptions()
    if opt.method not in ("arclength", "natural"):
        raise ValueError(f"unknown continuation method {opt.method!r}")
    if opt.solver not in ("newton", "ipopt"):
        raise ValueError(f"unknown corrector {opt.solver!r}")
    n = problem.n
    w = np.ones(n) if weights is None else np.asarray(weights, float)
    progress = _Progress(opt.label, opt.max_steps, opt.progress)
    t_start = time.perf_counter()
    i0 = param_index if start_index is None else start_index

    e_p = np.zeros(n)
    e_p[param_index] = 1.0
    if start_row is None:
        e_0 = np.zeros(n)
        e_0[i0] = 1.0
    else:
        e_0 = np.asarray(start_row, float)
    x0 = np.asarray(x0, float)
    x, st, J = _correct(problem, data, x0, e_0, float(np.dot(e_0, x0)), opt, 4 * opt.newton_max_iter)
    if not st["converged"]:
        raise ConvergenceError(
            f"{opt.label}: the start point did not converge (|F| = {st['residual']:.2e} after {st['iterations']} "
            f"iterations)")
    if start_check is not None:
        reason = start_check(x)
        if reason:
            raise ConvergenceError(f"{opt.label}: {reason}")
    if J is None:  # IPOPT corrector: evaluate the Jacobian at the start
        _, J = problem.evaluate(x, data)
    if tangent is None and start_row is not None:
        rhs = np.zeros(n)
        rhs[-1] = 1.0
        t = problem.solve_bordered(J, e_0, rhs)  # the tangent along which c . x grows
        t = t / math.sqrt(np.dot(t * w, t)) * (1 if direction >= 0 else -1)
    elif tangent is None:
        t = initial_tangent(J, i0, direction, w, problem)
    else:
        t = _null_tangent(J, np.asarray(tangent, float), w, problem)
        if np.dot(t, tangent) < 0:
            t = -t
    if update_data is not None:
        data = update_data(x)

    X, T, stats, datas = [x], [t], [dict(st, ds=0.0, time=time.perf_counter() - t_start)], [data]
    special: list[SpecialPoint] = []
    ds = opt.ds
    stop_reason, closed = "max_steps", False
    max_dist = 0.0
    natural = opt.method == "natural"
    inv0 = invariant(x) if invariant is not None else None
    d_last = 0.0  # distance of the last accepted point from the start (0 for the start itself)

    while len(X) < opt.max_steps:
        x_k, t_k = X[-1], T[-1]
        t0 = time.perf_counter()
        if natural:
            if abs(t_k[param_index]) < 1e-12:
                stop_reason = "fold"
                break
            x_pred = x_k + t_k * (ds * np.sign(t_k[param_index]) / t_k[param_index])
            x_new, st, J = _correct(problem, data, x_pred, e_p, float(x_pred[param_index]), opt)
        else:
            x_pred = x_k + ds * t_k
            c = t_k * w
            x_new, st, J = _correct(problem, data, x_pred, c, float(np.dot(c, x_pred)), opt)
        ok = st["converged"]
        if ok and accept is not None and not accept(x_k, x_new):
            ok = False
        if ok:
            if J is None:  # IPOPT corrector: evaluate the Jacobian at the new point
                _, J = problem.evaluate(x_new, data)
            try:
                t_new = _null_tangent(J, t_k, w, problem)
            except (np.linalg.LinAlgError, RuntimeError):
                ok = False
        corner = False
        if ok and not natural:
            angle = math.acos(max(-1.0, min(1.0, float(np.dot(t_new * w, t_k)))))
            if angle > opt.max_angle:
                # a smooth curve turns less and less as the step shrinks; a non-smooth one (a
                # kink, e.g. where a friction joint starts to slip) does not: accept the step once
                # it is small and record the corner
                if ds > opt.corner_ds * opt.ds_max:
                    ok = False
                else:
                    corner = True
        if ok and natural and t_new[param_index] * t_k[param_index] < 0:
            ok = False  # Newton jumped across a fold onto the other side of the branch
        if not ok:
            ds *= 0.5
            if ds < opt.ds_min:
                if natural:
                    stop_reason = "fold"
                    special.append(SpecialPoint("fold", float(x_k[param_index]), len(X) - 1, x_k.copy(),
                                                {"note": "natural continuation cannot pass a turning point; "
                                                         "use pseudo-arclength"}))
                else:
                    stop_reason = "step_size"
                break
            continue

        reason = monitor(x_new, len(X)) if monitor is not None else None
        if reason:  # stop before fold detection: the step may have crossed what the monitor watches
            X.append(x_new)
            T.append(t_new)
            stats.append(dict(st, ds=ds, time=time.perf_counter() - t0))
            datas.append(data)
            stop_reason = f"monitor: {reason}"
            break

        if corner:
            special.append(SpecialPoint("corner", float(x_new[param_index]), len(X) - 1, x_new.copy(),
                                        {"angle": angle, "note": "the curve has a kink here (non-smooth problem)"}))
        # fold: tangent's parameter component changes sign (not on a segment where the parameter
        # is constant to round-off, e.g. a linear joint's vertical branch)
        vertical = max(abs(t_new[param_index]), abs(t_k[param_index])) * math.sqrt(w[param_index]) < 1e-9
        if opt.detect_folds and not natural and not vertical and not corner and t_new[param_index] * t_k[param_index] < 0:
            sp_ = _locate_fold(problem, data, x_k, t_k, x_new, t_new, param_index, w, opt)
            if sp_ is not None:
                sp_.index = len(X) - 1
                special.append(sp_)

        # bounds
        if opt.bounds is not None:
            lo, hi = opt.bounds
            p_new = x_new[param_index]
            if p_new < lo or p_new > hi:
                edge = lo if p_new < lo else hi
                xb, stb = _solve_at_param(problem, data, x_k, x_new, param_index, edge, opt)
                if xb is not None:
                    _, Jb = problem.evaluate(xb, data)
                    X.append(xb)
                    T.append(_null_tangent(Jb, t_k, w, problem))
                    stats.append(dict(stb, ds=ds, time=time.perf_counter() - t0))
                    datas.append(data)
                    special.append(SpecialPoint("bound", float(edge), len(X) - 1, xb))
                stop_reason = "bounds"
                break

        X.append(x_new)
        T.append(t_new)
        stats.append(dict(st, ds=ds, time=time.perf_counter() - t0))
        if update_data is not None:
            data = update_data(x_new)
        datas.append(data)
        progress.update(len(X), float(x_new[param_index]), ds)

        # closed curve
        if invariant is None:
            dist = math.sqrt(np.dot((x_new - X[0]) * w, x_new - X[0]))
            max_dist = max(max_dist, dist)
            back = len(X) > 3 and max_dist > 10 * opt.close_tol and dist < max(opt.close_tol, 0.5 * ds)
        else:
            dist = float(np.linalg.norm(invariant(x_new) - inv0))
            max_dist = max(max_dist, dist)
            back = returned_to_start(dist, d_last, ds, len(X), max_dist, opt.close_tol)
        d_last = dist  # the distance of the point the next step starts from
        if back:
            closed, stop_reason = True, "closed"
            break
        # step adaptation
        if st["iterations"] <= 2:
            ds = min(opt.ds_max, ds * 1.5)
        elif st["iterations"] >= 5:
            ds = max(opt.ds_min, ds * 0.7)

    progress.close(stop_reason)
    return ContinuationResult(np.array(X), np.array(T), stats, special, stop_reason, closed, param_index, datas)


def returned_to_start(dist: float, d_prev: float | None, step: float, n_points: int, max_dist: float,
                      close_tol: float) -> bool:
    """Whether a curve compared by a time-shift invariant feature has come back to its start: the
    point is within max(close_tol, step / 2) of the start's features, or the last step passed
    the start (d_prev + dist < 1.5 step), after more than 10 points and an excursion of at least
    10 close_tol."""
    near = n_points > 10 and (dist < max(close_tol, 0.5 * step) or (d_prev is not None and dist + d_prev < 1.5 * step))
    return bool(max_dist > 10 * close_tol and near)


@dataclass
class JoinedCurve:
    """One curve from the runs of a continuation in both directions (:func:`join_runs`).

    ``parts`` pairs each run with ``remap(i, between=False)``, the position in ``x`` of its point
    i (``between=True``: of a special point that lies between points i and i + 1, e.g. a fold)."""

    x: np.ndarray
    stats: list
    data: list
    stop_reason: str
    closed: bool
    parts: list


def join_runs(runs: Sequence[ContinuationResult]) -> JoinedCurve:
    """Join one run, or two runs from the same start in opposite directions: the second run is
    reversed and put in front (the shared start point once), stop reasons "second / first"."""
    if len(runs) == 1:
        r = runs[0]
        return JoinedCurve(r.x, list(r.stats), list(r.data), r.stop_reason, r.closed, [(r, lambda i, between=False: i)])
    a, b = runs[1], runs[0]
    off = len(a.x) - 1

    def back(i, between=False):
        return max(off - i - 1, 0) if between else off - i

    return JoinedCurve(np.vstack([a.x[::-1], b.x[1:]]), a.stats[::-1] + b.stats[1:], a.data[::-1] + b.data[1:],
                       f"{a.stop_reason} / {b.stop_reason}", a.closed or b.closed,
                       [(a, back), (b, lambda i, between=False: i + off)])


def _correct_on_arc(problem, data, x_base, t_base, s, w, opt):
    c = t_base * w
    x, st, J = _correct(problem, data, x_base + s * t_base, c, float(np.dot(c, x_base)) + s, opt)
    if not st["converged"]:
        return None, None
    if J is None:
        _, J = problem.evaluate(x, data)
    return x, _null_tangent(J, t_base, w, problem)


def _locate_fold(problem, data, x0, t0, x1, t1, ip, w, opt, max_iter: int = 30):
    """Secant iteration on s -> t_p(s) along the arc from x0 (in direction t0) to the zero of t_p."""
    s1 = float(np.dot(t0 * w, x1 - x0))
    sa, fa = 0.0, t0[ip]
    sb, fb = s1, t1[ip]
    x_best, f_best = (x0, fa) if abs(fa) < abs(fb) else (x1, fb)
    for _ in range(max_iter):
        s = sb - fb * (sb - sa) / (fb - fa) if fb != fa else 0.5 * (sa + sb)
        if not (min(sa, sb) < s < max(sa, sb)):
            s = 0.5 * (sa + sb)
        x, t = _correct_on_arc(problem, data, x0, t0, s, w, opt)
        if x is None:
            break
        f = t[ip]
        if abs(f) < abs(f_best):
            x_best, f_best = x, f
        if abs(f) < 1e-10 or abs(sb - sa) < 1e-13:
            break
        if np.sign(f) == np.sign(fa):
            sa, fa = s, f
        else:
            sb, fb = s, f
    return SpecialPoint("fold", float(x_best[ip]), -1, x_best, {"tangent_param_component": float(f_best)})


def _solve_at_param(problem, data, x0, x1, ip, value, opt):
    """Solve F(x) = 0 with x[ip] = value, starting from linear interpolation between x0 and x1."""
    lam = (value - x0[ip]) / (x1[ip] - x0[ip])
    e = np.zeros(len(x0))
    e[ip] = 1.0
    x, st, _ = _correct(problem, data, x0 + lam * (x1 - x0), e, value, opt)
    return (x, st) if st["converged"] else (None, st)
