"""Harmonic balance of any first-order system y' = f(y, p), with AFT and an unknown frequency.

Ansatz for every state s over a chosen set of harmonics H, always with the constant term (the
equilibrium of a general system is not at the origin and the mean of an orbit is not zero):

    y_s(theta) = c_{0,s} + sum_{h in H} a_{h,s} cos(h theta) + b_{h,s} sin(h theta),   theta = omega t.

With theta = omega t the orbit solves omega dy/dtheta = f(y, p). The Galerkin projection on the
basis {1, cos h theta, sin h theta} gives, with D the derivative matrix of the coefficients
((a_h, b_h) -> (h b_h, -h a_h), :func:`~casquealer.periodic.hb.equations.derivative_matrix`),

    R(X, omega, p) = omega D X - P f(E X, p) = 0,

where f is evaluated by AFT (alternating frequency-time): E maps the coefficients to ``n_time``
uniform samples of theta (inverse DFT), f is evaluated on every sample (a CasADi map of the
model's right-hand side) and P projects back (forward DFT,
:func:`~casquealer.periodic.hb.equations.dft_matrices`). The residual is one CasADi MX expression
(the DFTs are dense matrix products, f a mapped function), its Jacobian exact by algorithmic
differentiation.

Closure. The time shift of an autonomous orbit is removed by a phase condition: the integral
condition sum h (a_h b_h^ref - b_h a_h^ref) = <c, D c_ref> = 0 against the previous point
(``phase="integral"``, the Fourier form of AUTO's), or b_{h1,k} = 0 for the lowest harmonic h1 of
a phase state k (``phase="dof"``). The equilibrium (constant term only) solves the balance for
every omega; a branch from a Hopf point is therefore started with an amplitude fixed, as in
:class:`~casquealer.periodic.hb.equations.HBEquations`.

Stability. Floquet multipliers from the monodromy of Phi' = J(y_HB(t)) Phi along the HB orbit
(J the exact Jacobian of f on the Fourier series; Gauss-Legendre steps by default, CVODES as the
reference: :mod:`casquealer.periodic.hb.monodromy`), and alongside from Hill's method
(:func:`hill_exponents_first_order`): the Floquet exponents are the eigenvalues of the Hill
matrix -dR/dX at fixed omega on the complete harmonic set 0..H_hill, of which the physical ones
are those whose eigenvectors are most concentrated on the low harmonics
(:mod:`casquealer.periodic.hb.hill`; Lazarus & Thomas, C. R. Mecanique 338, 2010; the eigenvector
criterion of Guillot, Lazarus, Thomas, Vergez & Cochelin, J. Comput. Phys. 416, 2020).
"""

from __future__ import annotations

import time
from typing import Sequence

import casadi as ca
import numpy as np

from casquealer.continuation.branch import Branch
from casquealer.continuation.problem import CasadiResidual
from casquealer.core.errors import CasquealerError, ConvergenceError, ParameterError
from casquealer.core.system import System
from casquealer.equilibria.equilibrium import equilibrium_inside
from casquealer.periodic.branches import on_equilibrium
from casquealer.periodic.discretisation import PeriodicEquations
from casquealer.periodic.floquet import FloquetResult
from casquealer.periodic.hb.equations import (
    FrequencyTail,
    coefficient_row,
    coefficients_from_samples,
    default_n_time,
    derivative_matrix,
    dft_matrices,
    fourier_basis,
    phase_normalised,
    positive_harmonics,
)
from casquealer.periodic.hb.hill import hill_exponents_from_samples, hill_order, hill_sample_count
from casquealer.periodic.hb.monodromy import orbit_jacobians
from casquealer.periodic.hb.stability import HBFloquet, hb_orbit_floquet, hb_stability_meta, point_details
from casquealer.periodic.measures import N_MEASURE, signal_measures
from casquealer.periodic.orbit import PeriodicOrbit

