"""The condensed bordered solve of the collocation equations as one compiled loop (numba).

The same elimination as :meth:`CondensedSolver.solve
<casquealer.periodic.collocation.condensation.CondensedSolver.solve>` (see its docstring for the
block names), written as plain loops over the mesh intervals for :func:`casquealer.core.kernels.compile_kernel`:

1. per interval, X_i = Ac_i^{-1} [Bc_i | Zc_i | -rc_i]: with the kinematic elimination (and
   blocks small enough), :data:`LANES` intervals side by side (one SIMD lane each) by an LU with
   threshold pivoting, an interval that needs row exchanges alone by LU with partial pivoting (the
   same solution to rounding); otherwise interval by interval with partial pivoting;
2. the reduced maps [T_i | G_i | -c_i] = [Bk_i | Zk_i | -rk_i] - Ak_i X_i and the bordering rows
   reduced the same way;
3. the recursion H_0 = [I, 0], H_{i+1} = [T_i | G_i | -c_i] H_i + [0 | G_i | -c_i] (y_i = H_i [y_0; z; 1]),
   with its growth max_i |P_i| (P_i the leading n x n block of H_i: P_N is the monodromy matrix);
4. the (n + k) system of periodicity and bordering rows by LU, then the mesh and inner values.

The kernel reports failure (a zero pivot, a non-finite value, growth above the limit) instead of
raising, and the caller falls back to the numpy path (sparse LU where the recursion is unsafe).
"""

from __future__ import annotations

import numpy as np

from casquealer.core.kernels import compile_module_kernels


def lu_solve_augmented(M: np.ndarray, p: int) -> float:
    """Solve A X = B in place for the augmented rows M = [A | B] (p x (p + r)): Gaussian
    elimination with partial pivoting, each row update one contiguous loop over the columns of A
    and B, then back substitution; M[:, p:] holds X afterwards (the multipliers of L are not
    kept). Returns the sign of det(A), 0.0 at a zero or non-finite pivot."""
    w = M.shape[1]
    sign = 1.0
    for c in range(p):
        piv, best = c, abs(M[c, c])
        for i in range(c + 1, p):
            v = abs(M[i, c])
            if v > best:
                piv, best = i, v
        if not (best > 0.0) or not np.isfinite(best):
            return 0.0
        if M[piv, c] < 0.0:
            sign = -sign
        if piv != c:
            sign = -sign
            for j in range(c, w):
                M[c, j], M[piv, j] = M[piv, j], M[c, j]
        inv = 1.0 / M[c, c]
        for i in range(c + 1, p):
            f = M[i, c] * inv
            if f != 0.0:
                for j in range(c + 1, w):
                    M[i, j] -= f * M[c, j]
    for c in range(p - 1, -1, -1):
        for i in range(c + 1, p):
            a = M[c, i]
            if a != 0.0:
                for j in range(p, w):
                    M[c, j] -= a * M[i, j]
        inv = 1.0 / M[c, c]
        for j in range(p, w):
            M[c, j] *= inv
    return sign


def inner_solve(aug_i, Ekk, X_i, P, SA) -> float:
    """X_i = Ac_i^{-1} [Bc_i | Zc_i | -rc_i] of one interval; ``aug_i`` = [Ac_i | Bc_i | Zc_i | -rc_i]
    (mn x (mn + c1)) is overwritten. With the kinematic elimination (``Ekk`` the constant inverse
    of the K block, mK x mK; 0 x 0 without): P = Ekk [Akr | Z_K], the Schur complement and its
    right-hand sides SA = [Arr | Z_R] - Ark P by LU, then X_K = P_z - P_r X_R; products skip zero
    entries (Ekk is a Kronecker product with the identity, Ark block diagonal over the points).
    The work arrays P and SA are contiguous, so that the compiled loops index them without
    strides. Returns the sign of det(Ac_i) (times that of det(Ckk) with the elimination), 0.0 at a
    singular block."""
    mn = aug_i.shape[0]
    c1 = X_i.shape[1]
    mK = Ekk.shape[0]
    if mK == 0:
        sign = lu_solve_augmented(aug_i, mn)
        for r in range(mn):
            for c in range(c1):
                X_i[r, c] = aug_i[r, mn + c]
        return sign
    mR = mn - mK
    w = mR + c1  # columns of [Akr | Z_K]: inner R values, then the right-hand columns
    for r in range(mK):
        for c in range(w):
            P[r, c] = 0.0
        for q in range(mK):
            e = Ekk[r, q]
            if e != 0.0:
                for c in range(w):
                    P[r, c] += e * aug_i[q, mK + c]
    # the products written out: through _minus_product this function ran 1.2x slower (measured)
    for r in range(mR):
        for c in range(w):
            SA[r, c] = aug_i[mK + r, mK + c]
        for q in range(mK):
            a = aug_i[mK + r, q]
            if a != 0.0:
                for c in range(w):
                    SA[r, c] -= a * P[q, c]
    sign = lu_solve_augmented(SA, mR)
    if sign == 0.0:
        return 0.0
    for r in range(mR):
        for c in range(c1):
            X_i[mK + r, c] = SA[r, mR + c]
    for r in range(mK):
        for c in range(c1):
            X_i[r, c] = P[r, mR + c]
        for q in range(mR):
            a = P[r, q]
            if a != 0.0:
                for c in range(c1):
                    X_i[r, c] -= a * SA[q, mR + c]
    return sign


