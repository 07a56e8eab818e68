"""The sparse factorisations (core/sparse_lu.py) against dense LAPACK solves."""

import numpy as np
import pytest
import scipy.sparse as sp

from casquealer.core.sparse_lu import BandedLU, SparseFactoriser


def _shuffled_chain(n, rng, complex_=True):
    """A tridiagonal (chain) matrix with its DOFs numbered at random: banded only after reordering."""
    main = 0.1 * rng.random(n)          # not diagonally dominant: the LU pivots
    off = -1.0 - rng.random(n - 1)
    A = sp.diags([off, main, off * 0.7], [-1, 0, 1], format="csr")
    if complex_:
        A = A + 1j * sp.diags(0.3 * rng.random(n))
    p = rng.permutation(n)
    return sp.csc_matrix(A[p][:, p])


@pytest.mark.parametrize("complex_", [True, False])
def test_banded_route_solves_like_dense_lapack(complex_):
    rng = np.random.default_rng(3)
    A = _shuffled_chain(300, rng, complex_)
    f = SparseFactoriser(A)
    assert f.banded and f.kl <= 2 and f.ku <= 2     # RCM finds the chain's band
    lu = f.factor(A)
    assert isinstance(lu, BandedLU)
    B = rng.standard_normal((300, 3))
    dense = A.toarray()
    assert np.allclose(lu.solve(B), np.linalg.solve(dense, B), rtol=1e-12, atol=1e-12)
    assert np.allclose(lu.solve(B[:, 0], trans="T"), np.linalg.solve(dense.T, B[:, 0]), rtol=1e-12, atol=1e-12)
    assert np.allclose(lu.solve(B + 1j * B, trans="T"), np.linalg.solve(dense.T, B + 1j * B), rtol=1e-12, atol=1e-12)
    # the data-array route (a matrix on the pattern itself) gives the same factorisation
    sorted_ = A.copy()
    sorted_.sort_indices()
    assert np.allclose(f.factor(sorted_.data).solve(B), lu.solve(B), rtol=1e-14, atol=1e-14)


def test_wide_band_goes_to_superlu():
    # a 2-D Laplacian (plate-like mesh): the band grows like sqrt(n), SuperLU is used
    k = 30
    T = sp.diags([-1.0, 4.0, -1.0], [-1, 0, 1], shape=(k, k))
    L = sp.csc_matrix(sp.kron(sp.eye(k), T) + sp.kron(sp.diags([-1.0, -1.0], [-1, 1], shape=(k, k)), sp.eye(k)))
    f = SparseFactoriser(L)
    assert not f.banded
    b = np.random.default_rng(0).standard_normal(k * k)
    assert np.allclose(f.factor(L).solve(b), np.linalg.solve(L.toarray(), b), rtol=1e-10, atol=1e-12)


def test_singular_and_off_pattern_matrices_are_refused():
    A = sp.csc_matrix(sp.diags([1.0, 0.0, 2.0]))
    f = SparseFactoriser(sp.csc_matrix(sp.diags([1.0, 1.0, 1.0])))
    with pytest.raises(RuntimeError, match="singular"):
        f.factor(A)
    with pytest.raises(ValueError, match="outside"):
        f.factor(sp.csc_matrix(np.ones((3, 3))))
