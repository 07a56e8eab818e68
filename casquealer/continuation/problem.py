"""The residual of a continuation problem: r(x, data) and its exact Jacobian from CasADi."""

from __future__ import annotations

import casadi as ca
import numpy as np

from casquealer.core.evaluation import BufferEvaluator
from casquealer.core.ipopt import feasibility_solver, solve_feasibility
from casquealer.core.linear_solve import append_row, determinant_sign, dm_to_csc, solve_linear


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
        self._ipopt: ca.Function | None = None
        self.orbit_size = orbit_size
        self._buffer: BufferEvaluator | None = None
        self._expressions = (ins, residual, J)
        self._res_buffer: BufferEvaluator | None = None

    def solve_bordered(self, J, extra_rows: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve [J; extra_rows] dx = rhs (one dense extra row). Discretisations with structure
        (collocation) override this with a faster solver."""
        return solve_linear(append_row(J, np.ravel(extra_rows)), rhs)

    def bordered_determinant_sign(self, J, extra_row: np.ndarray) -> int:
        """Sign of det [J; extra_row] (the branch-point test function), from an LU factorisation;
        discretisations with structure (collocation) override this."""
        return determinant_sign(append_row(J, np.ravel(extra_row)))

    #: IPOPT corrector with the limited-memory Hessian (see :mod:`casquealer.core.ipopt`)
    ipopt_limited_memory = False

    def arclength_system(self):
        """Symbols (x, p, g) of the bordered system g = [F(x, data); c . x - beta] = 0 with
        p = [data, c, beta], for the IPOPT corrector."""
        x, res, dat = self._symbols
        sym = ca.SX if isinstance(x, ca.SX) else ca.MX
        cs, bs = sym.sym("c", self.n), sym.sym("beta")
        pars = ca.vertcat(cs, bs) if dat is None else ca.vertcat(dat, cs, bs)
        return x, pars, ca.vertcat(res, ca.dot(cs, x) - bs)

    def ipopt_correct(self, x_guess: np.ndarray, data, c: np.ndarray, beta: float, tol: float):
        """Solve [F(x, data); c . x - beta] = 0 with IPOPT (feasibility problem, zero objective)."""
        if self._ipopt is None:
            x, p, g = self.arclength_system()
            self._ipopt = feasibility_solver(x, p, g, tol, 100, self.ipopt_limited_memory, "corrector")
        pv = np.concatenate([c, [beta]]) if data is None else np.concatenate([np.ravel(data), c, [beta]])
        xs, st = solve_feasibility(self._ipopt, x_guess, pv)
        r = np.append(self.residual(xs, data), np.dot(c, xs) - beta)
        res_norm = float(np.linalg.norm(r, np.inf))
        return xs, {"iterations": st["iterations"], "residual": res_norm,
                    "converged": st["success"] and res_norm <= 10 * tol, "solver": "ipopt"}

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
        if self._res_buffer is None:
            self._res_buffer = BufferEvaluator(self.res_fun)
        return self._res_buffer(*self._args(x, data))[0]

    def evaluate(self, x: np.ndarray, data=None):
        """(r, J) at x; J dense ndarray or scipy CSC. The dense form through CasADi's buffer API
        (:class:`~casquealer.core.evaluation.BufferEvaluator`: no DM conversion of the inputs and
        outputs, which otherwise costs more than the evaluation of a small HB residual)."""
        if not self.sparse:
            if self._buffer is None:
                ins, r, J = self._expressions
                self._buffer = BufferEvaluator(ca.Function("F_dense", ins, [r, ca.densify(J)]))
            r, Jnz = self._buffer(*self._args(x, data))
            return r, Jnz.reshape(self.n, self.m).T   # column-major nonzeros of the dense (m, n) Jacobian
        r, J = self.fun(*self._args(x, data))
        r = np.asarray(r).ravel()
        J = J.tocsc() if hasattr(J, "tocsc") else dm_to_csc(J)
        return r, J
