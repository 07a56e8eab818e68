"""Floquet exponents of condensed-HB orbits: Hill's method on the sparse structure, shift-invert.

Perturbing the orbit by e^{lambda t} sum_{k=-H..H} p_k e^{i k omega t} and linearising the joint
forces about it, dF_j = kappa_j(t) du_j + gamma_j(t) du_j' (kappa = dF/du, gamma = dF/du' sampled
on the orbit), gives Hill's quadratic eigenproblem (Lazarus & Thomas 2010, complex form)

    (lambda^2 Mh + lambda Ch + Kh) p = 0,
    Mh = I (x) M,   Ch = blockdiag(C + 2 i k omega M) + Ah Gamma Ah^T,
    Kh = blockdiag(H_k(omega)) + Ah S Ah^T,   S_kl = kappa_{k-l} + i l omega gamma_{k-l},

(H_k the dynamic stiffness of eq. C.5 at harmonic k, Ah = I (x) A, kappa_m, gamma_m the complex
Fourier coefficients of the joints' stiffness and damping along the orbit). The exponents nearest
zero are the largest eigenvalues of the shift-invert operator of its companion form at sigma = 0,
which needs solves with Kh only: Kh is block diagonal plus a low-rank joint coupling, so

    Kh^{-1} r = y - Zh (I + S Wh)^{-1} S Ah^T y,   y = blockdiag(H_k^{-1}) r,  Wh = blockdiag(R_k),

with one LU per harmonic 0..H (H_{-k} = conj(H_k)) -- the factorisations of the condensed HB --
and the joint receptances R_k. The operators commute with the conjugate symmetry p_{-k} = conj(p_k)
of real perturbations, so the eigenproblem is posed on the real coordinates (p_0, Re p_k, Im p_k,
k = 1..H: the same spectrum, H + 1 solves per product instead of 2 H + 1, real Arnoldi), and Arnoldi
(:func:`scipy.sparse.linalg.eigs`, 2 k + 1 Arnoldi vectors) returns the ``k`` exponents nearest
zero; those in the central strip |Im lambda| <= omega / 2 are kept, the one nearest zero is the
trivial exponent, multipliers exp(lambda T).

Stated limitation: this is a partial spectrum (the exponents nearest zero, where folds, the
branch's own amplitude mode and slow modulations cross), not all 2n; a mode crossing far from
zero in the strip is found only if it is among the ``k`` nearest. Joints with internal states
(hysteretic) are refused (their forces are not functions of u, u').
"""

from __future__ import annotations

import time
from typing import Sequence

import casadi as ca
import numpy as np
import scipy.sparse.linalg as spla

from casquealer.core.errors import CasquealerError
from casquealer.core.system import ParamSymbols
from casquealer.periodic.floquet import FloquetResult

__all__ = ["condensed_hill_exponents", "condensed_point_floquet", "condensed_stability_meta", "N_EXPONENTS"]

#: exponents computed per point (nearest zero)
N_EXPONENTS = 4