def _minus_product(D, C, c0, cc, A, a0, ac, nq, X, xc, nr, nc) -> None:
    """D[r, c] = C[c0 + r, cc + c] - sum_q A[a0 + r, ac + q] X[q, xc + c] (r < nr, c < nc, q < nq),
    skipping the zero entries of A; :func:`_lanes_minus_product` for blocks side by side."""
    for r in range(nr):
        for c in range(nc):
            D[r, c] = C[c0 + r, cc + c]
        for q in range(nq):
            a = A[a0 + r, ac + q]
            if a != 0.0:
                for c in range(nc):
                    D[r, c] -= a * X[q, xc + c]


#: intervals reduced side by side by :func:`reduce_intervals_in_lanes`, one per SIMD lane
LANES = 16
#: the unpivoted LU of :func:`lu_in_lanes` accepts a pivot of at least this fraction of the largest
#: entry below it in its column (threshold pivoting: element growth at most (1 + 1 / PIVOT_THRESHOLD)
#: per step); an interval with a smaller pivot is reduced again with partial pivoting
PIVOT_THRESHOLD = 0.1
#: the lanes' work arrays stay below this many bytes (in the cache next to the core), else the
#: intervals are reduced one by one
LANES_MAX_BYTES = 2 ** 21


def load_continuity(i, nz, rhs, extra, q_jac, ein_cols, e0_cols, kb_src, kb_loc, kb_ptr, mn, K) -> bool:
    """Interval i's continuity block [Ak | Bk | Zk | -rk | C] and the caller's bordering rows
    restricted to it into K (zeroed first; ``rhs`` of length 0: zero right-hand sides). False
    where C_i is not -I."""
    n = e0_cols.shape[1]
    W = K.shape[1] - n
    k = W - mn - n - 1
    K[:, :] = 0.0
    fk = K.reshape(-1)
    for t in range(kb_ptr[i], kb_ptr[i + 1]):
        fk[kb_loc[t]] = nz[kb_src[t]]
    for r in range(n):
        for c in range(n):
            if K[r, W + c] != (-1.0 if r == c else 0.0):
                return False
    if rhs.shape[0] > 0:
        for r in range(n):
            K[r, mn + n + k] = -rhs[i * (mn + n) + mn + r]
    for j in range(extra.shape[0]):
        for r in range(mn):
            K[n + q_jac + j, r] = extra[j, ein_cols[i, r]]
        for r in range(n):
            K[n + q_jac + j, mn + r] = extra[j, e0_cols[i, r]]
    return True


def load_collocation(i, nz, rhs, perm, aug_src, aug_loc, aug_ptr, n, A) -> None:
    """Interval i's collocation block [Ac | Bc | Zc | -rc] into A (mn x W, zeroed first)."""
    mn, W = A.shape
    A[:, :] = 0.0
    fa = A.reshape(-1)
    for t in range(aug_ptr[i], aug_ptr[i + 1]):
        fa[aug_loc[t]] = nz[aug_src[t]]
    if rhs.shape[0] > 0:
        for r in range(mn):
            A[r, W - 1] = -rhs[i * (mn + n) + perm[r]]


def kinematic_block_matches(A, Ckk) -> bool:
    """Whether the K block of A (its leading mK x mK) equals Ckk, so that the kinematic
    elimination applies (False without kinematic states)."""
    mK = Ckk.shape[0]
    if mK == 0:
        return False
    for r in range(mK):
        for c in range(mK):
            if A[r, c] != Ckk[r, c]:
                return False
    return True


