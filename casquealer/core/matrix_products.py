"""Eigenvalues of a product of square matrices, with or without forming the product.

For real n x n matrices T_0, ..., T_{N-1} the eigenvalues of the product

    P = T_{N-1} T_{N-2} ... T_0

(for a periodic orbit: the interval transfer matrices and the Floquet multipliers) are wanted
when P cannot be formed: its entries overflow, or -- long before that -- eig(P), whose error is
of the order of eps ||P||, loses every eigenvalue much smaller than the largest (with |mu_max| =
1e163 the trivial multiplier 1 comes out with an error of about 1e147). Two routes:

``"product"``
    P by a doubling scan of the partial products P_k = T_{k-1} ... T_0 (log2 N batched matrix
    products), then eig(P). Accepted (``info.safe``) when the partial products stay bounded,
    g = max_k max|P_k| <= ``PRODUCT_GROWTH_LIMIT``, and the first-order error estimate of every
    eigenvalue, kappa_j n N eps g with kappa_j = ||x_j|| ||y_j|| / |y_j^H x_j| its condition
    number (right and left eigenvectors of P), is below ``PRODUCT_ERROR_LIMIT`` max(1, |mu_j|).
    This is the cheap route for well-conditioned products.

``"periodic"``
    Block periodic Schur form by orthogonal (subspace) iteration on the factors, never forming
    P: a pass is the QR chain T_k Q_k = Q_{k+1} R_k (k = 0..N-1, R_k upper triangular), so that

        Q_0^T P Q_0 = C R_{N-1} ... R_0,        C = Q_0^T Q_N orthogonal,

    and the next pass starts from Q_0 <- Q_N (orthogonal iteration on P, Golub & Van Loan,
    *Matrix Computations*, 4th ed., Sec. 7.3.2; the "discrete QR" factorisation of products of
    Dieci & Van Vleck). The Schur vectors of eigenvalues of different modulus converge, the
    rate being the ratio of the moduli, so C becomes block diagonal; where its lower-left blocks
    are below ``SPLIT_TOL`` the product is block upper triangular (dropping them is a relative
    perturbation of one factor of that size) and the eigenvalues are those of the diagonal
    blocks C_bb (R_{N-1})_bb ... (R_0)_bb. A block of one eigenvalue gives
    mu = C_jj prod_k (R_k)_jj as a sum of logarithms (never overflows before the result); a block
    of several (complex pairs, clusters) is formed as a scaled product, which is accurate to
    about N n eps times the ratio of the moduli inside the block; the iteration goes on until
    that ratio is below ``BLOCK_SPREAD`` in every block (moduli below e^``LOG_ZERO`` counting as
    zero), at most ``MAX_PASSES`` passes, each converging the blocks by the ratio of their
    moduli. This is the eigenvalue part of the periodic Schur decomposition (Bojanczyk, Golub &
    Van Dooren, Proc. SPIE 1770, 1992), obtained by subspace iteration instead of the periodic QR
    algorithm, with which it shares the property that matters here: every eigenvalue is accurate
    relative to its own size (to about N n eps BLOCK_SPREAD + SPLIT_TOL, times its condition),
    at O(N n^3) per pass.

``"auto"`` (default): the product route where it is safe, else the periodic one.

The block-cyclic pencil of AUTO-07p's FLOWKM (orthogonal elimination of the interior blocks,
then QZ on the final pair, Fairgrieve & Jepson, SIAM J. Numer. Anal. 28, 1991) avoids the
overflow too, but its final QZ is only normwise backward stable: in our trial of that reduction,
with multipliers spread over 1e-50 .. 1e50, even the moderate ones came out with no correct
digit, which is why it is not used here.

Eigenvectors (for a ``flow`` vector, e.g. f(y(0)) of an autonomous system, whose eigenvalue is
the trivial multiplier): from eig(P) on the product route; on the periodic route, for mu in the
block b with eigenvector u of its block product and a the blocks before it, the Schur
coordinates are (x_a, u, 0) with

    (U_aa - mu D_a^{-1} C_aa^{-1}) x_a = -U_ac u - mu D_a^{-1} C_aa^{-1} C_ab C_bb^{-1} u,

where R_{N-1} ... R_0 = D U, D = diag(prod_k (R_k)_jj) and U unit upper triangular (built as the
product of D^(k+1)^{-1} R_k D^(k), D^(k) the diagonal of the partial products, so no entry
overflows); x = Q_0 (x_a, u, 0).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack

from casquealer.core import eigen_kernel
from casquealer.core.kernels import compiled_kernels

#: largest max|P_k| of the partial products for which the product route may be taken
PRODUCT_GROWTH_LIMIT = 1e4
#: largest first-order error estimate kappa_j n N eps g / max(1, |mu_j|) of the product route
PRODUCT_ERROR_LIMIT = 1e-8
#: size (Frobenius norm) below which a lower-left block of C = Q_0^T Q_N is dropped
SPLIT_TOL = 1e-13
#: largest ratio max|mu| / min|mu| inside one block whose product is formed
BLOCK_SPREAD = 1e3
#: log|mu| below which an eigenvalue counts as zero (e^-700 ~ 1e-304)
LOG_ZERO = -700.0
#: most passes of the orthogonal iteration
MAX_PASSES = 60
#: largest sine of the angle between ``flow`` and an eigenvector for it to count as aligned
ALIGNMENT_LIMIT = 0.1

_EPS = float(np.finfo(float).eps)
ROUTES = ("auto", "product", "periodic")


@dataclass
class ProductEigen:
    """How the eigenvalues of a product were obtained (the ``info`` of :func:`product_eigenvalues`).

    Attributes
    ----------
    method : {"product", "periodic"}
        The route taken.
    log_abs : ndarray (n,)
        log|mu_j|, finite where mu_j itself overflows to inf (periodic route).
    safe : bool
        Product route: the error estimate is below the limits (see the module docstring).
        Periodic route: the iteration converged (every block within ``BLOCK_SPREAD``).
    growth : float
        max_k max|P_k| of the partial products (inf if they overflow; nan if not computed).
    error_estimate : ndarray (n,) or None
        Product route: kappa_j n N eps g, the first-order error estimate of each eigenvalue.
    trivial_index : int or None
        With ``flow``: the eigenvalue whose eigenvector is most nearly parallel to it (None if
        none is within ``ALIGNMENT_LIMIT``, or the eigenvectors could not be computed).
    alignment : ndarray (n,) or None
        With ``flow``: sine of the angle between ``flow`` and each eigenvector (nan where unknown).
    vectors : ndarray (n, n) complex or None
        With ``flow``: the unit eigenvectors (columns), of P at the start of the product.
    product : ndarray (n, n) or None
        The formed product P where it was formed and is finite.
    passes : int
        Passes of the orthogonal iteration (periodic route).
    blocks : list of (start, stop)
        The diagonal blocks of the block periodic Schur form (periodic route).
    message : str
        Why a route was not taken or what went wrong ("" if nothing).
    """

    method: str
    log_abs: np.ndarray
    safe: bool = True
    growth: float = float("nan")
    error_estimate: np.ndarray | None = None
    trivial_index: int | None = None
    alignment: np.ndarray | None = None
    vectors: np.ndarray | None = field(default=None, repr=False)
    product: np.ndarray | None = field(default=None, repr=False)
    passes: int = 0
    blocks: list = field(default_factory=list)
    message: str = ""


def partial_products(Ts: np.ndarray) -> tuple[np.ndarray, float]:
    """Partial products P_0 = I, P_{k+1} = T_k P_k of ``Ts`` (N, n, n) by a doubling scan
    (Hillis-Steele: P_i <- P_i P_{i-d} for d = 1, 2, 4, ...; log2 N batched matrix products).

    Returns
    -------
    P : ndarray (N + 1, n, n)
        P[N] is the product T_{N-1} ... T_0 (inf/nan where it overflows).
    growth : float
        max over k and the entries of |P_k| (inf if any is not finite).
    """
    Ts = _check(Ts)
    N, n = Ts.shape[0], Ts.shape[1]
    Z = np.empty((N + 1, n, n))
    Z[0] = np.eye(n)
    Z[1:] = Ts
    d = 1
    with np.errstate(over="ignore", invalid="ignore"):
        while d <= N:
            Z[d:] = Z[d:] @ Z[:-d]
            d *= 2
        g = float(np.abs(Z).max()) if Z.size else 0.0
    return Z, (g if np.isfinite(g) else float("inf"))


def product_eigenvalues(Ts: np.ndarray, flow: np.ndarray | None = None, *,
                        method: str = "auto") -> tuple[np.ndarray, ProductEigen]:
    """Eigenvalues of P = T_{N-1} ... T_0 without overflow and, with ``flow``, which of them has
    the eigenvector most nearly parallel to ``flow``.

    Parameters
    ----------
    Ts : array (N, n, n), real
        The factors, T_0 first.
    flow : array (n,), optional
        A vector expected to be an eigenvector of P (the direction f(y(0)) along a periodic
        orbit of an autonomous system, whose eigenvalue is the trivial multiplier 1).
    method : {"auto", "product", "periodic"}
        The route (module docstring): ``"auto"`` takes the product where its error estimate is
        small, else the periodic route.

    Returns
    -------
    mu : ndarray (n,), complex
        The eigenvalues sorted by modulus, descending (ties: imaginary part descending); +inf
        (with ``info.log_abs`` finite) where |mu| exceeds the floating range; nan if they could
        not be computed (non-finite factors, failed eigen-solver: ``info.message`` says why).
    info : ProductEigen

    Notes
    -----
    Never raises for numerical trouble (only for a wrong shape or ``method``); O(N n^3) per pass.
    """
    if method not in ROUTES:
        raise ValueError(f"unknown route {method!r}; choose one of {', '.join(ROUTES)}")
    Ts = _check(Ts)
    N, n = Ts.shape[0], Ts.shape[1]
    if not np.all(np.isfinite(Ts)):
        return _failed(n, "periodic" if method == "periodic" else "product", "the factors are not finite")
    if method == "periodic":
        return periodic_eigenvalues(Ts, flow)
    P, g = partial_products(Ts)
    mu, info = formed_product_eigenvalues(P[N], g, N, flow)
    if method == "product" or info.safe:
        return mu, info
    mu2, info2 = periodic_eigenvalues(Ts, flow)
    info2.growth = g
    info2.product = info.product
    info2.message = "; ".join(s for s in (f"product route not safe ({info.message})", info2.message) if s)
    return mu2, info2


def formed_product_eigenvalues(M: np.ndarray, growth: float, n_factors: int,
                               flow: np.ndarray | None = None) -> tuple[np.ndarray, ProductEigen]:
    """Eigenvalues of a product M already formed from ``n_factors`` factors whose partial
    products have max-abs ``growth``, with the safety verdict of the product route
    (``info.safe``; the estimate is in the module docstring) and, with ``flow``, the alignment
    of the eigenvectors with it."""
    M = np.asarray(M, float)
    n = M.shape[0]
    if M.shape != (n, n):
        raise ValueError(f"expected a square matrix, got shape {M.shape}")
    g = float(growth)
    if not (math.isfinite(g) and np.isfinite(M).all()):
        mu, info = _failed(n, "product", "the product overflows")
        info.safe, info.growth = False, float("inf")
        return mu, info
    scale = n * max(int(n_factors), 1) * _EPS * max(g, 1.0)  # err_j = scale kappa_j, kappa_j = 1 / |u_j^H v_j|
    f = None if flow is None else _flow_vector(flow, n)
    try:
        w, V, err, log_abs, s, worst = _product_details(M, scale, f)
    except np.linalg.LinAlgError as exc:
        mu, info = _failed(n, "product", f"eig of the product failed ({exc})")
        info.safe, info.growth, info.product = False, g, M
        return mu, info
    safe = g <= PRODUCT_GROWTH_LIMIT and worst <= PRODUCT_ERROR_LIMIT
    message = "" if safe else f"partial products up to {g:.1e}, error estimate {worst:.1e}"
    info = ProductEigen("product", log_abs, safe, g, err, product=M, message=message)
    if f is not None:
        _set_alignment(info, V, s)
    return _sorted(w, info)


def _product_details(M: np.ndarray, scale: float, f: np.ndarray | None):
    """(eigenvalues w, unit right eigenvectors V, error estimates err_j = scale / |u_j^H v_j|,
    log|w_j|, the alignment sines of V with the flow f (None without f), max_j err_j / max(1, |w_j|))
    from dgeev of M: one compiled loop (:mod:`casquealer.core.eigen_kernel`) where the kernels are,
    else numpy. Raises LinAlgError if dgeev fails."""
    wr, wi, vl, vr = _geev(M)
    n = len(wr)
    if compiled_kernels():
        V, U = np.empty((n, n), complex), np.empty((n, n), complex)
        err, log_abs, s = np.empty(n), np.empty(n), np.empty(n)
        worst = float(_eigen_kernel()(wr, wi, vl, vr, scale, np.zeros(0) if f is None else f, V, U, err, log_abs, s))
        return wr + 1j * wi, V, err, log_abs, (None if f is None else s), worst
    w, V, U = _unpack_eigenvectors(wr, wi, vl, vr)
    aw = np.abs(w)
    with np.errstate(divide="ignore"):
        err = scale / np.abs((U.conj() * V).sum(axis=0))
        log_abs = np.log(aw)
    worst = float((err / np.maximum(1.0, aw)).max()) if n else 0.0
    return w, V, err, log_abs, (None if f is None else _alignment_sines(V, f)), worst


@functools.lru_cache(maxsize=1)
def _eigen_kernel():
    """:func:`casquealer.core.eigen_kernel.product_eigen_details`, compiled once."""
    return eigen_kernel.compiled()


_GEEV = lapack.get_lapack_funcs(("geev",), (np.zeros((2, 2)),))[0]


def _geev(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """LAPACK's dgeev of a real square M with left and right eigenvectors, packed: (wr, wi, vl, vr).
    Raises LinAlgError if it fails."""
    wr, wi, vl, vr, info = _GEEV(M, compute_vl=1, compute_vr=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dgeev failed ({info})")
    return wr, wi, vl, vr


def eig_left_right(M: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(eigenvalues w, right eigenvectors V, left eigenvectors U) of a real square M by LAPACK's
    dgeev, the columns of unit norm: M V = V diag(w), U^H M = diag(w) U^H (a complex pair's vectors
    from dgeev's packed real and imaginary parts). Raises LinAlgError if dgeev fails."""
    return _unpack_eigenvectors(*_geev(M))


