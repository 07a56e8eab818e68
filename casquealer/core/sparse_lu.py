"""LU factorisations of large sparse matrices: banded LAPACK after a bandwidth-reducing ordering when
the band is narrow, SuperLU otherwise.

Structures with a chain- or beam-like topology (the embedded brake, 1-D finite-element models) have
a bandwidth of a few entries after the reverse Cuthill-McKee ordering (``scipy.sparse.csgraph``):
P A P^T is then banded with kl sub- and ku super-diagonals, and LAPACK's banded LU with partial
pivoting (``?gbtrf``/``?gbtrs``) costs n kl (kl + ku) operations with none of SuperLU's symbolic
and supernodal overhead (several times faster on such matrices; the figures are in
``benchmarks/README.md``). The band is used when its storage (2 kl + ku + 1) n is at most
``BAND_STORAGE_FACTOR`` times the matrix's non-zeros; plate- and solid-like meshes, whose band grows
like sqrt(n) or faster, go to :func:`scipy.sparse.linalg.splu` (fill-reducing COLAMD ordering).
Both return an object with ``solve(B, trans="N" | "T")``; a singular matrix raises ``RuntimeError``
as ``splu`` does.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg.lapack as lapack
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import reverse_cuthill_mckee

from casquealer.core.kernels import compile_kernel, compiled_kernels

__all__ = ["BandedLU", "SuperLUFactor", "SparseFactoriser", "BAND_STORAGE_FACTOR"]

#: the banded LU is used when (2 kl + ku + 1) n <= BAND_STORAGE_FACTOR * nnz
BAND_STORAGE_FACTOR = 8


class BandedLU:
    """The LU of P A P^T in LAPACK band storage; solves with A or A^T."""

    def __init__(self, ab: np.ndarray, kl: int, ku: int, perm: np.ndarray):
        gbtrf, self._gbtrs = lapack.get_lapack_funcs(("gbtrf", "gbtrs"), (ab,))
        self.lu, self.piv, info = gbtrf(ab, kl, ku, overwrite_ab=1)
        if info > 0:
            raise RuntimeError(f"Factor is exactly singular (pivot {int(info)})")
        self.kl, self.ku, self.perm, self.dtype = kl, ku, perm, ab.dtype
        # LAPACK's ?gbtrs calls BLAS per column, slow for narrow bands: the compiled loops where numba runs
        self._band_solve = compile_kernel(band_lu_solve) if compiled_kernels() else None

    def solve(self, B: np.ndarray, trans: str = "N") -> np.ndarray:
        """A^{-1} B (``trans="T"``: A^{-T} B) for B of shape (n,) or (n, k)."""
        return solve_split(self._solve_same_type, self.dtype, B, trans)

    def _solve_same_type(self, B: np.ndarray, trans: str) -> np.ndarray:
        if self._band_solve is not None:
            X = B[self.perm].reshape(len(B), -1)
            self._band_solve(self.lu, self.kl, self.ku, self.piv, X, trans == "T")
            x = X.reshape(B.shape)
        else:
            x, info = self._gbtrs(self.lu, self.kl, self.ku, B[self.perm], self.piv, trans=0 if trans == "N" else 1)
        out = np.empty_like(x)
        out[self.perm] = x
        return out


def band_lu_solve(lu, kl, ku, piv, B, transpose):
    """In place B <- A^{-1} B (or A^{-T} B, transposed, not conjugated) from ?gbtrf's band LU of A
    (rows: kl + ku superdiagonals of U, its diagonal in row kl + ku, the multipliers of L below; piv
    the row interchanges, 0-based as scipy returns them), for B of shape (n, k): the loops of
    LAPACK's ?gbtrs (forward elimination with the interchanges, banded back substitution), compiled
    by :func:`~casquealer.core.kernels.compile_kernel`."""
    n, k = B.shape
    kd = kl + ku
    for c in range(k):
        if not transpose:
            for j in range(n - 1):
                p = piv[j]
                if p != j:
                    t = B[p, c]
                    B[p, c] = B[j, c]
                    B[j, c] = t
                bj = B[j, c]
                for i in range(1, min(kl, n - 1 - j) + 1):
                    B[j + i, c] -= lu[kd + i, j] * bj
            for j in range(n - 1, -1, -1):
                bj = B[j, c] / lu[kd, j]
                B[j, c] = bj
                for i in range(max(0, j - kd), j):
                    B[i, c] -= lu[kd + i - j, j] * bj
        else:
            for j in range(n):
                t = B[j, c]
                for i in range(max(0, j - kd), j):
                    t -= lu[kd + i - j, j] * B[i, c]
                B[j, c] = t / lu[kd, j]
            for j in range(n - 2, -1, -1):
                t = B[j, c]
                for i in range(1, min(kl, n - 1 - j) + 1):
                    t -= lu[kd + i, j] * B[j + i, c]
                B[j, c] = t
                p = piv[j]
                if p != j:
                    t = B[p, c]
                    B[p, c] = B[j, c]
                    B[j, c] = t


class SuperLUFactor:
    """:func:`scipy.sparse.linalg.splu`'s LU with the solves of :class:`BandedLU` (a real LU solves
    complex right-hand sides too)."""

    def __init__(self, A: sp.spmatrix):
        self.lu = spla.splu(sp.csc_matrix(A))
        self.dtype = self.lu.L.dtype

    def solve(self, B: np.ndarray, trans: str = "N") -> np.ndarray:
        """A^{-1} B (``trans="T"``: A^{-T} B) for B of shape (n,) or (n, k)."""
        return solve_split(lambda X, t: self.lu.solve(X, trans=t), self.dtype, B, trans)


def solve_split(solve, dtype: np.dtype, B: np.ndarray, trans: str) -> np.ndarray:
    """``solve(B, trans)`` of a factorisation of type ``dtype``; a real factorisation with complex B
    solves its real and imaginary parts."""
    B = np.asarray(B)
    if np.result_type(dtype, B.dtype) == dtype:
        return solve(B.astype(dtype, copy=False), trans)
    return solve(np.ascontiguousarray(B.real), trans) + 1j * solve(np.ascontiguousarray(B.imag), trans)


class SparseFactoriser:
    """Factorisations of matrices on one sparsity pattern (module docstring): the ordering, the
    band and the entries' places in band storage are found once, from ``pattern``."""

    def __init__(self, pattern: sp.spmatrix):
        P = sp.csc_matrix(pattern, copy=True)
        P.sum_duplicates()
        P.sort_indices()
        self.pattern, self.n = P, P.shape[0]
        S = abs(P).astype(float)
        self.perm = np.asarray(reverse_cuthill_mckee(sp.csr_matrix(S + S.T), symmetric_mode=True), np.int64)
        inv = np.empty(self.n, np.int64)
        inv[self.perm] = np.arange(self.n)
        cols = np.repeat(np.arange(self.n), np.diff(P.indptr))
        r, c = inv[P.indices], inv[cols]
        self.kl = int(max(0, np.max(r - c))) if P.nnz else 0
        self.ku = int(max(0, np.max(c - r))) if P.nnz else 0
        self.banded = (2 * self.kl + self.ku + 1) * self.n <= BAND_STORAGE_FACTOR * max(P.nnz, self.n)
        self._band_rows, self._band_cols = self.kl + self.ku + r - c, c

    def factor(self, A: sp.spmatrix | np.ndarray) -> BandedLU | SuperLUFactor:
        """The LU of A, a sparse matrix whose entries lie on the pattern, or the data array of a
        matrix stored on the pattern itself (``csc_matrix((data, pattern.indices, pattern.indptr))``)."""
        if isinstance(A, np.ndarray):
            data = A
            if not self.banded:
                P = self.pattern
                return SuperLUFactor(sp.csc_matrix((data, P.indices, P.indptr), shape=P.shape))
        else:
            if not self.banded:
                return SuperLUFactor(A)
            data = self._on_pattern(A)
        ab = np.zeros((2 * self.kl + self.ku + 1, self.n), dtype=np.result_type(data.dtype, np.float64), order="F")
        ab[self._band_rows, self._band_cols] = data
        return BandedLU(ab, self.kl, self.ku, self.perm)

    def _on_pattern(self, A: sp.spmatrix) -> np.ndarray:
        """The entries of A in the order of the pattern's entries (A's pattern within it)."""
        A = sp.csc_matrix(A)
        A.sum_duplicates()
        A.sort_indices()
        P = self.pattern
        if A.nnz == P.nnz and np.array_equal(A.indptr, P.indptr) and np.array_equal(A.indices, P.indices):
            return A.data
        n = self.n
        lin_p = np.repeat(np.arange(n, dtype=np.int64), np.diff(P.indptr)) * n + P.indices
        lin_a = np.repeat(np.arange(n, dtype=np.int64), np.diff(A.indptr)) * n + A.indices
        where = np.searchsorted(lin_p, lin_a)
        if np.any(where >= len(lin_p)) or np.any(lin_p[np.minimum(where, len(lin_p) - 1)] != lin_a):
            raise ValueError("the matrix has entries outside the factoriser's sparsity pattern")
        data = np.zeros(P.nnz, A.dtype)
        data[where] = A.data
        return data
