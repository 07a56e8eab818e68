"""Floquet exponents of harmonic-balance solutions by Hill's method.

A perturbation e^{lambda t} v(theta), theta = omega t, of the HB orbit y_HB solves the variational
equation when omega dv/dtheta + lambda v = J(y_HB(t)) v. With v a Fourier series on the complete
harmonic set 0..H (``H = n_harmonics``, default the solution's highest harmonic + 4) and the
product J v projected by the AFT (E, P: inverse and forward DFT on uniform samples) this is the
eigenvalue problem of the Hill matrix

    Hill = (P (x) I) blockdiag(J(y_HB(theta_k))) (E (x) I) - omega (D (x) I),

(D the derivative matrix of the coefficients; for a first-order system Hill = -dR/dX of the HB
residual at fixed omega). A mechanical model enters in its first-order form y = (q, q'): since
dq/dt = q' is linear and exactly represented, its exponents are those of the second-order
quadratic eigenvalue problem (lambda^2 M + lambda D1 + D0) v = 0 of Lazarus & Thomas. Only the
Jacobian samples are needed, the ones the Gauss monodromy is evaluated with
(:func:`~casquealer.periodic.hb.monodromy.gauss_floquet`, same mapped call).

Which exponents are physical. Each exponent appears once per harmonic, shifted by i k omega,
with its eigenvector shifted by k harmonics. Kept: the n_states exponents whose eigenvectors are
the most concentrated on the low harmonics -- the smallest |mean signed harmonic|
sum_k k |v_k|^2 / sum_k |v_k|^2 of their complex-exponential content v_k, k = -H..H (the
unshifted copy is centred on k = 0; the eigenvector criterion of Guillot, Lazarus, Thomas,
Vergez & Cochelin, "A purely frequency based Floquet-Hill formulation for the efficient
stability computation of periodic solutions of ODE systems", J. Comput. Phys. 416, 2020). It
replaces the central-band rule (smallest |Im lambda|, Lazarus & Thomas, C. R. Mecanique 338,
2010), which picks spurious copies when the truncation errors of the outer harmonics reach the
band. A candidate that is a shifted copy of one kept already (lambda_i = lambda_j + i k omega,
k != 0, to ``COPY_TOL`` omega: a negative real multiplier has two copies equally centred, at Im
= +- omega / 2, equal only to the truncation error) is skipped; two genuine multipliers that
close (a relative distance below about 2 pi ``COPY_TOL``) are then reported as one, twice.

Half-period symmetry. When J(t + T/2) = J(t) on the samples (an orbit with odd harmonics only of
an odd system, as the paper's HB {1} and {1, 3, 5}), the Hill matrix couples even harmonics with
even ones and odd with odd, and the odd block is, up to the truncation, the even block shifted by
one harmonic: its eigenvalues are those of the even block plus i omega, the same multipliers.
Only the even block is solved, on the harmonics 0, 2, 4, ... up to H + 2: an exponent whose central
copy has odd harmonics (the trivial one, whose eigenvector dy/dt has odd harmonics only) appears
there centred on harmonic +-1, and the two further harmonics resolve it. One eigenproblem instead
of the two blocks on 0..H, and on the paper's branches closer to the Gauss monodromy than the whole
matrix on 0..H (``benchmarks/README.md``, HB stability).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from casquealer.periodic.hb.equations import default_n_time, derivative_matrix, dft_matrices

#: relative size of |J(t + T/2) - J(t)| on the samples below which the half-period reduction is used
HALF_PERIOD_TOL = 1e-12
#: distance (relative to omega) below which an exponent counts as a shifted copy of another
COPY_TOL = 1e-4


def sort_by_modulus(m: np.ndarray) -> np.ndarray:
    return m[np.argsort(-np.abs(m), kind="stable")]


def hill_order(harmonics, n_harmonics: int | None = None) -> int:
    """H of the complete set 0..H of Hill's method: ``n_harmonics``, default max(harmonics) + 4."""
    return int(n_harmonics or max(harmonics) + 4)


def hill_sample_count(n_time: int, H: int) -> int:
    """Uniform samples of J for Hill's method on 0..H: at least the HB's ``n_time`` and the AFT
    default (:func:`~casquealer.periodic.hb.equations.default_n_time`) for harmonics up to H + 2
    (the reach of the half-period reduction, module docstring)."""
    return max(int(n_time), default_n_time(range(1, H + 3)))


