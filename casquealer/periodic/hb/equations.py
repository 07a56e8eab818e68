"""Harmonic balance with alternating frequency-time (AFT) nonlinear forces, unknown frequency.

Ansatz (paper eq. 4) for every DOF, over a chosen set of harmonics H (e.g. {1}, {1, 3, 5},
0..H) and optionally a constant term:

    q(t) = c_0 + sum_{h in H} a_h cos(h omega t) + b_h sin(h omega t).

Balancing eq. (3) harmonic by harmonic gives, with F_{a,h}, F_{b,h}, F_0 the Fourier
coefficients of f_nl (paper eqs. C.4-C.6 in real form):

    (K - (h omega)^2 M) a_h + h omega C b_h + F_{a,h} = 0
    (K - (h omega)^2 M) b_h - h omega C a_h + F_{b,h} = 0
    K c_0 + F_0 - f_ext = 0.

AFT: the coefficients are mapped to N_t samples per period by an inverse-DFT matrix, the joint
force law is evaluated on the samples symbolically, and a forward-DFT matrix projects back, so
the residual and its Jacobian are CasADi functions with exact derivatives. Joints with memory
(the hysteretic elasto-slip element) march their internal state over the samples
(:meth:`~casquealer.joints.Joint.periodic_force`).

Closures. The time-shift invariance of an autonomous orbit is removed by a phase condition,
b_{h1, k} = 0 for the lowest harmonic h1 and a phase DOF k. The trivial solution q = 0 solves
the balance for every omega, so a branch is started away from it: at a Hopf point, the first
point is solved with its amplitude fixed (a_{h1,k} = eps) and the parameter free, and the
pseudo-arclength continuation then moves along the nontrivial branch, whose tangent is
transversal to the trivial one. The paper's own closure (eqs. C.11-C.12, the largest real part
of the eigenvalues of the quasi-linearised Jacobian set to zero) is available as
:func:`solve_hb_paper_closure` for comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from casquealer.continuation.problem import CasadiResidual
from casquealer.core.errors import CasquealerError, ConvergenceError, ParameterError
from casquealer.core.newton import newton
from casquealer.core.system import ParamSymbols
from casquealer.models.joints.describing import has_describing_function
from casquealer.models.mechanical import MechanicalModel
from casquealer.periodic.discretisation import PeriodicEquations
from casquealer.periodic.hb.describing import describing_force_coefficients, describing_slip_measures, has_slip_onset
from casquealer.periodic.measures import N_MEASURE, joint_direction, signal_measures
from casquealer.periodic.orbit import PeriodicOrbit


def default_n_time(harmonics: Sequence[int], smooth: bool = True) -> int:
    """Samples per period: a power of two >= 8 * max harmonic (32 at least) for smooth joints,
    four times that for non-smooth ones (their force spectrum decays slowly)."""
    hmax = max(max(harmonics), 1)
    n = max(32, 2 ** math.ceil(math.log2(8 * hmax)))
    return n if smooth else 4 * n


def fourier_basis(harmonics: Sequence[int], constant: bool, theta: np.ndarray, derivative: bool = False) -> np.ndarray:
    """Matrix (len(theta), n_coef) of the real Fourier basis at the angles ``theta``: columns 1 (if
    ``constant``), then cos(h theta), sin(h theta) per harmonic h, so that the signal of the
    coefficients c is ``fourier_basis(...) @ c``; with ``derivative`` the columns are the d/dtheta
    of these (0, -h sin(h theta), h cos(h theta))."""
    th = np.asarray(theta, float)
    cols = [np.zeros(len(th)) if derivative else np.ones(len(th))] if constant else []
    for h in harmonics:
        cols += [-h * np.sin(h * th), h * np.cos(h * th)] if derivative else [np.cos(h * th), np.sin(h * th)]
    return np.column_stack(cols)


def dft_matrices(harmonics: Sequence[int], constant: bool, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E, Ed, P) of the AFT on n uniform samples theta_k = 2 pi k / n: samples = E @ c, their
    d/dtheta = Ed @ c, and c = P @ samples (forward DFT: 1/n for the constant term, 2/n cos and
    2/n sin for the harmonics; exact for trigonometric polynomials of degree < n/2)."""
    th = 2 * np.pi * np.arange(n) / n
    E = fourier_basis(harmonics, constant, th)
    Ed = fourier_basis(harmonics, constant, th, derivative=True)
    scale = np.full(E.shape[1], 2.0 / n)
    if constant:
        scale[0] = 1.0 / n
    return E, Ed, (E * scale).T


