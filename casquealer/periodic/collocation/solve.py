"""Fixed-parameter solves of the collocation equations: Newton with the condensed solver, IPOPT."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse.linalg as spla

from casquealer.core.errors import ConvergenceError
from casquealer.core.evaluation import BufferEvaluator
from casquealer.core.ipopt import solve_feasibility
from casquealer.core.newton import newton
from casquealer.periodic.collocation.condensation import CondensedSolver
from casquealer.periodic.collocation.residual import CollocationCore

SOLVERS = ("newton", "ipopt")


DEFAULT_SOLVER = "newton"


# ------------------------------------------------------------------------------------------
# Newton's method with backtracking on the sparse exact Jacobian
# ------------------------------------------------------------------------------------------
def _linear_solve(ev: BufferEvaluator, cs: "CondensedSolver | None", Jnz: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Newton step: condensation (fast), else sparse LU of the full Jacobian."""
    if cs is not None:
        try:
            dx = cs.solve(Jnz, rhs)
            if np.all(np.isfinite(dx)):
                return dx
        except (np.linalg.LinAlgError, RuntimeError, ValueError):
            pass
    return spla.splu(ev.csc(1, Jnz)).solve(rhs)


def newton_collocation(ev, x0: np.ndarray, data: np.ndarray, tol: float, max_iter: int,
                       cs: "CondensedSolver | None" = None, step_tol: float | None = None,
                       max_rises: int | None = None):
    """Newton on the fixed-parameter collocation equations ``ev(x, data) -> [r, Jacobian nonzeros]``
    with the condensed solver (:func:`casquealer.core.newton.newton` with its blow-up guard:
    full steps, halved only when the residual explodes -- a line search on |F| pulls the iterates
    towards the always-present trivial solution Y = const and makes starts from moderate guesses
    collapse onto it); ``step_tol`` and ``max_rises`` as for :func:`~casquealer.core.newton.newton`
    (default: the residual test alone, no limit on rises)."""
    x, st, _ = newton(lambda z: ev(z, data), x0, tol, max_iter, step_tol, lambda J, b: _linear_solve(ev, cs, J, b),
                      backtrack=True, diverge_factor=1e8, diverge_floor=1.0, diverge_after=1, max_rises=max_rises)
    return x, st


def solve_ipopt_fixed(core: CollocationCore, x0: np.ndarray, data: np.ndarray, tol: float, max_iter: int):
    """IPOPT on the fixed-parameter collocation equations (the square feasibility problem)."""
    t0 = time.perf_counter()
    x, st = solve_feasibility(core.ipopt_solver(tol, max_iter), x0, data)
    r = core.assembler(core.system, "fixed").residual(x, data)
    res = float(np.linalg.norm(r, np.inf))
    converged = st["success"] and res <= max(tol, 1e-9)
    return x, {"solver": "ipopt", "iterations": st["iterations"], "residual": res, "converged": converged,
               "return_status": st["return_status"],
               "reason": "" if converged else f"IPOPT: {st['return_status'] or '?'}", "time": time.perf_counter() - t0}


def check_orbit_solution(Y: np.ndarray, T: float, label: str, trivial_tol: float) -> None:
    if not (np.isfinite(T) and T > 0):
        raise ConvergenceError(f"{label} converged to a non-positive period T = {T:.6g}: not a periodic orbit")
    flat = Y.reshape(-1, Y.shape[-1])
    spread = float(np.max(flat.max(axis=0) - flat.min(axis=0)))
    scale = max(1.0, float(np.max(np.abs(flat.mean(axis=0)))))
    if spread < trivial_tol * scale:
        raise ConvergenceError(f"{label} collapsed to an equilibrium (largest peak-to-peak range {spread:.2e}): "
                               f"trivial solution rejected; start closer to the orbit or further from the Hopf point")