def _joint_derivatives(E, x: np.ndarray, pv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(kappa, gamma) samples (n_time, n_joints): dF/du and dF/du' along the orbit of x."""
    key = ("condensed_joint_derivatives", E.harmonics, E.constant, E.n_time)
    cache = E.model.structure_cache
    model = E.model
    if key not in cache:
        if any(j.n_internal for j in model.joints):
            raise CasquealerError("condensed Hill stability needs memoryless joints (forces F(u, u')); joints with "
                                  "internal states need the uncondensed HB on a small model")
        u, ud = ca.SX.sym("u"), ca.SX.sym("ud")
        p = ca.SX.sym("p", len(model.param_names))
        ps = ParamSymbols(model.param_names, p)
        none = ca.SX(0, 1)
        fs = []
        for att in model.attachments:
            F = att.joint.force(u, ud, none, ps)
            fs.append(ca.Function("dF", [u, ud, p], [ca.jacobian(F, u), ca.jacobian(F, ud)]).map(E.n_time))
        cache[key] = fs
    U = E.coefficients(x)
    omega = float(x[E.n_x])
    us, uds = E.E @ U, omega * (E.Ed @ U)
    P = np.repeat(pv[:, None], E.n_time, axis=1)
    kap = np.empty((E.n_time, E.n_joints))
    gam = np.empty((E.n_time, E.n_joints))
    for j, f in enumerate(cache[key]):
        a, b = f(us[:, j][None, :], uds[:, j][None, :], P)
        kap[:, j], gam[:, j] = np.asarray(a).ravel(), np.asarray(b).ravel()
    return kap, gam


class _HillData:
    """What the shift-invert Arnoldi (:func:`arnoldi_exponents`) uses at one orbit: the structure,
    the LUs of H_0..H_H, the Fourier matrices S and Gamma of the joints' derivatives (nb nj square,
    blocks k, l = -H..H) and Zpos = H_k^{-1} A for k = 0..H."""

    def __init__(self, E, x: np.ndarray, H: int):
        self.H, self.nj, self.n = H, E.n_joints, E.model.n
        nj = self.nj
        self.omega = omega = float(x[E.n_x])
        pv = E.params_at(x)
        self.S0 = S0 = E.structure_at(pv)
        kap, gam = _joint_derivatives(E, x, pv)
        N = E.n_time
        self.ks = ks = np.arange(-H, H + 1)
        self.nb = nb = len(ks)
        theta = 2 * np.pi * np.arange(N) / N
        ms = np.arange(-2 * H, 2 * H + 1)
        ex = np.exp(-1j * np.outer(ms, theta)) / N
        kap_m, gam_m = ex @ kap, ex @ gam                       # (len(ms), nj)
        self.Sm = Sm = np.zeros((nb * nj, nb * nj), complex)
        self.Gm = Gm = np.zeros((nb * nj, nb * nj), complex)
        for a, kk in enumerate(ks):
            for b, ll in enumerate(ks):
                idx = (kk - ll) + 2 * H
                Sm[a * nj:(a + 1) * nj, b * nj:(b + 1) * nj] = np.diag(kap_m[idx] + 1j * ll * omega * gam_m[idx])
                Gm[a * nj:(a + 1) * nj, b * nj:(b + 1) * nj] = np.diag(gam_m[idx])
        self.lus = {h: S0.factor(h, omega) for h in range(H + 1)}
        # H_k^{-1} A, k = 0..H: (H+1, n, nj); H_{-k} = conj(H_k), A real
        self.Zpos = np.array([self.lus[h].solve(S0.Ad) for h in range(H + 1)], complex)


def condensed_hill_exponents(E, x: np.ndarray, n_harmonics: int | None = None, k: int = N_EXPONENTS) -> np.ndarray:
    """The Floquet exponents nearest zero of the condensed-HB orbit x (module docstring), in the
    central strip, sorted by distance to zero (the first is the trivial one)."""
    return arnoldi_exponents(_HillData(E, x, int(n_harmonics or max(E.harmonics))), k)


def arnoldi_exponents(d: _HillData, k: int = N_EXPONENTS) -> np.ndarray:
    """The ``k`` Floquet exponents nearest zero (central strip) by shift-invert Arnoldi on the
    companion form of the whole Hill problem (module docstring)."""
    H, nj, n, nb, omega, S0 = d.H, d.nj, d.n, d.nb, d.omega, d.S0
    lus, Zpos, Sm, Gm, ks = d.lus, d.Zpos, d.Sm, d.Gm, d.ks
    Zb = [np.conj(Zpos[-kk]) if kk < 0 else Zpos[kk] for kk in ks]
    W = np.zeros((nb * nj, nb * nj), complex)
    for a in range(nb):
        W[a * nj:(a + 1) * nj, a * nj:(a + 1) * nj] = S0.A.T @ Zb[a]
    T = np.linalg.solve(np.eye(nb * nj) + Sm @ W, Sm)
    # real coordinates of the conjugate-symmetric vectors (p_{-k} = conj(p_k)): the rows p_0, Re p_1,
    # Im p_1, .., Re p_H, Im p_H of a (2H + 1, n) array; the Hill operators commute with that symmetry,
    # so Arnoldi runs on the real operator (the same eigenvalues) with H + 1 harmonic blocks, not 2 H + 1
    Cr, Mr = S0.Cc.tocsr(), S0.M.tocsr()                  # products with vectors (rows), not (n, k) blocks
    Ar = S0.Ad
    two_h_omega = 2.0 * omega * np.arange(1, H + 1)[:, None]

    def joint_values(X: np.ndarray) -> np.ndarray:
        """(A^T p_k)_k for k = -H..H stacked, from the real coordinates X (2H + 1, n)."""
        g = X @ Ar                                          # (2H + 1, nj)
        pos = np.vstack([g[:1], g[1::2] + 1j * g[2::2]])    # k = 0..H
        return np.concatenate([np.conj(pos[:0:-1]), pos]).ravel()

    def real_rows(G: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Complex blocks k = 0..H (H + 1, ...) -> the real coordinate rows (2H + 1, ...)."""
        out = np.empty((2 * H + 1,) + G.shape[1:]) if out is None else out
        out[0], out[1::2], out[2::2] = G[0].real, G[1:].real, G[1:].imag
        return out

    def Kh_inv(R: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Kh^{-1} on the real coordinates (2H + 1, n) of a conjugate-symmetric right-hand side."""
        y = np.empty((H + 1, n), complex)
        y[0] = lus[0].solve(R[0])
        for h in range(1, H + 1):
            y[h] = lus[h].solve(R[2 * h - 1] + 1j * R[2 * h])
        corr = (T @ joint_values(real_rows(y))).reshape(nb, nj)[H:]
        y -= (Zpos @ corr[:, :, None])[:, :, 0]
        return real_rows(y, out)

    def Ch_plus_Mh(X1: np.ndarray, X2: np.ndarray) -> np.ndarray:
        """Mh V2 + Ch V1 on the real coordinates: C p1_k + M (p2_k + 2 i k omega p1_k) + A (Gamma A^T p1)_k."""
        Y = X2.copy()
        Y[1::2] -= two_h_omega * X1[2::2]
        Y[2::2] += two_h_omega * X1[1::2]
        g = (Gm @ joint_values(X1)).reshape(nb, nj)[H:]
        out = real_rows(g) @ Ar.T
        for r in range(nb):
            out[r] += Cr @ X1[r]
            out[r] += Mr @ Y[r]
        return out

    m = nb * n

    def op(w: np.ndarray) -> np.ndarray:
        out = np.empty(2 * m)
        Kh_inv(Ch_plus_Mh(w[:m].reshape(nb, n), w[m:].reshape(nb, n)), out[:m].reshape(nb, n))
        out[:m] *= -1.0
        out[m:] = w[:m]
        return out

    L = spla.LinearOperator((2 * m, 2 * m), matvec=op, dtype=float)
    v0 = np.random.default_rng(2024).standard_normal(2 * m)
    kk_ = int(min(k, 2 * m - 2))
    nu = spla.eigs(L, k=kk_, which="LM", tol=1e-9, v0=v0, ncv=min(2 * m, 2 * kk_ + 1),
                   return_eigenvectors=False)
    lam = 1.0 / nu
    lam = lam[np.abs(lam.imag) <= 0.5 * omega * (1 + 1e-9)]
    return lam[np.argsort(np.abs(lam))]


def condensed_point_floquet(E, x: np.ndarray) -> FloquetResult:
    """The (partial) Floquet multipliers exp(lambda T) of a condensed-HB point from
    :func:`condensed_hill_exponents`; the exponent nearest zero is the trivial one."""
    t0 = time.perf_counter()
    lam = condensed_hill_exponents(E, x)
    T = 2 * np.pi / float(x[E.n_x])
    mu = np.exp(lam * T)
    res = FloquetResult.from_multipliers(list(mu), "condensed Hill (shift-invert, exponents nearest 0)",
                                         time.perf_counter() - t0, trivial_index=0 if len(mu) else None,
                                         note=f"partial spectrum: the {len(mu)} exponents nearest zero in the "
                                              f"central strip")
    res.details["exponents"] = lam
    return res


def condensed_stability_meta(results: Sequence, elapsed: float) -> dict:
    return {"stability_method": "condensed Hill's method: the Floquet exponents nearest zero of the sparse Hill "
                                "matrix by shift-invert Arnoldi (partial spectrum)",
            "floquet_time": elapsed}