def _unpack_eigenvectors(wr, wi, vl, vr) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(w, V, U) as complex arrays from dgeev's packed output (:func:`eig_left_right`)."""
    if not wi.any():
        return wr.astype(complex), vr.astype(complex), vl.astype(complex)
    unpack = np.eye(len(wr), dtype=complex)  # packed columns -> complex columns (exact: entries 0, 1, +-i)
    for j in np.flatnonzero(wi > 0).tolist():  # the first of a pair: v_j = vr_j + i vr_{j+1}, v_{j+1} = conj(v_j)
        unpack[j + 1, j], unpack[j, j + 1], unpack[j + 1, j + 1] = 1j, 1.0, -1j
    both = np.array((vr, vl)) @ unpack
    return wr + 1j * wi, both[0], both[1]


def periodic_eigenvalues(Ts: np.ndarray, flow: np.ndarray | None = None) -> tuple[np.ndarray, ProductEigen]:
    """Eigenvalues of T_{N-1} ... T_0 by the block periodic Schur form (the ``"periodic"`` route
    of :func:`product_eigenvalues`, whose arguments and results these are)."""
    Ts = _check(Ts)
    N, n = Ts.shape[0], Ts.shape[1]
    if not np.all(np.isfinite(Ts)):
        return _failed(n, "periodic", "the factors are not finite")
    if n == 0:
        return np.zeros(0, complex), ProductEigen("periodic", np.zeros(0))
    if N == 0:
        Ts = np.eye(n)[None]
        N = 1
    Q0 = np.eye(n)
    passes, converged = 0, False
    limit = np.log(BLOCK_SPREAD)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        try:
            while True:
                QN, Rs = _qr_chain(Ts, Q0)
                passes += 1
                if not np.all(np.isfinite(QN)):
                    return _failed(n, "periodic", "the orthogonal iteration broke down (non-finite Q)")
                C = Q0.T @ QN
                d = np.diagonal(Rs, axis1=1, axis2=2)
                L = np.log(np.abs(d)).sum(axis=0)
                blocks = _blocks(C)
                # the diagonal of R estimates the moduli; the block eigenvalues confirm them
                if all(_spread(L[s:e]) <= limit for s, e in blocks) or passes >= MAX_PASSES:
                    mu, log_abs, U_blocks = _block_eigenvalues(C, Rs, d, blocks, want_vectors=flow is not None)
                    converged = all(_spread(log_abs[s:e]) <= limit for s, e in blocks)
                    if converged or passes >= MAX_PASSES:
                        break
                Q0 = QN
        except (np.linalg.LinAlgError, ValueError) as exc:
            return _failed(n, "periodic", f"block periodic Schur form failed ({exc})")
    message = "" if converged else (f"orthogonal iteration not converged after {passes} passes "
                                    f"(a block spans moduli over more than {BLOCK_SPREAD:.0e})")
    info = ProductEigen("periodic", log_abs, converged, passes=passes, blocks=blocks, message=message)
    if flow is not None:
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            V = _periodic_vectors(C, Rs, d, L, blocks, mu, log_abs, U_blocks, Q0)
        _attach_alignment(info, V, flow)
    return _sorted(mu, info)