def hill_exponents_from_samples(J: np.ndarray, omega: float, H: int) -> np.ndarray:
    """Floquet exponents (n,) by Hill's method on the complete set 0..H from J(y_HB(theta_k)) (N,
    n, n) on N uniform samples theta_k = 2 pi k / N of one period (module docstring; with the
    half-period symmetry on the even harmonics up to H + 2)."""
    J = np.asarray(J, float)
    n = J.shape[1]
    w = float(omega)
    lam, centre = _hill_eigen(J, w, hill_basis(J, int(H)))
    kept: list[int] = []
    for i in np.argsort(centre, kind="stable"):
        if any(_is_copy(lam[i], lam[j], w) for j in kept):
            continue
        kept.append(int(i))
        if len(kept) == n:
            break
    return lam[kept]


def hill_matrix(J: np.ndarray, omega: float, hs: list[int]) -> np.ndarray:
    """The Hill matrix (P (x) I) blockdiag(J_k) (E (x) I) - omega (D (x) I) (module docstring) on the
    basis 1, cos h theta, sin h theta (h in ``hs``), coefficient-major, from J(y_HB(theta_k)) (N, n, n)
    on N uniform samples."""
    N, n = J.shape[0], J.shape[1]
    PE, D = _hill_parts(tuple(hs), N, n)
    m = D.shape[0] // n
    # sum_k P[l, k] E[k, l'] J_k[s, t]: one product with the pairs (l, l') of the DFT rows and columns
    PJE = (PE @ J.reshape(N, n * n)).reshape(m, m, n, n).transpose(0, 2, 1, 3).reshape(m * n, m * n)
    return PJE - omega * D


def hill_basis(J: np.ndarray, H: int) -> list[int]:
    """The harmonics h of the basis 1, cos h theta, sin h theta that :func:`hill_exponents_from_samples`
    solves on, for J (N, n, n) on uniform samples: the even ones up to H + 2 with the half-period
    symmetry, else 1..H (module docstring)."""
    N = J.shape[0]
    half = N % 2 == 0 and bool(np.max(np.abs(J[: N // 2] - J[N // 2:]))
                               <= HALF_PERIOD_TOL * max(1.0, float(np.max(np.abs(J)))))
    return list(range(2, H + 3, 2)) if half else list(range(1, H + 1))


def _hill_eigen(J: np.ndarray, omega: float, hs: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of the Hill matrix (:func:`hill_matrix`) and the |mean signed harmonic| of each
    eigenvector (module docstring)."""
    n = J.shape[1]
    m = 1 + 2 * len(hs)
    lam, V = np.linalg.eig(hill_matrix(J, omega, hs))
    Vc = V.reshape(m, n, len(lam))                 # eigenvector i: Vc[:, :, i] (coefficient, state)
    a, b = Vc[1::2][: len(hs)], Vc[2::2][: len(hs)]
    w_pos = np.sum(np.abs(a - 1j * b) ** 2, axis=1)           # (len(hs), m n): 4 |e^{+i h theta} content|^2
    w_neg = np.sum(np.abs(a + 1j * b) ** 2, axis=1)           # e^{-i h theta}
    total = np.sum(w_pos + w_neg, axis=0) + 4 * np.sum(np.abs(Vc[0]) ** 2, axis=0)
    return lam, np.abs(np.asarray(hs, float) @ (w_pos - w_neg)) / np.maximum(total, 1e-300)


@lru_cache(maxsize=32)
def _hill_parts(hs: tuple, N: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(PE, D (x) I) of :func:`hill_matrix` for the basis ``hs`` on N samples of n states:
    PE[(l, l'), k] = P[l, k] E[k, l'] (m^2, N) and the derivative matrix's Kronecker product with
    the identity (cached, read-only)."""
    E, _, P = dft_matrices(hs, True, N)
    m = E.shape[1]
    PE = np.ascontiguousarray((P[:, None, :] * E.T[None, :, :]).reshape(m * m, N))
    D = np.kron(derivative_matrix(list(hs), True), np.eye(n))
    for a in (PE, D):
        a.setflags(write=False)
    return PE, D


def _is_copy(a: complex, b: complex, omega: float) -> bool:
    """a = b + i k omega for an integer k != 0, to COPY_TOL omega (module docstring)."""
    k = round((a.imag - b.imag) / omega)
    return k != 0 and abs(a - b - 1j * k * omega) <= COPY_TOL * omega