def derivative_matrix(harmonics: Sequence[int], constant: bool) -> np.ndarray:
    """D (n_coef, n_coef) with D c the coefficients of d/dtheta of the signal of c:
    (a_h, b_h) -> (h b_h, -h a_h), the constant term -> 0. ``D @ c`` is also the direction of a
    time shift of the orbit (the integral phase condition is orthogonality to it)."""
    j0 = 1 if constant else 0
    D = np.zeros((j0 + 2 * len(harmonics),) * 2)
    for i, h in enumerate(harmonics):
        ia, ib = j0 + 2 * i, j0 + 2 * i + 1
        D[ia, ib], D[ib, ia] = h, -h
    return D


def coefficients_from_samples(q: np.ndarray, harmonics: Sequence[int], constant: bool, phase_col: int) -> np.ndarray:
    """Coefficient matrix (n_coef, n_cols) of uniform samples q (n, n_cols) of one period, with
    the time origin moved to where the lowest harmonic h1 of column ``phase_col`` is a pure cosine
    (b_{h1} = 0, a_{h1} > 0). Harmonics the samples cannot resolve are left zero."""
    q = np.asarray(q, float)
    n = q.shape[0]
    Q = np.fft.rfft(q, axis=0) / n
    h1 = harmonics[0]
    if h1 >= Q.shape[0]:
        raise CasquealerError("too few samples for the requested harmonics")
    shift = np.angle(Q[h1, phase_col]) / h1  # q_h e^{i h theta}: rotate so that the h1 coefficient is real
    X = np.zeros(((1 if constant else 0) + 2 * len(harmonics), q.shape[1]))
    if constant:
        X[0] = Q[0].real
    j = 1 if constant else 0
    for h in harmonics:
        if h < Q.shape[0]:
            z = 2 * Q[h] * np.exp(-1j * h * shift)  # complex amplitude a - i b
            X[j], X[j + 1] = z.real, -z.imag
        j += 2
    return X


def phase_normalised(Z: np.ndarray, harmonics: Sequence[int], phase_col: int) -> np.ndarray:
    """Complex amplitudes Z (n_harmonics, n_cols), z_h = a_h - i b_h, rotated to the time origin where
    the lowest harmonic h1 of column ``phase_col`` is real and positive: z_h (conj(z_{h1,k}) /
    |z_{h1,k}|)^{h/h1}. The same orbit with another phase gives the same array."""
    h1 = harmonics[0]
    z1 = Z[0, phase_col]
    rot = np.conj(z1) / abs(z1) if abs(z1) > 0 else 1.0
    return np.array([Z[i] * rot ** (h / h1) for i, h in enumerate(harmonics)])


@dataclass(frozen=True)
class _Layout:
    n_dof: int
    constant: bool
    harmonics: tuple[int, ...]

    @property
    def n_coef(self) -> int:
        return (1 if self.constant else 0) + 2 * len(self.harmonics)

    @property
    def n_x(self) -> int:
        return self.n_dof * self.n_coef


def positive_harmonics(harmonics: Sequence[int]) -> tuple[list[int], bool]:
    """The sorted harmonics > 0 of ``harmonics`` and whether 0 was among them (a constant term asked for)."""
    hs = sorted({int(h) for h in harmonics})
    if not hs or hs[0] < 0:
        raise ParameterError(f"harmonics must be non-negative integers, got {list(harmonics)}")
    if not [h for h in hs if h > 0]:
        raise ParameterError("harmonic balance needs at least one harmonic > 0")
    return [h for h in hs if h > 0], hs[0] == 0


def needs_constant(model, has0: bool, static_load: np.ndarray) -> bool:
    """The default of the constant term: harmonic 0 asked for, a static load, or a joint that is not
    odd (here: every non-polynomial joint) -- otherwise the orbit has odd harmonics only."""
    odd = all(type(j).__name__ == "PolynomialJoint" for j in model.joints)
    return has0 or bool(np.any(np.asarray(static_load) != 0)) or not odd


