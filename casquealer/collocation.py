"""Orthogonal collocation for periodic orbits of any :class:`~casquealer.system.System`.

The orbit of y' = f(y, p) with unknown period T is sought in normalised time tau = t / T on
[0, 1], where it satisfies

    dy/dtau = T f(y, p),        y(1) = y(0),        int_0^1 <y(tau), y_ref'(tau)> dtau = 0.

The last condition is AUTO's integral phase condition: it fixes the time shift of the orbit
relative to a reference orbit y_ref (the previous solution or the initial guess).

Discretisation
--------------
The mesh 0 = tau_0 < tau_1 < ... < tau_N = 1 (``ntst`` = N intervals, uniform or given) has
interval lengths h_i. On interval i the orbit is the polynomial of degree m (``ncol``)

    y(tau_i + h_i s) = sum_{k=0}^{m} Y_{i,k} l_k(s),     s in [0, 1],

with l_k the Lagrange basis on the nodes s_0 = 0 < s_1 < ... < s_m, where s_1..s_m are the m
Gauss-Legendre points (``scheme="gauss"``, superconvergent: error O(h^{2m}) at the mesh points)
or the Radau IIA points (``scheme="radau"``, s_m = 1, order 2m - 1), from
``casadi.collocation_points``. The equations are

    collocation   sum_k Y_{i,k} l_k'(s_j) - h_i T f(Y_{i,j}, p) = 0,   j = 1..m,
    continuity    sum_k Y_{i,k} l_k(1) - Y_{i+1,0} = 0,   (Y_{N,0} := Y_{0,0}: periodicity)
    phase         sum_i sum_j w_j <Y_{i,j}, sum_k Yref_{i,k} l_k'(s_j)> = 0,

where w_j are the quadrature weights of the collocation points (the h_i of the quadrature and
the 1/h_i of the derivative cancel). That is N(m+1)n + 1 equations for the N(m+1)n values Y
and T: a square system at fixed parameters; one equation short (a curve) when a parameter
is free.

Unknown layout
--------------
``x = [Y_{0,0}, Y_{0,1}, ..., Y_{0,m}, Y_{1,0}, ..., Y_{N-1,m}, T, param]``, each Y_{i,k} a block
of n states: the value of state s at node k of interval i is ``x[(i*(m+1) + k)*n + s]``. T is
``x[N(m+1)n]`` and the free parameter (continuation form only) is ``x[-1]``. The data vector
of the continuation form is ``[Yref (same layout as Y), the other parameters (in
System.param_names order without the free one), h (N interval lengths)]``.

What evaluates the residual is built once per (system structure, ntst, ncol, scheme) and
cached in ``system._shared`` (shared by all parameter variants of a model): parameters, the
reference orbit and the mesh are inputs, so changing any of them (continuation, mesh
adaptation) never rebuilds anything.

Jacobian and linear algebra
---------------------------
The Newton route never differentiates the whole residual symbolically. Everything except the
model is linear in the node values with the constant tables of the scheme, so one flat CasADi
function evaluates f, the nonzeros of df/dy and df/dp_k at the N m collocation points
(:class:`_PointEval`, buffer API; optionally JIT-compiled, ``CASQUEALER_JIT=1``) and numpy
assembles residual and Jacobian (:class:`_Assembler`): the linear part of the residual is a
CSR product whose rows add their terms in the order of the symbolic residual, and the
Jacobian has a fixed pattern whose constant entries are a template and whose model entries
are written into it by index. Residual and Jacobian agree with CasADi's Jacobian of the
symbolic residual (tests/test_collocation.py compares them; bitwise in our checks), which is
built on demand (``_Core.residual``, ``CollocationProblem.fun``) for IPOPT. (``ca.jacobian`` of the
whole residual is slow here -- 7 s at N = 40, 30 s at N = 80 for the brake model: the dense
phase row and T/parameter columns defeat CasADi's colouring -- hence the row-block Jacobian
:meth:`_Core.jacobian` for that route.) Newton steps are solved by :class:`CondensedSolver`:
the inner collocation values are eliminated interval by interval (batched dense solves) and
the remaining cyclic block-bidiagonal bordered system in the mesh values is solved by a
stable-when-bounded recursion (a doubling scan of the interval transfer maps; sparse LU with
pivoting as fallback). States whose right-hand side depends on none of them (the
displacements of a mechanical system) are eliminated first with a precomputed inverse, so
only an m (n - |K|) Schur complement is factorised per interval (brake: 12 x 12 instead of
24 x 24). The product of the interval transfer matrices -- the monodromy matrix of
:mod:`casquealer.floquet` -- is a by-product of every solve, kept for the point it was
computed at (:meth:`CollocationProblem.monodromy_at`).

Cost per Newton iteration, brake model, N = 80, m = 4 (2-core machine, in a branch run):
evaluation ~0.28 ms (of which the CasADi point function 0.085 ms, 0.05 ms JIT-compiled), the
condensed bordered solve ~0.74 ms (of which 0.26 ms in the batched 12 x 12 LAPACK solves, the
rest numpy call overhead); the Fig. 6 branch (about 740 points) takes about 4 ms per point
with Floquet multipliers, 3.4 s end to end, against 10-12 ms per point before this structure
(``benchmarks/bench_collocation.py``).

Solvers -- measurement (2-core machine shared with other jobs, casadi 3.8.2, warm caches,
median of 5 solves from the converged orbit with states scaled by 1.02 and period by 1.01,
|F|_inf <= 1e-10, solver time only; ``python -m casquealer.collocation``):

    ============================  ======================  ===================================
    problem                       Newton (condensation)   IPOPT (feasibility, f = 0, L-BFGS)
    ============================  ======================  ===================================
    Van der Pol, N=40, m=4        0.95 ms, 3 iterations   5.6 ms, 3 iterations
    Van der Pol, N=80, m=4        1.2 ms, 3 iterations    10 ms, 3 iterations
    brake (poly), N=40, m=4       1.8 ms, 3 iterations    35 ms, 3 iterations
    brake (poly), N=80, m=4       2.7 ms, 3 iterations    90 ms, 3 iterations
    ============================  ======================  ===================================

One-off costs per (model structure, N, m): the Newton route's point function and assembler
0.02-0.05 s; the symbolic residual 0.1-0.26 s and the IPOPT solver (first call) 0.1-0.5 s,
only when IPOPT is used. Newton is the default; IPOPT
solves the same feasibility problem (the primal step of a square equality-constrained
problem does not depend on the Hessian, hence the limited-memory option; its constraint
Jacobian is the row-block one passed as ``custom_jacobian``) and is kept as an option.
Newton takes full steps and backtracks only against blow-up: a line search on |F| pulls the
iterates onto the always-present trivial solution (Y = equilibrium), which was observed to
make starts from half-amplitude guesses collapse.

Mesh adaptation (``adapt=k``) re-distributes the mesh k times so that h_i^{m+1} |y^{(m+1)}| is
equidistributed (de Boor): |y^{(m+1)}| on each interval is estimated from the jumps of the
piecewise-constant m-th derivative of the collocation polynomials between neighbouring
intervals (as AUTO does), the new mesh equidistributes the integral of |y^{(m+1)}|^{1/(m+1)},
and the orbit is re-interpolated onto it and solved again. Measured on the relaxation
oscillation of Van der Pol at mu = 5 with N = 40, m = 4: period error 3e-3 on the uniform
mesh, 3e-8 after one pass; further passes do not improve it (1e-7..2e-7, the estimate is
noisy), so ``adapt=1`` is the useful setting.
"""

from __future__ import annotations

import functools
import math
import os
import time
from typing import TYPE_CHECKING, Any, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack as _lapack

from .continuation import CasadiResidual
from .errors import ConvergenceError, ParameterError
from .orbit import PeriodicOrbit
from .system import System

if TYPE_CHECKING:  # pragma: no cover
    from .linear import HopfPoint

__all__ = ["CollocationTable", "collocation_table", "CondensedSolver", "Collocation", "CollocationProblem",
           "periodic_orbit", "orbit_nodes", "node_times", "adapt_mesh", "initial_orbit_from_hopf", "benchmark_solvers"]

SCHEMES = {"gauss": "legendre", "legendre": "legendre", "radau": "radau"}
SOLVERS = ("newton", "ipopt")
DEFAULT_SOLVER = "newton"


# ------------------------------------------------------------------------------------------
# numeric tables of the scheme
# ------------------------------------------------------------------------------------------
class CollocationTable:
    """Lagrange basis tables of a collocation scheme of degree ``ncol`` on [0, 1].

    Attributes
    ----------
    nodes : ndarray (m+1,)
        s_0 = 0 followed by the m collocation points.
    D : ndarray (m+1, m)
        D[k, j] = l_k'(s_{j+1}), derivative of basis k at collocation point j.
    end : ndarray (m+1,)
        end[k] = l_k(1).
    weights : ndarray (m,)
        Quadrature weights of the collocation points (Gauss: exact to degree 2m-1).
    dm : ndarray (m+1,)
        m-th derivative of each basis polynomial (a constant).
    """

    def __init__(self, ncol: int, scheme: str = "gauss"):
        if scheme not in SCHEMES:
            raise ParameterError(f"unknown collocation scheme {scheme!r}; choose 'gauss' or 'radau'")
        if int(ncol) != ncol or not 1 <= ncol <= 9:
            raise ParameterError(f"ncol must be an integer in 1..9, got {ncol!r}")
        m = int(ncol)
        self.ncol, self.scheme = m, "radau" if scheme == "radau" else "gauss"
        c = np.array(ca.collocation_points(m, SCHEMES[scheme]), float)
        self.points = c
        self.nodes = np.r_[0.0, c]
        V = np.vander(self.nodes, m + 1, increasing=True)
        C = np.linalg.inv(V)  # l_k(s) = sum_q C[q, k] s^q
        q = np.arange(m + 1)
        self.D = np.array([[np.sum(q[1:] * C[1:, k] * s ** (q[1:] - 1)) for s in c] for k in range(m + 1)])
        self.end = C.sum(axis=0)
        self.dm = math.factorial(m) * C[m, :]
        Vc = np.vander(c, m, increasing=True)
        Cc = np.linalg.inv(Vc)
        self.weights = (Cc / (np.arange(m) + 1.0)[:, None]).sum(axis=0)

    @property
    def radau(self) -> bool:
        return self.scheme == "radau"


# ------------------------------------------------------------------------------------------
# fast evaluation of CasADi functions into preallocated numpy buffers
# ------------------------------------------------------------------------------------------
class _Evaluator:
    """Evaluate a CasADi function with the buffer API (no DM conversions); outputs are the
    nonzeros (CSC order for sparse outputs)."""

    def __init__(self, f: ca.Function):
        self.f = f
        self.buf, self._ev = f.buffer()
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.res = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))
        self.sparsity = [f.sparsity_out(i) for i in range(f.n_out())]

    def __call__(self, *args) -> list[np.ndarray]:
        for a, v in zip(self.args, args):
            a[:] = np.asarray(v, float).ravel()
        self._ev()
        return [r.copy() for r in self.res]

    def csc(self, k: int, nz: np.ndarray) -> sp.csc_matrix:
        s = self.sparsity[k]
        return sp.csc_matrix((nz, np.asarray(s.row()), np.asarray(s.colind())), shape=(s.size1(), s.size2()))