# ------------------------------------------------------------------------------------------
# the steps
# ------------------------------------------------------------------------------------------
def _check(Ts) -> np.ndarray:
    Ts = np.asarray(Ts, float)
    if Ts.ndim != 3 or Ts.shape[1] != Ts.shape[2]:
        raise ValueError(f"expected factors of shape (N, n, n), got {Ts.shape}")
    return Ts


def _failed(n: int, method: str, message: str) -> tuple[np.ndarray, ProductEigen]:
    return (np.full(n, np.nan + 0j), ProductEigen(method, np.full(n, np.nan), False, message=message))


def _sorted(mu: np.ndarray, info: ProductEigen) -> tuple[np.ndarray, ProductEigen]:
    """Sort by log|mu| descending, then imaginary part descending (nan last), and permute the
    per-eigenvalue fields alike."""
    la = info.log_abs
    if math.isnan(float(la.sum())) or math.isnan(float(mu.imag.sum())):  # a nan (or inf - inf: the nan-safe sort too)
        order = np.lexsort((-np.nan_to_num(mu.imag), -np.where(np.isnan(la), -np.inf, la)))
    else:
        order = np.lexsort((-mu.imag, -la))
    info.log_abs = la[order]
    if info.error_estimate is not None:
        info.error_estimate = info.error_estimate[order]
    if info.alignment is not None and info.vectors is not None:
        info.alignment = info.alignment[order]
        info.vectors = info.vectors[:, order]
        if info.trivial_index is not None:
            info.trivial_index = order.tolist().index(info.trivial_index)
    return mu[order], info