def coefficient_row(kind: str, h: int, harmonics: Sequence[int], constant: bool) -> int:
    """Row of coefficient ``kind`` ('c': the constant, 'a': cos h theta, 'b': sin h theta) in the
    coefficient matrix of the basis [1 if ``constant``], cos h theta, sin h theta for h in ``harmonics``."""
    if kind == "c":
        if not constant:
            raise KeyError("no constant term")
        return 0
    return (1 if constant else 0) + 2 * list(harmonics).index(h) + (0 if kind == "a" else 1)


class FrequencyTail:
    """The unknowns x = [orbit coefficients (``n_orbit_unknowns``), omega, parameter] shared by the HB
    discretisations: the parameters' data slots, the frequency, the period and the arclength weights."""

    model: MechanicalModel

    @property
    def n_orbit_unknowns(self) -> int:
        raise NotImplementedError

    def param_slots(self, names) -> list[int]:
        """Data = [parameter vector, phase reference]: a parameter's slot is its index."""
        return [self.model.param_index(n) for n in names]

    def omega(self, x: np.ndarray) -> float:
        return float(x[-2])

    def period_of(self, x: np.ndarray) -> float:
        return float(2 * np.pi / x[-2])

    def weights(self, param_weight: float = 1.0) -> np.ndarray:
        w = np.ones(self.n_orbit_unknowns + 2)
        w[-1] = param_weight
        return w

    def at_equilibrium(self, x: np.ndarray, value: float, omega: float) -> np.ndarray:
        """The unknowns of the equilibrium at the origin (every coefficient zero) at ``value``."""
        x = np.zeros_like(x)
        x[-2:] = omega, value
        return x


