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

__all__ = ["BandedLU", "SparseFactoriser", "BAND_STORAGE_FACTOR"]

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

    def solve(self, B: np.ndarray, trans: str = "N") -> np.ndarray:
        """A^{-1} B (``trans="T"``: A^{-T} B) for B of shape (n,) or (n, k)."""
        B = np.asarray(B)
        if np.result_type(self.dtype, B.dtype) != self.dtype:  # a real factorisation, complex right-hand sides: both parts
            return self.solve(B.real, trans) + 1j * self.solve(B.imag, trans)
        x, info = self._gbtrs(self.lu, self.kl, self.ku, B[self.perm], self.piv, trans=0 if trans == "N" else 1)
        out = np.empty_like(x)
        out[self.perm] = x
        return out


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

    def factor(self, A: sp.spmatrix | np.ndarray) -> BandedLU | spla.SuperLU:
        """The LU of A, a sparse matrix whose entries lie on the pattern, or the data array of a
        matrix stored on the pattern itself (``csc_matrix((data, pattern.indices, pattern.indptr))``)."""
        if isinstance(A, np.ndarray):
            data = A
            if not self.banded:
                P = self.pattern
                return spla.splu(sp.csc_matrix((data, P.indices, P.indptr), shape=P.shape))
        else:
            if not self.banded:
                return spla.splu(sp.csc_matrix(A))
            data = self._on_pattern(A)
        ab = np.zeros((2 * self.kl + self.ku + 1, self.n), dtype=np.result_type(data.dtype, np.float64))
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