def _flow_vector(flow, n: int) -> np.ndarray:
    """``flow`` as a contiguous float vector of the factors' size n (ValueError otherwise)."""
    f = np.ascontiguousarray(flow, float).ravel()
    if len(f) != n:
        raise ValueError(f"flow has {len(f)} components, the factors are {n} x {n}")
    return f


def _alignment_sines(Vn: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Sine of the angle between the flow f and each unit column of Vn, |f - v (v^H f)| / |f|
    (accurate for small angles, unlike sqrt(1 - cos^2); nan for a zero flow)."""
    nf = math.sqrt(float(f @ f))
    if not nf > 0:
        return np.full(Vn.shape[1], np.nan)
    fu = f / nf
    with np.errstate(invalid="ignore", over="ignore"):
        return np.linalg.norm(fu[:, None] - Vn * (Vn.conj().T @ fu)[None, :], axis=0)


def _attach_alignment(info: ProductEigen, V: np.ndarray, flow) -> None:
    """The alignment of the columns of V (normalised here) with ``flow`` and the best-aligned index."""
    f = _flow_vector(flow, V.shape[0])
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        Vn = V / np.linalg.norm(V, axis=0)
    _set_alignment(info, Vn, _alignment_sines(Vn, f))


def _set_alignment(info: ProductEigen, Vn: np.ndarray, s: np.ndarray) -> None:
    """Store the unit eigenvectors Vn, their alignment sines s with the flow, and the best-aligned
    index when it is within ``ALIGNMENT_LIMIT``."""
    info.vectors = Vn
    finite = np.isfinite(s)
    if finite.all():
        k = int(np.argmin(s))
    else:
        s = np.where(finite, s, np.nan)
        k = int(np.argmin(np.where(finite, s, np.inf))) if finite.any() else -1
    info.alignment = s
    if k >= 0:
        info.trivial_index = k if s[k] <= ALIGNMENT_LIMIT else None


_GEQRF, _ORGQR = lapack.get_lapack_funcs(("geqrf", "orgqr"), (np.zeros((2, 2)),))


def _qr_chain(Ts: np.ndarray, Q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One pass T_k Q_k = Q_{k+1} R_k, k = 0..N-1 (Householder QR, LAPACK directly).
    Returns (Q_N, R) with R (N, n, n) upper triangular."""
    N, n = Ts.shape[0], Ts.shape[1]
    Rs = np.empty((N, n, n))
    lw = max(1, 64 * n)
    Q = Q0
    for k in range(N):
        qr, tau, _, info = _GEQRF(Ts[k] @ Q, lwork=lw)
        if info != 0:
            raise np.linalg.LinAlgError(f"geqrf failed ({info})")
        Rs[k] = qr
        Q, _, info = _ORGQR(qr, tau, lwork=lw)
        if info != 0:
            raise np.linalg.LinAlgError(f"orgqr failed ({info})")
    return Q, np.triu(Rs)


def _blocks(C: np.ndarray) -> list[tuple[int, int]]:
    """Diagonal blocks of C = Q_0^T Q_N: a boundary before index j where ||C[j:, :j]||_F <= SPLIT_TOL."""
    n = C.shape[0]
    cuts = [0] + [j for j in range(1, n) if np.linalg.norm(C[j:, :j]) <= SPLIT_TOL] + [n]
    return list(zip(cuts[:-1], cuts[1:]))


def _spread(L: np.ndarray) -> float:
    """log of max|mu| / max(min|mu|, e^LOG_ZERO) from the log-moduli of a block (inf if one is nan)."""
    if np.isnan(L).any():
        return np.inf
    hi = float(np.max(L))
    return 0.0 if hi <= LOG_ZERO else hi - max(float(np.min(L)), LOG_ZERO)


def _scaled_product(B: np.ndarray) -> tuple[np.ndarray, float]:
    """B[K-1] ... B[0] = P exp(s) (pairwise, each partial product scaled by its max-abs)."""
    s = 0.0
    B = B.copy()
    while B.shape[0] > 1:
        K = B.shape[0]
        odd = B[-1:] if K % 2 else B[:0]
        B = np.concatenate([B[1:K - K % 2:2] @ B[0:K - K % 2:2], odd])
        m = np.abs(B).reshape(B.shape[0], -1).max(axis=1)
        m = np.where(m > 0, m, 1.0)
        B /= m[:, None, None]
        s += float(np.log(m).sum())
    return B[0], s


def _block_eigenvalues(C, Rs, d, blocks, want_vectors: bool):
    """Eigenvalues (and, for blocks of several, the eigenvectors of the scaled block product)."""
    n = C.shape[0]
    mu = np.empty(n, complex)
    log_abs = np.empty(n)
    sgn = np.prod(np.sign(d), axis=0)
    L = np.log(np.abs(d)).sum(axis=0)
    U_blocks: dict[int, tuple] = {}
    for s, e in blocks:
        if e - s == 1:
            c = C[s, s]
            log_abs[s] = L[s] + np.log(abs(c))
            mu[s] = np.sign(c) * sgn[s] * np.exp(log_abs[s])
            U_blocks[s] = (np.ones((1, 1), complex), np.array([np.sign(c) * sgn[s]], complex), log_abs[s])
            continue
        P, sc = _scaled_product(Rs[:, s:e, s:e])
        B = C[s:e, s:e] @ P
        if want_vectors:
            nu, u = np.linalg.eig(B)
        else:
            nu, u = np.linalg.eigvals(B), None
        log_abs[s:e] = np.log(np.abs(nu)) + sc
        mu[s:e] = nu * np.exp(sc)
        U_blocks[s] = (u, nu, sc)
    return mu, log_abs, U_blocks


def _periodic_vectors(C, Rs, d, L, blocks, mu, log_abs, U_blocks, Q0) -> np.ndarray:
    """Eigenvectors from the block periodic Schur form (equation in the module docstring)."""
    n = C.shape[0]
    sg = np.sign(d)
    logd = np.log(np.abs(d))
    Lp = np.vstack([np.zeros(n), np.cumsum(logd, axis=0)])[:-1]  # log|D^(k)|, k = 0..N-1
    Sp = np.vstack([np.ones(n), np.cumprod(sg, axis=0)])[:-1]
    # G_k = D^(k+1)^{-1} R_k D^(k): (R_k)_jl / (R_k)_jj * d^(k)_l / d^(k)_j
    G = Rs / d[:, :, None] * np.exp(Lp[:, None, :] - Lp[:, :, None]) * (Sp[:, None, :] * Sp[:, :, None])
    G = np.triu(G)
    U = _product(G)
    block_of = np.empty(n, int)
    for b, (s, e) in enumerate(blocks):
        block_of[s:e] = b
    Cp = np.where(block_of[:, None] > block_of[None, :], 0.0, C)  # lower-left blocks dropped
    sgn = np.prod(sg, axis=0)
    V = np.full((n, n), np.nan + 0j)
    for s, e in blocks:
        u_all, nu_all, sc = U_blocks[s]
        for j in range(e - s):
            u = u_all[:, j]
            if s == 0:
                V[:, j] = Q0[:, :e] @ u
                continue
            # mu D_a^{-1} = nu exp(sc - L_k) / sgn_k for k < s
            wk = nu_all[j] * np.exp(sc - L[:s]) / sgn[:s]
            Caa = Cp[:s, :s]
            try:
                A = U[:s, :s] - wk[:, None] * np.linalg.solve(Caa, np.eye(s))
                rhs = -U[:s, s:e] @ u - wk * np.linalg.solve(Caa, Cp[:s, s:e] @ np.linalg.solve(C[s:e, s:e], u))
                xa = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                continue  # this eigenvector stays unknown (nan)
            V[:, s + j] = Q0[:, :e] @ np.concatenate([xa, u])
    return V


def _product(G: np.ndarray) -> np.ndarray:
    """G[K-1] ... G[0], pairwise, without rescaling (for the unit upper triangular G_k)."""
    B = G
    while B.shape[0] > 1:
        K = B.shape[0]
        odd = B[-1:] if K % 2 else B[:0]
        B = np.concatenate([B[1:K - K % 2:2] @ B[0:K - K % 2:2], odd])
    return B[0]