# ------------------------------------------------------------------------------------------
# structured linear solver: condensation of the inner collocation values
# ------------------------------------------------------------------------------------------
def _kinematic_states(dep: np.ndarray) -> tuple[int, ...]:
    """States whose right-hand side does not depend on any of them (structurally).

    ``dep[s, t]``: f_s depends on y_t. The chosen set K is an independent set of the
    dependency graph without self-loops (greedy, fewest neighbours first): for a mechanical
    system q' = v, v' = g(q, v) it is the displacements q. For these states the block
    d(collocation rows of K) / d(inner values of K) of every interval is the constant
    D1^T (x) I, so they can be eliminated with a precomputed inverse (:class:`CondensedSolver`).
    """
    dep = np.asarray(dep, bool)
    adj = dep | dep.T
    chosen: list[int] = []
    for s in sorted((s for s in range(dep.shape[0]) if not dep[s, s]), key=lambda s: (int(adj[s].sum()), s)):
        if not any(adj[s, t] for t in chosen):
            chosen.append(s)
    return tuple(sorted(chosen))


def _affine_prefix(C: np.ndarray) -> np.ndarray:
    """H_0 = [I, 0], H_{i+1} = A_i H_i + [0, b_i] for the affine maps C_i = [A_i, b_i] (N, n, n + c),
    by a doubling scan of the augmented matrices [[A_i, b_i], [0, I]] (log2 N batched matrix
    products instead of N small ones). Returns H, shape (N + 1, n, n + c)."""
    N, n, nc = C.shape
    Z = np.zeros((N + 1, nc, nc))
    Z[0, :n, :n] = np.eye(n)
    Z[1:, :n, :] = C
    Z[:, n:, n:] = np.eye(nc - n)
    d = 1
    while d <= N:  # Z_i <- Z_i Z_{i-d} for i >= d (Hillis-Steele); Z_0 = [I, 0] starts the chain
        Z[d:] = Z[d:] @ Z[:-d]
        d *= 2
    return Z[:, :n, :]


