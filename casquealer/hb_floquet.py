"""Floquet multipliers of harmonic-balance solutions, two ways, reported side by side.

1. **Monodromy along the HB orbit**: the variational equation Phi' = J(y_HB(t)) Phi, Phi(0) = I,
   integrated over one period with J the exact (CasADi) Jacobian of the first-order system
   evaluated on the HB-reconstructed orbit y_HB(t) (not on the true orbit). The multipliers
   are the eigenvalues of Phi(T). They inherit the truncation error of the HB solution: the
   trivial multiplier's distance from 1 measures it.

2. **Hill's method**: perturb the orbit by e^{lambda t} sum_k (a_k cos k w t + b_k sin k w t)
   over the complete harmonic set k = 0..H_hill and linearise eq. (3); with E, P the inverse
   and forward DFT matrices of the AFT,

       (lambda^2 D2 + lambda D1 + D0) v = 0,
       D0 = dR/dX (the HB Jacobian on 0..H_hill),  D2 = P (M) E = blockdiag(M),
       D1 = P [2 w M d/dtheta + C + df_nl/dq'(t)] E,

   solved through its companion linearisation. Each physical Floquet exponent appears once per
   harmonic shifted by i k w; the rule used here (the one of Lazarus & Thomas, "A harmonic-based
   method for computing the stability of periodic solutions of dynamical systems", 2010) keeps
   the 2 n_dof exponents with the smallest |Im lambda|, i.e. those whose imaginary part lies in
   the central band [-w/2, w/2]. Multipliers exp(lambda T).

The two are compared by :func:`hb_floquet`; a disagreement beyond a tolerance is flagged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .floquet import FloquetResult, max_nontrivial_abs
from .hb import HarmonicBalance, _ParamView
from .mechanical import MechanicalModel

__all__ = ["HBFloquet", "hill_exponents", "monodromy_along_hb_orbit", "hb_floquet"]


@dataclass
class HBFloquet:
    """Floquet multipliers of one HB point by both methods.

    Attributes
    ----------
    result : FloquetResult
        The multipliers from the variational equations along the HB orbit, with the stable /
        unstable / marginal verdict (``trivial_error``, ``stable`` and ``monodromy`` -- the
        multipliers, sorted by |.| desc -- read from it).
    hill : complex ndarray
        Multipliers exp(lambda T) from Hill's method (sorted by |.| desc).
    agree : bool
        The largest nontrivial |mu| of both methods agree within ``tol`` and give the same verdict.
    """

    result: FloquetResult = field(repr=False)
    hill: np.ndarray
    agree: bool
    info: dict = field(default_factory=dict)

    @property
    def monodromy(self) -> np.ndarray:
        return self.result.multipliers

    @property
    def trivial_error(self) -> float:
        """|mu_trivial - 1| of the monodromy multipliers (HB truncation indicator)."""
        return self.result.trivial_error

    @property
    def stable(self) -> bool:
        return self.result.stable

    @property
    def max_nontrivial_abs(self) -> float:
        return self.result.max_nontrivial_abs


def _sorted(m: np.ndarray) -> np.ndarray:
    return m[np.argsort(-np.abs(m), kind="stable")]


def _hill_matrices(hb: HarmonicBalance, model: MechanicalModel) -> ca.Function:
    """CasADi function (X_full, omega, p) -> (D0, D1, D2) for the complete set 0..H."""
    key = ("hill", hb.harmonics, hb.n_time)
    cache = model._shared
    if key in cache:
        return cache[key]
    L = hb.layout
    c = ca.SX.sym("c", L.n_x)
    w = ca.SX.sym("w")
    p = ca.SX.sym("p", len(model.param_names))
    X = ca.reshape(c, L.n_dof, L.n_coef).T
    R = hb.balance(X, w, p)
    D0 = ca.jacobian(R, c)
    M, C, K, fext, A = model.matrices(p)
    E, Ed, P = ca.DM(hb.E), ca.DM(hb.Ed), ca.DM(hb.P)
    Q = ca.mtimes(E, X)
    Qd = w * ca.mtimes(Ed, X)
    U, Ud = ca.mtimes(Q, A), ca.mtimes(Qd, A)
    n_j = len(model.attachments)
    N = hb.n_time
    # dF/du' at each sample, per joint (diagonal in time for memoryless joints)
    us, uds = ca.SX.sym("u", N), ca.SX.sym("ud", N)
    dFdud_of = [ca.Function("dF", [us, uds, p], [ca.jacobian(att.joint.periodic_force(us, uds, _ParamView(
        model.param_names, p)), uds)]) for att in model.attachments]
    n = L.n_dof
    # D1 acting on a perturbation coefficient vector v (same layout as c)
    v = ca.SX.sym("v", L.n_x)
    V = ca.reshape(v, L.n_dof, L.n_coef).T
    dQ = ca.mtimes(E, V)           # perturbation samples
    dQd_theta = ca.mtimes(Ed, V)   # d/dtheta of the perturbation samples
    lin_vel = ca.mtimes(dQ, C.T)   # C delta q  (times lambda)
    acc = 2 * w * ca.mtimes(dQd_theta, M.T)
    damp_nl = ca.SX.zeros(N, n)
    for j in range(n_j):
        dFdud = dFdud_of[j](U[:, j], Ud[:, j], p)
        dU = ca.mtimes(dQ, A[:, j])
        damp_nl = damp_nl + ca.mtimes(ca.mtimes(dFdud, dU), A[:, j].T)
    term = ca.mtimes(P, acc + lin_vel + damp_nl)   # (n_coef, n_dof)
    D1 = ca.jacobian(ca.reshape(term.T, -1, 1), v)
    term2 = ca.mtimes(P, ca.mtimes(dQ, M.T))
    D2 = ca.jacobian(ca.reshape(term2.T, -1, 1), v)
    f = ca.Function("hill", [c, w, p], [D0, D1, D2])
    cache[key] = f
    return f


def hill_exponents(hb: HarmonicBalance, coeffs: np.ndarray, omega: float, model: MechanicalModel | None = None,
                   n_harmonics: int | None = None) -> np.ndarray:
    """Floquet exponents of an HB solution by Hill's method (see module docstring).

    ``n_harmonics`` is H_hill (default: the solution's highest harmonic + 4); the
    complete set 0..H_hill is used whatever harmonics the solution has.
    """
    model = model or hb.model
    H = n_harmonics or max(hb.harmonics) + 4
    key = ("hill_hb", H, max(hb.n_time, 8 * H))  # the complete-set discretisation, once per structure
    cache = model._shared
    if key not in cache:
        cache[key] = HarmonicBalance(model, range(0, H + 1), constant=True, n_time=key[2])
    full = cache[key]
    c = full.embed_coefficients(coeffs, hb)
    D0, D1, D2 = (np.asarray(ca.densify(m)) for m in _hill_matrices(full, model)(c, omega, model.param_vector()))
    m = D0.shape[0]
    D2inv = np.linalg.inv(D2)
    comp = np.block([[np.zeros((m, m)), np.eye(m)], [-D2inv @ D0, -D2inv @ D1]])
    lam = np.linalg.eigvals(comp)
    n_phys = 2 * model.n_dof
    keep = np.argsort(np.abs(lam.imag), kind="stable")[:n_phys]
    return lam[keep]


def _variational_integrator(hb: HarmonicBalance, model: MechanicalModel, rtol: float) -> ca.Function:
    """CVODES integrator of dPhi/dtau = T J(y_HB(tau)) Phi on tau in [0, 1] (no sensitivities:
    Phi is integrated as a plain ODE), with the HB coefficients, omega and p as parameters."""
    key = ("hb_variational", hb.harmonics, hb.constant, rtol)
    cache = model._shared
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


def monodromy_along_hb_orbit(hb: HarmonicBalance, coeffs: np.ndarray, omega: float,
                             model: MechanicalModel | None = None, rtol: float = 1e-10) -> np.ndarray:
    """Monodromy matrix of Phi' = J(y_HB(t)) Phi over one period, J exact (CasADi), y_HB the
    HB-reconstructed orbit (displacements and velocities from the Fourier series), integrated
    by CVODES."""
    model = model or hb.model
    ns = model.n_states
    if ns != 2 * model.n_dof:
        raise NotImplementedError("monodromy along an HB orbit needs a model without internal joint states")
    F = _variational_integrator(hb, model, rtol)
    out = F(x0=np.eye(ns).ravel(order="F"), p=np.concatenate([coeffs, [omega], model.param_vector()]))
    return np.asarray(out["xf"]).reshape(ns, ns, order="F")


def hb_floquet(hb: HarmonicBalance, coeffs: np.ndarray, omega: float, model: MechanicalModel | None = None,
               tol: float = 1e-3) -> HBFloquet:
    """Floquet multipliers of an HB point by monodromy along the HB orbit and by Hill's method.

    ``model`` is the model at the point's parameters (default ``hb.model``). Stability is taken
    from the monodromy multipliers: every multiplier but the one closest to 1 inside the unit
    circle by a margin tied to the trivial multiplier's error (the HB truncation indicator);
    ``info["uncertain"]`` flags a point inside that margin (marginal: undecidable at this
    accuracy, add harmonics).
    """
    model = model or hb.model
    T = 2 * np.pi / omega
    Phi = monodromy_along_hb_orbit(hb, coeffs, omega, model)
    res = FloquetResult.from_monodromy(Phi, "monodromy along the HB orbit")
    hill = _sorted(np.exp(hill_exponents(hb, coeffs, omega, model) * T))
    a_m, a_h = res.max_nontrivial_abs, max_nontrivial_abs(hill)
    agree = abs(a_m - a_h) <= tol * max(1.0, a_m) and (a_h < 1.0) == (a_m < 1.0)
    return HBFloquet(res, hill, bool(agree),
                     {"max_nontrivial_monodromy": a_m, "max_nontrivial_hill": a_h, "uncertain": res.marginal})
