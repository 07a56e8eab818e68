"""Solver-agnostic continuation of one-dimensional solution curves F(x) = 0, F: R^n -> R^(n-1).

The unknown vector x holds the state of the discretisation (HB coefficients, a collocation
mesh, a Hopf eigenvector, ...) and the continuation parameter(s). The engine knows nothing
of what x means: it needs the residual and its Jacobian (exact, from CasADi), the index of
the parameter in x, and optionally per-component weights for the arclength norm.

Pseudo-arclength (Keller): from a point x_k with unit tangent t_k, predict x_p = x_k + ds t_k
(``options.predictor="quadratic"``: plus ds^2 / 2 kappa_k, kappa_k = (t_k - t_{k-1}) / h_k the
change of the unit tangent over the last step of weighted length h_k, i.e. the curve's second
derivative, so that the prediction is the curve's second-order Taylor polynomial: Allgower &
Georg, *Introduction to Numerical Continuation Methods*, SIAM 2003, ch. 6) and correct with
Newton's method on

    F(x) = 0,      t_k . W (x - x_p) = 0,

then take the new tangent as the null vector of dF/dx oriented along t_k. The step length
adapts to the Newton iteration count and to the angle between successive tangents. A fold
(turning point in the parameter) is a sign change of the parameter component of the tangent;
it is located by a secant iteration on that component along the curve. A turning point across
which det [dF/dx; t^T W] also changes sign is a branch point instead (another branch crosses
the curve there: the vertex of a pitchfork), AUTO-07p's branch-point test.

Natural-parameter continuation (paper Fig. C.11) is available with ``method="natural"``:
the parameter is stepped and fixed, the rest solved by Newton from the previous point
(tangent predictor); it stops with ``stop_reason="fold"`` when the curve turns back.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import numpy as np

from casquealer.continuation.corrector import correct, initial_tangent, null_tangent
from casquealer.continuation.events import locate_fold, returned_to_start, solve_at_param, vertex_at_fold
from casquealer.continuation.options import ContinuationOptions
from casquealer.continuation.problem import CasadiResidual
from casquealer.continuation.progress import Progress
from casquealer.continuation.results import ContinuationResult, SpecialPoint
from casquealer.core import interrupt
from casquealer.core.errors import ConvergenceError

__all__ = ["continue_curve"]


def continue_curve(problem: CasadiResidual, x0: np.ndarray, param_index: int, *, direction: float = 1.0,
                   tangent: np.ndarray | None = None, options: ContinuationOptions | None = None,
                   weights: np.ndarray | None = None, data: Any = None,
                   update_data: Callable[[np.ndarray], Any] | None = None,
                   monitor: Callable[[np.ndarray, int], str | None] | None = None,
                   start_index: int | None = None, start_row: np.ndarray | None = None,
                   start_check: Callable[[np.ndarray], str | None] | None = None,
                   accept: Callable[[np.ndarray, np.ndarray], bool] | None = None,
                   invariant: Callable[[np.ndarray], np.ndarray] | None = None,
                   rescale: Callable[[np.ndarray], np.ndarray] | None = None) -> ContinuationResult:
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
    rescale : callable, optional
        ``rescale(x) -> weights``: the arclength weights at each accepted point (a norm scaled to
        the solution, e.g. relative to the orbit's size); the tangent is renormalised in them.
        Default: ``weights`` throughout.
    """

    run = _CurveRun(problem, param_index, (options or ContinuationOptions()).resolved(), weights, data, update_data, monitor,
                    accept, invariant, rescale)
    run.start(np.asarray(x0, float), direction, tangent, start_index, start_row, start_check)
    while len(run.X) < run.opt.max_steps and run.step():
        pass
    run.progress.close(run.stop_reason)
    return run.result()