class CondensedSolver:
    """Solve bordered collocation systems by condensing the inner collocation unknowns.

    The Jacobian of the collocation residual (rows: N interval blocks of m n collocation and n
    continuity equations, then any further rows; columns: N interval blocks of (m+1) n node
    values, then k border columns such as T and the parameter) is split per interval into

        collocation   Bc_i dY_{i,0} + Ac_i dY_{i,in} + Zc_i dz = rc_i
        continuity    Bk_i dY_{i,0} + Ak_i dY_{i,in} + C_i dY_{i+1,0} + Zk_i dz = rk_i

    The inner values are eliminated interval by interval, dY_{i,in} = a_i + S_i dY_{i,0} + W_i dz
    (batched dense solves with Ac_i), leaving the cyclic block-bidiagonal bordered system

        (Bk_i + Ak_i S_i) dY_{i,0} + C_i dY_{i+1,0} + (Zk_i + Ak_i W_i) dz = rk_i - Ak_i a_i,
        sum_i (E0_i + Ein_i S_i) dY_{i,0} + (Ez + sum_i Ein_i W_i) dz = re - sum_i Ein_i a_i

    in the N n mesh values and dz (the dense rows E are the phase condition and any rows the
    caller borders the Jacobian with, e.g. the arclength equation), solved by a shooting-type
    recursion while its transfer-matrix products stay bounded, else by sparse LU.
    ``Bk_i + Ak_i S_i`` is the interval transfer matrix T_i of :mod:`casquealer.floquet`, and the
    recursion's product of them is the monodromy matrix (:attr:`last_monodromy`).

    ``kinematic`` (state indices K whose right-hand side depends on no state of K, e.g. the
    displacements of a mechanical system, see :func:`_kinematic_states`): the K-block of Ac_i
    is then the constant D1^T (x) I (checked numerically at every solve), eliminated with its
    precomputed inverse, and only a Schur complement of size m (n - |K|) is factorised per
    interval (brake model: 12 x 12 instead of 24 x 24).

    The work arrays are reused between calls (one solver per Jacobian pattern): not for
    concurrent use from several threads.
    """

    #: largest growth max_i |P_i| of the transfer-matrix products accepted by the recursion
    GROWTH_LIMIT = 1e4

    def __init__(self, N: int, m: int, n: int, sparsity: ca.Sparsity, kinematic: Sequence[int] = (),
                 table: "CollocationTable | None" = None):
        self.N, self.m, self.n = N, m, n
        nb = (m + 1) * n
        mn = m * n
        self.nb, self.nY = nb, N * nb
        self.nrow, self.ncol = sparsity.size1(), sparsity.size2()
        self.k = self.ncol - self.nY
        self.nnz = sparsity.nnz()
        row = np.asarray(sparsity.row(), np.int64)
        colind = np.asarray(sparsity.colind(), np.int64)
        col = np.repeat(np.arange(self.ncol), np.diff(colind))
        pos = np.arange(len(row))
        zero = self.nnz  # index of an appended 0.0
        nY = self.nY
        struct_r, struct_c = row < nY, col < nY
        same = struct_r & struct_c & (row // nb == col // nb)
        idx_blk = np.full((N, nb, nb), zero)
        idx_blk[row[same] // nb, row[same] % nb, col[same] % nb] = pos[same]
        other = struct_r & struct_c & ~same
        ri, ci = row[other] // nb, col[other] // nb
        ok = (ci == (ri + 1) % N) & (col[other] % nb < n) & (row[other] % nb >= mn)
        if not np.all(ok):
            raise ValueError("Jacobian does not have the collocation block structure")
        idx_next = np.full((N, n, n), zero)
        idx_next[ri, row[other] % nb - mn, col[other] % nb] = pos[other]
        bord = struct_r & ~struct_c
        idx_z = np.full((N, nb, self.k), zero)
        idx_z[row[bord] // nb, row[bord] % nb, col[bord] - nY] = pos[bord]
        ext = row >= nY
        self.q_jac = self.nrow - nY
        self.idx_e = np.full((self.q_jac, self.ncol), zero)
        self.idx_e[row[ext] - nY, col[ext]] = pos[ext]
        self.idx_blk, self.idx_next, self.idx_z = idx_blk, idx_next, idx_z

        # inner unknowns and collocation rows reordered as [K states of all points, the others]
        K = tuple(int(s) for s in kinematic)
        Rs = tuple(s for s in range(n) if s not in K)
        perm = np.array([j * n + s for j in range(m) for s in K] + [j * n + s for j in range(m) for s in Rs], int)
        self.perm = perm
        self.mK = m * len(K)
        self._Ekk = None
        if K and Rs and table is not None:
            # Ckk[(j, a), (l, b)] = l_{l+1}'(s_j) delta_ab, the derivative part of the collocation
            # rows of K; whether a Jacobian really has it is checked at every solve
            self._Ckk = np.kron(table.D[1:, :].T, np.eye(len(K)))
            self._Ekk = np.linalg.inv(self._Ckk)
        # persistent work arrays, written at the structurally present positions only (the others
        # stay zero): per interval the augmented collocation block [Ac | Bc | Zc | -rc] (rows and
        # inner columns permuted) and the continuity block [Ak | Bk | Zk | -rk | C]
        k_ = self.k
        blank = np.full((N, mn, 1), zero)
        aug_idx = np.concatenate([idx_blk[:, :mn, n:][:, perm][:, :, perm], idx_blk[:, :mn, :n][:, perm],
                                  idx_z[:, :mn][:, perm], blank], axis=2)
        kb_idx = np.concatenate([idx_blk[:, mn:, n:][:, :, perm], idx_blk[:, mn:, :n], idx_z[:, mn:],
                                 np.full((N, n, 1), zero), idx_next], axis=2)
        # followed by the k bordering rows restricted to the interval, [Ein | E0 | 0 | 0 | 0], so
        # that one product with the inner solution reduces them too: the Jacobian's own rows
        # (phase condition) from the nonzeros, the caller's rows written at every solve
        self._ein_cols = (np.arange(N)[:, None] * nb + n + perm[None, :])
        self._e0_cols = (np.arange(N)[:, None] * nb + np.arange(n)[None, :])
        e_idx = np.full((N, k_, kb_idx.shape[2]), zero)
        for q in range(self.q_jac):
            e_idx[:, q, :mn] = self.idx_e[q][self._ein_cols]
            e_idx[:, q, mn:mn + n] = self.idx_e[q][self._e0_cols]
        self._ez_r, self._ez_c = np.nonzero(self.idx_e[:, nY:] != zero)
        self._ez_s = self.idx_e[:, nY:][self._ez_r, self._ez_c]
        kb_idx = np.concatenate([kb_idx, e_idx], axis=1)
        self._aug = np.zeros(aug_idx.shape)
        self._kb = np.zeros(kb_idx.shape)
        fa, fk = aug_idx.ravel(), kb_idx.ravel()
        self._aug_dst = np.flatnonzero(fa != zero)
        self._aug_src = fa[self._aug_dst]
        self._kb_dst = np.flatnonzero(fk != zero)
        self._kb_src = fk[self._kb_dst]
        # the constant blocks checked at every solve, read straight from the nonzeros: C_i = -I,
        # and (K-state elimination) the K block of Ac equal to Ckk
        cn_present = idx_next != zero
        self._cn_ok = bool(np.all(cn_present[:, np.arange(n), np.arange(n)]))
        self._cn_src = idx_next[cn_present]
        self._cn_val = np.broadcast_to(-np.eye(n), idx_next.shape)[cn_present]
        if self._Ekk is not None:
            kk = aug_idx[:, :self.mK, :self.mK]
            present = kk != zero
            Ck = np.broadcast_to(self._Ckk, kk.shape)
            if np.any(Ck[~present] != 0):  # a nonzero of D1^T missing from the pattern
                self._Ekk = None
            else:
                self._kk_src, self._kk_val = kk[present], Ck[present]
        # COO pattern of the reduced matrix: N n continuity rows, then k extra rows
        nr = N * n + self.k
        I = np.arange(N)
        rr = (I[:, None, None] * n + np.arange(n)[None, :, None]) * np.ones((1, 1, n), int)
        cc_self = (I[:, None, None] * n + np.arange(n)[None, None, :]) * np.ones((1, n, 1), int)
        cc_next = (((I + 1) % N)[:, None, None] * n + np.arange(n)[None, None, :]) * np.ones((1, n, 1), int)
        rz = (I[:, None, None] * n + np.arange(n)[None, :, None]) * np.ones((1, 1, self.k), int)
        cz = N * n + np.arange(self.k)[None, None, :] * np.ones((N, n, 1), int)
        re = N * n + np.arange(self.k)[:, None] * np.ones((1, nr), int)
        ce = np.arange(nr)[None, :] * np.ones((self.k, 1), int)
        self._rows = np.concatenate([rr.ravel(), rr.ravel(), rz.ravel(), re.ravel()])
        self._cols = np.concatenate([cc_self.ravel(), cc_next.ravel(), cz.ravel(), ce.ravel()])
        self._shape = (nr, nr)
        self.last_monodromy: np.ndarray | None = None
        self.recursion = True

    @property
    def kinematic(self) -> bool:
        """Whether the K-state elimination is available for this pattern."""
        return self._Ekk is not None

    def _load(self, nz: np.ndarray, rc: np.ndarray | None, rk: np.ndarray | None) -> None:
        """Write the Jacobian nonzeros (and right-hand sides, permuted) into the work arrays."""
        nz = np.asarray(nz, float)
        if nz.shape != (self.nnz,):
            raise ValueError(f"expected {self.nnz} Jacobian nonzeros, got {nz.shape}")
        self._nz = nz
        self._aug.reshape(-1)[self._aug_dst] = nz[self._aug_src]
        self._kb.reshape(-1)[self._kb_dst] = nz[self._kb_src]
        mn, n, k = self.m * self.n, self.n, self.k
        if rc is None:
            self._aug[:, :, mn + n + k] = 0.0
            self._kb[:, :, mn + n + k] = 0.0
        else:
            np.negative(rc[:, self.perm], out=self._aug[:, :, mn + n + k])
            np.negative(rk, out=self._kb[:, :n, mn + n + k])

    def _minus_identity_next(self, nz: np.ndarray) -> bool:
        """All continuity blocks C_i (coefficients of Y_{i+1,0}) are -I."""
        return self._cn_ok and np.array_equal(nz[self._cn_src], self._cn_val)

    def _inner_solve(self) -> np.ndarray:
        """X = Ac^{-1} [Bc | Zc | -rc] for all intervals (permuted rows), from the work array;
        with the K-state elimination when the K block of Ac is the constant it must be."""
        mn, mK = self.m * self.n, self.mK
        aug = self._aug
        if self._Ekk is not None and np.array_equal(self._nz[self._kk_src], self._kk_val):
            mR = mn - mK
            P = self._Ekk @ aug[:, :mK, mK:]  # [Ekk Akr | Ekk R_K]
            G2 = aug[:, mK:, :mK] @ P
            np.subtract(aug[:, mK:, mK:], G2, out=G2)  # [Schur | reduced right-hand sides]
            X = np.empty((self.N, mn, G2.shape[2] - mR))
            X[:, mK:] = np.linalg.solve(G2[:, :, :mR], G2[:, :, mR:])
            np.matmul(P[:, :, :mR], X[:, mK:], out=X[:, :mK])
            np.subtract(P[:, :, mR:], X[:, :mK], out=X[:, :mK])
            return X
        return np.linalg.solve(aug[:, :, :mn], aug[:, :, mn:])

    def _reduce(self):
        """(X, C, Cn): inner solution, the affine maps C_i = [T_i | G_i | -c_i] of the reduced
        recursion y_{i+1} = T_i y_i + G_i z - c_i (valid as such when C_i = -I), and C_i."""
        mn, n, k = self.m * self.n, self.n, self.k
        X = self._inner_solve()
        kb = self._kb
        C = kb[:, :, mn:mn + n + k + 1] - kb[:, :, :mn] @ X  # (N, n + k, c): continuity, then bordering rows
        return X, C, kb[:, :n, mn + n + k + 1:]

    def _solve_recursion(self, C, Ered0, Eredz, cre):
        """Shooting-type solve of the reduced system when its products stay bounded.

        y_{i+1} = T_i y_i + G_i z - c_i gives y_i = P_i y_0 + Q_i z + q_i; periodicity
        (P_N - I) y_0 + Q_N z + q_N = 0 and the bordering rows form an (n + k) dense system.
        Returns None (caller falls back to sparse LU with pivoting) when max |P_i| exceeds
        GROWTH_LIMIT, where this elimination would lose accuracy.
        """
        N, n, k = self.N, self.n, self.k
        H = _affine_prefix(C)
        if not (np.abs(H[:, :, :n]).max() <= self.GROWTH_LIMIT and np.isfinite(H.sum())):
            return None
        self.last_monodromy = H[N, :, :n].copy()
        Ms = np.empty((n + k, n + k + 1))
        Ms[:n] = H[N]
        Ms[np.arange(n), np.arange(n)] -= 1.0
        np.sum(Ered0 @ H[:N], axis=0, out=Ms[n:])
        Ms[n:, n:n + k] += Eredz
        b = -Ms[:, n + k]
        b[n:] += cre
        _, _, u, info = _lapack.dgesv(Ms[:, :n + k], b)  # (n + k) square: LAPACK directly, no wrapper overhead
        if info != 0 or not np.all(np.isfinite(u)):
            return None
        y = H[:N, :, :n + k] @ u + H[:N, :, n + k]
        return np.concatenate([y.ravel(), u[n:]])

    def transfer_matrices(self, nz: np.ndarray) -> np.ndarray:
        """Interval transfer matrices T_i (N, n, n) from the Jacobian nonzeros: with the border
        unknowns (T, parameter) held fixed, dY_{i+1,0} = T_i dY_{i,0},
        T_i = -C_i^{-1} (Bk_i - Ak_i Ac_i^{-1} Bc_i)."""
        self._load(nz, None, None)
        _, C, Cn = self._reduce()
        Tm = C[:, :self.n, :self.n]
        if self._minus_identity_next(nz):
            return Tm.copy()
        return -np.linalg.solve(Cn, Tm)

    def monodromy(self, nz: np.ndarray) -> np.ndarray:
        """M = T_{N-1} ... T_0 (see :func:`casquealer.floquet.monodromy_condensation`)."""
        Ti = self.transfer_matrices(nz)
        return _affine_prefix(Ti)[-1].copy()

    def solve(self, nz: np.ndarray, rhs: np.ndarray, extra_rows: np.ndarray | None = None) -> np.ndarray:
        """Solve [J; extra_rows] dx = rhs for J given by its nonzeros ``nz`` (CasADi order).

        ``extra_rows`` (q x ncol, dense) must make the system square: q_jac + q = k.
        """
        N, m, n, k, nb, nY = self.N, self.m, self.n, self.k, self.nb, self.nY
        mn = m * n
        nz = np.asarray(nz, float)
        extra = np.zeros((0, self.ncol)) if extra_rows is None else np.atleast_2d(np.asarray(extra_rows, float))
        if self.q_jac + extra.shape[0] != k:
            raise ValueError(f"system is not square: {self.q_jac + extra.shape[0]} bordering rows for {k} border columns")
        if nz.shape != (self.nnz,):
            raise ValueError(f"expected {self.nnz} Jacobian nonzeros, got {nz.shape}")
        rhs = np.asarray(rhs, float)
        rs = rhs[:nY].reshape(N, nb)
        self._load(nz, rs[:, :mn], rs[:, mn:])
        kb, q0 = self._kb, self.q_jac
        for j, row in enumerate(extra):
            kb[:, n + q0 + j, :mn] = row[self._ein_cols]
            kb[:, n + q0 + j, mn:mn + n] = row[self._e0_cols]
        X, CE, Cn = self._reduce()  # X = [S' | W' | -a] with S = -S', W = -W' (dY_in = a + S dY_0 + W dz)
        C, ER = CE[:, :n], CE[:, n:]
        Ez = np.zeros((k, k))
        Ez[self._ez_r, self._ez_c] = nz[self._ez_s]
        Ez[q0:] = extra[:, nY:]
        Ered0 = ER[:, :, :n]
        s = ER[:, :, n:].sum(axis=0)
        Eredz = Ez + s[:, :k]
        cre = rhs[nY:] - s[:, k]
        self.last_monodromy = None
        sol = None
        if self.recursion and self._minus_identity_next(nz):
            sol = self._solve_recursion(C, Ered0, Eredz, cre)
        if sol is None:
            data = np.concatenate([C[:, :, :n].ravel(), Cn.ravel(), C[:, :, n:n + k].ravel(),
                                   np.concatenate([Ered0.transpose(1, 0, 2).reshape(k, -1), Eredz], axis=1).ravel()])
            M = sp.csc_matrix((data, (self._rows, self._cols)), shape=self._shape)
            sol = spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1).solve(np.concatenate([-C[:, :, n + k].ravel(), cre]))
        out = np.empty(nY + k)
        Yv = out[:nY].reshape(N, nb)
        Yv[:, :n] = sol[:N * n].reshape(N, n)
        w = np.empty((N, n + k + 1))
        w[:, :n] = Yv[:, :n]
        w[:, n:n + k] = sol[N * n:]
        w[:, n + k] = 1.0
        Yv[:, n + self.perm] = -(X @ w[:, :, None])[:, :, 0]
        out[nY:] = sol[N * n:]
        return out


# ------------------------------------------------------------------------------------------
# fast residual and Jacobian: point functions in CasADi, assembly in numpy
# ------------------------------------------------------------------------------------------
class _PointEval:
    """f(y, p), the nonzeros of df/dy and optionally df/dp_k at K points, from one flat SX
    function (the K copies of the point function inlined) through the buffer API.

    This is the only model-dependent work of a residual/Jacobian evaluation; everything else
    is linear in the node values with the constant tables of the scheme (:class:`_Assembler`).
    """

    def __init__(self, system: System, K: int, k: int | None):
        y, p = system.y, system.p
        f = system.rhs_expr
        Jf = ca.jacobian(f, y)
        spf = Jf.sparsity()
        self.n, self.K = y.numel(), K
        self.jrow = np.asarray(spf.row(), int)
        self.jcol = np.repeat(np.arange(self.n), np.diff(np.asarray(spf.colind(), int)))
        self.nnzj = len(self.jrow)
        outs = [f, Jf.nz[:]]
        if k is not None:
            fp = ca.jacobian(f, p[k])
            self.prow = np.asarray(fp.sparsity().row(), int)
            outs.append(ca.densify(fp))
        else:
            self.prow = np.zeros(0, int)
        self.jit = False
        self.fun = _jit_map(y, p, outs, K) if _jit_requested() else None
        if self.fun is not None:
            self.jit = True
        else:
            g = ca.Function("colloc_point", [y, p], outs)
            Ys = ca.SX.sym("Yc", self.n, K)
            calls = [g(Ys[:, c], p) for c in range(K)]
            cols = [ca.horzcat(*[cl[i] for cl in calls]) for i in range(len(outs))]
            self.fun = ca.Function("colloc_points", [Ys, p], cols)
        self.ev = _Evaluator(self.fun)
        self.Yc = self.ev.args[0].reshape(K, self.n)  # write the point values here
        self.p = self.ev.args[1]
        self.F = self.ev.res[0].reshape(K, self.n)
        self.J = self.ev.res[1].reshape(K, self.nnzj)
        self.Fp = self.ev.res[2].reshape(K, self.n) if k is not None else None

    def run(self) -> None:
        self.ev._ev()


def _jit_requested() -> bool:
    """Opt-in JIT compilation of the point function: environment variable CASQUEALER_JIT=1."""
    return os.environ.get("CASQUEALER_JIT", "").strip().lower() not in ("", "0", "false", "no")


def _jit_map(y, p, outs, K: int) -> ca.Function | None:
    """The point function compiled by CasADi's JIT (system C compiler, in a private temporary
    directory, removed after loading) and mapped serially over K points; None if anything fails
    (no compiler, ...), and the caller falls back to the interpreted function.

    Measured (brake model, K = 320 points, gcc 12 -O2): 52 us per evaluation against 85 us for
    the interpreted flat function, bitwise the same results; compilation 0.15 s per model
    structure and free parameter. Opt-in because it needs a working compiler at run time.
    """
    import shutil
    import tempfile

    d = tempfile.mkdtemp(prefix="casquealer_jit_")
    try:
        g = ca.Function("cq_point", [y, p], outs,
                        {"jit": True, "compiler": "shell", "jit_name": "cq_point", "jit_temp_suffix": True,
                         "jit_cleanup": False, "jit_options": {"flags": ["-O2"], "verbose": False, "cleanup": False,
                                                               "directory": d + os.sep}})
        f = g.map("colloc_points", "serial", K, [1], [])
        f(np.zeros((y.numel(), K)), np.zeros(p.numel()))  # load it now, while the files exist
        return f
    except Exception:  # pragma: no cover - depends on the machine's compiler
        return None
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _jacobian_dependence(system: System) -> np.ndarray:
    """dep[s, t]: f_s depends on y_t (structural sparsity of df/dy)."""
    spf = ca.jacobian(system.rhs_expr, system.y).sparsity()
    n = system.n_states
    dep = np.zeros((n, n), bool)
    dep[np.asarray(spf.row(), int), np.repeat(np.arange(n), np.diff(np.asarray(spf.colind(), int)))] = True
    return dep


class _Assembler:
    """Residual and Jacobian nonzeros of the collocation equations, assembled in numpy.

    Forms (unknowns x / data / rows, as in the module docstring):

    * ``"fixed"``: x = [Y, T], data = [Yref, p, h]; collocation, continuity, phase.
    * ``"free"`` (parameter k free): x = [Y, T, p_k], data = [Yref, p without p_k, h]; same rows.
    * ``"amp"``: as "free" with data + [Phi, yeq, eps] and the amplitude row (square).

    The Jacobian has a fixed pattern (:attr:`sparsity`, CSC): the constant entries of the
    scheme (l_k'(s_j), l_k(1), -1) are a template, the model-dependent ones are written into it
    by index from one :class:`_PointEval` call. Called as ``asm(x, data) -> [r, Jnz]``, like
    :class:`_Evaluator` of the equivalent CasADi function; sums are accumulated in the order
    of the symbolic residual (``_Core.residual``), so the residual agrees with it to rounding.
    """

    def __init__(self, core: "_Core", system: System, form: str, k: int | None = None):
        if form not in ("fixed", "free", "amp"):
            raise ValueError(form)
        tab = core.tab
        N, m, n, nY = core.N, core.m, core.n, core.nY
        self.N, self.m, self.n, self.nY, self.form, self.k = N, m, n, nY, form, k
        self.n_p = len(core.param_names)
        nb = (m + 1) * n
        self.pe = pe = core.point_eval(system, None if form == "fixed" else k)
        self.nrow = nY + 1 + (form == "amp")
        self.ncol = nY + 1 + (form != "fixed")
        self.D, self.end, self.w = tab.D, tab.end, tab.weights
        I = np.arange(N)[:, None, None]
        J = np.arange(m)[None, :, None]
        S = np.arange(n)[None, None, :]
        groups: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # collocation rows (i, j, s) = i nb + j n + s; node columns (i, k, s) = i nb + k n + s
        crow = I * nb + J * n + S  # (N, m, n)
        Kn = np.arange(m + 1)
        groups["D"] = (np.broadcast_to(crow[:, :, None, :], (N, m, m + 1, n)),
                       I[:, :, None] * nb + Kn[None, None, :, None] * n + S[:, :, None],
                       np.broadcast_to(tab.D.T[None, :, :, None], (N, m, m + 1, n)))
        q = np.arange(pe.nnzj)[None, None, :]
        groups["jf"] = (I * nb + J * n + pe.jrow[q], I * nb + (J + 1) * n + pe.jcol[q], np.zeros((N, m, pe.nnzj)))
        groups["T"] = (crow, np.full(crow.shape, nY), np.zeros(crow.shape))
        if form != "fixed":
            pr = pe.prow[None, None, :]
            groups["p"] = (I * nb + J * n + pr, np.full((N, m, len(pe.prow)), nY + 1), np.zeros((N, m, len(pe.prow))))
        krow = I[:, :, 0] * nb + m * n + np.arange(n)[None, :]  # continuity rows (N, n)
        groups["end"] = (np.broadcast_to(krow[:, None, :], (N, m + 1, n)),
                         I * nb + np.arange(m + 1)[None, :, None] * n + S[:, 0:1, :],
                         np.broadcast_to(tab.end[None, :, None], (N, m + 1, n)))
        groups["next"] = (krow, ((I[:, :, 0] + 1) % N) * nb + np.arange(n)[None, :], -np.ones((N, n)))
        inner_col = I * nb + (J + 1) * n + S  # (N, m, n)
        groups["ph"] = (np.full(inner_col.shape, nY), inner_col, np.zeros(inner_col.shape))
        if form == "amp":
            groups["amp"] = (np.full(inner_col.shape, nY + 1), inner_col, np.zeros(inner_col.shape))
        for g, (gr, gc, gv) in groups.items():
            shape = np.broadcast_shapes(np.shape(gr), np.shape(gc), np.shape(gv))
            groups[g] = tuple(np.broadcast_to(a, shape) for a in (gr, gc, gv))
        names = list(groups)
        rows = np.concatenate([np.ravel(groups[g][0]) for g in names]).astype(np.int64)
        cols = np.concatenate([np.ravel(groups[g][1]) for g in names]).astype(np.int64)
        vals = np.concatenate([np.ravel(groups[g][2]) for g in names])
        keys, inv = np.unique(cols * self.nrow + rows, return_inverse=True)  # CSC order
        self.nnz = len(keys)
        self.template = np.zeros(self.nnz)
        np.add.at(self.template, inv, vals)
        self.idx, o = {}, 0
        for g in names:
            size = np.size(groups[g][0])
            self.idx[g] = inv[o:o + size].reshape(np.shape(groups[g][0]))
            o += size
        self.indices = (keys % self.nrow).astype(np.int32)
        self.indptr = np.searchsorted(keys // self.nrow, np.arange(self.ncol + 1)).astype(np.int32)
        self.sparsity = ca.Sparsity(self.nrow, self.ncol, self.indptr.tolist(), self.indices.tolist())
        self.shape = (self.nrow, self.ncol)
        self.jf_const = self.template[self.idx["jf"]]
        self._cs: CondensedSolver | None = None
        self._kin = _kinematic_states(_jacobian_dependence(system))
        self._tab = tab
        self._others = np.array([i for i in range(self.n_p) if i != k], int)
        self._dref_cache = None
        # the linear part of the main rows, sum_k Y_{i,k} l_k'(s_j) and sum_k Y_{i,k} l_k(1) - Y_{i+1,0},
        # as a CSR matrix whose rows list their terms in the order of the symbolic residual
        # (so its products agree with it to the last bit); and the per-point sum over states
        ent_c = [np.broadcast_to(I[:, :, None, :] * nb + Kn[None, None, :, None] * n + S[:, :, None, :],
                                 (N, m, m + 1, n)).transpose(0, 1, 3, 2),  # (i, j, s, k)
                 np.broadcast_to(tab.D.T[None, :, None, :], (N, m, n, m + 1))]
        kcols = np.concatenate([(I[:, 0, :, None] * nb + np.arange(m + 1)[None, None, :] * n
                                 + np.arange(n)[None, :, None]),
                                (((I[:, 0, :] + 1) % N) * nb + np.arange(n)[None, :])[:, :, None]], axis=2)
        kvals = np.broadcast_to(np.r_[tab.end, -1.0][None, None, :], (N, n, m + 2))
        lin_cols = np.concatenate([ent_c[0].reshape(N, m * n * (m + 1)), kcols.reshape(N, n * (m + 2))], axis=1)
        lin_vals = np.concatenate([ent_c[1].reshape(N, m * n * (m + 1)), kvals.reshape(N, n * (m + 2))], axis=1)
        lens = np.r_[np.full(m * n, m + 1), np.full(n, m + 2)]
        indptr = np.r_[0, np.cumsum(np.tile(lens, N))]
        self._lin = sp.csr_matrix((lin_vals.ravel(), lin_cols.ravel(), indptr), shape=(nY, nY))
        self._ssum = sp.csr_matrix((np.ones(N * m * n), np.arange(N * m * n), np.arange(0, N * m * n + 1, n)),
                                   shape=(N * m, N * m * n))

    @property
    def condensed(self) -> CondensedSolver:
        if self._cs is None:
            self._cs = CondensedSolver(self.N, self.m, self.n, self.sparsity, self._kin, self._tab)
        return self._cs

    def _unpack(self, x, data):
        N, m, n, nY, n_p = self.N, self.m, self.n, self.nY, self.n_p
        x = np.asarray(x, float).ravel()
        data = np.asarray(data, float).ravel()
        Y = x[:nY].reshape(N, m + 1, n)
        T = x[nY]
        p = self.pe.p  # written in place: the point function's parameter input
        if self.form == "fixed":
            p[:] = data[nY:nY + n_p]
            o = nY + n_p
        else:
            p[self._others] = data[nY:nY + n_p - 1]
            p[self.k] = x[nY + 1]
            o = nY + n_p - 1
        return Y, T, p, data[o:o + N], data, o + N

    def _points(self, Y, p):
        pe = self.pe
        pe.Yc.reshape(self.N, self.m, self.n)[...] = Y[:, 1:, :]
        pe.run()
        return pe.F.reshape(self.N, self.m, self.n)

    def _dref(self, Yref: np.ndarray) -> np.ndarray:
        """sum_k Yref_{i,k} l_k'(s_j), (N, m, n), kept for the last reference (it changes once
        per continuation point, not per Newton iteration)."""
        last = self._dref_cache
        if last is not None and np.array_equal(last[0], Yref):
            return last[1]
        dref = (self._lin @ Yref).reshape(self.N, self.m + 1, self.n)[:, :self.m, :]
        self._dref_cache = (Yref.copy(), dref)
        return dref

    def _residual(self, Y, T, h, F, data, o):
        N, m, n, nY = self.N, self.m, self.n, self.nY
        r = np.empty(self.nrow)
        main = r[:nY].reshape(N, m + 1, n)
        main[...] = (self._lin @ Y.reshape(nY)).reshape(N, m + 1, n)
        hT = h * T
        main[:, :m, :] -= hT[:, None, None] * F
        dref = self._dref(data[:nY])
        dots = self._ssum @ (Y[:, 1:, :] * dref).reshape(N * m * n)  # in order over the states
        r[nY] = np.cumsum(dots.reshape(N, m) * self.w)[-1]
        wdref = self.w[None, :, None] * dref
        aux = None
        if self.form == "amp":
            Phi = data[o:o + N * m * n].reshape(N, m, n)
            yeq = data[o + N * m * n:o + N * m * n + n]
            eps = data[o + N * m * n + n]
            hw = h[:, None] * self.w[None, :]
            num = _ordered_sum(Y[:, 1:, :] - yeq, Phi, hw)
            den = _ordered_sum(Phi, Phi, hw)
            r[nY + 1] = num / den - eps
            aux = (Phi, hw, den)
        return r, hT, wdref, aux

    def residual(self, x, data) -> np.ndarray:
        Y, T, p, h, data, o = self._unpack(x, data)
        F = self._points(Y, p)
        return self._residual(Y, T, h, F, data, o)[0]

    def __call__(self, x, data) -> list[np.ndarray]:
        Y, T, p, h, data, o = self._unpack(x, data)
        F = self._points(Y, p)
        r, hT, wdref, aux = self._residual(Y, T, h, F, data, o)
        pe, idx = self.pe, self.idx
        v = self.template.copy()
        v[idx["jf"]] = self.jf_const - hT[:, None, None] * pe.J.reshape(self.N, self.m, pe.nnzj)
        v[idx["T"]] = -h[:, None, None] * F
        if self.form != "fixed":
            v[idx["p"]] = -hT[:, None, None] * pe.Fp.reshape(self.N, self.m, self.n)[:, :, pe.prow]
        v[idx["ph"]] = wdref
        if aux is not None:
            Phi, hw, den = aux
            v[idx["amp"]] = hw[:, :, None] * Phi / den
        return [r, v]

    def csc(self, k: int, nz: np.ndarray) -> sp.csc_matrix:
        """The Jacobian as a CSC matrix (``k`` is ignored: for the :class:`_Evaluator` interface)."""
        return sp.csc_matrix((nz, self.indices, self.indptr), shape=self.shape)


def _ordered_sum(A: np.ndarray, B: np.ndarray, w: np.ndarray) -> float:
    """sum over (i, j) of w[..j] * (sum_s A[i,j,s] B[i,j,s]), each sum accumulated in order (as the
    symbolic residual does), w of shape (m,) or (N, m)."""
    dot = A[:, :, 0] * B[:, :, 0]
    for s in range(1, A.shape[2]):
        dot = dot + A[:, :, s] * B[:, :, s]
    terms = (w * dot).ravel()
    return float(np.cumsum(terms)[-1]) if len(terms) else 0.0


# ------------------------------------------------------------------------------------------
# the symbolic core, built once per (system structure, ntst, ncol, scheme)
# ------------------------------------------------------------------------------------------
class _Core:
    """What one (system structure, ntst, ncol, scheme) shares: the symbols, the symbolic
    residual (built on first use: only the IPOPT route and the generic CasADi functions need
    it), the point functions and the numpy assemblers of the Newton route."""

    def __init__(self, system: System, ntst: int, ncol: int, scheme: str):
        if int(ntst) != ntst or ntst < 2:
            raise ParameterError(f"ntst must be an integer >= 2, got {ntst!r}")
        self.tab = tab = collocation_table(ncol, scheme)
        n, N, m = system.n_states, int(ntst), tab.ncol
        self.n, self.N, self.m = n, N, m
        self.param_names = list(system.param_names)
        self.nY = nY = N * (m + 1) * n
        self.Y = ca.SX.sym("Y", nY)
        self.T = ca.SX.sym("T")
        self.psyms = [ca.SX.sym(f"p_{name}") for name in self.param_names]
        self.Yref = ca.SX.sym("Yref", nY)
        self.h = ca.SX.sym("h", N)
        self._system = system
        self._sym: dict | None = None
        self._funcs: dict = {}

    def _symbolic(self) -> dict:
        """The symbolic residual (collocation, continuity, periodicity, phase)."""
        if self._sym is None:
            system, tab = self._system, self.tab
            n, N, m = self.n, self.N, self.m
            Y, T, Yref, h = self.Y, self.T, self.Yref, self.h
            p = ca.vertcat(*self.psyms)
            Ym = ca.reshape(Y, n, N * (m + 1))
            Yr = ca.reshape(Yref, n, N * (m + 1))
            inner = [i * (m + 1) + j for i in range(N) for j in range(1, m + 1)]
            Yc = Ym[:, inner]
            Fc = system.rhs.map(N * m)(Yc, ca.repmat(p, 1, N * m))
            D, end, w = ca.DM(tab.D), ca.DM(tab.end), tab.weights
            parts, phase = [], 0
            for i in range(N):
                Yi = Ym[:, i * (m + 1):(i + 1) * (m + 1)]
                col = ca.mtimes(Yi, D) - h[i] * T * Fc[:, i * m:(i + 1) * m]
                nxt = ((i + 1) % N) * (m + 1)
                cont = ca.mtimes(Yi, end) - Ym[:, nxt]
                parts += [ca.vec(col), cont]
                dref = ca.mtimes(Yr[:, i * (m + 1):(i + 1) * (m + 1)], D)
                for j in range(m):
                    phase += w[j] * ca.dot(Yi[:, j + 1], dref[:, j])
            main = ca.vertcat(*parts)
            self._sym = {"main": main, "phase": phase, "residual": ca.vertcat(main, phase)}
        return self._sym

    @property
    def main(self) -> ca.SX:
        return self._symbolic()["main"]

    @property
    def phase(self) -> ca.SX:
        return self._symbolic()["phase"]

    @property
    def residual(self) -> ca.SX:
        return self._symbolic()["residual"]

    def point_eval(self, system: System, k: int | None) -> _PointEval:
        """The point function at the N m collocation points (f, df/dy, df/dp_k), cached."""
        key = ("points", k)
        if key not in self._funcs:
            self._funcs[key] = _PointEval(system, self.N * self.m, k)
        return self._funcs[key]

    def assembler(self, system: System, form: str, k: int | None = None) -> _Assembler:
        """The numpy residual/Jacobian of ``form`` ("fixed", "free", "amp"), cached."""
        key = ("assembler", form, k)
        if key not in self._funcs:
            self._funcs[key] = _Assembler(self, system, form, k)
        return self._funcs[key]

    def jacobian(self, x: ca.SX) -> ca.SX:
        """d(residual)/dx, assembled row block by row block.

        ``ca.jacobian`` of the whole residual is very slow here (about 30 s for the brake model at
        N = 80): the phase row is dense and so are the T and parameter columns, which defeats
        CasADi's one-sided colouring. The banded collocation/continuity block (forward mode, few
        colours) and the dense phase row (reverse mode) are differentiated separately, which
        takes a fraction of a second.
        """
        return ca.vertcat(ca.jacobian(self.main, x), ca.jacobian(self.phase, x))

    # -- functions, built lazily ------------------------------------------------------------
    def free_symbols(self, k: int):
        x = ca.vertcat(self.Y, self.T, self.psyms[k])
        data = ca.vertcat(self.Yref, *[s for i, s in enumerate(self.psyms) if i != k], self.h)
        return x, data

    def residual_function(self, x: ca.SX, data: ca.SX, extra: ca.SX | None = None,
                          extra_data: ca.SX | None = None, name: str = "g") -> ca.Function:
        """(x, data) -> residual (plus ``extra`` rows) as a Function whose Jacobian is supplied
        (``custom_jacobian``, assembled by row blocks), for solvers that differentiate it
        themselves (IPOPT): CasADi's own Jacobian of this residual takes tens of seconds."""
        rows = [self.main, self.phase] + ([extra] if extra is not None else [])
        data_all = data if extra_data is None else ca.vertcat(data, extra_data)
        g = ca.vertcat(*rows)
        Jx = ca.vertcat(*[ca.jacobian(r, x) for r in rows])
        Jd = ca.vertcat(*[ca.jacobian(r, data_all) for r in rows])
        out = ca.SX.sym("g_out", g.numel())
        jac = ca.Function(f"jac_{name}", [x, data_all, out], [Jx, Jd])
        return ca.Function(name, [x, data_all], [g], {"custom_jacobian": jac, "jac_penalty": 0})

    def ipopt_solver(self, tol: float, max_iter: int) -> ca.Function:
        """IPOPT on the square feasibility problem F(x; data) = 0, zero objective.

        The primal step of a square equality-constrained problem does not depend on the
        Hessian of the Lagrangian, so the limited-memory approximation is used; the constraint
        Jacobian is the exact row-block one (``residual_function``).
        """
        key = ("ipopt", tol, max_iter)
        if key not in self._funcs:
            x = ca.vertcat(self.Y, self.T)
            data = ca.vertcat(self.Yref, *self.psyms, self.h)
            g = self.residual_function(x, data)
            X, P = ca.MX.sym("x", x.numel()), ca.MX.sym("p", data.numel())
            opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                    "ipopt.tol": tol, "ipopt.constr_viol_tol": tol, "ipopt.max_iter": max_iter,
                    "ipopt.hessian_approximation": "limited-memory"}
            self._funcs[key] = ca.nlpsol("coll_ipopt", "ipopt", {"x": X, "p": P, "f": 0, "g": g(X, P)}, opts)
        return self._funcs[key]


def _core(system: System, ntst: int, ncol: int, scheme: str) -> _Core:
    scheme = "radau" if scheme == "radau" else ("gauss" if scheme in SCHEMES else scheme)
    key = ("collocation_core", int(ntst), int(ncol), scheme)
    cache = system._shared
    if key not in cache:
        cache[key] = _Core(system, ntst, ncol, scheme)
    return cache[key]


# ------------------------------------------------------------------------------------------
# mesh and node values
# ------------------------------------------------------------------------------------------
def _check_mesh(mesh, ntst: int) -> np.ndarray:
    if mesh is None:
        return np.linspace(0.0, 1.0, ntst + 1)
    mesh = np.asarray(mesh, float).ravel()
    if len(mesh) != ntst + 1:
        raise ParameterError(f"mesh must have ntst + 1 = {ntst + 1} points, got {len(mesh)}")
    if abs(mesh[0]) > 1e-14 or abs(mesh[-1] - 1.0) > 1e-14 or np.any(np.diff(mesh) <= 0):
        raise ParameterError("mesh must increase strictly from 0 to 1")
    mesh = mesh.copy()
    mesh[0], mesh[-1] = 0.0, 1.0
    return mesh


def node_times(mesh: np.ndarray, tab: CollocationTable) -> np.ndarray:
    """Normalised times of all nodes, shape (N, m+1): mesh[i] + h[i] * s_k."""
    h = np.diff(mesh)
    return mesh[:-1, None] + h[:, None] * tab.nodes[None, :]


@functools.lru_cache(maxsize=32)
def collocation_table(ncol: int, scheme: str = "gauss") -> CollocationTable:
    """Cached :class:`CollocationTable` (treat it as read-only)."""
    return CollocationTable(ncol, scheme)


def orbit_nodes(orbit: PeriodicOrbit) -> tuple[np.ndarray, np.ndarray, CollocationTable]:
    """Node values Y (N, m+1, n) and mesh of a collocation orbit, read from its samples."""
    info = orbit.info
    try:
        N, m, scheme = int(info["ntst"]), int(info["ncol"]), info["scheme"]
        mesh = np.asarray(info["mesh"], float)
    except KeyError:
        raise ParameterError(f"orbit from method {orbit.method!r} carries no collocation mesh") from None
    tab = collocation_table(m, scheme)
    n = orbit.n_states
    Y = np.empty((N, m + 1, n))
    if tab.radau:
        Y[:, :m] = orbit.y[:-1].reshape(N, m, n)
        Y[:, m] = orbit.y[m::m]
    else:
        Y[:] = orbit.y[:-1].reshape(N, m + 1, n)
    return Y, mesh, tab


def _orbit_from_nodes(system: System, Y: np.ndarray, T: float, mesh: np.ndarray, tab: CollocationTable,
                      info: dict) -> PeriodicOrbit:
    N, m1, n = Y.shape
    m = m1 - 1
    tn = node_times(mesh, tab)
    if tab.radau:
        t = np.r_[tn[:, :m].ravel(), 1.0]
        y = np.vstack([Y[:, :m].reshape(N * m, n), Y[-1, m][None, :]])
        k = m
    else:
        t = np.r_[tn.ravel(), 1.0]
        y = np.vstack([Y.reshape(N * m1, n), (tab.end @ Y[-1])[None, :]])
        k = m1
    info = dict(info, ntst=N, ncol=m, scheme=tab.scheme, mesh=mesh.copy(), interp_nodes=k)
    return PeriodicOrbit(system, t, y, T, "collocation", info)


def _nodes_on_mesh(orbit: PeriodicOrbit, mesh: np.ndarray, tab: CollocationTable) -> np.ndarray:
    """Values of ``orbit`` at the nodes of (mesh, tab), shape (N, m+1, n); exact copy when the
    orbit is a collocation orbit on the same mesh and scheme."""
    info = orbit.info
    if (orbit.method == "collocation" and info.get("ncol") == tab.ncol and info.get("scheme") == tab.scheme
            and len(info.get("mesh", ())) == len(mesh) and np.allclose(info["mesh"], mesh, rtol=0, atol=1e-15)):
        return orbit_nodes(orbit)[0]
    tn = node_times(mesh, tab)
    return orbit(tn.ravel()).reshape(tn.shape[0], tn.shape[1], orbit.n_states)


# ------------------------------------------------------------------------------------------
# Newton's method with backtracking on the sparse exact Jacobian
# ------------------------------------------------------------------------------------------
def _linear_solve(ev: _Evaluator, cs: "CondensedSolver | None", Jnz: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Newton step: condensation (fast), else sparse LU of the full Jacobian."""
    if cs is not None:
        try:
            dx = cs.solve(Jnz, rhs)
            if np.all(np.isfinite(dx)):
                return dx
        except (np.linalg.LinAlgError, RuntimeError, ValueError):
            pass
    return spla.splu(ev.csc(1, Jnz)).solve(rhs)


def _newton_sparse(ev: _Evaluator, x0: np.ndarray, data: np.ndarray, tol: float, max_iter: int,
                   cs: "CondensedSolver | None" = None):
    t0 = time.perf_counter()
    x = np.array(x0, float)
    r, Jnz = ev(x, data)
    hist = [float(np.linalg.norm(r, np.inf))]
    reason, it, n_fact = "", 0, 0
    while hist[-1] > tol:
        if it >= max_iter:
            reason = f"no convergence in {max_iter} Newton iterations"
            break
        if not np.isfinite(hist[-1]):
            reason = "residual is not finite"
            break
        try:
            dx = _linear_solve(ev, cs, Jnz, -r)
            n_fact += 1
        except RuntimeError as exc:  # singular factor
            reason = f"singular Jacobian ({exc})"
            break
        if not np.all(np.isfinite(dx)):
            reason = "singular Jacobian (non-finite Newton step)"
            break
        # full Newton steps; damping only against blow-up (a line search on |F| pulls the
        # iterates towards the always-present trivial solution Y = const and was measured to
        # make starts from moderate guesses collapse onto it)
        lam = 1.0
        for _ in range(8):
            xn = x + lam * dx
            rn, Jn = ev(xn, data)
            nn = float(np.linalg.norm(rn, np.inf))
            if np.isfinite(nn) and nn < 1e3 * max(hist[-1], tol):
                break
            lam *= 0.5
        best = (nn, xn, rn, Jn)
        hist.append(best[0])
        x, r, Jnz = best[1], best[2], best[3]
        it += 1
        if hist[-1] > 1e8 * max(hist[0], 1.0):
            reason = "Newton diverged"
            break
    converged = hist[-1] <= tol
    return x, {"solver": "newton", "iterations": it, "linear_solves": n_fact, "residual": hist[-1],
               "residual_history": hist, "converged": converged, "reason": "" if converged else reason,
               "time": time.perf_counter() - t0}


def _ipopt(core: _Core, x0: np.ndarray, data: np.ndarray, tol: float, max_iter: int):
    t0 = time.perf_counter()
    S = core.ipopt_solver(tol, max_iter)
    nr = core.nY + 1
    sol = S(x0=x0, p=data, lbg=np.zeros(nr), ubg=np.zeros(nr))
    st = S.stats()
    x = np.asarray(sol["x"]).ravel()
    r = core.assembler(core._system, "fixed").residual(x, data)
    res = float(np.linalg.norm(r, np.inf))
    converged = bool(st.get("success", False)) and res <= max(tol, 1e-9)
    return x, {"solver": "ipopt", "iterations": int(st.get("iter_count", -1)), "residual": res,
               "converged": converged, "return_status": st.get("return_status", ""),
               "reason": "" if converged else f"IPOPT: {st.get('return_status', '?')}", "time": time.perf_counter() - t0}


# ------------------------------------------------------------------------------------------
# the residual in the form of the continuation engine
# ------------------------------------------------------------------------------------------
class CollocationProblem(CasadiResidual):
    """A :class:`~casquealer.continuation.CasadiResidual` for the collocation equations with one
    free parameter; the Jacobian is a scipy CSC matrix.

    Equivalent to ``CasadiResidual(col.x, col.residual, col.data, sparse=True)`` (same residual,
    same Jacobian values), but built in milliseconds instead of ~30 s at N = 80 for the brake
    model, and evaluated ~3x faster: only the model's right-hand side and its derivatives are
    evaluated by CasADi (:class:`_PointEval`), the rest is assembled in numpy
    (:class:`_Assembler`). The CasADi functions of the whole residual (:attr:`fun`,
    :attr:`res_fun`) are still available, built on first access.

    Monodromy matrices: every bordered solve whose recursion succeeds yields the product of the
    interval transfer matrices at no cost; it is kept (bounded cache) for the point the Jacobian
    was evaluated at, so :meth:`monodromy` of a Jacobian evaluated again at a point whose
    tangent was just computed costs nothing.
    """

    #: number of monodromy matrices kept (a few per continuation point)
    MONODROMY_CACHE = 4096

    def __init__(self, col: "Collocation"):
        if col.param is None:
            raise ParameterError("CollocationProblem needs a Collocation with a free parameter (param=...)")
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

    def _build_ipopt(self, tol: float):
        """IPOPT corrector of the continuation engine: [F(x, data); c . x - beta] = 0, zero
        objective, with the supplied row-block Jacobian (see :meth:`_Core.residual_function`);
        the solve itself is the base class's :meth:`ipopt_correct`."""
        x, _, dat = self._symbols
        cs, bs = ca.SX.sym("c", self.n), ca.SX.sym("beta")
        g = self._core.residual_function(x, dat, ca.dot(cs, x) - bs, ca.vertcat(cs, bs), "g_arc")
        X, P = ca.MX.sym("x", self.n), ca.MX.sym("p", g.size1_in(1))
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
                "ipopt.constr_viol_tol": tol, "ipopt.max_iter": 100,
                "ipopt.hessian_approximation": "limited-memory"}
        return ca.nlpsol("corrector", "ipopt", {"x": X, "p": P, "f": 0, "g": g(X, P)}, opts)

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
                    if len(self._mono) >= self.MONODROMY_CACHE:
                        self._mono.pop(next(iter(self._mono)))
                    self._mono[key] = (cs.last_monodromy, self._fingerprint(J.data))
                return dx
        except (np.linalg.LinAlgError, RuntimeError, ValueError):
            pass
        return super().solve_bordered(J, extra_rows, rhs)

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

    def residual(self, x: np.ndarray, data=None) -> np.ndarray:
        return self._asm.residual(x, data)

    def evaluate(self, x: np.ndarray, data=None):
        r, Jnz = self._asm(x, data)
        J = self._asm.csc(1, Jnz)
        J._cq_key = self._key(x, data)
        return r, J


# ------------------------------------------------------------------------------------------
# public class
# ------------------------------------------------------------------------------------------
class Collocation:
    """Collocation discretisation of periodic orbits of ``system`` on a mesh.

    Parameters
    ----------
    system : System
        The model (its parameter values are the fixed parameters).
    ntst, ncol : int
        Number of mesh intervals N and polynomial degree m (collocation points per interval).
    scheme : {"gauss", "radau"}
        Gauss-Legendre (default) or Radau IIA collocation points.
    param : str, optional
        Name of a free (continuation) parameter: then :attr:`x` ends with it and
        :attr:`residual` has one equation fewer than unknowns.
    mesh : array (N+1,), optional
        Mesh points 0 = tau_0 < ... < tau_N = 1 (default uniform).

    Notes
    -----
    Use with the continuation engine::

        col = Collocation(model, 40, 4, param="kx")
        prob = col.problem()     # a CasadiResidual; CasadiResidual(col.x, col.residual, col.data)
                                 # works too but its Jacobian construction is ~100x slower
        x0 = col.pack(orbit)                      # [Y, T, kx] from any PeriodicOrbit
        res = continue_curve(prob, x0, col.param_index, data=col.data_value(orbit),
                             update_data=col.update_data, weights=col.weights())
        orbits = [col.orbit(x) for x in res.x]
    """

    def __init__(self, system: System, ntst: int = 40, ncol: int = 4, scheme: str = "gauss",
                 param: str | None = None, mesh: Sequence[float] | None = None):
        self.system = system
        self.core = _core(system, ntst, ncol, scheme)
        self.tab = self.core.tab
        self.ntst, self.ncol, self.scheme = self.core.N, self.core.m, self.tab.scheme
        self.mesh = _check_mesh(mesh, self.ntst)
        self.param = param
        self.param_k = system.param_index(param) if param is not None else None

    # -- sizes and symbols ------------------------------------------------------------------
    @property
    def n_y(self) -> int:
        """Number of node values N (m+1) n."""
        return self.core.nY

    @property
    def period_index(self) -> int:
        return self.core.nY

    @property
    def param_index(self) -> int | None:
        """Index of the free parameter in x (the last entry), or None."""
        return None if self.param is None else self.core.nY + 1

    @property
    def x(self) -> ca.SX:
        """Symbolic unknowns [Y, T] or, with a free parameter, [Y, T, param]."""
        if self.param is None:
            return ca.vertcat(self.core.Y, self.core.T)
        return self.core.free_symbols(self.param_k)[0]

    @property
    def data(self) -> ca.SX:
        """Symbolic data: [Yref, p, h] (fixed parameters) or [Yref, p without param, h]."""
        if self.param is None:
            return ca.vertcat(self.core.Yref, *self.core.psyms, self.core.h)
        return self.core.free_symbols(self.param_k)[1]

    @property
    def residual(self) -> ca.SX:
        """Symbolic residual (collocation, continuity, periodicity, phase), N(m+1)n + 1 equations."""
        return self.core.residual

    def problem(self) -> CollocationProblem:
        """The residual for :func:`~casquealer.continuation.continue_curve` (cached per system
        structure, mesh size, scheme and free parameter)."""
        key = ("problem", self.param_k)
        if key not in self.core._funcs:
            self.core._funcs[key] = CollocationProblem(self)
        return self.core._funcs[key]

    # -- numeric packing --------------------------------------------------------------------
    def nodes_of(self, orbit: PeriodicOrbit) -> np.ndarray:
        """Values of an orbit at this discretisation's nodes, shape (N, m+1, n)."""
        if orbit.n_states != self.core.n:
            raise ParameterError(f"orbit has {orbit.n_states} states, the system {self.core.n}")
        return _nodes_on_mesh(orbit, self.mesh, self.tab)

    def pack(self, orbit: PeriodicOrbit) -> np.ndarray:
        """Numeric x for an orbit of any method (re-interpolated onto the mesh)."""
        x = np.r_[self.nodes_of(orbit).ravel(), orbit.period]
        if self.param is not None:
            value = orbit.system.param(self.param) if orbit.system is not None else self.system.param(self.param)
            x = np.r_[x, value]
        return x

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, float, float | None]:
        """(Y of shape (N, m+1, n), T, param value or None) from x."""
        x = np.asarray(x, float).ravel()
        Y = x[:self.core.nY].reshape(self.ntst, self.ncol + 1, self.core.n)
        return Y, float(x[self.core.nY]), (float(x[-1]) if self.param is not None else None)

    def data_value(self, ref: PeriodicOrbit | np.ndarray, system: System | None = None) -> np.ndarray:
        """Numeric data for a reference orbit (a PeriodicOrbit or an x vector) and the fixed
        parameters of ``system`` (default: this discretisation's system)."""
        Yref = self.nodes_of(ref).ravel() if isinstance(ref, PeriodicOrbit) else np.asarray(ref, float)[:self.core.nY]
        pv = (system or self.system).param_vector()
        if self.param is not None:
            pv = np.delete(pv, self.param_k)
        return np.r_[Yref, pv, np.diff(self.mesh)]

    def update_data(self, x: np.ndarray, data: Any = None) -> np.ndarray:
        """New data after an accepted point x: the phase reference becomes x's orbit."""
        return self.data_value(np.asarray(x))

    def weights(self, param_weight: float = 1.0) -> np.ndarray:
        """Arclength weights: node values weighted by their share of the period (so the norm
        approximates the L2 norm of the orbit), T and the parameter by 1 (or ``param_weight``)."""
        wn = np.diff(self.mesh)[:, None, None] * np.ones((1, self.ncol + 1, self.core.n)) / (self.ncol + 1)
        w = np.r_[wn.ravel(), 1.0]
        return np.r_[w, param_weight] if self.param is not None else w

    def system_at(self, x: np.ndarray) -> System:
        """The system with the free parameter set from x."""
        if self.param is None:
            return self.system
        return self.system.with_params(**{self.param: float(np.asarray(x).ravel()[-1])})

    def orbit(self, x: np.ndarray, info: dict | None = None) -> PeriodicOrbit:
        """PeriodicOrbit from x (free parameter applied to the system)."""
        Y, T, _ = self.unpack(x)
        return _orbit_from_nodes(self.system_at(x), Y, T, self.mesh, self.tab, info or {})

    def samples(self, x: np.ndarray, n: int = 256) -> np.ndarray:
        """Uniform samples Y(tau_k), tau_k = k / n, of the orbit x, shape (n, n_states): the
        values of ``self.orbit(x).sample(n)[1]`` (the orbit's piecewise interpolation), from one
        product with a cached sparse matrix instead of building the orbit (for amplitude
        measures along a branch)."""
        key = int(n)
        cache = self.__dict__.setdefault("_samplers", {})
        if key not in cache:
            cache[key] = self._sample_matrix(key)
        x = np.asarray(x, float).ravel()
        return cache[key] @ x[:self.core.nY].reshape(-1, self.core.n)

    def measures(self, x: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """(first-harmonic amplitudes, half peak-to-peak, u_HB) of the orbit x: the displacement
        part (the DOFs of a mechanical model, else every state) of :meth:`samples`."""
        from .measures import N_MEASURE, joint_direction, signal_measures

        ndof = getattr(self.system, "n_dof", self.system.n_states)
        return signal_measures(self.samples(x, n or N_MEASURE)[:, :ndof], joint_direction(self.system))

    def _sample_matrix(self, n: int) -> sp.csr_matrix:
        """B with samples = B @ (node values, (N (m+1), n_states)), replicating
        :func:`_orbit_from_nodes` (stored rows as combinations of the nodes) and
        ``PeriodicOrbit._eval_piecewise`` (Lagrange weights on the stored times)."""
        N, m, tab = self.ntst, self.ncol, self.tab
        nn = N * (m + 1)
        tn = node_times(self.mesh, tab)
        if tab.radau:
            t = np.r_[tn[:, :m].ravel(), 1.0]
            rows = [sp.eye(nn, format="csr")[[i * (m + 1) + j for i in range(N) for j in range(m)]],
                    sp.csr_matrix(([1.0], ([0], [nn - 1])), shape=(1, nn))]
            kk = m
        else:
            t = np.r_[tn.ravel(), 1.0]
            rows = [sp.eye(nn, format="csr"),
                    sp.csr_matrix((tab.end, (np.zeros(m + 1, int), (N - 1) * (m + 1) + np.arange(m + 1))), shape=(1, nn))]
            kk = m + 1
        R = sp.vstack(rows, format="csr")  # stored orbit rows from the node values
        s = np.arange(n) / n
        n_int = (len(t) - 1) // kk
        idx = np.clip(np.searchsorted(t[::kk], s, side="right") - 1, 0, n_int - 1)
        cols = idx[:, None] * kk + np.arange(kk + 1)[None, :]
        nodes = t[cols]
        diff = s[:, None] - nodes
        L = np.empty_like(nodes)
        for a in range(kk + 1):
            others = [b for b in range(kk + 1) if b != a]
            L[:, a] = np.prod(diff[:, others] / (nodes[:, [a]] - nodes[:, others]), axis=1)
        Lm = sp.csr_matrix((L.ravel(), cols.ravel(), np.arange(0, L.size + 1, kk + 1)), shape=(n, len(t)))
        return (Lm @ R).tocsr()

    # -- fixed-parameter solve -------------------------------------------------------------------
    def solve(self, guess: PeriodicOrbit, solver: str = DEFAULT_SOLVER, tol: float = 1e-10, max_iter: int = 30,
              reference: PeriodicOrbit | None = None, trivial_tol: float = 1e-6) -> PeriodicOrbit:
        """Solve the collocation equations at the system's fixed parameters.

        Parameters
        ----------
        guess : PeriodicOrbit
            Initial orbit (any method), re-interpolated onto the mesh.
        solver : {"newton", "ipopt"}
        tol : float
            Convergence tolerance on |F|_inf.
        reference : PeriodicOrbit, optional
            Phase reference (default: the guess).
        trivial_tol : float
            A solution whose largest peak-to-peak range of any state is below
            ``trivial_tol * max(1, |mean|_inf)`` is a collapsed (equilibrium) solution and raises.

        Raises
        ------
        ConvergenceError
            The solver did not converge (with its reason and residual), or the solution is
            trivial, or the period is not positive.
        """
        if solver not in SOLVERS:
            raise ParameterError(f"unknown collocation solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        Yg = self.nodes_of(guess)
        Yref = Yg if reference is None else self.nodes_of(reference)
        x0 = np.r_[Yg.ravel(), guess.period]
        data = np.r_[Yref.ravel(), self.system.param_vector(), np.diff(self.mesh)]
        if solver == "newton":
            asm = self.core.assembler(self.system, "fixed")
            x, st = _newton_sparse(asm, x0, data, tol, max_iter, asm.condensed)
        else:
            x, st = _ipopt(self.core, x0, data, tol, max(max_iter, 100))
        label = f"collocation ({st['solver']}, ntst={self.ntst}, ncol={self.ncol})"
        if not st["converged"]:
            raise ConvergenceError(f"{label} did not converge: {st['reason']} (|F|_inf = {st['residual']:.2e} after "
                                   f"{st['iterations']} iterations)")
        Y, T, _ = self.unpack(x)
        _check_solution(Y, T, label, trivial_tol)
        st.pop("residual_history", None)
        return _orbit_from_nodes(self.system, Y, T, self.mesh, self.tab, st)


def _check_solution(Y: np.ndarray, T: float, label: str, trivial_tol: float) -> None:
    if not (np.isfinite(T) and T > 0):
        raise ConvergenceError(f"{label} converged to a non-positive period T = {T:.6g}: not a periodic orbit")
    flat = Y.reshape(-1, Y.shape[-1])
    spread = float(np.max(flat.max(axis=0) - flat.min(axis=0)))
    scale = max(1.0, float(np.max(np.abs(flat.mean(axis=0)))))
    if spread < trivial_tol * scale:
        raise ConvergenceError(f"{label} collapsed to an equilibrium (largest peak-to-peak range {spread:.2e}): "
                               f"trivial solution rejected; start closer to the orbit or further from the Hopf point")


# ------------------------------------------------------------------------------------------
# mesh adaptation
# ------------------------------------------------------------------------------------------
def adapt_mesh(orbit: PeriodicOrbit, ntst: int | None = None) -> np.ndarray:
    """A new mesh that equidistributes h_i^{m+1} |y^{(m+1)}| for a collocation orbit.

    The m-th derivative of the collocation polynomial on interval i is the constant
    P_i = sum_k Y_{i,k} l_k^{(m)} / h_i^m; |y^{(m+1)}| at mesh point i+1 is estimated by
    |P_{i+1} - P_i|_inf / ((h_i + h_{i+1}) / 2) (periodically), averaged to the intervals. The new
    mesh points equidistribute the piecewise-constant density |y^{(m+1)}|^{1/(m+1)} (with a
    floor of 1e-3 of its mean so that flat parts keep some points).
    """
    Y, mesh, tab = orbit_nodes(orbit)
    N, m = Y.shape[0], tab.ncol
    ntst = N if ntst is None else int(ntst)
    h = np.diff(mesh)
    P = np.einsum("k,ikn->in", tab.dm, Y) / h[:, None] ** m
    jump = np.abs(np.roll(P, -1, axis=0) - P).max(axis=1) / (0.5 * (h + np.roll(h, -1)))  # at mesh point i+1
    d = 0.5 * (jump + np.roll(jump, 1))
    rho = d ** (1.0 / (m + 1))
    rho = np.maximum(rho, 1e-3 * max(rho.mean(), 1e-300))
    F = np.r_[0.0, np.cumsum(rho * h)]
    targets = np.linspace(0.0, F[-1], ntst + 1)
    new = np.interp(targets, F, mesh)
    new[0], new[-1] = 0.0, 1.0
    return new


# ------------------------------------------------------------------------------------------
# initial orbits
# ------------------------------------------------------------------------------------------
def hopf_state_vector(hp: "HopfPoint", system: System) -> np.ndarray:
    """The Hopf eigenvector in ``system``'s full state [q, q', w]: zeros for the joints' internal
    states, which the linearisation about the stuck equilibrium freezes (w' = 0 there)."""
    v = np.asarray(hp.eigenvector, complex)
    if len(v) > system.n_states:
        raise ParameterError(f"the Hopf eigenvector has {len(v)} components, the system {system.n_states} states")
    return np.r_[v, np.zeros(system.n_states - len(v), complex)]


def initial_orbit_from_hopf(hp: "HopfPoint", system: System | None = None, amplitude: float = 1e-2,
                            n: int = 64) -> PeriodicOrbit:
    """Small-amplitude orbit of a Hopf point (the linear approximation).

    y(tau) = y_eq + eps Re(v e^{2 pi i tau}), T = 2 pi / omega, with v the Hopf eigenvector
    (displacement part of unit norm), eps = ``amplitude``.
    """
    system = system or hp.model
    yeq = system.equilibrium()
    v = hopf_state_vector(hp, system)
    tau = np.linspace(0.0, 1.0, n + 1)
    y = yeq[None, :] + amplitude * np.real(v[None, :] * np.exp(2j * np.pi * tau)[:, None])
    phi = lambda s: yeq[None, :] + amplitude * np.real(v[None, :] * np.exp(2j * np.pi * np.asarray(s))[:, None])
    return PeriodicOrbit(system, tau, y, 2 * np.pi / hp.omega, "hopf", {"amplitude": amplitude}, interpolant=phi)


def _from_hopf(system: System, hp, ntst: int, ncol: int, scheme: str, mesh, solver: str, tol: float,
               max_iter: int, amplitude: float | None, target: float | None, trivial_tol: float) -> PeriodicOrbit:
    """Orbit near a Hopf point.

    With a target parameter value: amplitude-constrained solves (parameter free) at growing
    amplitudes eps, using p - p_H ~ c eps^2 (secant in eps^2) until the parameter reaches the
    target, then a fixed-parameter solve. Without one: the orbit of amplitude ``amplitude`` on
    the Hopf branch (its parameter is part of the solution).
    """
    k = system.param_index(hp.param)
    base = system.with_params(**{hp.param: hp.value})
    col = Collocation(base, ntst, ncol, scheme, param=hp.param, mesh=mesh)
    tab, core = col.tab, col.core
    yeq = base.equilibrium()
    v = hopf_state_vector(hp, base)
    tn = node_times(col.mesh, tab)
    phi = np.real(v[None, None, :] * np.exp(2j * np.pi * tn)[:, :, None])  # (N, m+1, n)
    Phi = phi[:, 1:, :].ravel()
    scale = max(1.0, float(np.max(np.abs(yeq))))
    ev = core.assembler(base, "amp", k)
    cs = ev.condensed
    h = np.diff(col.mesh)
    pv_other = np.delete(base.param_vector(), k)
    history = []

    def amp_solve(eps, x_start):
        Yref = x_start[:core.nY]
        data = np.r_[Yref, pv_other, h, Phi, yeq, eps]
        # the nonlinear terms, which decide the parameter, are O(eps^3): the tolerance must be below them
        x, st = _newton_sparse(ev, x_start, data, min(tol, 1e-6 * eps ** 3), max_iter, cs)
        if not st["converged"]:
            raise ConvergenceError(f"collocation from the Hopf point {hp.param} = {hp.value:.8g}: amplitude-"
                                   f"constrained solve at eps = {eps:.3g} did not converge: {st['reason']} "
                                   f"(|F|_inf = {st['residual']:.2e})")
        history.append((eps, float(x[-1]), st["iterations"]))
        return x, st

    def start_x(eps):
        Y0 = yeq[None, None, :] + eps * phi
        return np.r_[Y0.ravel(), 2 * np.pi / hp.omega, hp.value]

    if target is None:
        eps = (1e-2 * scale) if amplitude is None else float(amplitude)
        x, st = amp_solve(eps, start_x(eps))
        Y, T, pval = col.unpack(x)
        label = f"collocation from the Hopf point {hp.param} = {hp.value:.8g}"
        _check_solution(Y, T, label, trivial_tol)
        st.pop("residual_history", None)
        st.update(start="hopf", amplitude_constraint=eps)
        return _orbit_from_nodes(base.with_params(**{hp.param: pval}), Y, T, col.mesh, tab, st)

    dp_target = target - hp.value
    if amplitude is not None:
        guess = initial_orbit_from_hopf(hp, system, float(amplitude))
        return Collocation(system, ntst, ncol, scheme, mesh=mesh).solve(guess, solver, tol, max_iter,
                                                                       trivial_tol=trivial_tol)
    # secant in u = eps^2 on g(u) = p(u) - target, from (0, p_H)
    eps = 1e-2 * scale
    x, _ = amp_solve(eps, start_x(eps))
    u_a, g_a = 0.0, -dp_target
    u_b, g_b = eps ** 2, x[-1] - target
    c = (x[-1] - hp.value) / eps ** 2
    if c == 0 or np.sign(c) != np.sign(dp_target):
        side = "below" if c < 0 else "above"
        raise ConvergenceError(
            f"no small-amplitude orbit at {hp.param} = {target:.8g}: the periodic branch leaves the Hopf point "
            f"{hp.param} = {hp.value:.8g} towards values {side} it (p - p_H ~ {c:.3g} eps^2); start from a "
            f"parameter on the other side, or give amplitude=, or use continuation")
    for _ in range(40):
        if abs(g_b) <= 1e-3 * abs(dp_target):
            break
        u_new = u_b - g_b * (u_b - u_a) / (g_b - g_a) if g_b != g_a else 2 * u_b
        u_new = min(max(u_new, 0.25 * u_b), 16.0 * u_b)  # eps grows at most 4x per step
        eps = math.sqrt(u_new)
        x, _ = amp_solve(eps, x)
        u_a, g_a, u_b, g_b = u_b, g_b, u_new, x[-1] - target
    else:
        raise ConvergenceError(f"collocation from the Hopf point {hp.param} = {hp.value:.8g}: the branch did not reach "
                               f"{hp.param} = {target:.8g} (last {x[-1]:.8g} at amplitude {eps:.3g}; it may fold)")
    Y, T, pval = col.unpack(x)
    guess = _orbit_from_nodes(base.with_params(**{hp.param: pval}), Y, T, col.mesh, tab, {})
    orbit = Collocation(system, ntst, ncol, scheme, mesh=mesh).solve(guess, solver, tol, max_iter,
                                                                   trivial_tol=trivial_tol)
    orbit.info.update(start="hopf", hopf_steps=history)
    return orbit


def _resolve_system(model_or_system, guess, params) -> System:
    from .linear import HopfPoint

    base = model_or_system
    if base is None:
        if isinstance(guess, HopfPoint):
            base = guess.model
        elif isinstance(guess, PeriodicOrbit) and guess.system is not None:
            base = guess.system
        else:
            raise ParameterError("periodic_orbit needs a model unless the guess is a HopfPoint or carries one")
    if not isinstance(base, System):
        raise ParameterError(f"expected a System (model), got {type(base).__name__}")
    return base.with_params(**params) if params else base


def periodic_orbit(model_or_system: System | None, guess, method: str = "collocation", ntst: int = 40,
                   ncol: int = 4, solver: str = DEFAULT_SOLVER, *, scheme: str = "gauss",
                   mesh: Sequence[float] | None = None, adapt: int = 0, amplitude: float | None = None,
                   tol: float = 1e-10, max_iter: int = 30, trivial_tol: float = 1e-6,
                   **params: float) -> PeriodicOrbit:
    """One periodic orbit of a model at fixed parameters (no continuation).

    Solves dy/dtau = T f(y, p), y(1) = y(0), int <y, y_ref'> dtau = 0 by orthogonal collocation
    (see the module docstring), or finds it by time integration.

    Parameters
    ----------
    model_or_system : System or None
        The model (None: take it from the guess).
    guess : HopfPoint, PeriodicOrbit, (t, Y) tuple, or state vector
        * HopfPoint: the small-amplitude orbit y_eq + eps Re(v e^{2 pi i tau}), T = 2 pi / omega.
          If ``params`` sets the Hopf parameter, eps is found from amplitude-constrained solves
          (p - p_H ~ c eps^2) so that the orbit lands on that value; with ``amplitude=`` given,
          that eps is used directly. If the Hopf parameter is not set, the orbit of amplitude
          ``amplitude`` (default 1e-2) on the Hopf branch is returned, with the parameter value
          it has there.
        * PeriodicOrbit (collocation, HB, simulation): re-interpolated onto the mesh.
        * (t, Y): a simulated steady state covering at least one period; the period is
          estimated from Poincare-section crossings.
        * a state vector (``method="simulation"`` only): initial condition.
    method : {"collocation", "simulation"}
        ``"simulation"`` integrates to the periodic steady state (:func:`casquealer.simulate.steady_state_orbit`).
    ntst, ncol : int
        Mesh intervals and collocation degree.
    solver : {"newton", "ipopt"}
    scheme : {"gauss", "radau"}
    mesh : array, optional
        Non-uniform mesh (ntst + 1 points from 0 to 1).
    adapt : int
        Number of mesh-adaptation passes after the first solve.
    amplitude : float, optional
        Amplitude eps for a HopfPoint guess.
    tol, max_iter : float, int
        Newton/IPOPT tolerance on |F|_inf and iteration limit.
    trivial_tol : float
        Threshold for rejecting a collapsed (equilibrium) solution.
    **params : float
        Parameter overrides for the model.

    Returns
    -------
    PeriodicOrbit
        ``method="collocation"``; ``info`` has the solver statistics, residual, mesh.

    Raises
    ------
    ConvergenceError
        Non-convergence, a trivial solution, or no orbit on the requested side of a Hopf point.
    """
    from .linear import HopfPoint

    if method == "simulation":
        from .simulate import steady_state_orbit

        system = _resolve_system(model_or_system, guess, params)
        if isinstance(guess, HopfPoint):
            y0 = initial_orbit_from_hopf(guess, system, amplitude or 1e-2)(0.0)
        elif isinstance(guess, PeriodicOrbit):
            y0 = guess(0.0)
        elif isinstance(guess, tuple):
            y0 = np.asarray(guess[1])[-1]
        else:
            y0 = np.asarray(guess, float)
        return steady_state_orbit(system, y0)
    if method != "collocation":
        raise ParameterError(f"unknown method {method!r} for periodic_orbit; use 'collocation' or 'simulation'")

    system = _resolve_system(model_or_system, guess, params)
    t0 = time.perf_counter()
    if isinstance(guess, HopfPoint):
        if guess.param not in system.param_names:
            raise ParameterError(f"Hopf parameter {guess.param!r} is not a parameter of {system.describe()}")
        hp_model = guess.model
        if list(getattr(hp_model, "param_names", [])) == list(system.param_names):
            for name in system.param_names:
                a, b = hp_model.param(name), system.param(name)
                if name != guess.param and abs(a - b) > 1e-12 * (1.0 + abs(a)):
                    raise ParameterError(f"the Hopf point was computed with {name} = {a:g}, the model has {name} = {b:g}; "
                                         f"compute the Hopf point for this model")
        target = params.get(guess.param)
        if target is None:
            system = system.with_params(**{guess.param: guess.value})
        orbit = _from_hopf(system, guess, ntst, ncol, scheme, mesh, solver, tol, max_iter, amplitude,
                           None if target is None else float(target), trivial_tol)
        system = orbit.system
    else:
        if isinstance(guess, PeriodicOrbit):
            start = guess
        elif isinstance(guess, tuple) and len(guess) == 2:
            from .simulate import orbit_from_samples

            start = orbit_from_samples(system, guess[0], guess[1])
        else:
            raise ParameterError("guess must be a HopfPoint, a PeriodicOrbit or a (t, Y) tuple for collocation")
        if start.n_states != system.n_states:
            raise ParameterError(f"guess has {start.n_states} states, the system {system.n_states}")
        orbit = Collocation(system, ntst, ncol, scheme, mesh=mesh).solve(start, solver, tol, max_iter,
                                                                        trivial_tol=trivial_tol)
    for _ in range(int(adapt)):
        new_mesh = adapt_mesh(orbit)
        info = orbit.info
        orbit = Collocation(system, ntst, ncol, scheme, mesh=new_mesh).solve(orbit, solver, tol, max_iter,
                                                                            trivial_tol=trivial_tol)
        orbit.info.update({k: v for k, v in info.items() if k in ("start", "hopf_steps")})
    orbit.info["adapted"] = int(adapt)
    orbit.info["total_time"] = time.perf_counter() - t0
    return orbit


# ------------------------------------------------------------------------------------------
# measurement of the solvers (module docstring table)
# ------------------------------------------------------------------------------------------
def benchmark_solvers(repeats: int = 5, sizes: Sequence[tuple[int, int]] = ((40, 4), (80, 4))) -> list[dict]:
    """Time Newton and IPOPT on Van der Pol and the polynomial brake model.

    Each solve starts from the converged orbit with its period perturbed by 1% and its states
    scaled by 1.02 (a continuation-corrector-like start); median wall time of ``repeats``.
    """
    from .brake import BrakeModel
    from .vanderpol import VanDerPol
    from .simulate import steady_state_orbit

    rows = []
    cases = [("vanderpol", VanDerPol(), np.array([2.0, 0.0])),
             ("brake-poly kx=20", BrakeModel.paper("polynomial", kx=20.0), np.array([0.5, -3.0, 0.0, 0.0, 0.0, 0.0]))]
    for name, system, y0 in cases:
        sim = steady_state_orbit(system, y0)
        for N, m in sizes:
            ref = periodic_orbit(system, sim, ntst=N, ncol=m)
            pert = PeriodicOrbit(system, ref.t, 1.02 * ref.y, 1.01 * ref.period, "perturbed", dict(ref.info))
            col = Collocation(system, N, m)
            for solver in SOLVERS:
                t0 = time.perf_counter()
                col.solve(pert, solver, reference=ref)  # warm up (function/IPOPT construction)
                first = time.perf_counter() - t0
                times, totals, its = [], [], []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    o = col.solve(pert, solver, reference=ref)
                    totals.append(time.perf_counter() - t0)
                    times.append(o.info["time"])
                    its.append(o.info["iterations"])
                rows.append({"system": name, "ntst": N, "ncol": m, "solver": solver,
                             "time_ms": 1e3 * float(np.median(times)), "total_ms": 1e3 * float(np.median(totals)),
                             "first_ms": 1e3 * first, "iterations": int(np.median(its)), "period": o.period,
                             "period_error": abs(o.period - ref.period)})
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in benchmark_solvers():
        print(f"{row['system']:>18}  N={row['ntst']:3d} m={row['ncol']}  {row['solver']:>6}: "
              f"{row['time_ms']:8.2f} ms solver ({row['total_ms']:7.2f} ms with interpolation of the guess; first "
              f"call {row['first_ms']:7.0f} ms)  {row['iterations']:2d} it  "
              f"T={row['period']:.10f}")
