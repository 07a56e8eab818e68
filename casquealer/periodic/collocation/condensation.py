"""Structured linear solves of the collocation equations: condensation of the inner values.

Newton steps are solved by :class:`CondensedSolver`: the inner collocation values are
eliminated interval by interval (batched dense solves) and the remaining cyclic
block-bidiagonal bordered system in the mesh values is solved by a stable-when-bounded
recursion (a doubling scan of the interval transfer maps; sparse LU with pivoting as
fallback). States whose right-hand side depends on none of them (the displacements of a
mechanical system) are eliminated first with a precomputed inverse, so only an m (n - |K|)
Schur complement is factorised per interval (brake: 12 x 12 instead of 24 x 24). The product
of the interval transfer matrices -- the monodromy matrix -- is a by-product of every solve,
and the Floquet multipliers are obtained from the transfer matrices without forming that
product where it would be inaccurate (:meth:`CondensedSolver.multipliers`,
:mod:`casquealer.core.matrix_products`).
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack as _lapack

from casquealer.core.kernels import compiled_kernels
from casquealer.core.matrix_products import ProductEigen, product_eigenvalues
from casquealer.periodic.collocation import condensation_kernel
from casquealer.periodic.collocation.scheme import CollocationTable


# ------------------------------------------------------------------------------------------
# structured linear solver: condensation of the inner collocation values
# ------------------------------------------------------------------------------------------
def kinematic_states(dep: np.ndarray) -> tuple[int, ...]:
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
    displacements of a mechanical system, see :func:`kinematic_states`): the K-block of Ac_i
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
        self.nb, self.nY = nb, N * nb
        self.nrow, self.ncol = sparsity.size1(), sparsity.size2()
        self.k = self.ncol - self.nY
        self.nnz = sparsity.nnz()
        self._index_blocks(sparsity)
        self._kinematic_elimination(kinematic, table)
        self._work_arrays()
        self._reduced_pattern()
        self.last_monodromy: np.ndarray | None = None
        #: max-abs of the partial products of the last successful recursion (with last_monodromy)
        self.last_growth = float("nan")
        self.recursion = True
        #: the compiled kernel (:mod:`.condensation_kernel`) when :func:`compiled_kernels` says so
        self.compiled = compiled_kernels()
        self._kernel, self._transfer_kernel = condensation_kernel.compiled_kernels() if self.compiled else (None, None)

    def _index_blocks(self, sparsity: ca.Sparsity) -> None:
        """Positions of the Jacobian's nonzeros in the interval blocks (an appended 0.0 where a
        block entry is structurally absent): diagonal blocks, the next interval's first nodes,
        the border columns, the extra rows."""
        N, n, nb, nY = self.N, self.n, self.nb, self.nY
        mn = self.m * n
        row = np.asarray(sparsity.row(), np.int64)
        colind = np.asarray(sparsity.colind(), np.int64)
        col = np.repeat(np.arange(self.ncol), np.diff(colind))
        pos = np.arange(len(row))
        zero = self.nnz  # index of an appended 0.0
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


    def _kinematic_elimination(self, kinematic: Sequence[int], table) -> None:
        """The permutation [K states of all points, the others] of the inner unknowns and the
        constant inverse of the K block (states whose right-hand side depends on none of K)."""
        m, n = self.m, self.n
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

    def _work_arrays(self) -> None:
        """Persistent work arrays, written at the structurally present positions only (the others
        stay zero): per interval the augmented collocation block [Ac | Bc | Zc | -rc] (rows and
        inner columns permuted) and the continuity block [Ak | Bk | Zk | -rk | C]."""
        N, n, nb, nY = self.N, self.n, self.nb, self.nY
        mn = self.m * n
        zero = self.nnz
        idx_blk, idx_next, idx_z, perm = self.idx_blk, self.idx_next, self.idx_z, self.perm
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

    def _reduced_pattern(self) -> None:
        """COO pattern of the reduced matrix: N n continuity rows, then k extra rows."""
        N, n = self.N, self.n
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
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is caught just below
            H = _affine_prefix(C)
            growth = np.abs(H[:, :, :n]).max()
        if not (growth <= self.GROWTH_LIMIT and np.isfinite(H.sum())):
            return None
        self.last_monodromy = H[N, :, :n].copy()
        self.last_growth = float(growth)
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

    @property
    def _kernel_indices(self) -> list[np.ndarray]:
        """The index arrays of the compiled kernels, int64 and contiguous."""
        if not hasattr(self, "_kargs"):
            N = self.N
            per_a, per_k = self._aug[0].size, self._kb[0].size  # entries of one interval's blocks
            a_ptr = np.searchsorted(self._aug_dst, np.arange(N + 1) * per_a)
            k_ptr = np.searchsorted(self._kb_dst, np.arange(N + 1) * per_k)
            self._kargs = [np.ascontiguousarray(a, np.int64) for a in
                           (self._aug_src, self._aug_dst % per_a, a_ptr, self._kb_src, self._kb_dst % per_k, k_ptr,
                            self.perm, self._ein_cols, self._e0_cols, self._ez_r, self._ez_c, self._ez_s)]
        return self._kargs

    def _solve_compiled(self, nz: np.ndarray, rhs: np.ndarray, extra: np.ndarray) -> np.ndarray | None:
        """The recursion path of :meth:`solve` by the compiled kernel; None where the caller must take
        the numpy path (a singular block, growth above GROWTH_LIMIT)."""
        self._nz = nz
        out = np.empty(self.ncol)
        mono = np.empty((self.n, self.n))
        det = np.zeros(1)
        growth = self._kernel(nz, rhs, np.ascontiguousarray(extra), *self._kernel_indices,
                              self.q_jac, float(self.GROWTH_LIMIT), *self._kernel_kinematic, out, mono, det)
        self.last_monodromy, self.last_growth, self.last_det_sign = None, float("nan"), 0
        if growth < 0:
            return None
        self.last_monodromy, self.last_growth = mono, float(growth)
        # det [J; extra] = (-1)^(m n n N^2) det(Ckk)^N prod_i det(Schur_i) det(M_s): the interleaved
        # row and column blocks reordered (inner values first), the -I continuity blocks eliminated
        n, N, mn = self.n, self.N, self.m * self.n
        self.last_det_sign = int(det[0] * (-1.0) ** ((mn * n * N * N) % 2))
        return out

    @property
    def _kernel_kinematic(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(Ckk, Ekk, sign det Ckk) for the compiled kernels; 0 x 0 blocks without the elimination."""
        if not hasattr(self, "_kkin"):
            if self._Ekk is None:
                self._kkin = (np.zeros((0, 0)), np.zeros((0, 0)), 1.0)
            else:
                self._kkin = (np.ascontiguousarray(self._Ckk), np.ascontiguousarray(self._Ekk),
                              float(np.linalg.slogdet(self._Ckk)[0]))
        return self._kkin

    def determinant_sign(self, nz: np.ndarray, extra_rows: np.ndarray) -> int | None:
        """Sign of det [J; extra_rows] from the condensation (the compiled path); None where it
        cannot tell (no compiled kernel, recursion unsafe): the caller then factorises the matrix."""
        nz = np.ascontiguousarray(nz, float)
        if self._kernel is None or not self.recursion:
            return None
        extra = np.atleast_2d(np.asarray(extra_rows, float))
        if self.q_jac + extra.shape[0] != self.k:
            raise ValueError("system is not square")
        if self._solve_compiled(nz, np.zeros(self.ncol), extra) is None:
            return None
        return self.last_det_sign

    def transfer_matrices(self, nz: np.ndarray) -> np.ndarray:
        """Interval transfer matrices T_i (N, n, n) from the Jacobian nonzeros: with the border
        unknowns (T, parameter) held fixed, dY_{i+1,0} = T_i dY_{i,0},
        T_i = -C_i^{-1} (Bk_i - Ak_i Ac_i^{-1} Bc_i)."""
        nz = np.ascontiguousarray(nz, float)
        if self._transfer_kernel is not None:
            Tk = np.empty((self.N, self.n, self.n))
            if self._transfer_kernel(nz, *self._kernel_indices[:9], self.k, *self._kernel_kinematic[:2], Tk):
                return Tk
        self._load(nz, None, None)
        _, C, Cn = self._reduce()
        Tm = C[:, :self.n, :self.n]
        if self._minus_identity_next(nz):
            return Tm.copy()
        return -np.linalg.solve(Cn, Tm)

    def monodromy(self, nz: np.ndarray) -> np.ndarray:
        """M = T_{N-1} ... T_0 (see :func:`casquealer.floquet.monodromy_condensation`); inf/nan
        where the product overflows. For the multipliers use :meth:`multipliers`."""
        Ti = self.transfer_matrices(nz)
        with np.errstate(over="ignore", invalid="ignore"):
            return _affine_prefix(Ti)[-1].copy()

    def multipliers(self, nz: np.ndarray, flow: np.ndarray | None = None,
                    method: str = "auto") -> tuple[np.ndarray, ProductEigen]:
        """Floquet multipliers, the eigenvalues of T_{N-1} ... T_0, from the transfer matrices
        (:meth:`transfer_matrices`) by :func:`~casquealer.core.matrix_products.product_eigenvalues`:
        the formed product where that is safe, else the block periodic Schur form, which never
        forms it. ``flow`` (f(y(0)), optional) identifies the trivial multiplier by its
        eigenvector (``info.trivial_index``); ``info.product`` is the monodromy matrix where it
        was formed and is finite."""
        return product_eigenvalues(self.transfer_matrices(nz), flow, method=method)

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
        if self._kernel is not None and self.recursion:
            out = self._solve_compiled(nz, rhs, extra)
            if out is not None:
                return out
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
        self.last_monodromy, self.last_growth = None, float("nan")
        sol = None
        if self.recursion and self._minus_identity_next(nz):
            sol = self._solve_recursion(C, Ered0, Eredz, cre)
        if sol is None:
            data = np.concatenate([C[:, :, :n].ravel(), Cn.ravel(), C[:, :, n:n + k].ravel(),
                                   np.concatenate([Ered0.transpose(1, 0, 2).reshape(k, -1), Eredz], axis=1).ravel()])
            M = sp.csc_matrix((data, (self._rows, self._cols)), shape=self._shape)
            lu = spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1)
            sol = lu.solve(np.concatenate([-C[:, :, n + k].ravel(), cre]))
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