def reduce_interval(i, nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, Ckk, Ekk,
                    ckk_sign, A, P, SA, X, CE, K) -> float:
    """Interval i alone (``K`` already loaded by :func:`load_continuity`): its collocation block,
    the inner solve X_i with partial pivoting (:func:`inner_solve`) and the reduced maps CE_i.
    Returns the sign of det(Ac_i), 0.0 at a singular block."""
    n = e0_cols.shape[1]
    load_collocation(i, nz, rhs, perm, aug_src, aug_loc, aug_ptr, n, A)
    kin = kinematic_block_matches(A, Ckk)
    si = inner_solve(A, Ekk if kin else np.zeros((0, 0)), X[i], P, SA)  # contiguous like Ekk: one compiled type
    if si == 0.0:
        return 0.0
    mn = A.shape[0]
    _minus_product(CE[i], K, 0, mn, K, 0, 0, mn, X[i], 0, CE.shape[1], CE.shape[2])  # the reduced maps
    return si * (ckk_sign if kin else 1.0)


def lu_in_lanes(S, p, nl, ok, sg, f, mx) -> None:
    """The augmented rows S = [A | B] (p x (p + r) x lanes) of ``nl`` systems side by side, each
    solved A X = B in place without pivoting (S[:, p:] holds X afterwards), the lane index
    innermost so that every loop over the lanes is one vector operation. Lanes with a pivot below
    :data:`PIVOT_THRESHOLD` of its column's largest entry, zero or not finite get ``ok`` False (their
    values are then meaningless); ``sg`` gets the sign of det(A) of each lane; ``f`` and ``mx`` are
    work arrays of the lanes' length."""
    w = S.shape[1]
    for t in range(nl):
        sg[t] = 1.0
    for c in range(p):
        for t in range(nl):
            mx[t] = abs(S[c, c, t])
        for i in range(c + 1, p):
            for t in range(nl):
                v = abs(S[i, c, t])
                mx[t] = v if v > mx[t] else mx[t]
        for t in range(nl):
            d = S[c, c, t]
            if not (abs(d) >= PIVOT_THRESHOLD * mx[t] and abs(d) > 0.0 and mx[t] < np.inf):
                ok[t] = False
                d = 1.0
            if d < 0.0:
                sg[t] = -sg[t]
            f[t] = 1.0 / d
        for i in range(c + 1, p):
            for t in range(nl):
                mx[t] = S[i, c, t] * f[t]  # the multiplier l_ic
            for j in range(c + 1, w):
                for t in range(nl):
                    S[i, j, t] -= mx[t] * S[c, j, t]
    for c in range(p - 1, -1, -1):
        for i in range(c + 1, p):
            for t in range(nl):
                mx[t] = S[c, i, t]
            for j in range(p, w):
                for t in range(nl):
                    S[c, j, t] -= mx[t] * S[i, j, t]
        for t in range(nl):
            d = S[c, c, t]
            f[t] = 1.0 / d if d != 0.0 else 0.0
        for j in range(p, w):
            for t in range(nl):
                S[c, j, t] *= f[t]