class _CurveRun:
    """The state of one :func:`continue_curve` run and its steps: start, predict-correct, accept,
    events (monitor, corner, fold, bound), store, closed curve, step adaptation."""

    def __init__(self, problem, param_index, opt, weights, data, update_data, monitor, accept, invariant, rescale=None):
        if opt.method not in ("arclength", "natural"):
            raise ValueError(f"unknown continuation method {opt.method!r}")
        if opt.solver not in ("newton", "ipopt"):
            raise ValueError(f"unknown corrector {opt.solver!r}")
        self.problem, self.ip, self.opt = problem, param_index, opt
        n = problem.n
        self.w = np.ones(n) if weights is None else np.asarray(weights, float)
        self.rescale = rescale
        self._turns: dict = {}  # angles of the steps refused for turning too much, from the current point
        self.data, self.update_data, self.monitor, self.accept, self.invariant = data, update_data, monitor, accept, invariant
        self.progress = Progress(opt.label, opt.max_steps, opt.progress)
        self.natural = opt.method == "natural"
        self.e_p = np.zeros(n)
        self.e_p[param_index] = 1.0
        self.special: list[SpecialPoint] = []
        self.ds = opt.ds
        self.stop_reason, self.closed = "max_steps", False
        self.max_dist = 0.0
        self._curved = False  # the last prediction had the quadratic term (step adaptation)
        self.d_last = 0.0  # distance of the last accepted point from the start (0 for the start itself)

    # -- start ---------------------------------------------------------------------------------
    def start(self, x0, direction, tangent, start_index, start_row, start_check):
        """Correct the start with one component (or a functional) held fixed, then its tangent."""
        t_start = time.perf_counter()
        problem, opt, w, n = self.problem, self.opt, self.w, self.problem.n
        i0 = self.ip if start_index is None else start_index
        if start_row is None:
            e_0 = np.zeros(n)
            e_0[i0] = 1.0
        else:
            e_0 = np.asarray(start_row, float)
        x, st, J = correct(problem, self.data, x0, e_0, float(np.dot(e_0, x0)), opt, 4 * opt.newton_max_iter)
        if not st["converged"]:
            raise ConvergenceError(
                f"{opt.label}: the start point did not converge (|F| = {st['residual']:.2e} after {st['iterations']} "
                f"iterations)")
        if start_check is not None:
            reason = start_check(x)
            if reason:
                raise ConvergenceError(f"{opt.label}: {reason}")
        if J is None:  # IPOPT corrector: evaluate the Jacobian at the start
            _, J = problem.evaluate(x, self.data)
        if self.rescale is not None:
            self.w = w = np.asarray(self.rescale(x), float)
        if tangent is None and start_row is not None:
            rhs = np.zeros(n)
            rhs[-1] = 1.0
            t = problem.solve_bordered(J, e_0, rhs)  # the tangent along which c . x grows
            t = t / math.sqrt(np.dot(t * w, t)) * (1 if direction >= 0 else -1)
        elif tangent is None:
            t = initial_tangent(J, i0, direction, w, problem)
        else:
            t = null_tangent(J, np.asarray(tangent, float), w, problem)
            if np.dot(t, tangent) < 0:
                t = -t
        if self.update_data is not None:
            self.data = self.update_data(x)
        self.X, self.T = [x], [t]
        self.stats, self.datas = [dict(st, ds=0.0, time=time.perf_counter() - t_start)], [self.data]
        self.inv0 = self.invariant(x) if self.invariant is not None else None

    # -- one step --------------------------------------------------------------------------------
    def step(self) -> bool:
        """One predictor-corrector step; False when the run ends."""
        interrupt.check()
        x_k, t_k = self.X[-1], self.T[-1]
        t0 = time.perf_counter()
        if self.natural and abs(t_k[self.ip]) < 1e-12:
            self.stop_reason = "fold"
            return False
        x_new, st, t_new, corner, angle = self._predict_correct(x_k, t_k)
        if x_new is None:
            return self._refuse(x_k)
        reason = self.monitor(x_new, len(self.X)) if self.monitor is not None else None
        if reason:  # stop before fold detection: the step may have crossed what the monitor watches
            self._store(x_new, t_new, st, t0, update=False)
            self.stop_reason = f"monitor: {reason}"
            return False
        if corner:
            self.special.append(SpecialPoint("corner", float(x_new[self.ip]), len(self.X) - 1, x_new.copy(),
                                             {"angle": angle, "note": "the curve has a kink here (non-smooth problem)"}))
        self._detect_fold(x_k, t_k, x_new, t_new, corner)
        if self._crossed_bound(x_k, t_k, x_new, t0):
            return False
        self._store(x_new, t_new, st, t0)
        self.progress.update(len(self.X), float(x_new[self.ip]), self.ds)
        if self._back_at_start(x_new):
            self.closed, self.stop_reason = True, "closed"
            return False
        self._adapt(st["iterations"])
        return True

    def _predict_correct(self, x_k, t_k):
        """(x_new, stats, tangent, corner, angle) of an acceptable step, or x_new = None."""
        problem, opt, ds, ip = self.problem, self.opt, self.ds, self.ip
        if self.natural:
            x_pred = x_k + t_k * (ds * np.sign(t_k[ip]) / t_k[ip])
            x_new, st, J = correct(problem, self.data, x_pred, self.e_p, float(x_pred[ip]), opt)
        else:
            x_pred = self._prediction(x_k, t_k, ds)
            c = t_k * self.w
            x_new, st, J = correct(problem, self.data, x_pred, c, float(np.dot(c, x_pred)), opt)
        if not st["converged"] or (self.accept is not None and not self.accept(x_k, x_new)):
            return None, st, None, False, 0.0
        if J is None:  # IPOPT corrector: evaluate the Jacobian at the new point
            _, J = problem.evaluate(x_new, self.data)
        try:
            t_new = null_tangent(J, t_k, self.w, problem)
        except (np.linalg.LinAlgError, RuntimeError):
            return None, st, None, False, 0.0
        corner, angle = False, 0.0
        if not self.natural:
            angle = math.acos(max(-1.0, min(1.0, float(np.dot(t_new * self.w, t_k)))))
            if angle > opt.max_angle:
                # a smooth curve turns less and less as the step shrinks (the angle halves with the
                # step); a non-smooth one (a kink, e.g. where a friction joint starts to slip) does
                # not: once the step is small and halving it no longer reduces the angle, accept
                # the step and record the corner
                turns = self._turns.get(id(x_k), [])
                self._turns = {id(x_k): turns + [angle]}
                if ds > opt.corner_ds * opt.ds_max or len(turns) < 2 or angle < 0.7 * turns[-1]:
                    return None, st, None, False, angle
                corner = True
        elif t_new[ip] * t_k[ip] < 0:
            return None, st, None, False, 0.0  # Newton jumped across a fold onto the other side of the branch
        return x_new, st, t_new, corner, angle

    def _prediction(self, x_k: np.ndarray, t_k: np.ndarray, ds: float) -> np.ndarray:
        """x_k + ds t_k, plus ds^2 / 2 (t_k - t_{k-1}) / h_k with the quadratic predictor (module
        docstring) where the last step exists in this run and turned by at most ``max_angle``."""
        x_pred = x_k + ds * t_k
        self._curved = False
        if self.opt.predictor != "quadratic" or len(self.X) < 2:
            return x_pred
        d, t_m, w = x_k - self.X[-2], self.T[-2], self.w
        h = math.sqrt(float(np.dot(d * w, d)))
        if h > 0 and float(np.dot(t_k * w, t_m)) >= math.cos(self.opt.max_angle):
            x_pred += (0.5 * ds * ds / h) * (t_k - t_m)
            self._curved = True
        return x_pred

    def _refuse(self, x_k) -> bool:
        """A refused step: halve ds; below ds_min the run ends (natural continuation: at a fold)."""
        self.ds *= 0.5
        if self.ds >= self.opt.ds_min:
            return True
        if self.natural:
            self.stop_reason = "fold"
            self.special.append(SpecialPoint("fold", float(x_k[self.ip]), len(self.X) - 1, x_k.copy(),
                                             {"note": "natural continuation cannot pass a turning point; "
                                                      "use pseudo-arclength"}))
        else:
            self.stop_reason = "step_size"
        return False

    def _detect_fold(self, x_k, t_k, x_new, t_new, corner):
        """A fold: the tangent's parameter component changes sign (not on a segment where the
        parameter is constant to round-off, e.g. a linear joint's vertical branch)."""
        ip = self.ip
        vertical = max(abs(t_new[ip]), abs(t_k[ip])) * math.sqrt(self.w[ip]) < 1e-9
        if self.opt.detect_folds and not self.natural and not vertical and not corner and t_new[ip] * t_k[ip] < 0:
            sp_ = locate_fold(self.problem, self.data, x_k, t_k, x_new, t_new, ip, self.w, self.opt)
            if sp_ is not None:
                sp_.index = len(self.X) - 1
                if vertex_at_fold(self.problem, self.data, x_k, t_k, x_new, t_new, sp_, self.w, self.opt):
                    sp_.kind = "branch_point"
                    sp_.info["vertex"] = True
                    sp_.info["note"] = ("the curve turns where another branch crosses it (the vertex of a pitchfork): "
                                        "det [F_x; t^T W] changes sign across the turn")
                self.special.append(sp_)

    def _crossed_bound(self, x_k, t_k, x_new, t0) -> bool:
        """A step past a parameter bound ends the run on the bound (solved exactly there)."""
        if self.opt.bounds is None:
            return False
        lo, hi = self.opt.bounds
        p_new = x_new[self.ip]
        if lo <= p_new <= hi:
            return False
        edge = lo if p_new < lo else hi
        xb, stb = solve_at_param(self.problem, self.data, x_k, x_new, self.ip, edge, self.opt)
        if xb is not None:
            _, Jb = self.problem.evaluate(xb, self.data)
            self._store(xb, null_tangent(Jb, t_k, self.w, self.problem), stb, t0, update=False)
            self.special.append(SpecialPoint("bound", float(edge), len(self.X) - 1, xb, residual=float(stb["residual"])))
        self.stop_reason = "bounds"
        return True

    def _store(self, x, t, st, t0, update=True):
        if self.rescale is not None:  # the norm at the new point; the tangent renormalised in it
            self.w = np.asarray(self.rescale(x), float)
            t = t / math.sqrt(np.dot(t * self.w, t))
        self.X.append(x)
        self.T.append(t)
        self.stats.append(dict(st, ds=self.ds, time=time.perf_counter() - t0))
        if update and self.update_data is not None:
            self.data = self.update_data(x)
        self.datas.append(self.data)

    def _back_at_start(self, x_new) -> bool:
        """The curve has closed: back at the start point (or its invariant features)."""
        opt, w = self.opt, self.w
        if self.invariant is None:
            dist = math.sqrt(np.dot((x_new - self.X[0]) * w, x_new - self.X[0]))
            self.max_dist = max(self.max_dist, dist)
            back = returned_to_start(dist, self.d_last, self.ds, len(self.X), self.max_dist, opt.close_tol, min_points=3)
        else:
            dist = float(np.linalg.norm(self.invariant(x_new) - self.inv0))
            self.max_dist = max(self.max_dist, dist)
            back = returned_to_start(dist, self.d_last, self.ds, len(self.X), self.max_dist, opt.close_tol)
        self.d_last = dist  # the distance of the point the next step starts from
        return bool(back)

    def _adapt(self, iterations: int):
        """Step adaptation to the corrector's iteration count: grown by 1.5 after at most 2
        iterations, shrunk by 0.7 after 5 or more. After a quadratic prediction both thresholds are
        one iteration lower: its smaller error saves the corrector about an iteration on the same
        step, and the step is to follow the curve as closely as with the tangent predictor (the
        count measures how fast the curve departs from the prediction)."""
        shift = 1 if self._curved else 0
        if iterations <= 2 - shift:
            self.ds = min(self.opt.ds_max, self.ds * 1.5)
        elif iterations >= 5 - shift:
            self.ds = max(self.opt.ds_min, self.ds * 0.7)

    def result(self) -> ContinuationResult:
        return ContinuationResult(np.array(self.X), np.array(self.T), self.stats, self.special, self.stop_reason,
                                  self.closed, self.ip, self.datas)