__all__ = ["FirstOrderHBEquations", "hill_exponents_first_order", "monodromy_first_order", "first_order_hb_floquet",
           "first_order_stability_results"]


class FirstOrderHBEquations(FrequencyTail, PeriodicEquations):
    """The harmonic-balance equations of any :class:`~casquealer.core.system.System` in first-order
    form (the bound form of :class:`~casquealer.periodic.hb.method.HarmonicBalance` for a model
    that is not a :class:`~casquealer.models.mechanical.MechanicalModel`); see the module docstring.

    Parameters
    ----------
    model : System
    harmonics : sequence of int
        Harmonics retained, e.g. ``[1, 2, 3]`` or ``range(0, 16)``; the constant term is always
        kept (0 may be listed or not).
    constant : bool or None
        None or True; False is refused (the mean of an orbit of a general system is not zero).
    n_time : int, optional
        AFT samples per period (default :func:`~casquealer.periodic.hb.equations.default_n_time`).
    phase_dof : str or int
        The phase state: with ``phase="dof"`` its sine coefficient of the lowest harmonic is zero;
        always the state whose lowest harmonic orients starting guesses and the shift invariant.
    phase : {"integral", "dof"}
        Phase condition (see the module docstring).
    param : str, optional
        The free (continuation) parameter of :meth:`problem`.

    Unknowns of the continuation problem: ``x = [coefficients, omega, param]``, the coefficients
    ordered as ``X[j, s]`` (coefficient j = c0, a_h1, b_h1, a_h2, ... of state s) flattened
    row-major.
    """

    #: the forces' closure (only AFT for a general system)
    forces = "aft"
    #: always the constant term
    constant = True
    #: scale the corrector tolerance by the coefficients' size (CasadiResidual.orbit_size)
    relative_tolerance = True

    def __init__(self, model: System, harmonics: Sequence[int] = (1,), constant: bool | None = None,
                 n_time: int | None = None, phase_dof: str | int = 0, phase: str = "integral",
                 param: str | None = None, method=None):
        if not isinstance(model, System):
            raise CasquealerError(f"harmonic balance needs a System, got {type(model).__name__}")
        if constant is False:
            raise ParameterError("harmonic balance of a first-order system always keeps the constant term (the "
                                 "equilibrium and the mean of an orbit are in general not zero)")
        hs, _ = positive_harmonics(harmonics)
        if phase not in ("integral", "dof"):
            raise ParameterError(f"phase must be 'integral' or 'dof', got {phase!r}")
        self.model = model
        self.harmonics = tuple(hs)
        self.n = model.n_states
        self.n_coef = 1 + 2 * len(hs)
        self.n_x = self.n_coef * self.n
        self.n_time = int(n_time or default_n_time(hs))
        if self.n_time < 2 * max(hs) + 1:
            raise ParameterError(f"n_time = {self.n_time} cannot resolve harmonic {max(hs)} (needs > {2 * max(hs)})")
        self.phase_dof = model.state_index(phase_dof) if isinstance(phase_dof, str) else int(phase_dof)
        if not 0 <= self.phase_dof < self.n:
            raise ParameterError(f"phase state {phase_dof!r} out of range for {self.n} states")
        self.phase = phase
        self.E, self.Ed, self.P = dft_matrices(self.harmonics, True, self.n_time)
        self.D = derivative_matrix(self.harmonics, True)
        if param is not None:
            model.param_index(param)
        self.param = param
        self.method = method

    # -- coefficient bookkeeping ------------------------------------------------------------
    @property
    def n_coef_total(self) -> int:
        return self.n_x

    def coef_index(self, kind: str, h: int, state: int) -> int:
        """Index in x of coefficient ``kind`` ('c', 'a' or 'b') of harmonic h of a state."""
        return coefficient_row(kind, h, self.harmonics, True) * self.n + state

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        """Coefficient matrix X (n_coef, n_states) of an unknown vector."""
        return np.asarray(x[: self.n_x], float).reshape(self.n_coef, self.n)

    def basis_terms(self) -> list[tuple[str, int]]:
        """The basis in coefficient order: ("c", 0), then ("c", h), ("s", h) per harmonic."""
        return [("c", 0)] + [(k, h) for h in self.harmonics for k in ("c", "s")]

    def embed_coefficients(self, x: np.ndarray, other: "FirstOrderHBEquations") -> np.ndarray:
        """The coefficients of ``other``'s unknowns x in this basis (common terms copied, others 0)."""
        X = np.zeros((self.n_coef, self.n))
        mine = self.basis_terms()
        for jo, t in enumerate(other.basis_terms()):
            if t in mine:
                X[mine.index(t)] = other.coefficients(x)[jo]
        return X.ravel()

    def complex_amplitudes(self, x: np.ndarray, h: int = 1) -> np.ndarray:
        """Complex amplitude z_h = a_h - i b_h of each state, y(t) = c_0 + Re(sum z_h e^{i h omega t})."""
        if h not in self.harmonics:
            return np.zeros(self.n, complex)
        X = self.coefficients(x)
        j = 1 + 2 * self.harmonics.index(h)
        return X[j] - 1j * X[j + 1]

    def time_samples(self, x: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(theta, y) with y of shape (n, n_states) on n uniform samples of one period."""
        n = n or self.n_time
        th = 2 * np.pi * np.arange(n) / n
        return th, fourier_basis(self.harmonics, True, th) @ self.coefficients(x)

    def orbit_states(self, coeffs: np.ndarray, omega: float, theta: np.ndarray) -> np.ndarray:
        """States y of the HB orbit of the coefficients ``coeffs`` at the angles ``theta`` (K,), shape
        (K, n_states): the Fourier series (``omega`` unused: the states are the series themselves)."""
        X = np.asarray(coeffs, float)[: self.n_x].reshape(self.n_coef, self.n)
        return fourier_basis(self.harmonics, True, np.asarray(theta, float)) @ X

    # -- symbolic residual ---------------------------------------------------------------------
    def balance(self, X: ca.MX | ca.SX, omega: ca.MX | ca.SX, p: ca.MX | ca.SX) -> ca.MX | ca.SX:
        """Galerkin residual omega D X - P f(E X, p), flattened row-major (n_coef * n_states,), for
        coefficients X (n_coef x n_states, MX or SX); f by AFT on ``n_time`` samples (CasADi map)."""
        N = self.n_time
        Y = ca.mtimes(ca.DM(self.E), X)                          # (N, n) samples of the orbit
        F = self.model.rhs.map(N)(Y.T, ca.repmat(p, 1, N))      # (n, N) f at every sample
        R = omega * ca.mtimes(ca.DM(self.D), X) - ca.mtimes(ca.DM(self.P), F.T)
        return ca.reshape(R.T, -1, 1)

    def phase_condition(self, x: ca.MX | ca.SX, x_ref: ca.MX | ca.SX) -> ca.MX | ca.SX:
        """<c, (D (x) I) c_ref> (phase="integral"), or b_{h1,k} of the phase state k (phase="dof")."""
        if self.phase == "integral":
            return ca.dot(x[: self.n_x], ca.mtimes(ca.DM(self.shift_matrix()), x_ref))
        return x[self.coef_index("b", self.harmonics[0], self.phase_dof)]

    def shift_matrix(self) -> np.ndarray:
        """G = D (x) I with G c the coefficients of d/dtheta of the orbit of c (a time shift)."""
        return np.kron(self.D, np.eye(self.n))

    def _structure_key(self) -> tuple:
        return (type(self).__name__, self.harmonics, self.n_time, self.phase_dof, self.phase)

    def residual_function(self, param: str, symbols: str = "MX") -> tuple:
        """Symbols ``(x, data, residual)`` of the continuation problem in ``param``: x = [coefficients,
        omega, param]; data = [the full parameter vector (its entry for ``param`` ignored), the
        reference coefficients (``phase="integral"`` only)]; residual = [balance; phase] (n_x + 1).

        ``symbols="MX"`` (the continuation problem): the dense DFT products stay single nodes, fast
        to build and to differentiate; ``"SX"`` (extended systems, :meth:`symbolic`): scalar
        expressions, whose Jacobians are built entry by entry (slower to build, any AD works on them).
        """
        key = ("hb_first_order_residual",) + self._structure_key() + (param, symbols)
        cache = self.model.structure_cache
        if key not in cache:
            idx = self.model.param_index(param)
            n_p = len(self.model.param_names)
            sym = {"MX": ca.MX, "SX": ca.SX}[symbols]
            x = sym.sym("x", self.n_x + 2)
            d = sym.sym("d", n_p + (self.n_x if self.phase == "integral" else 0))
            p = ca.vertcat(d[:idx], x[-1], d[idx + 1:n_p])
            X = ca.reshape(x[: self.n_x], self.n, self.n_coef).T
            cache[key] = (x, d, ca.vertcat(self.balance(X, x[self.n_x], p), self.phase_condition(x, d[n_p:])))
        return cache[key]

    def continuation_problem(self, param: str) -> CasadiResidual:
        """The :class:`~casquealer.continuation.problem.CasadiResidual` of :meth:`residual_function`
        (cached per model structure, settings and parameter)."""
        key = ("hb_first_order_problem",) + self._structure_key() + (param,)
        cache = self.model.structure_cache
        if key not in cache:
            x, d, r = self.residual_function(param)
            cache[key] = CasadiResidual(x, r, d, sparse=False, orbit_size=self.n_x if self.relative_tolerance else 0)
        return cache[key]

    def coefficient_jacobian(self, x: np.ndarray, pv: np.ndarray | None = None) -> np.ndarray:
        """dR/dc of the balance at x (parameters ``pv``, default those of x) at fixed omega, from its
        structure omega (D (x) I) - (P (x) I) blockdiag(J(y_k)) (E (x) I), J(y_k) = df/dy on the AFT
        samples (the Hill matrix of :func:`hill_exponents_first_order` is its negative)."""
        _, Y = self.time_samples(x)
        Jk = self.model.jacobian_many(Y, self.params_at(x) if pv is None else pv)   # (N, n, n)
        n, m = self.n, self.n_coef
        W = (Jk[:, :, :, None] * self.E[:, None, None, :]).reshape(len(Y), -1)   # J_k[s, t] E[k, l]
        PJE = (self.P @ W).reshape(m, n, n, m).transpose(0, 1, 3, 2).reshape(self.n_x, self.n_x)
        return float(x[-2]) * self.shift_matrix() - PJE

    def data_value(self, x_ref: np.ndarray, pv: np.ndarray | None = None) -> np.ndarray:
        """Numeric data of :meth:`residual_function`: parameters (default: the model's) and the phase
        reference x_ref."""
        pv = self.model.param_vector() if pv is None else np.asarray(pv, float)
        return np.concatenate([pv, np.asarray(x_ref, float)[: self.n_x]]) if self.phase == "integral" else pv

    # -- starting points ------------------------------------------------------------------------
    def from_mode(self, v: np.ndarray, amplitude: float, y_eq: np.ndarray | None = None) -> np.ndarray:
        """Coefficients of y(t) = y_eq + amplitude Re(v e^{i omega t}) (v normalised to unit norm and
        rotated so that its phase-state entry is real and positive: the phase condition holds)."""
        v = np.asarray(v, complex)
        if v.shape != (self.n,):
            raise ParameterError(f"the mode has {v.size} components, the system {self.n} states")
        v = v / np.linalg.norm(v)
        k = self.phase_dof
        if abs(v[k]) < 1e-12:
            raise CasquealerError(f"phase state {self.model.state_names[k]!r} does not move in this mode; pick another")
        v = v * (abs(v[k]) / v[k])
        X = np.zeros((self.n_coef, self.n))
        X[0] = 0.0 if y_eq is None else np.asarray(y_eq, float)
        X[1], X[2] = amplitude * v.real, -amplitude * v.imag   # the lowest harmonic
        return X.ravel()

    def from_samples(self, Y: np.ndarray) -> np.ndarray:
        """Coefficients of uniform samples Y (n, n_states) of one period, the time origin moved to
        where the phase state's lowest harmonic is a pure cosine."""
        return coefficients_from_samples(Y, self.harmonics, True, self.phase_dof).ravel()

    # -- measures on a solution -------------------------------------------------------------------
    def measures(self, x: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """(first-harmonic amplitudes, half peak-to-peak, NaN) of every state of x
        (:func:`~casquealer.periodic.measures.signal_measures` on ``n`` samples, default N_MEASURE)."""
        return signal_measures(self.time_samples(x, n or N_MEASURE)[1], None)

    def describe(self) -> dict:
        """The settings as a plain record (``branch.meta["options"]``)."""
        return {"harmonics": list(self.harmonics), "constant": True, "n_time": self.n_time,
                "phase_dof": self.model.state_names[self.phase_dof], "phase": self.phase, "forces": "aft"}

    # -- the discretisation interface (casquealer.periodic.discretisation) ---------------------------
    def problem(self) -> CasadiResidual:
        return self.continuation_problem(self.param)

    def symbolic(self):
        """The SX form of :meth:`residual_function` (the fold system differentiates slices of x)."""
        return self.residual_function(self.param, "SX")

    @property
    def n_orbit_unknowns(self) -> int:
        return self.n_x

    def orbit_size(self, x: np.ndarray) -> float:
        """The norm of the non-constant coefficients (zero at the equilibrium, wherever it is)."""
        return float(np.linalg.norm(x[self.n:self.n_x]))

    def deviation(self, x: np.ndarray) -> np.ndarray:
        """The non-constant coefficients: the orbit about its mean (the equilibrium may sit anywhere)."""
        return np.asarray(x[self.n:self.n_x], float)

    def deviation_weights(self) -> np.ndarray:
        return np.ones(self.n_x - self.n)

    def equilibrium_of(self, x: np.ndarray, value: float | None = None) -> np.ndarray:
        """The equilibrium the orbit x surrounds at the parameter ``value`` (default x's): from its
        mean, the constant term, and its size
        (:func:`~casquealer.equilibria.equilibrium.equilibrium_inside`)."""
        _, Y = self.time_samples(x, 64)
        pval = float(x[-1]) if value is None else float(value)
        m = self.model if self.param is None else self.model.with_params(**{self.param: pval})
        return equilibrium_inside(m, self.param, self.coefficients(x)[0], float(np.max(np.ptp(Y, axis=0))))

    def max_abs(self, x: np.ndarray) -> float:
        return float(np.max(np.abs(x[:self.n_x])))

    def defect(self, x: np.ndarray) -> float:
        """The HB truncation indicator |z_H| / |z| of the highest retained harmonic against all the
        non-constant coefficients (NaN for one harmonic: nothing to compare with)."""
        if len(self.harmonics) == 1:
            return float("nan")
        X = self.coefficients(x)
        return float(np.linalg.norm(X[-2:]) / max(np.linalg.norm(X[1:]), 1e-300))

    def shape(self, x: np.ndarray) -> np.ndarray:
        """The non-constant coefficients (their sign flips onto the half-period-shifted copy)."""
        return self.deviation(x)

    smooth_residual = True

    def shift_invariant(self, x: np.ndarray) -> np.ndarray:
        """Time-shift-invariant features of x: the constant term, the complex amplitudes rotated to
        the phase state's lowest harmonic (:func:`~casquealer.periodic.hb.equations.phase_normalised`),
        omega and the parameter."""
        Z = np.array([self.complex_amplitudes(x, h) for h in self.harmonics])
        f = phase_normalised(Z, self.harmonics, self.phase_dof).ravel()
        return np.concatenate([self.coefficients(x)[0], f.real, f.imag, np.asarray(x[-2:], float)])

    def invariant(self, param_weight: float, x0: np.ndarray):
        """The time-shift invariant with omega and the parameter weighted as in the arclength norm."""
        w = self.weights(param_weight)

        def weighted(x):
            v = self.shift_invariant(x)
            v[-2:] *= np.sqrt(w[-2:])
            return v
        return weighted

    def at_equilibrium(self, x: np.ndarray, value: float, omega: float) -> np.ndarray:
        """The unknowns of the equilibrium the orbit x shrinks onto at ``value`` (:meth:`equilibrium_of`;
        the orbit's mean where Newton's method fails)."""
        try:
            y_eq = self.equilibrium_of(x, value)
        except ConvergenceError:
            y_eq = self.coefficients(x)[0]
        out = np.zeros_like(np.asarray(x, float))
        out[:self.n] = y_eq
        out[-2:] = omega, value
        return out

    def pack(self, orbit) -> np.ndarray:
        _, Y = orbit.sample(max(256, 4 * self.n_time))
        if Y.shape[1] != self.n:
            raise ParameterError(f"the orbit has {Y.shape[1]} states, the system {self.n}")
        value = orbit.system.param(self.param) if orbit.system is not None else self.model.param(self.param)
        return np.concatenate([self.from_samples(Y), [2 * np.pi / orbit.period, value]])

    def orbit(self, x: np.ndarray) -> PeriodicOrbit:
        """The orbit of x: its Fourier series, evaluated exactly at any normalised time."""
        m = self.model if self.param is None else self.model.with_params(**{self.param: float(x[-1])})
        X = self.coefficients(x).copy()
        hs = self.harmonics

        def state(tau):
            return fourier_basis(hs, True, 2 * np.pi * np.atleast_1d(np.asarray(tau, float))) @ X

        tau = np.linspace(0.0, 1.0, 257)
        return PeriodicOrbit(m, tau, state(tau), 2 * np.pi / float(x[-2]), "hb",
                             {"harmonics": list(hs), "constant": True}, interpolant=state)

    def x_layout(self) -> str:
        return (f"HB coefficients ({self.n_coef} x {self.n} states, row-major: c0, a_h, b_h per harmonic), omega, "
                f"{self.param}")

    # -- stability ----------------------------------------------------------------------------------
    def params_at(self, x: np.ndarray) -> np.ndarray:
        """The parameter vector of the point x (the free parameter from x)."""
        pv = self.model.param_vector()
        if self.param is not None:
            pv[self.model.param_index(self.param)] = float(x[-1])
        return pv


# -- Hill's method ------------------------------------------------------------------------------------
def hill_exponents_first_order(hb: FirstOrderHBEquations, x: np.ndarray, n_harmonics: int | None = None) -> np.ndarray:
    """Floquet exponents of the HB solution x by Hill's method
    (:func:`~casquealer.periodic.hb.hill.hill_exponents_from_samples`): the eigenvalues of the Hill
    matrix -dR/dX at fixed omega on the complete set 0..H_hill (``n_harmonics``, default the
    solution's highest harmonic + 4), the n_states physical ones chosen by their eigenvectors."""
    H = hill_order(hb.harmonics, n_harmonics)
    n = hill_sample_count(hb.n_time, H)
    J = orbit_jacobians(hb, hb.model, x[:hb.n_x], float(x[-2]), hb.params_at(x), np.arange(n) / n)
    return hill_exponents_from_samples(J, float(x[-2]), H)


# -- the monodromy along the HB orbit ---------------------------------------------------------------
def _variational_integrator(hb: FirstOrderHBEquations, rtol: float) -> ca.Function:
    """CVODES integrator of dPhi/dtau = T J(y_HB(tau)) Phi on tau in [0, 1] with the coefficients,
    omega and p as parameters."""
    key = ("hb_first_order_variational", hb.harmonics, float(rtol))
    cache = hb.model.structure_cache
    if key not in cache:
        n = hb.n
        tau = ca.SX.sym("tau")
        c = ca.SX.sym("c", hb.n_x)
        w = ca.SX.sym("w")
        p = ca.SX.sym("p", len(hb.model.param_names))
        th = 2 * np.pi * tau
        basis = ca.vertcat(1, *[f(h * th) for h in hb.harmonics for f in (ca.cos, ca.sin)])
        y = ca.mtimes(ca.reshape(c, n, hb.n_coef), basis)   # (n, 1): sum_j X[j, :] basis_j
        J = hb.model.rhs_jacobian(y, p)
        Phi = ca.SX.sym("Phi", n, n)
        dae = {"x": ca.vec(Phi), "t": tau, "p": ca.vertcat(c, w, p), "ode": ca.vec(2 * np.pi / w * ca.mtimes(J, Phi))}
        cache[key] = ca.integrator("hb_first_order_variational", "cvodes", dae, 0.0, 1.0,
                                   {"reltol": rtol, "abstol": rtol * 1e-2, "max_num_steps": 100000,
                                    "linear_multistep_method": "adams"})
    return cache[key]


def monodromy_first_order(hb: FirstOrderHBEquations, x: np.ndarray, rtol: float = 1e-11) -> np.ndarray:
    """Monodromy matrix Phi(T) of Phi' = J(y_HB(t)) Phi, Phi(0) = I, over one period, J the exact
    (CasADi) Jacobian of f on the HB orbit's Fourier series y_HB (not on the true orbit: the
    multipliers inherit the HB truncation error, measured by the trivial multiplier), by CVODES
    (Adams; absolute tolerance rtol / 100)."""
    n = hb.n
    out = _variational_integrator(hb, rtol)(x0=np.eye(n).ravel(order="F"),
                                            p=np.concatenate([x[:hb.n_x], [x[-2]], hb.params_at(x)]))
    return np.asarray(out["xf"]).reshape(n, n, order="F")


def first_order_hb_floquet(hb: FirstOrderHBEquations, x: np.ndarray, tol: float = 1e-3,
                           method: str = "gauss") -> HBFloquet:
    """Floquet multipliers of the HB point x by the monodromy along the HB orbit (the verdict;
    ``method`` ``"gauss"`` or the CVODES reference ``"cvodes"``) and by Hill's method (alongside),
    compared (:func:`~casquealer.periodic.hb.stability.hb_orbit_floquet`)."""
    return hb_orbit_floquet(hb, hb.model, x[:hb.n_x], float(x[-2]), hb.params_at(x), method,
                            lambda: monodromy_first_order(hb, x), tol)


def first_order_point_floquet(hb: FirstOrderHBEquations, x: np.ndarray, method: str = "gauss") -> FloquetResult:
    """Floquet multipliers of one HB point of a first-order system (:func:`first_order_hb_floquet`),
    Hill's multipliers, their agreement and the Gauss scheme's steps in ``details``."""
    return point_details(first_order_hb_floquet(hb, x, method=method))


def first_order_stability_results(branch: Branch, hb: FirstOrderHBEquations,
                                  method: str = "gauss") -> tuple[list, dict]:
    """(FloquetResult or None per point, stability metadata) of an HB branch of a first-order
    system, in the form of :func:`~casquealer.periodic.hb.stability.hb_stability_results`."""
    t0 = time.perf_counter()
    results = [None if on_equilibrium(branch, i) else first_order_point_floquet(hb, x, method)
               for i, x in enumerate(branch.x)]
    return results, hb_stability_meta(results, hb.n, time.perf_counter() - t0, False)