def reduce_intervals_in_lanes(nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, kb_src,
                              kb_loc, kb_ptr, Ckk, Ekk, ckk_sign, X, CE) -> float:
    """:func:`reduce_intervals` with the kinematic elimination, :data:`LANES` intervals at a time side
    by side (the lane index innermost: the blocks, P = Ekk [Akr | Z_K], the Schur complement with
    its right-hand sides [Arr | Z_R] - Ark P and its LU by :func:`lu_in_lanes`, X_K = P_z - P_r X_R
    and the reduced maps, each loop over the lanes one vector operation; products skip terms that
    vanish in every lane). An interval whose K block is not Ckk or whose unpivoted LU meets a small
    pivot is reduced alone with partial pivoting (:func:`reduce_interval`). Same arguments and result."""
    N, mn, c1 = X.shape[0], X.shape[1], X.shape[2]
    n = e0_cols.shape[1]
    k = c1 - n - 1
    W = mn + c1
    mK = Ckk.shape[0]
    mR = mn - mK
    w = mR + c1
    rows = CE.shape[1]
    nb = mn + n
    L = LANES
    AT = np.empty((mn, W, L))
    KT = np.empty((n + k, W + n, L))
    P = np.empty((mK, w, L))
    S = np.empty((mR, w, L))
    XT = np.empty((mn, c1, L))
    CT = np.empty((rows, c1, L))
    ok = np.empty(L, np.bool_)
    sg, f, mx = np.empty(L), np.empty(L), np.empty(L)
    A1, P1, SA1, K1 = np.empty((mn, W)), np.empty((mK, w)), np.empty((mR, w)), np.empty((n + k, W + n))
    sign = 1.0
    for i0 in range(0, N, L):
        nl = min(L, N - i0)
        # the blocks of the nl intervals, lane t = interval i0 + t
        AT[:, :, :] = 0.0
        KT[:, :, :] = 0.0
        fa, fk = AT.reshape(-1), KT.reshape(-1)
        for t in range(nl):
            i = i0 + t
            for s in range(aug_ptr[i], aug_ptr[i + 1]):
                fa[aug_loc[s] * L + t] = nz[aug_src[s]]
            for s in range(kb_ptr[i], kb_ptr[i + 1]):
                fk[kb_loc[s] * L + t] = nz[kb_src[s]]
            if rhs.shape[0] > 0:
                for r in range(mn):
                    AT[r, W - 1, t] = -rhs[i * nb + perm[r]]
                for r in range(n):
                    KT[r, W - 1, t] = -rhs[i * nb + mn + r]
            for j in range(extra.shape[0]):
                for r in range(mn):
                    KT[n + q_jac + j, r, t] = extra[j, ein_cols[i, r]]
                for r in range(n):
                    KT[n + q_jac + j, mn + r, t] = extra[j, e0_cols[i, r]]
        for t in range(nl):
            ok[t] = True
        for r in range(n):
            for c in range(n):
                for t in range(nl):
                    if KT[r, W + c, t] != (-1.0 if r == c else 0.0):
                        return 0.0
        for r in range(mK):
            for c in range(mK):
                e = Ckk[r, c]
                for t in range(nl):
                    if AT[r, c, t] != e:
                        ok[t] = False
        # P = Ekk [Akr | Z_K]
        for r in range(mK):
            for c in range(w):
                for t in range(nl):
                    P[r, c, t] = 0.0
            for q in range(mK):
                e = Ekk[r, q]
                if e != 0.0:
                    for c in range(w):
                        for t in range(nl):
                            P[r, c, t] += e * AT[q, mK + c, t]
        # S = [Arr | Z_R] - Ark P
        _lanes_minus_product(S, AT, mK, mK, AT, mK, 0, mK, P, 0, mR, w, nl)
        lu_in_lanes(S, mR, nl, ok, sg, f, mx)
        # X = [P_z - P_r X_R; X_R]
        _lanes_minus_product(XT, P, 0, mR, P, 0, 0, mR, S, mR, mK, c1, nl)
        for r in range(mR):
            for c in range(c1):
                for t in range(nl):
                    XT[mK + r, c, t] = S[r, mR + c, t]
        # the reduced maps CE = K[:, mn:mn + c1] - K[:, :mn] X
        _lanes_minus_product(CT, KT, 0, mn, KT, 0, 0, mn, XT, 0, rows, c1, nl)
        for t in range(nl):
            i = i0 + t
            if ok[t]:
                for r in range(mn):
                    for c in range(c1):
                        X[i, r, c] = XT[r, c, t]
                for r in range(rows):
                    for c in range(c1):
                        CE[i, r, c] = CT[r, c, t]
                sign *= sg[t] * ckk_sign
            else:
                load_continuity(i, nz, rhs, extra, q_jac, ein_cols, e0_cols, kb_src, kb_loc, kb_ptr, mn, K1)
                si = reduce_interval(i, nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, Ckk,
                                     Ekk, ckk_sign, A1, P1, SA1, X, CE, K1)
                if si == 0.0:
                    return 0.0
                sign *= si
    return sign


def _lanes_minus_product(D, C, c0, cc, A, a0, ac, nq, X, xc, nr, nc, nl) -> None:
    """:func:`_minus_product` lane by lane for the first ``nl`` lanes (the last index of every
    array); terms whose factor of A vanishes in every lane are skipped (the blocks share their
    sparsity)."""
    for r in range(nr):
        for c in range(nc):
            for t in range(nl):
                D[r, c, t] = C[c0 + r, cc + c, t]
        for q in range(nq):
            if _any_nonzero(A[a0 + r, ac + q], nl):
                for c in range(nc):
                    for t in range(nl):
                        D[r, c, t] -= A[a0 + r, ac + q, t] * X[q, xc + c, t]


