"""The monodromy matrix along a harmonic-balance orbit.

The variational equation Phi' = J(y_HB(t)) Phi, Phi(0) = I, over one period, with J the exact
(CasADi) Jacobian of the first-order system evaluated on the HB-reconstructed orbit y_HB(t) (its
Fourier series, known in closed form; not the true orbit). The multipliers are the eigenvalues of
Phi(T); they inherit the truncation error of the HB solution, measured by the trivial multiplier's
distance from 1.

Two ways to compute them:

``"gauss"`` (the default, :func:`gauss_floquet`)
    s-stage Gauss-Legendre collocation (s = ``GAUSS_STAGES`` = 6, order 2s = 12, A-stable) on N
    uniform steps of tau = t / T in [0, 1]. For the linear equation dPhi/dtau = A(tau) Phi,
    A = T J(y_HB), the stage values Y_i = Phi_n + h sum_j a_ij A_j Y_j (A_j = A(tau_n + c_j h))
    are linear in Phi_n, so that one step is the transfer matrix

        R_n = I + h sum_i b_i A_i Y_i,    (I_{sn} - h [a_ij A_j]_{ij}) Y = 1_s (x) I_n,

    one dense (s n x s n) solve per step, all steps in one batched ``numpy.linalg.solve``; J at
    the N s Gauss nodes comes from one mapped CasADi call (the Fourier series evaluated in
    numpy). The multipliers are the eigenvalues of R_{N-1} ... R_0 by
    :func:`~casquealer.core.matrix_products.product_eigenvalues` (the formed product where that
    is safe, else the block periodic Schur form). Error: Gauss collocation has order 2s at the
    step ends (Hairer, Norsett & Wanner, *Solving Ordinary Differential Equations I*, 2nd ed.,
    Thm. II.7.9), so the error of the product -- and of every simple multiplier -- is
    O(h^{2s}) = O(N^-12) and drops by 2^{2s} = 4096 when N doubles. Step count (no tuning): N
    starts at half the AFT sample count of the HB (``n_time / 2`` >= 16 steps, i.e. 3 n_time
    Gauss nodes: more nodes than the AFT has samples, and more for more harmonics) and the
    multipliers are also computed on N / 2 steps; their difference over 2^{2s} - 1 (Richardson)
    estimates the error of the N-step multipliers, and N is doubled until that estimate is
    below ``GAUSS_TOL`` (relative to max(1, |mu|)), at most ``GAUSS_MAX_STEPS`` steps. High
    order and few steps: the cost is the per-step solve (36 x 36 for 6 states), so s = 6 on 16
    steps beats s = 3 on the 128-256 steps it needs for the same accuracy (the fast linear modes
    of a model set the step, whatever its harmonics).

``"cvodes"`` (:func:`monodromy_along_hb_orbit`)
    an adaptive CVODES run of the variational equation (rtol 1e-10): the independent reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Protocol

import casadi as ca
import numpy as np

from casquealer.core.matrix_products import ProductEigen, product_eigenvalues
from casquealer.core.system import System
from casquealer.models.mechanical import MechanicalModel
from casquealer.periodic.hb.equations import HBEquations

#: stages of the Gauss-Legendre scheme (order 2 * GAUSS_STAGES)
GAUSS_STAGES = 6
#: accepted Richardson estimate of the multipliers' error, relative to max(1, |mu|)
GAUSS_TOL = 1e-10
#: most steps per period
GAUSS_MAX_STEPS = 4096
#: ways to compute the monodromy along an HB orbit
MONODROMY_METHODS = ("gauss", "cvodes")


class OrbitSampler(Protocol):
    """What the Gauss scheme needs of an HB discretisation: its orbit's states at given angles."""

    n_time: int
    harmonics: tuple

    def orbit_states(self, coeffs: np.ndarray, omega: float, theta: np.ndarray) -> np.ndarray: ...


