"""The collocation equations with one free parameter, in the form of the continuation engine.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casquealer.continuation.problem import CasadiResidual
from casquealer.core.errors import ParameterError
from casquealer.core.evaluation import BufferEvaluator
from casquealer.core.matrix_products import ProductEigen, formed_product_eigenvalues
from casquealer.periodic.collocation.condensation import CondensedSolver


# ------------------------------------------------------------------------------------------
# the residual in the form of the continuation engine
# ------------------------------------------------------------------------------------------
class CollocationProblem(CasadiResidual):
    """A :class:`~casquealer.continuation.problem.CasadiResidual` for the collocation equations
    with one free parameter; the Jacobian is a scipy CSC matrix.

    Equivalent to ``CasadiResidual(col.x, col.residual, col.data, sparse=True)`` (same residual,
    same Jacobian values), but without differentiating the whole residual symbolically: only
    the model's right-hand side and its derivatives are evaluated by CasADi (:class:`_PointEval`),
    the rest is assembled in numpy (:class:`_Assembler`). The CasADi functions of the whole
    residual (:attr:`fun`, :attr:`res_fun`) are still available, built on first access.

    Monodromy matrices: every bordered solve whose recursion succeeds yields the product of the
    interval transfer matrices at no cost; it is kept (bounded cache) for the point the Jacobian
    was evaluated at, so :meth:`monodromy` of a Jacobian evaluated again at a point whose
    tangent was just computed costs nothing. With it the cache keeps the growth of its partial
    products (the recursion's max |P_k|, at most ``CondensedSolver.GROWTH_LIMIT``), which is what
    :func:`~casquealer.core.matrix_products.formed_product_eigenvalues` needs to decide whether
    the multipliers may be taken from that product: :meth:`multipliers_at` uses the cached
    product where this is safe and otherwise evaluates the Jacobian again and takes the
    multipliers from the transfer matrices (block periodic Schur form, never forming the
    product). The transfer matrices themselves are not cached: they are N times the size of M
    (N = 80: 80 times the cache's memory), and a cached entry, coming from a recursion with
    bounded growth, rarely needs them.
    """

    #: memory for the cached monodromy matrices (a few per continuation point): at n = 6 about
    #: 70 000 entries, so that the multipliers of a branch of tens of thousands of points are
    #: never evaluated again (the cost per point stays flat in the branch's length)
    MONODROMY_CACHE_BYTES = 64 * 2 ** 20

    def __init__(self, col):
        if col.param is None:
            raise ParameterError("CollocationProblem needs collocation equations with a free parameter (param=...)")
        self._col = col
        self._core = col.core
        self._asm = col.core.assembler(col.system, "free", col.param_k)
        self.n = col.core.nY + 2
        self.m = col.core.nY + 1
        self.orbit_size = col.core.nY
        self.has_data = True
        self.sparse = True
        self._pattern = self._asm.sparsity
        self._N, self._m, self._n = col.ntst, col.ncol, col.core.n
        self._ipopt = None
        self._lazy: dict = {}
        self._mono: dict = {}
        #: entries of the monodromy cache: M (n x n), the fingerprint (32) and the growth, with the dict's overhead
        self._mono_capacity = max(4096, self.MONODROMY_CACHE_BYTES // (8 * (col.core.n ** 2 + 33) + 400))
        self._last_eval: tuple | None = None
        self._n_data = col.core.nY + len(col.core.param_names) - 1 + col.ntst  # Yref, p_other, h

    # -- the generic CasADi view, built on demand -------------------------------------------------
    def _casadi(self) -> dict:
        if not self._lazy:
            col = self._col
            x, data, r = col.x, col.data, col.residual
            J = col.core.jacobian(x)
            self._lazy.update(fun=ca.Function("F", [x, data], [r, J]), res_fun=ca.Function("r", [x, data], [r]),
                              symbols=(x, r, data))
        return self._lazy

    @property
    def fun(self) -> ca.Function:
        """CasADi function (x, data) -> (r, J) of the whole residual (row-block Jacobian)."""
        return self._casadi()["fun"]

    @property
    def res_fun(self) -> ca.Function:
        return self._casadi()["res_fun"]

    @property
    def _symbols(self):
        return self._casadi()["symbols"]

    ipopt_limited_memory = True

    def arclength_system(self):
        """[F(x, data); c . x - beta] with the supplied row-block Jacobian (see
        :meth:`CollocationCore.residual_function`), as MX symbols for the IPOPT corrector."""
        x, _, dat = self._symbols
        cs, bs = ca.SX.sym("c", self.n), ca.SX.sym("beta")
        g = self._core.residual_function(x, dat, ca.dot(cs, x) - bs, ca.vertcat(cs, bs), "g_arc")
        X, P = ca.MX.sym("x", self.n), ca.MX.sym("p", g.size1_in(1))
        return X, P, g(X, P)

    @property
    def condensed(self) -> CondensedSolver:
        """The structured solver for this Jacobian's sparsity."""
        return self._asm.condensed

    def _key(self, x: np.ndarray, data) -> int:
        """Identifies what the collocation rows of the Jacobian depend on: x and the fixed
        parameters and mesh (not the phase reference)."""
        d = np.asarray(data, float).ravel()
        return hash((np.asarray(x, float).tobytes(), d[self._core.nY:self._n_data].tobytes()))

    def _fingerprint(self, nz: np.ndarray) -> np.ndarray:
        """A few model-dependent Jacobian entries, checked when a cached monodromy is reused."""
        if not hasattr(self, "_fp_idx"):
            jf = self._asm.idx["jf"].ravel()
            self._fp_idx = jf[np.linspace(0, len(jf) - 1, min(len(jf), 32)).astype(int)]
        return nz[self._fp_idx]

    def solve_bordered(self, J: sp.csc_matrix, extra_rows: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve [J; extra_rows] dx = rhs by condensation (J as returned by :meth:`evaluate`,
        ``extra_rows`` dense, one row for one free parameter: the arclength or a fixed-parameter
        row). Falls back to a sparse LU of the bordered matrix if the condensation fails."""
        cs = self.condensed
        try:
            dx = cs.solve(J.data, rhs, extra_rows)
            if np.all(np.isfinite(dx)):
                key = getattr(J, "_cq_key", None)
                if key is not None and cs.last_monodromy is not None:
                    if len(self._mono) >= self._mono_capacity:
                        self._mono.pop(next(iter(self._mono)))
                    self._mono[key] = (cs.last_monodromy, self._fingerprint(J.data), cs.last_growth)
                return dx
        except (np.linalg.LinAlgError, RuntimeError, ValueError):
            pass
        return super().solve_bordered(J, extra_rows, rhs)

    def bordered_determinant_sign(self, J: sp.csc_matrix, extra_row: np.ndarray) -> int:
        """Sign of det [J; extra_row] from the condensation where it applies, else by sparse LU."""
        sign = self.condensed.determinant_sign(J.data, extra_row)
        return super().bordered_determinant_sign(J, extra_row) if sign is None else sign

    def monodromy(self, J: sp.csc_matrix) -> np.ndarray:
        """Monodromy matrix from the Jacobian J = evaluate(x, data)[1] at a converged point (the
        condensation of :mod:`casquealer.floquet`); ``FloquetResult.from_monodromy(M)`` turns it
        into multipliers. Free when a bordered solve with a Jacobian at the same point (e.g. the
        continuation's tangent) already produced it."""
        hit = self._mono.get(getattr(J, "_cq_key", None))
        if hit is not None and np.array_equal(hit[1], self._fingerprint(J.data)):
            return hit[0].copy()
        return self.condensed.monodromy(J.data)

    def monodromy_at(self, x: np.ndarray, data) -> np.ndarray:
        """Monodromy matrix at the point x (data: its phase reference and fixed parameters), the
        same as ``monodromy(evaluate(x, data)[1])``; without evaluating anything when a bordered
        solve at this point (the continuation's tangent) already produced it."""
        hit = self._mono.get(self._key(x, data))
        if hit is not None:
            return hit[0].copy()
        return self.monodromy(self.evaluate(x, data)[1])

    @property
    def n_states(self) -> int:
        """States of the system (the size of the monodromy matrix)."""
        return self._n

    def flow_at(self, x: np.ndarray) -> np.ndarray:
        """f(y(0)) of the orbit x: the direction along the orbit at tau = 0, the eigenvector of
        the trivial multiplier."""
        col = self._col
        if not hasattr(self, "_flow_eval"):
            self._flow_eval = BufferEvaluator(col.system.rhs)
            self._flow_p = col.system.param_vector()
        ev = self._flow_eval
        ev.args[0][:] = np.asarray(x, float)[:self._n]  # y(0) = Y_{0,0}
        ev.args[1][:] = self._flow_p
        ev.args[1][col.param_k] = float(np.asarray(x).ravel()[-1])
        ev._ev()
        return ev.res[0].copy()

    def multipliers(self, J: sp.csc_matrix, flow: np.ndarray | None = None,
                    method: str = "auto") -> tuple[np.ndarray, ProductEigen]:
        """Floquet multipliers from the Jacobian J = evaluate(x, data)[1] at a converged point
        (:meth:`CondensedSolver.multipliers`; ``method`` as for
        :func:`~casquealer.core.matrix_products.product_eigenvalues`). From the cached product
        of a bordered solve at the same point where that product is safe to use."""
        hit = self._mono.get(getattr(J, "_cq_key", None))
        if method != "periodic" and hit is not None and np.array_equal(hit[1], self._fingerprint(J.data)):
            mu, info = formed_product_eigenvalues(hit[0], hit[2], self._N, flow)
            if info.safe or method == "product":
                return mu, info
        return self.condensed.multipliers(J.data, flow, method)

    def multipliers_at(self, x: np.ndarray, data, method: str = "auto") -> tuple[np.ndarray, ProductEigen]:
        """Floquet multipliers at the point x (data: its phase reference and fixed parameters),
        with the trivial one identified by its eigenvector's alignment with :meth:`flow_at`
        (``info.trivial_index``): from the cached product of the continuation's tangent solve
        where that is safe (without evaluating anything), else from the transfer matrices of the
        Jacobian at x (:meth:`multipliers`)."""
        flow = self.flow_at(x)
        hit = self._mono.get(self._key(x, data))
        if method != "periodic" and hit is not None:
            mu, info = formed_product_eigenvalues(hit[0], hit[2], self._N, flow)
            if info.safe or method == "product":
                return mu, info
        return self.multipliers(self.evaluate(x, data)[1], flow, method)

    def residual(self, x: np.ndarray, data=None) -> np.ndarray:
        return self._asm.residual(x, data)

    def evaluate(self, x: np.ndarray, data=None):
        """(r, J) at x; the last evaluation is kept, so that evaluating the point a corrector just
        converged to again (its multipliers, a test function) costs nothing."""
        key = self._key(x, data)
        last = self._last_eval
        if (last is not None and last[0] == key and np.array_equal(last[1], x)
                and np.array_equal(last[2], np.asarray(data, float).ravel())):
            return last[3].copy(), last[4]
        r, Jnz = self._asm(x, data)
        J = self._asm.csc(1, Jnz)
        J._cq_key = key
        self._last_eval = (key, np.array(x, float), np.array(data, float).ravel(), r.copy(), J)
        return r, J
