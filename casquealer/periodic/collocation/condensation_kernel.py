"""The condensed bordered solve of the collocation equations as one compiled loop (numba).

The same elimination as :meth:`CondensedSolver.solve
<casquealer.periodic.collocation.condensation.CondensedSolver.solve>` (see its docstring for the
block names), written as plain loops over the mesh intervals for :func:`casquealer.core.kernels.compile_kernel`:

1. per interval, X_i = Ac_i^{-1} [Bc_i | Zc_i | -rc_i] by LU with partial pivoting (after the
   kinematic elimination where the solver found it valid);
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

from casquealer.core.kernels import compile_kernel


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


def reduce_intervals(nz, rhs, extra, q_jac, perm, ein_cols, e0_cols, aug_src, aug_loc, aug_ptr, kb_src, kb_loc,
                     kb_ptr, Ckk, Ekk, ckk_sign, X, CE) -> float:
    """Interval by interval (each loaded while it is in cache): the Jacobian nonzeros of the interval
    written into zeroed blocks [Ac | Bc | Zc | -rc] and [Ak | Bk | Zk | -rk | C] (``rhs`` of length 0:
    zero right-hand sides), the caller's bordering rows restricted to it, the checks C_i = -I and
    (kinematic elimination) K block = Ckk, the inner solve X_i (:func:`inner_solve`) and the
    reduced maps CE_i = kb_i[:, mn:mn + c1] - kb_i[:, :mn] X_i (continuity rows, then bordering
    rows; CE may hold the continuity rows only). Returns the sign of prod_i det(Ac_i), 0.0 where
    the caller must take the numpy path (C_i not -I, a singular block)."""
    N, mn, c1 = X.shape[0], X.shape[1], X.shape[2]
    n = e0_cols.shape[1]
    k = c1 - n - 1
    nb = mn + n
    W = mn + c1
    A = np.zeros((mn, W))
    K = np.zeros((n + k, W + n))
    mK = Ckk.shape[0]
    P = np.empty((mK, mn - mK + c1))
    SA = np.empty((mn - mK, mn - mK + c1))
    no_kin = np.zeros((0, 0))
    rows = CE.shape[1]
    sign = 1.0
    for i in range(N):
        A[:, :] = 0.0
        K[:, :] = 0.0
        fa = A.reshape(-1)
        for t in range(aug_ptr[i], aug_ptr[i + 1]):
            fa[aug_loc[t]] = nz[aug_src[t]]
        fk = K.reshape(-1)
        for t in range(kb_ptr[i], kb_ptr[i + 1]):
            fk[kb_loc[t]] = nz[kb_src[t]]
        for r in range(n):
            for c in range(n):
                if K[r, W + c] != (-1.0 if r == c else 0.0):
                    return 0.0
        if rhs.shape[0] > 0:
            for r in range(mn):
                A[r, mn + n + k] = -rhs[i * nb + perm[r]]
            for r in range(n):
                K[r, mn + n + k] = -rhs[i * nb + mn + r]
        for j in range(extra.shape[0]):
            for r in range(mn):
                K[n + q_jac + j, r] = extra[j, ein_cols[i, r]]
            for r in range(n):
                K[n + q_jac + j, mn + r] = extra[j, e0_cols[i, r]]
        kin = mK > 0
        for r in range(mK):
            for c in range(mK):
                if A[r, c] != Ckk[r, c]:
                    kin = False
        si = inner_solve(A, Ekk if kin else no_kin, X[i], P, SA)
        if si == 0.0:
            return 0.0
        sign *= si * (ckk_sign if kin else 1.0)
        for r in range(rows):
            for c in range(c1):
                CE[i, r, c] = K[r, mn + c]
            for q in range(mn):
                a = K[r, q]
                if a != 0.0:
                    for c in range(c1):
                        CE[i, r, c] -= a * X[i, q, c]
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
    """(:func:`condensed_solve`, :func:`transfer_matrices`) compiled, their helpers compiled first:
    numba resolves a helper through this module's globals, so each global is rebound to its
    compiled version."""
    globals()["lu_solve_augmented"] = compile_kernel(_PYTHON["lu_solve_augmented"])
    for name in ("inner_solve", "reduce_intervals"):
        globals()[name] = compile_kernel(_PYTHON[name])
    return compile_kernel(_PYTHON["condensed_solve"]), compile_kernel(_PYTHON["transfer_matrices"])


#: the plain Python functions, before any rebinding
_PYTHON = {f.__name__: f for f in (lu_solve_augmented, inner_solve, reduce_intervals, transfer_matrices, condensed_solve)}