@lru_cache(maxsize=8)
def gauss_legendre_tableau(s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c, b, A) of the s-stage Gauss-Legendre Runge-Kutta method: nodes c_i in (0, 1) (Gauss
    points), weights b_i, and a_ij = int_0^{c_i} l_j(t) dt (l_j the Lagrange polynomials on c),
    i.e. the collocation conditions sum_j a_ij c_j^{k-1} = c_i^k / k, k = 1..s."""
    x, w = np.polynomial.legendre.leggauss(s)
    c, b = (x + 1) / 2, w / 2
    k = np.arange(1, s + 1)
    V = c[:, None] ** (k - 1)                   # V[j, k] = c_j^(k-1)
    A = np.linalg.solve(V.T, (c[:, None] ** k / k).T).T
    for arr in (c, b, A):   # shared by every caller (cached)
        arr.setflags(write=False)
    return c, b, A


def gauss_nodes(n_steps: int, s: int = GAUSS_STAGES) -> np.ndarray:
    """The Gauss nodes tau_{n,i} = (n + c_i) / N of N uniform steps of [0, 1], shape (N s,)."""
    c = gauss_legendre_tableau(s)[0]
    return ((np.arange(n_steps)[:, None] + c[None, :]) / n_steps).ravel()


def gauss_transfer_matrices(B: np.ndarray, s: int = GAUSS_STAGES) -> np.ndarray:
    """Step transfer matrices R_n (N, n, n) of the s-stage Gauss-Legendre scheme for the linear
    equation Phi' = A Phi from B[n, i] = h A(tau_n + c_i h), shape (N, s, n, n) (module
    docstring): one batched solve of (I - [a_ij B_j]) Y = 1 (x) I, then R = I + sum_i b_i B_i Y_i."""
    _, b, A = gauss_legendre_tableau(s)
    N, _, n, _ = B.shape
    big = (-A[None, :, None, :, None] * B.transpose(0, 2, 1, 3)[:, None]).reshape(N, s * n, s * n)  # [k, i, a, j, b]
    big[:, np.arange(s * n), np.arange(s * n)] += 1.0
    rhs = np.broadcast_to(np.tile(np.eye(n), (s, 1)), (N, s * n, n))
    Y = np.linalg.solve(big, rhs).reshape(N, s, n, n)
    return np.eye(n) + np.tensordot(b, B @ Y, axes=(0, 1))


@dataclass
class GaussMonodromy:
    """The multipliers of the Gauss scheme along an HB orbit (:func:`gauss_floquet`).

    Attributes
    ----------
    multipliers : complex ndarray (n,)
        Sorted by modulus, descending (as :func:`~casquealer.core.matrix_products.product_eigenvalues`).
    info : ProductEigen
        How the eigenvalues of the product were obtained (``info.product``: the monodromy matrix
        where it was formed).
    steps : int
        Steps N per period.
    error_estimate : float
        Richardson estimate of the multipliers' error, |mu_N - mu_{N/2}| / (2^{2s} - 1) relative
        to max(1, |mu|) (nan where the multipliers are not finite).
    converged : bool
        ``error_estimate <= GAUSS_TOL``.
    """

    multipliers: np.ndarray
    info: ProductEigen = field(repr=False)
    steps: int
    error_estimate: float
    converged: bool


def multiplier_distance(mu: np.ndarray, ref: np.ndarray) -> float:
    """max over mu of the distance to the nearest of ``ref``, relative to max(1, |mu|) (nan if
    either is not finite)."""
    if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(ref))):
        return float("nan")
    d = np.min(np.abs(mu[:, None] - ref[None, :]), axis=1)
    return float(np.max(d / np.maximum(1.0, np.abs(mu)))) if len(mu) else 0.0


def orbit_jacobians(hb: OrbitSampler, system: System, coeffs: np.ndarray, omega: float, pv: np.ndarray,
                    tau: np.ndarray) -> np.ndarray:
    """J(y_HB(tau_k)) (K, n, n) at the normalised times ``tau`` (K,): the HB orbit's Fourier
    series evaluated in numpy, the Jacobian in one mapped CasADi call
    (:meth:`~casquealer.core.system.System.jacobian_many`, built once per model structure and K)."""
    return system.jacobian_many(hb.orbit_states(coeffs, omega, 2 * np.pi * np.asarray(tau, float)), pv)


def gauss_floquet(hb: OrbitSampler, system: System, coeffs: np.ndarray, omega: float, pv: np.ndarray,
                  extra_tau: np.ndarray | None = None, s: int = GAUSS_STAGES) -> tuple[GaussMonodromy, np.ndarray]:
    """Multipliers of the HB orbit ``coeffs`` (frequency ``omega``, parameters ``pv``) by the
    Gauss-Legendre scheme with the step-doubling rule of the module docstring.

    ``extra_tau``: further normalised times at which J is wanted (Hill's method's uniform samples),
    evaluated in the same mapped call. Returns the result and J at ``extra_tau`` (K, n, n)."""
    T = 2 * np.pi / float(omega)
    extra = np.zeros(0) if extra_tau is None else np.asarray(extra_tau, float)
    N = max(int(hb.n_time) // 2, 16)
    coarse = None
    J_extra = None
    while True:
        parts = [gauss_nodes(N, s)] + ([gauss_nodes(N // 2, s), extra] if coarse is None else [])
        J = orbit_jacobians(hb, system, coeffs, omega, pv, np.concatenate(parts))
        n = J.shape[1]
        if J_extra is None:
            J_extra = J[len(J) - len(extra):]
        k = N * s
        fine = _multipliers(J[:k].reshape(N, s, n, n) * (T / N), s)
        if coarse is None:
            coarse = _multipliers(J[k:k + k // 2].reshape(N // 2, s, n, n) * (2 * T / N), s)
        est = multiplier_distance(fine[0], coarse[0]) / (2.0 ** (2 * s) - 1.0)
        ok = bool(est <= GAUSS_TOL)
        if ok or not np.isfinite(est) or 2 * N > GAUSS_MAX_STEPS:
            return GaussMonodromy(fine[0], fine[1], N, est, ok), J_extra
        coarse, N = fine, 2 * N


def _multipliers(B: np.ndarray, s: int) -> tuple[np.ndarray, ProductEigen]:
    return product_eigenvalues(gauss_transfer_matrices(B, s))


# -- the CVODES reference -----------------------------------------------------------------------
def _variational_integrator(hb: HBEquations, model: MechanicalModel, rtol: float) -> ca.Function:
    """CVODES integrator of dPhi/dtau = T J(y_HB(tau)) Phi on tau in [0, 1] (no sensitivities:
    Phi is integrated as a plain ODE), with the HB coefficients, omega and p as parameters."""
    key = ("hb_variational", hb.harmonics, hb.constant, rtol)
    cache = model.structure_cache
    if key in cache:
        return cache[key]
    n, ns = model.n_dof, model.n_states
    L = hb.layout
    tau = ca.SX.sym("tau")
    c = ca.SX.sym("c", L.n_x)
    w = ca.SX.sym("w")
    p = ca.SX.sym("p", len(model.param_names))
    X = ca.reshape(c, L.n_dof, L.n_coef).T
    th = 2 * np.pi * tau
    q = X[0, :].T if hb.constant else ca.SX.zeros(n)
    qd = ca.SX.zeros(n)
    j = 1 if hb.constant else 0
    for h in hb.harmonics:
        q = q + ca.cos(h * th) * X[j, :].T + ca.sin(h * th) * X[j + 1, :].T
        qd = qd + h * w * (-ca.sin(h * th) * X[j, :].T + ca.cos(h * th) * X[j + 1, :].T)
        j += 2
    J = ca.substitute(ca.jacobian(model.rhs_expr, model.y), ca.vertcat(model.y, model.p), ca.vertcat(q, qd, p))
    Phi = ca.SX.sym("Phi", ns, ns)
    T = 2 * np.pi / w
    dae = {"x": ca.vec(Phi), "t": tau, "p": ca.vertcat(c, w, p), "ode": ca.vec(T * ca.mtimes(J, Phi))}
    f = ca.integrator("hb_variational", "cvodes", dae, 0.0, 1.0, {"reltol": rtol, "abstol": rtol * 1e-2,
                                                                   "max_num_steps": 100000})
    cache[key] = f
    return f


def monodromy_along_hb_orbit(hb: HBEquations, coeffs: np.ndarray, omega: float,
                             model: MechanicalModel | None = None, rtol: float = 1e-10) -> np.ndarray:
    """Monodromy matrix of Phi' = J(y_HB(t)) Phi over one period, J exact (CasADi), y_HB the
    HB-reconstructed orbit (displacements and velocities from the Fourier series), integrated
    by CVODES (the ``"cvodes"`` method; the reference of :func:`gauss_floquet`)."""
    model = model or hb.model
    ns = model.n_states
    if ns != 2 * model.n_dof:
        raise NotImplementedError("monodromy along an HB orbit needs a model without internal joint states")
    F = _variational_integrator(hb, model, rtol)
    out = F(x0=np.eye(ns).ravel(order="F"), p=np.concatenate([coeffs, [omega], model.param_vector()]))
    return np.asarray(out["xf"]).reshape(ns, ns, order="F")
