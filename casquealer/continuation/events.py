"""Events on a continued curve: folds (located by a secant on the tangent's parameter
component), parameter bounds (the point on the bound solved exactly), the return to the start
of a closed curve.
"""

from __future__ import annotations

import numpy as np

from casquealer.continuation.corrector import correct, null_tangent
from casquealer.continuation.results import SpecialPoint
from casquealer.core.linear_solve import append_row, determinant_sign


def returned_to_start(dist: float, d_prev: float | None, step: float, n_points: int, max_dist: float,
                      close_tol: float) -> bool:
    """Whether a curve compared by a time-shift invariant feature has come back to its start: the
    point is within max(close_tol, step / 2) of the start's features, or the last step passed
    the start (d_prev + dist < 1.5 step), after more than 10 points and an excursion of at least
    10 close_tol."""
    near = n_points > 10 and (dist < max(close_tol, 0.5 * step) or (d_prev is not None and dist + d_prev < 1.5 * step))
    return bool(max_dist > 10 * close_tol and near)


def _correct_on_arc(problem, data, x_base, t_base, s, w, opt):
    c = t_base * w
    x, st, J = correct(problem, data, x_base + s * t_base, c, float(np.dot(c, x_base)) + s, opt)
    if not st["converged"]:
        return None, None, st
    if J is None:
        _, J = problem.evaluate(x, data)
    return x, null_tangent(J, t_base, w, problem), st


def locate_fold(problem, data, x0, t0, x1, t1, ip, w, opt, max_iter: int = 30):
    """Secant iteration on s -> t_p(s) along the arc from x0 (in direction t0) to the zero of t_p."""
    s1 = float(np.dot(t0 * w, x1 - x0))
    sa, fa = 0.0, t0[ip]
    sb, fb = s1, t1[ip]
    x_best, f_best = (x0, fa) if abs(fa) < abs(fb) else (x1, fb)
    res_best = float("nan")
    for _ in range(max_iter):
        s = sb - fb * (sb - sa) / (fb - fa) if fb != fa else 0.5 * (sa + sb)
        if not (min(sa, sb) < s < max(sa, sb)):
            s = 0.5 * (sa + sb)
        x, t, st = _correct_on_arc(problem, data, x0, t0, s, w, opt)
        if x is None:
            break
        f = t[ip]
        if abs(f) < abs(f_best):
            x_best, f_best, res_best = x, f, float(st["residual"])
        if abs(f) < 1e-10 or abs(sb - sa) < 1e-13:
            break
        if np.sign(f) == np.sign(fa):
            sa, fa = s, f
        else:
            sb, fb = s, f
    return SpecialPoint("fold", float(x_best[ip]), -1, x_best, {"tangent_param_component": float(f_best)},
                        residual=res_best)


def crossing_branch(problem, data, x0, t0, x1, t1, w) -> bool:
    """Whether the branch-point test function det [F_x(x); t^T W] changes sign between two points of
    the curve (with their tangents): it vanishes at a simple branch point, not at a fold."""
    signs = []
    for x, t in ((x0, t0), (x1, t1)):
        _, J = problem.evaluate(x, data)
        row = np.asarray(t) * w
        sign_of = getattr(problem, "bordered_determinant_sign", None)
        signs.append(sign_of(J, row) if sign_of is not None else determinant_sign(append_row(J, row)))
    return signs[0] * signs[1] < 0


def solve_at_param(problem, data, x0, x1, ip, value, opt):
    """Solve F(x) = 0 with x[ip] = value, starting from linear interpolation between x0 and x1."""
    lam = (value - x0[ip]) / (x1[ip] - x0[ip])
    e = np.zeros(len(x0))
    e[ip] = 1.0
    x, st, _ = correct(problem, data, x0 + lam * (x1 - x0), e, value, opt)
    return (x, st) if st["converged"] else (None, st)