def _any_nonzero(v, nl) -> bool:
    """Whether any of the first ``nl`` lanes of v is nonzero."""
    for t in range(nl):
        if v[t] != 0.0:
            return True
    return False


def reduce_intervals(nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, kb_src, kb_loc,
                     kb_ptr, Ckk, Ekk, ckk_sign, X, CE) -> float:
    """Interval by interval: the Jacobian nonzeros of the interval written into zeroed blocks
    [Ac | Bc | Zc | -rc] and [Ak | Bk | Zk | -rk | C] (``rhs`` of length 0: zero right-hand sides),
    the caller's bordering rows restricted to it, the checks C_i = -I and (kinematic elimination)
    K block = Ckk, the inner solve X_i (:func:`inner_solve`) and the reduced maps
    CE_i = kb_i[:, mn:mn + c1] - kb_i[:, :mn] X_i (continuity rows, then bordering rows; CE may
    hold the continuity rows only). With kinematic states and blocks small enough
    (:data:`LANES_MAX_BYTES`), :data:`LANES` intervals at a time (:func:`reduce_intervals_in_lanes`).
    Returns the sign of prod_i det(Ac_i), 0.0 where the caller must take the numpy path (C_i not -I,
    a singular block)."""
    N, mn, c1 = X.shape[0], X.shape[1], X.shape[2]
    n = e0_cols.shape[1]
    k = c1 - n - 1
    W = mn + c1
    if Ckk.shape[0] > 0 and 8 * LANES * (mn * W + (n + k) * (W + n)) <= LANES_MAX_BYTES:
        return reduce_intervals_in_lanes(nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr,
                                         kb_src, kb_loc, kb_ptr, Ckk, Ekk, ckk_sign, X, CE)
    mK = Ckk.shape[0]
    A = np.empty((mn, W))
    K = np.empty((n + k, W + n))
    P = np.empty((mK, mn - mK + c1))
    SA = np.empty((mn - mK, mn - mK + c1))
    sign = 1.0
    for i in range(N):
        if not load_continuity(i, nz, rhs, extra, q_jac, ein_cols, e0_cols, kb_src, kb_loc, kb_ptr, mn, K):
            return 0.0
        si = reduce_interval(i, nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, Ckk, Ekk,
                             ckk_sign, A, P, SA, X, CE, K)
        if si == 0.0:
            return 0.0
        sign *= si
    return sign


def transfer_matrices(nz, aug_src, aug_loc, aug_ptr, kb_src, kb_loc, kb_ptr, perm, ein_cols, e0_cols, k, Ckk, Ekk, T):
    """Interval transfer matrices T_i = Bk_i - Ak_i Ac_i^{-1} Bc_i (N, n, n) into ``T`` (``k`` border
    columns); False where the caller must take the numpy path (C_i not -I, a singular block, a
    non-finite entry)."""
    N, n = T.shape[0], T.shape[1]
    mn = perm.shape[0]
    c1 = n + k + 1
    X = np.empty((N, mn, c1))
    CE = np.empty((N, n, c1))
    none = np.zeros(0)
    if reduce_intervals(nz, none, np.zeros((0, 1)), 0, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, kb_src,
                        kb_loc, kb_ptr, Ckk, Ekk, 1.0, X, CE) == 0.0:
        return False
    for i in range(N):
        for r in range(n):
            for c in range(n):
                v = CE[i, r, c]
                if not np.isfinite(v):
                    return False
                T[i, r, c] = v
    return True


