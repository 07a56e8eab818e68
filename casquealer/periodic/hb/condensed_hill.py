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


def condensed_hill_exponents(E, x: np.ndarray, n_harmonics: int | None = None, k: int = N_EXPONENTS) -> np.ndarray:
    """The Floquet exponents nearest zero of the condensed-HB orbit x (module docstring), in the
    central strip, sorted by distance to zero (the first is the trivial one)."""
    H = int(n_harmonics or max(E.harmonics))
    nj, n = E.n_joints, E.model.n
    omega = float(x[E.n_x])
    pv = E.params_at(x)
    S0 = E.structure_at(pv)
    kap, gam = _joint_derivatives(E, x, pv)
    N = E.n_time
    ks = np.arange(-H, H + 1)
    nb = len(ks)
    theta = 2 * np.pi * np.arange(N) / N
    ms = np.arange(-2 * H, 2 * H + 1)
    ex = np.exp(-1j * np.outer(ms, theta)) / N
    kap_m, gam_m = ex @ kap, ex @ gam                       # (len(ms), nj)
    Sm = np.zeros((nb * nj, nb * nj), complex)
    Gm = np.zeros((nb * nj, nb * nj), complex)
    for a, kk in enumerate(ks):
        for b, ll in enumerate(ks):
            idx = (kk - ll) + 2 * H
            Sm[a * nj:(a + 1) * nj, b * nj:(b + 1) * nj] = np.diag(kap_m[idx] + 1j * ll * omega * gam_m[idx])
            Gm[a * nj:(a + 1) * nj, b * nj:(b + 1) * nj] = np.diag(gam_m[idx])
    lus = {h: S0.factor(h, omega) for h in range(H + 1)}
    Zpos = np.array([lus[h].solve(S0.Ad) for h in range(H + 1)])   # H_k^{-1} A, k = 0..H: (H+1, n, nj)
    Zb = [np.conj(Zpos[-kk]) if kk < 0 else Zpos[kk] for kk in ks]  # H_{-k} = conj(H_k), A real
    W = np.zeros((nb * nj, nb * nj), complex)
    for a in range(nb):
        W[a * nj:(a + 1) * nj, a * nj:(a + 1) * nj] = S0.A.T @ Zb[a]
    T = np.linalg.solve(np.eye(nb * nj) + Sm @ W, Sm)
    # real coordinates of the conjugate-symmetric vectors (p_{-k} = conj(p_k)): p_0 real, Re and Im of
    # p_1..p_H; the Hill operators commute with that symmetry, so Arnoldi runs on the real operator
    # (the same eigenvalues) with H + 1 harmonic blocks instead of 2 H + 1
    Mc, Cc = S0.M.astype(complex), S0.Cc.astype(complex)
    hs = np.arange(H + 1)                                   # the blocks kept: k = 0..H (index H + k in ks)
    shift = 2j * omega * hs[:, None]

    def to_blocks(v: np.ndarray) -> np.ndarray:
        """(2H+1) n real coordinates -> the blocks p_0..p_H, (H+1, n)."""
        P = np.empty((H + 1, n), complex)
        P[0] = v[:n]
        half = v[n:].reshape(H, 2, n)
        P[1:] = half[:, 0] + 1j * half[:, 1]
        return P

    def to_real(P: np.ndarray) -> np.ndarray:
        return np.concatenate([P[0].real, np.stack([P[1:].real, P[1:].imag], axis=1).ravel()])

    def joint_values(P: np.ndarray) -> np.ndarray:
        """(A^T p_k)_k for k = -H..H stacked (p_{-k} = conj(p_k)), from the blocks 0..H."""
        g = P @ S0.Ad
        return np.concatenate([np.conj(g[:0:-1]), g]).ravel()

    def Kh_inv(R: np.ndarray) -> np.ndarray:
        y = np.array([lus[h].solve(R[h]) for h in hs])
        corr = (T @ joint_values(y)).reshape(nb, nj)[H:]
        return y - np.einsum("hnj,hj->hn", Zpos, corr)

    def Ch_plus_Mh(V1: np.ndarray, V2: np.ndarray) -> np.ndarray:
        """Mh V2 + Ch V1 on the blocks k = 0..H."""
        g = (Gm @ joint_values(V1)).reshape(nb, nj)[H:]
        return (Cc @ V1.T + Mc @ (V2 + shift * V1).T).T + g @ S0.Ad.T

    m = nb * n

    def op(w: np.ndarray) -> np.ndarray:
        w1, w2 = w[:m], w[m:]
        y1 = -Kh_inv(Ch_plus_Mh(to_blocks(w1), to_blocks(w2)))
        return np.concatenate([to_real(y1), w1])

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
