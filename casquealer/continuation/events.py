"""Events on a continued curve: folds (located by a secant on the tangent's parameter
component, the located point corrected to a tighter tolerance), parameter bounds (the point on
the bound solved exactly), the return to the start of a closed curve.

The fold's parameter value is more sensitive to the corrector's residual than an ordinary point:
a residual r moves it by about kappa |r| with kappa = |psi|_1 / |psi . F_p| (psi the left null
vector of F_x there), which for collocation grows with the number of mesh intervals (the rows are
h-scaled differences, so a row residual r is an ODE defect r / h). The located point is therefore
corrected once more to ``FOLD_TOL_FACTOR`` times the corrector tolerance.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from casquealer.continuation.corrector import correct, null_tangent
from casquealer.continuation.results import SpecialPoint
from casquealer.core.linear_solve import append_row, determinant_sign


def returned_to_start(dist: float, d_prev: float | None, step: float, n_points: int, max_dist: float,
                      close_tol: float, min_points: int = 10) -> bool:
    """Whether a curve has come back to its start (``dist``: the new point's distance from the
    start, in the arclength norm or, for periodic orbits, in time-shift invariant features;
    ``d_prev``: the previous point's): the point is within max(close_tol, step / 2) of the start,
    or the last step passed the start (d_prev + dist < 1.5 step: the start lies between two
    points more than step / 2 from it), after more than ``min_points`` points and an excursion of
    at least 10 close_tol."""
    near = n_points > min_points and (dist < max(close_tol, 0.5 * step)
                                      or (d_prev is not None and dist + d_prev < 1.5 * step))
    return bool(max_dist > 10 * close_tol and near)


#: the located fold is corrected to this fraction of the corrector tolerance (module docstring)
FOLD_TOL_FACTOR = 1e-3


def _correct_on_arc(problem, data, x_base, t_base, s, w, opt, guess=None):
    c = t_base * w
    x_guess = x_base + s * t_base if guess is None else guess
    x, st, J = correct(problem, data, x_guess, c, float(np.dot(c, x_base)) + s, opt)
    if not st["converged"]:
        return None, None, st
    if J is None:
        _, J = problem.evaluate(x, data)
    return x, null_tangent(J, t_base, w, problem), st


def locate_fold(problem, data, x0, t0, x1, t1, ip, w, opt, max_iter: int = 30):
    """Secant iteration on s -> t_p(s) along the arc from x0 (in direction t0) to the zero of t_p;
    the best point is then corrected to ``FOLD_TOL_FACTOR`` times the tolerance (module docstring)."""
    s1 = float(np.dot(t0 * w, x1 - x0))
    sa, fa = 0.0, t0[ip]
    sb, fb = s1, t1[ip]
    x_best, f_best = (x0, fa) if abs(fa) < abs(fb) else (x1, fb)
    res_best, s_best = float("nan"), None
    for _ in range(max_iter):
        s = sb - fb * (sb - sa) / (fb - fa) if fb != fa else 0.5 * (sa + sb)
        if not (min(sa, sb) < s < max(sa, sb)):
            s = 0.5 * (sa + sb)
        x, t, st = _correct_on_arc(problem, data, x0, t0, s, w, opt)
        if x is None:
            break
        f = t[ip]
        if abs(f) < abs(f_best):
            x_best, f_best, res_best, s_best = x, f, float(st["residual"]), s
        if abs(f) < 1e-10 or abs(sb - sa) < 1e-13:
            break
        if np.sign(f) == np.sign(fa):
            sa, fa = s, f
        else:
            sb, fb = s, f
    if s_best is not None:
        tight = replace(opt, newton_tol=opt.newton_tol * FOLD_TOL_FACTOR)
        x, t, st = _correct_on_arc(problem, data, x0, t0, s_best, w, tight, guess=x_best)
        if x is not None and float(st["residual"]) <= res_best:
            x_best, f_best, res_best = x, t[ip], float(st["residual"])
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


def vertex_at_fold(problem, data, x0, t0, x1, t1, fold, w, opt, rel: float = 1e-2) -> bool:
    """Whether a located fold is the vertex of a pitchfork (another branch crosses the curve at the
    turn): det [F_x; t^T W] changes sign between the points at arclength -+ delta from the fold
    along its own tangent (delta = ``rel`` times the step). A sign change between the step's ends
    alone is not enough: the step may also hold a branch point away from the fold. Falls back to
    the ends when the fold's tangent or a point next to it cannot be computed."""
    if not crossing_branch(problem, data, x0, t0, x1, t1, w):
        return False
    xf = fold.x
    delta = rel * abs(float(np.dot(t0 * w, x1 - x0)))
    try:
        _, Jf = problem.evaluate(xf, data)
        tf = null_tangent(Jf, t0, w, problem)
    except (np.linalg.LinAlgError, RuntimeError):
        return True
    near = []
    for s in (-delta, delta):
        x, t, _ = _correct_on_arc(problem, data, xf, tf, s, w, opt)
        if x is None:
            return True
        near.append((x, t))
    (xa, ta), (xb, tb) = near
    return crossing_branch(problem, data, xa, ta, xb, tb, w)


def solve_at_param(problem, data, x0, x1, ip, value, opt):
    """Solve F(x) = 0 with x[ip] = value, starting from linear interpolation between x0 and x1."""
    lam = (value - x0[ip]) / (x1[ip] - x0[ip])
    e = np.zeros(len(x0))
    e[ip] = 1.0
    x, st, _ = correct(problem, data, x0 + lam * (x1 - x0), e, value, opt)
    return (x, st) if st["converged"] else (None, st)