def condensed_solve(nz, rhs, extra, aug_src, aug_loc, aug_ptr, kb_src, kb_loc, kb_ptr, perm, ein_cols, e0_cols,
                    ez_r, ez_c, ez_s, q_jac, growth_limit, Ckk, Ekk, ckk_sign, out, mono, det_sign):
    """[J; extra] dx = rhs by condensation (module docstring), the nonzeros of interval i at
    ``*_loc[*_ptr[i]:*_ptr[i + 1]]`` of its blocks (:func:`reduce_intervals`). The kinematic
    elimination (``Ckk``, its inverse ``Ekk``, sign(det Ckk); 0 x 0 without) is used where the K
    block equals Ckk. Writes dx into ``out``, P_N into ``mono`` and into ``det_sign[0]`` the sign
    of det [J; extra] up to the permutation factor the caller knows
    (:meth:`CondensedSolver.determinant_sign`); returns the growth max_i |P_i|, or -1.0 when the
    caller must fall back (C_i not -I, a singular block, a non-finite value, growth above
    ``growth_limit``)."""
    N, mn = ein_cols.shape[0], perm.shape[0]
    n = mono.shape[0]
    k = extra.shape[0] + q_jac
    nb = mn + n
    nY = N * nb
    c1 = n + k + 1
    # 1-2. inner solves and the reduced maps
    X = np.empty((N, mn, c1))
    CE = np.empty((N, n + k, c1))
    sign = reduce_intervals(nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, kb_src, kb_loc,
                            kb_ptr, Ckk, Ekk, ckk_sign, X, CE)
    if sign == 0.0:
        return -1.0
    # 3. the recursion y_i = H_i [y_0; z; 1]
    H = np.zeros((N + 1, n, c1))
    for r in range(n):
        H[0, r, r] = 1.0
    growth = 1.0
    for i in range(N):
        for r in range(n):
            for c in range(c1):
                s = CE[i, r, c] if c >= n else 0.0
                for q in range(n):
                    s += CE[i, r, q] * H[i, q, c]
                H[i + 1, r, c] = s
                if c < n:
                    a = abs(s)
                    if not (a <= growth_limit):  # also catches nan
                        return -1.0
                    if a > growth:
                        growth = a
    # 4. periodicity and bordering rows, (n + k) dense
    Ms = np.zeros((n + k, n + k + 1))  # [matrix | right-hand side]
    for r in range(n):
        for c in range(n + k):
            Ms[r, c] = H[N, r, c]
        Ms[r, r] -= 1.0
        Ms[r, n + k] = -H[N, r, n + k]
    for e in range(k):
        for c in range(n + k + 1):
            s = 0.0
            for i in range(N):
                for q in range(n):
                    s += CE[i, n + e, q] * H[i, q, c]
            if c >= n:  # the reduced border columns and right-hand side: sum_i ER_i[:, n:]
                for i in range(N):
                    s += CE[i, n + e, c]
            Ms[n + e, c] = s if c < n + k else -s + rhs[nY + e]
    for t in range(ez_s.shape[0]):
        Ms[n + ez_r[t], n + ez_c[t]] += nz[ez_s[t]]
    for j in range(extra.shape[0]):
        for c in range(k):
            Ms[n + q_jac + j, n + c] += extra[j, nY + c]
    sm = lu_solve_augmented(Ms, n + k)
    if sm == 0.0:
        return -1.0
    det_sign[0] = sign * sm
    # mesh values, inner values, border unknowns
    w = np.empty(c1)
    for c in range(k):
        w[n + c] = Ms[n + c, n + k]
        out[nY + c] = Ms[n + c, n + k]
    w[n + k] = 1.0
    for i in range(N):
        for r in range(n):
            s = H[i, r, n + k]
            for c in range(n + k):
                s += H[i, r, c] * Ms[c, n + k]
            w[r] = s
            out[i * nb + r] = s
        for r in range(mn):
            s = 0.0
            for c in range(c1):
                s += X[i, r, c] * w[c]
            out[i * nb + n + perm[r]] = -s
    for r in range(n):
        for c in range(n):
            mono[r, c] = H[N, r, c]
    for t in range(out.shape[0]):
        if not np.isfinite(out[t]):
            return -1.0
    return growth


def compiled_kernels():
    """(:func:`condensed_solve`, :func:`transfer_matrices`) compiled, every helper too: numba resolves
    a helper through this module's globals when it compiles a caller (at its first call), so each
    global is rebound to its compiled version first (:func:`~casquealer.core.kernels.compile_module_kernels`)."""
    done = compile_module_kernels(globals(), _PYTHON.values())
    return done["condensed_solve"], done["transfer_matrices"]


#: the plain Python functions, before any rebinding
_PYTHON = {f.__name__: f for f in (lu_solve_augmented, _minus_product, inner_solve, load_continuity, load_collocation,
                                   kinematic_block_matches, reduce_interval, lu_in_lanes,
                                   reduce_intervals_in_lanes, _lanes_minus_product, _any_nonzero, reduce_intervals,
                                   transfer_matrices, condensed_solve)}
