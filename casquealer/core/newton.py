"""Newton's method on square systems F(x) = 0 with a supplied Jacobian.

One implementation for every corrector of the package: the continuation engine's bordered
systems, fixed-parameter orbit solves (collocation, HB), equilibria and the Hopf system.

    x_{k+1} = x_k - lambda_k J(x_k)^{-1} F(x_k)

with lambda_k = 1, or -- with ``backtrack`` -- halved (at most 8 times) while the new residual
is not finite or exceeds 1e3 times the current one: a guard against blow-up only, not a line
search on |F| (which, for periodic orbits, pulls the iterates onto the always-present trivial
solution).
"""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from casquealer.core.linear_solve import solve_linear

__all__ = ["newton"]


def _max_abs(v: np.ndarray) -> float:
    """|v|_inf (nan if v has a nan, like np.linalg.norm; 0 for an empty v)."""
    return float(np.max(np.abs(v))) if v.size else 0.0


def newton(fun: Callable[[np.ndarray], tuple[np.ndarray, Any]], x0: np.ndarray, tol: float = 1e-10,
           max_iter: int = 20, step_tol: float | None = 1e-12,
           solve: Callable[[Any, np.ndarray], np.ndarray] | None = None, *, backtrack: bool = False,
           diverge_factor: float = 1e2, diverge_floor: float = 0.0, diverge_after: int = 3,
           max_rises: int | None = None) -> tuple[np.ndarray, dict, Any]:
    """Newton's method on a square system.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> (r, J)``, the residual and its Jacobian (any object ``solve`` accepts).
    x0 : ndarray
        Start.
    tol : float
        Converged when |r|_inf <= tol.
    max_iter : int
        Largest number of iterations.
    step_tol : float or None
        Also converged when the update is below ``step_tol * (1 + |x|_inf)`` and |r|_inf <= 1e3 tol
        (None: residual test only).
    solve : callable, optional
        ``solve(J, b)``, the linear solver (default: dense or sparse LU of J).
    backtrack : bool
        Halve a step whose residual blows up (module docstring).
    diverge_factor, diverge_floor, diverge_after : float, float, int
        Stop (not converged) when, from iteration ``diverge_after`` on,
        |r|_inf > diverge_factor * max(|r_0|_inf, diverge_floor).
    max_rises : int or None
        Stop (not converged) when |r|_inf has grown from one iteration to the next this many
        times: no longer in Newton's region of convergence (None: no such limit).

    Returns
    -------
    (x, stats, J)
        The last iterate, a dict (``converged``, ``iterations``, ``residual``,
        ``residual_history``, ``linear_solves``, ``reason``, ``time``, ``solver``) and the
        Jacobian at x (for a tangent there). Raises nothing: ``stats["converged"]`` tells.
    """
    t0 = time.perf_counter()
    solve = solve or solve_linear
    x = np.array(x0, float)
    r, J = fun(x)
    norms = [_max_abs(r)]
    converged = norms[-1] <= tol
    it, n_solves, rises, reason = 0, 0, 0, ""
    while not converged:
        if it >= max_iter:
            reason = f"no convergence in {max_iter} Newton iterations"
            break
        if not np.isfinite(norms[-1]):
            reason = "residual is not finite"
            break
        try:
            dx = solve(J, -r)
        except (np.linalg.LinAlgError, RuntimeError) as exc:
            reason = f"singular Jacobian ({exc})"
            break
        n_solves += 1
        if not np.all(np.isfinite(dx)):
            reason = "singular Jacobian (non-finite Newton step)"
            break
        lam = 1.0
        for _ in range(8 if backtrack else 1):
            x_new = x + lam * dx
            r, J = fun(x_new)
            nn = _max_abs(r)
            if not backtrack or (np.isfinite(nn) and nn < 1e3 * max(norms[-1], tol)):
                break
            lam *= 0.5
        step = lam * dx
        x = x_new
        it += 1
        rises += nn > norms[-1]
        norms.append(nn)
        small = step_tol is not None and _max_abs(step) <= step_tol * (1.0 + _max_abs(x))
        converged = norms[-1] <= tol or (small and norms[-1] <= 1e3 * tol)
        if not converged and it >= diverge_after and norms[-1] > diverge_factor * max(norms[0], diverge_floor):
            reason = "Newton diverged"
            break
        if not converged and max_rises is not None and rises >= max_rises:
            reason = f"the residual grew {max_rises} times: outside Newton's region of convergence"
            break
    stats = {"solver": "newton", "iterations": it, "linear_solves": n_solves, "residual": norms[-1],
             "residual_history": norms, "converged": bool(converged), "reason": "" if converged else reason,
             "time": time.perf_counter() - t0}
    return x, stats, J