class HBEquations(FrequencyTail, PeriodicEquations):
    """The harmonic-balance equations of a :class:`~casquealer.models.mechanical.MechanicalModel`
    (bound form of the :class:`~casquealer.periodic.hb.method.HarmonicBalance` descriptor).

    Parameters
    ----------
    model : MechanicalModel
    harmonics : sequence of int
        Harmonics retained, e.g. ``[1]``, ``[1, 3, 5]`` or ``range(0, 6)`` (0 = constant term).
    constant : bool, optional
        Keep the constant term. Default: when 0 is in ``harmonics``, or f_ext != 0 at the
        model's parameters, or a joint is not odd (here: every non-polynomial joint).
    n_time : int, optional
        AFT samples per period (default :func:`default_n_time`).
    phase_dof : str or int
        With ``phase="dof"``: the DOF whose sine coefficient of the lowest harmonic is set to zero
        (default: first DOF). Always used to orient starting guesses.
    phase : {"integral", "dof"}
        Phase condition. ``"integral"`` (default): the orbit is orthogonal to the time shift of a
        reference orbit (the previous branch point), sum_{d,h} h (a_h b_h^ref - b_h a_h^ref) = 0,
        the Fourier form of AUTO's integral condition; robust when any one DOF's amplitude
        passes through zero along a branch. ``"dof"``: b_{h1,k} = 0 for the phase DOF k.
    forces : {"aft", "describing"}
        How the joint forces' Fourier coefficients are computed. ``"aft"`` (default): alternating
        frequency-time method on ``n_time`` samples. ``"describing"``: the joints' closed-form
        describing functions (:mod:`casquealer.models.joints.describing`), the exact HB {1} (one
        harmonic, no constant term) with no sampling error; smooth where the sampled AFT of a
        non-smooth joint has kinks.
    param : str, optional
        The free (continuation) parameter of :meth:`problem`.

    Unknown vector of the continuation problem: ``x = [coefficients, omega, param]`` with the
    coefficients ordered as ``X[j, d]`` (coefficient j = c0, a_h1, b_h1, a_h2, ... of DOF d),
    flattened row-major.
    """

    def __init__(self, model: MechanicalModel, harmonics: Sequence[int] = (1,), constant: bool | None = None,
                 n_time: int | None = None, phase_dof: str | int = 0, phase: str = "integral",
                 forces: str = "aft", param: str | None = None, method=None):
        if not isinstance(model, MechanicalModel):
            raise CasquealerError("harmonic balance needs a MechanicalModel (second-order form with joints)")
        if forces not in ("aft", "describing"):
            raise ParameterError(f"forces must be 'aft' or 'describing', got {forces!r}")
        hs, has0 = positive_harmonics(harmonics)
        if forces == "describing":

            if hs != [1] or has0 or constant:
                raise ParameterError("forces='describing' is the exact HB {1}: harmonics [1], no constant term")
            bad = [j.describe() for j in model.joints if not has_describing_function(j)]
            if bad:
                raise ParameterError(f"no closed-form describing function for {', '.join(bad)}; use forces='aft'")
            constant = False
        if constant is None:
            constant = needs_constant(model, has0, model.numeric_matrices()["f_ext"])
        self.model = model
        self.harmonics = tuple(hs)
        self.constant = bool(constant)
        smooth = all(j.smooth for j in model.joints)
        self.n_time = int(n_time or default_n_time(hs, smooth))
        if self.n_time < 2 * max(hs) + 1:
            raise ParameterError(f"n_time = {self.n_time} cannot resolve harmonic {max(hs)} (needs > {2 * max(hs)})")
        self.phase_dof = model.dof_index(phase_dof) if isinstance(phase_dof, str) else int(phase_dof)
        if phase not in ("integral", "dof"):
            raise ParameterError(f"phase must be 'integral' or 'dof', got {phase!r}")
        self.phase = phase
        self.forces = forces
        self.layout = _Layout(model.n_dof, self.constant, self.harmonics)
        self._build_dft()
        if param is not None:
            model.param_index(param)
        self.param = param
        self.method = method

    # -- coefficient bookkeeping ------------------------------------------------------------
    @property
    def n_coef_total(self) -> int:
        return self.layout.n_x

    def coef_index(self, kind: str, h: int, dof: int) -> int:
        """Index in x of coefficient ``kind`` ('c', 'a' or 'b') of harmonic h of a DOF."""
        return coefficient_row(kind, h, self.harmonics, self.constant) * self.layout.n_dof + dof

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        """Coefficient matrix X (n_coef, n_dof) from an unknown vector."""
        return np.asarray(x[: self.layout.n_x]).reshape(self.layout.n_coef, self.layout.n_dof)

    def basis_terms(self) -> list[tuple[str, int]]:
        """The basis in coefficient order: ("c", 0) for the constant, then ("c", h), ("s", h)."""
        return ([("c", 0)] if self.constant else []) + [(k, h) for h in self.harmonics for k in ("c", "s")]

    def embed_coefficients(self, x: np.ndarray, other: "HBEquations") -> np.ndarray:
        """The coefficients of ``other``'s unknowns x in this basis: the terms both have copied,
        the others zero."""
        X = np.zeros((self.layout.n_coef, self.layout.n_dof))
        mine = self.basis_terms()
        for jo, t in enumerate(other.basis_terms()):
            if t in mine:
                X[mine.index(t)] = other.coefficients(x)[jo]
        return X.ravel()

    def complex_amplitudes(self, x: np.ndarray, h: int = 1) -> np.ndarray:
        """Complex amplitude q_h = a_h - i b_h of each DOF, so q(t) = Re(sum q_h e^{i h omega t})."""
        if h not in self.harmonics:
            return np.zeros(self.layout.n_dof, complex)
        X = self.coefficients(x)
        j = (1 if self.constant else 0) + 2 * self.harmonics.index(h)
        return X[j] - 1j * X[j + 1]

    def basis(self, n: int, derivative: bool = False) -> np.ndarray:
        """Inverse-DFT matrix (n, n_coef) on n uniform samples of theta in [0, 2 pi): samples of the
        signal (or of its d/dtheta with ``derivative``) are ``basis @ X``."""
        key = (int(n), bool(derivative))
        bases = self.__dict__.setdefault("_bases", {})
        if key not in bases:   # the same few n repeat at every point (AFT, measures): built once, read-only
            B = fourier_basis(self.harmonics, self.constant, 2 * np.pi * np.arange(n) / n, derivative)
            B.setflags(write=False)
            bases[key] = B
        return bases[key]

    def _build_dft(self) -> None:
        # samples = E @ X, d/dtheta samples = Ed @ X, coefficients = P @ samples (forward DFT: 1/N, 2/N cos, 2/N sin)
        self.E, self.Ed, self.P = dft_matrices(self.harmonics, self.constant, self.n_time)

    def time_samples(self, x: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(theta, q) with q of shape (n, n_dof) on n uniform samples of one period."""
        n = n or self.n_time
        return 2 * np.pi * np.arange(n) / n, self.basis(n) @ self.coefficients(x)

    def velocity_samples(self, x: np.ndarray, omega: float, n: int | None = None) -> np.ndarray:
        """Velocity samples q' = omega dq/dtheta, shape (n, n_dof)."""
        return omega * self.basis(n or self.n_time, derivative=True) @ self.coefficients(x)

    def orbit_states(self, coeffs: np.ndarray, omega: float, theta: np.ndarray) -> np.ndarray:
        """First-order states y = (q, q') of the HB orbit of the coefficients ``coeffs`` at the angles
        ``theta`` (K,), shape (K, 2 n_dof): the Fourier series and omega times its d/dtheta (models
        with internal joint states have no such closed form: NotImplementedError)."""
        if self.model.n_states != 2 * self.layout.n_dof:
            raise NotImplementedError("the states of an HB orbit need a model without internal joint states")
        X = np.asarray(coeffs, float)[: self.layout.n_x].reshape(self.layout.n_coef, self.layout.n_dof)
        B, Bd = self._bases_at(np.asarray(theta, float))
        return np.hstack([B @ X, float(omega) * (Bd @ X)])

    def _bases_at(self, th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Fourier basis and its d/dtheta at the angles th, kept for the last few sets of angles
        (the Gauss nodes and Hill's samples repeat at every point of a branch)."""
        cache = self.__dict__.setdefault("_node_bases", {})
        key = (th.shape, th.tobytes())
        if key not in cache:
            if len(cache) >= 8:
                cache.pop(next(iter(cache)))
            cache[key] = (fourier_basis(self.harmonics, self.constant, th),
                          fourier_basis(self.harmonics, self.constant, th, derivative=True))
        return cache[key]

    # -- symbolic residual -----------------------------------------------------------------------
    def joint_force_coefficients(self, X: ca.SX, omega: ca.SX, p: ca.SX) -> ca.SX:
        """Fourier coefficients (n_coef, n_joints) of the joint forces for coefficients X (n_coef x
        n_dof): AFT (forces="aft") or the joints' describing functions (forces="describing")."""
        model = self.model
        A = model.matrices(p)[4]
        psym = ParamSymbols(model.param_names, p)
        if self.forces == "describing":
            return describing_force_coefficients(model, ca.mtimes(X, A), omega, psym)
        U = ca.mtimes(ca.mtimes(ca.DM(self.E), X), A)              # (N, n_joints) joint deflection samples
        Ud = omega * ca.mtimes(ca.mtimes(ca.DM(self.Ed), X), A)    # and their rates
        Fs = ca.horzcat(*[att.joint.periodic_force(U[:, j], Ud[:, j], psym) for j, att in enumerate(model.attachments)])
        return ca.mtimes(ca.DM(self.P), Fs)

    def balance(self, X: ca.SX, omega: ca.SX, p: ca.SX, joint_forces: ca.SX | None = None) -> ca.SX:
        """Harmonic-balance residual (n_coef * n_dof,) for coefficients X (n_coef x n_dof):
        per harmonic h, (K - (h w)^2 M) a_h + h w C b_h + f_a,h and (K - (h w)^2 M) b_h - h w C a_h
        + f_b,h (constant term: K c_0 + f_0 - f_ext), with the joint forces' coefficients
        ``joint_forces`` (n_coef, n_joints; default :meth:`joint_force_coefficients`)."""
        M, C, K, fext, A = self.model.matrices(p)
        Fc = self.joint_force_coefficients(X, omega, p) if joint_forces is None else joint_forces
        Fnl = ca.mtimes(Fc, A.T)                # (n_coef, n_dof) coefficients of f_nl
        rows = []
        j = 0
        if self.constant:
            rows.append(ca.mtimes(X[0, :], K.T) + Fnl[0, :] - fext.T)
            j = 1
        for h in self.harmonics:
            a, b = X[j, :].T, X[j + 1, :].T
            hw = h * omega
            D = K - hw**2 * M
            rows.append((ca.mtimes(D, a) + hw * ca.mtimes(C, b)).T + Fnl[j, :])
            rows.append((ca.mtimes(D, b) - hw * ca.mtimes(C, a)).T + Fnl[j + 1, :])
            j += 2
        return ca.reshape(ca.vertcat(*rows).T, -1, 1)

    def residual_function(self, param: str) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Symbols ``(x, data, residual)`` of the continuation problem in ``param``.

        x = [coefficients, omega, param]; data = [the full parameter vector (its entry for
        ``param`` is ignored), reference coefficients (``phase="integral"`` only)];
        residual = [balance; phase condition] (n_x + 1 equations).
        """
        key = ("hb_residual",) + self._structure_key() + (param,)
        cache = self.model.structure_cache
        if key not in cache:
            idx = self.model.param_index(param)
            L = self.layout
            n_p = len(self.model.param_names)
            x = ca.SX.sym("x", L.n_x + self.n_extra + 2)
            d = ca.SX.sym("d", n_p + (L.n_x if self.phase == "integral" else 0))
            p = ca.SX(d[:n_p])
            p[idx] = x[-1]
            X = ca.reshape(x[: L.n_x], L.n_dof, L.n_coef).T
            forces, extra = self._closure(x, X, p)
            balance = self.balance(X, x[L.n_x + self.n_extra], p, joint_forces=forces)
            cache[key] = (x, d, ca.vertcat(balance, *extra, self.phase_condition(x, d[n_p:])))
        return cache[key]

    #: unknowns between the coefficients and omega (a closure's own unknowns, e.g. switching angles)
    n_extra = 0
    #: scale the corrector tolerance by the coefficients' size (CasadiResidual.orbit_size)
    relative_tolerance = True

    def _structure_key(self) -> tuple:
        """What the symbolic residual depends on besides the model structure and the parameter."""
        return (type(self).__name__, self.harmonics, self.constant, self.n_time, self.phase_dof, self.phase, self.forces)

    def _closure(self, x: ca.SX, X: ca.SX, p: ca.SX) -> tuple:
        """(joint force coefficients or None for :meth:`joint_force_coefficients`, further equations
        on the extra unknowns) of the residual; subclasses with another closure override it."""
        return None, []

    def phase_condition(self, x: ca.SX, x_ref: ca.SX) -> ca.SX:
        """The phase condition on the coefficients x[:n_x]: orthogonal to the time shift of the
        reference ``x_ref`` (phase="integral"), or the sine coefficient of the phase DOF = 0."""
        n_x = self.layout.n_x
        if self.phase == "integral":
            return ca.dot(x[:n_x], ca.DM(self._shift_matrix()) @ x_ref)
        return x[self.coef_index("b", self.harmonics[0], self.phase_dof)]

    def _shift_matrix(self) -> np.ndarray:
        """G with (G c) the coefficients of d/dtheta of the signal of c: (a_h, b_h) -> (h b_h, -h a_h)."""
        return np.kron(derivative_matrix(self.harmonics, self.constant), np.eye(self.layout.n_dof))

    def shift_invariant(self, x: np.ndarray) -> np.ndarray:
        """Time-shift-invariant features of a solution x = [coefficients, omega, param]:
        z_{h,d} (conj(z_{h1,k}) / |z_{h1,k}|)^{h/h1} for every harmonic h and DOF d (k the phase
        DOF), plus omega and the parameter; the same orbit with another phase gives the same vector."""
        Z = np.array([self.complex_amplitudes(x, h) for h in self.harmonics])
        f = phase_normalised(Z, self.harmonics, self.phase_dof).ravel()
        return np.concatenate([f.real, f.imag, np.asarray(x[-2:], float)])

    def data_value(self, x_ref: np.ndarray, pv: np.ndarray | None = None) -> np.ndarray:
        """Numeric data of :meth:`residual_function`: parameters (default: the model's), and the
        phase reference x_ref."""
        pv = self.model.param_vector() if pv is None else np.asarray(pv, float)
        return np.concatenate([pv, np.asarray(x_ref, float)[: self.layout.n_x]]) if self.phase == "integral" else pv

    def continuation_problem(self, param: str) -> CasadiResidual:
        """The :class:`~casquealer.continuation.problem.CasadiResidual` of :meth:`residual_function`,
        built once per model structure, HB settings and parameter (cached on the model)."""

        key = ("hb_problem",) + self._structure_key() + (param,)
        cache = self.model.structure_cache
        if key not in cache:
            x, d, r = self.residual_function(param)
            cache[key] = CasadiResidual(x, r, d, sparse=False,
                                        orbit_size=self.n_coef_total if self.relative_tolerance else 0)
        return cache[key]

    def balance_function(self) -> ca.Function:
        """CasADi function (coefficients, omega, p) -> balance residual (no phase condition)."""
        key = ("hb_balance", self.harmonics, self.constant, self.n_time, self.forces)
        cache = self.model.structure_cache
        if key not in cache:
            L = self.layout
            c = ca.SX.sym("c", L.n_x)
            w = ca.SX.sym("w")
            p = ca.SX.sym("p", len(self.model.param_names))
            X = ca.reshape(c, L.n_dof, L.n_coef).T
            r = self.balance(X, w, p)
            cache[key] = ca.Function("hb_balance", [c, w, p], [r, ca.jacobian(r, ca.vertcat(c, w))])
        return cache[key]

    def solve(self, coefficients: np.ndarray, omega: float, tol: float = 1e-10, max_iter: int = 30) -> tuple:
        """One HB solution at the model's parameters (no continuation) from a guess: Newton on the
        balance and the integral phase condition against the guess. Returns (coefficients, omega,
        stats); raises ConvergenceError when Newton fails or the orbit collapses to zero."""

        c0 = np.asarray(coefficients, float)
        f = self.balance_function()
        p = self.model.param_vector()
        row = np.r_[self._shift_matrix() @ c0, 0.0]  # d/d[c, omega] of <c, G c0>

        def fun(z):
            r, J = f(z[:-1], z[-1], p)
            return np.append(np.asarray(r).ravel(), row @ z), np.vstack([np.asarray(J), row])

        z, st, _ = newton(fun, np.r_[c0, omega], tol=tol * max(1.0, float(np.max(np.abs(c0)))), max_iter=max_iter)
        if not st["converged"]:
            raise ConvergenceError(f"HB solve did not converge (|F| = {st['residual']:.2e} after {st['iterations']} iterations)")
        if np.linalg.norm(z[:-1]) < 1e-6 * np.linalg.norm(c0):
            raise ConvergenceError("HB solve collapsed to the equilibrium (trivial solution)")
        return z[:-1], float(z[-1]), st

    # -- starting points ------------------------------------------------------------------------
    def from_mode(self, phi_q: np.ndarray, omega: float, amplitude: float) -> np.ndarray:
        """Coefficients of q(t) = amplitude * Re(phi e^{i omega t}) (paper eq. C.13) with the phase
        rotated so the phase condition holds; ``phi`` normalised to unit norm."""
        phi = np.asarray(phi_q, complex)
        phi = phi / np.linalg.norm(phi)
        k = self.phase_dof
        if abs(phi[k]) < 1e-12:
            raise CasquealerError(f"phase DOF {self.model.dof_names[k]!r} does not move in this mode; pick another")
        phi = phi * (abs(phi[k]) / phi[k])
        c = np.zeros(self.layout.n_x)
        h1 = self.harmonics[0]
        for d in range(self.layout.n_dof):
            c[self.coef_index("a", h1, d)] = amplitude * phi[d].real
            c[self.coef_index("b", h1, d)] = -amplitude * phi[d].imag
        return c

    def from_samples(self, q: np.ndarray) -> np.ndarray:
        """Coefficients from uniform samples q (n, n_dof) of one period, phase-shifted so that the
        phase condition holds (the sample start is moved to where b_{h1,k} = 0, a_{h1,k} > 0)."""
        return coefficients_from_samples(q, self.harmonics, self.constant, self.phase_dof).ravel()

    # -- measures on a solution -------------------------------------------------------------------
    def amplitudes(self, x: np.ndarray, n: int = 1024) -> dict[str, np.ndarray]:
        """First-harmonic amplitude |q_1| and half peak-to-peak of the reconstructed signal, per DOF."""
        first = np.abs(self.complex_amplitudes(x, 1))
        _, q = self.time_samples(x, n)
        return {"first": first, "peak": 0.5 * (q.max(axis=0) - q.min(axis=0))}

    def measures(self, x: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """(first-harmonic amplitudes, half peak-to-peak, u_HB) of the solution x
        (:func:`casquealer.measures.signal_measures` on ``n`` samples, default N_MEASURE)."""

        if "_joint_direction" not in self.__dict__:   # the model's parameters are fixed: computed once
            self._joint_direction = joint_direction(self.model)
        return signal_measures(self.time_samples(x, n or N_MEASURE)[1], self._joint_direction)

    def fold_measures(self) -> tuple:
        """(meeting measure, admissibility check) for a fold curve of this discretisation, or
        (None, None): with describing functions a stick-slip joint's fold curve ends at slip onset
        (the describing function's kink), see :func:`~casquealer.periodic.hb.describing.describing_slip_measures`."""
        if self.forces == "describing" and has_slip_onset(self.model):
            return describing_slip_measures(self, self.model, self.param)
        return None, None

    def describe(self) -> dict:
        """The settings as a plain record (``branch.meta["options"]``)."""
        return {"harmonics": list(self.harmonics), "constant": self.constant, "n_time": self.n_time,
                "phase_dof": self.model.dof_names[self.phase_dof], "phase": self.phase, "forces": self.forces}

    # -- the discretisation interface (casquealer.periodic.discretisation) ---------------------------
    def problem(self) -> CasadiResidual:
        return self.continuation_problem(self.param)

    def symbolic(self):
        return self.residual_function(self.param)

    @property
    def n_orbit_unknowns(self) -> int:
        return self.layout.n_x + self.n_extra

    def orbit_size(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(x[:-2]))

    def deviation(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x[:-2])

    def deviation_weights(self) -> np.ndarray:
        return np.ones(self.layout.n_x + self.n_extra)

    def max_abs(self, x: np.ndarray) -> float:
        return float(np.max(np.abs(x[:-2])))

    def defect(self, x: np.ndarray) -> float:
        """The HB truncation indicator: |q_H| / |q| of the highest retained harmonic H against all
        coefficients (small when the series has converged; the neglected harmonics are smaller)."""
        if len(self.harmonics) == 1:
            return float("nan")  # one harmonic: nothing to compare with
        X = self.coefficients(x)
        return float(np.linalg.norm(X[-2:]) / max(np.linalg.norm(X), 1e-300))

    def shape(self, x: np.ndarray) -> np.ndarray:
        """The Fourier coefficients (their sign flips onto the half-period-shifted copy of the orbit)."""
        return np.asarray(x[:self.layout.n_x])

    @property
    def smooth_residual(self) -> bool:
        """False for the sampled AFT of a non-smooth joint: piecewise linear in the coefficients,
        with kinks where a sample changes between stick and slip."""
        return not (self.forces == "aft" and not all(j.smooth for j in self.model.joints))

    def invariant(self, param_weight: float, x0: np.ndarray):
        """The time-shift invariant with omega and the parameter weighted as in the arclength norm."""
        w = self.weights(param_weight)

        def weighted(x):
            v = self.shift_invariant(x)
            v[-2:] *= np.sqrt(w[-2:])
            return v
        return weighted

    def pack(self, orbit) -> np.ndarray:
        _, Y = orbit.sample(max(256, 4 * self.n_time))
        c = self.from_samples(Y[:, :self.layout.n_dof])
        value = orbit.system.param(self.param) if orbit.system is not None else self.model.param(self.param)
        return np.concatenate([c, np.zeros(self.n_extra), [2 * np.pi / orbit.period, value]])

    def orbit(self, x: np.ndarray) -> PeriodicOrbit:
        """The orbit of x: its Fourier series (displacements and velocities; internal joint states
        zero), evaluated exactly at any time."""
        m = self.model if self.param is None else self.model.with_params(**{self.param: float(x[-1])})
        omega = float(x[-2])
        X = self.coefficients(x)
        nd = m.n_dof

        def state(tau):
            tau = np.atleast_1d(np.asarray(tau, float))
            th = 2 * np.pi * tau
            q = np.tile(X[0], (len(tau), 1)) if self.constant else np.zeros((len(tau), nd))
            qd = np.zeros_like(q)
            j = 1 if self.constant else 0
            for h in self.harmonics:
                c, s_ = np.cos(h * th)[:, None], np.sin(h * th)[:, None]
                q = q + c * X[j] + s_ * X[j + 1]
                qd = qd + h * omega * (-s_ * X[j] + c * X[j + 1])
                j += 2
            return np.hstack([q, qd, np.zeros((len(tau), m.n_states - 2 * nd))])

        tau = np.linspace(0.0, 1.0, 257)
        return PeriodicOrbit(m, tau, state(tau), 2 * np.pi / omega, "hb", {"harmonics": list(self.harmonics)},
                             interpolant=lambda t: state(t) if np.ndim(t) else state(t)[0])

    def x_layout(self) -> str:
        return (f"HB coefficients ({self.layout.n_coef} x {self.layout.n_dof}, row-major: c0?, a_h, b_h per "
                f"harmonic), omega, {self.param}")
