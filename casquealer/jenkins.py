"""The hysteretic elasto-slip (Jenkins) joint: describing functions, event-driven simulation,
non-smooth periodic orbits and their Floquet multipliers (saltation matrices).

A Jenkins element is a spring kt in series with a Coulomb slider of threshold FR. With the
slider position w as internal state its force is

    F = kt (u - w),   |F| <= FR,   w' = u'  while |F| = FR and F u' > 0 (slip),  w' = 0 otherwise (stick).

Three things live here:

1. **Describing functions** (first-harmonic equivalent stiffness and dissipation) of the
   hysteretic element and of the memoryless law of the paper's eq. (2), in closed form:
   :func:`describing_function`.  Time-domain references: :func:`jenkins_force_samples`
   (exact return mapping of the element along sampled u) and :func:`memoryless_force_samples`.
2. **Event-driven time integration** of a :class:`~casquealer.mechanical.MechanicalModel`
   whose joints are hysteretic :class:`~casquealer.joints.ElastoSlipJoint` elements:
   :func:`simulate_event_driven`, :func:`simulate_to_periodic`.  Per joint the motion is in one
   of three phases, stick (w' = 0, F = kt (u - w)), slip+ (F = +FR, w' = u') or slip- (F = -FR).
   In every phase the model is a *linear* ODE y' = A_m y + b_m in y = [q, q', w], so each
   phase is propagated exactly by the matrix exponential of the augmented matrix
   [[A_m, b_m], [0, 0]]; events (stick->slip when |kt (u - w)| reaches FR, slip->stick when u'
   reverses) are affine functions of y, located by a safeguarded Newton iteration on the
   Taylor polynomial of the exact flow.  No regularisation and no truncation error: only
   rounding.  Measured on the kt = 10 orbit (tests/test_jenkins.py): event times agree with a
   phase-wise DOP853 (rtol = atol = 1e-13, terminal events) to < 1e-11 s and the state after one
   period to < 1e-9 relative, at about 2-4 ms per period versus about 10 ms for that DOP853
   and 50-300 ms for Radau at 1e-8..1e-11 (which also do not give the monodromy for free); a
   fixed-step RK4 on the model's discontinuous right-hand side converges to it only at first
   order (relative error 3e-5 at h = 1e-5), because the slider force overshoots FR by
   O(kt u' h) at every stick->slip.

3. **Shooting and Floquet multipliers of the non-smooth orbit**: :func:`event_driven_orbit`
   (Newton on y(T) - y(0) = 0 with an orthogonal phase condition, T unknown) and
   :func:`saltation_multipliers` / :func:`monodromy`.  The monodromy matrix is the exact
   product of the phase transition matrices exp(A_m tau_m) and of the saltation matrices

       S = I + (f+ - f-) n^T / (n^T f-)

   at the switching events h(y) = n^T y + c = 0.

A static load F_stat only shifts the motion (the slider absorbs the static joint deflection),
and with F_stat = 0 the model is positively homogeneous in (q, w, FR): orbits scale with FR
at equal period and multipliers.

Saltation matrices of the Jenkins element (derived in :func:`saltation_matrix`):

* stick -> slip(s) at h = s kt (u - w) - FR = 0: q'' is continuous (F = s FR on both sides),
  only w' jumps from 0 to u'.  With n = s kt [a, 0, -e_w] and n^T f- = s kt u',
  S = I + e_w [a^T, 0, -e_w^T]: the row of w becomes dw+ = a^T dq = du.  S annihilates e_w, so
  the slider position is *reset*: a perturbation of w before slip onset is forgotten.
* slip(s) -> stick at h = -s u' = 0: the field is continuous (F = s FR = kt (u - w) and
  w' = u' = 0 at the event), so S = I; only the Jacobian of the field changes.

Consequences for the multipliers of y = [q, q', w] (n = 2 n_dof + n_joints states):

* every joint that slips during the period contributes one **exactly zero** multiplier
  (det S = 0; rank Phi = n - number of slipping joints on the brake orbits found): the
  w-direction is not neutral but reset, and the other 2 n_dof - 1 non-trivial multipliers are
  those of the mechanical motion;
* a joint that sticks during the whole period keeps w constant and its slider position is a
  neutral direction: the orbit belongs to a family parametrised by w and has a second
  multiplier 1 (:attr:`casquealer.floquet.FloquetResult.neutral`, excluded from the verdict).  Likewise the stuck
  system has a continuum of equilibria parametrised by w (a zero eigenvalue of A_stick);
* the trivial multiplier 1 (time shift) remains, and its distance from 1 measures accuracy.

Sign conventions are those of :mod:`casquealer.mechanical`: u_j = a_j . q and the joint
force enters the equation of motion as + a_j F_j on the left-hand side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.linalg

from .errors import ConvergenceError, ParameterError
from .floquet import FloquetResult
from .describing import slip_gains
from .joints import ElastoSlipJoint, jenkins_march

__all__ = [
    "DescribingFunction",
    "describing_function",
    "jenkins_force_samples",
    "memoryless_force_samples",
    "first_harmonic",
    "JointEvent",
    "EventTrajectory",
    "simulate_event_driven",
    "PeriodicSteadyState",
    "simulate_to_periodic",
    "FloquetResult",  # re-exported from casquealer.floquet (one class for smooth and non-smooth orbits)
    "EventOrbit",
    "monodromy",
    "saltation_matrix",
    "saltation_multipliers",
    "event_driven_orbit",
    "mechanical_energy",
    "JenkinsPhases",
]


# ======================================================================================
# 1. Describing functions
# ======================================================================================


@dataclass(frozen=True)
class DescribingFunction:
    """First-harmonic (describing-function) representation of a joint force for u = A cos(theta).

    F(theta) = Re(F1 e^{i theta}) + higher (odd) harmonics, with F1 = (1/pi) int_0^{2pi} F e^{-i theta} dtheta.

    Attributes
    ----------
    amplitude : ndarray
        A (>= 0).
    F1 : ndarray (complex)
        First-harmonic coefficient of the force.
    k_eq : ndarray
        Equivalent stiffness Re(F1) / A (kt below the slip amplitude FR/kt).
    k_diss : ndarray
        Dissipative ("hysteretic stiffness") part Im(F1) / A >= 0: the force component in
        quadrature, leading the displacement.  For u = A cos(omega t) the equivalent viscous
        damping is c_eq = k_diss / omega (see :meth:`c_eq`).
    energy_per_cycle : ndarray
        Energy dissipated per cycle, oint F du = pi A Im(F1) = pi A^2 k_diss.
    law : str
        ``"hysteretic"`` or ``"memoryless"``.
    """

    amplitude: np.ndarray
    F1: np.ndarray
    k_eq: np.ndarray
    k_diss: np.ndarray
    energy_per_cycle: np.ndarray
    law: str

    def c_eq(self, omega: float) -> np.ndarray:
        """Equivalent viscous damping k_diss / omega for u = A cos(omega t)."""
        return self.k_diss / float(omega)

    def complex_gain(self) -> np.ndarray:
        """N(A) = F1 / A = k_eq + i k_diss, so that F1 = N(|U|) U for u = Re(U e^{i theta})."""
        return self.k_eq + 1j * self.k_diss


def _check_joint_params(kt: float, FR: float) -> tuple[float, float]:
    kt, FR = float(kt), float(FR)
    if not (math.isfinite(kt) and kt > 0):
        raise ParameterError(f"kt must be positive and finite, got {kt}")
    if not (math.isfinite(FR) and FR > 0):
        raise ParameterError(f"FR must be positive and finite, got {FR}")
    return kt, FR


def describing_function(amplitude, kt: float, FR: float, law: str = "hysteretic") -> DescribingFunction:
    """Closed-form first-harmonic describing function of the elasto-slip joint, u = A cos(theta).

    Hysteretic (Jenkins) element, periodic steady state of the loop.  For A <= FR/kt the
    element sticks: F1 = kt A.  For A > FR/kt, starting at theta = 0 (u = A, slipping with
    F = +FR) the element sticks, F = FR - kt A (1 - cos theta), until F = -FR at the slip-onset
    angle theta* with

        cos theta* = 1 - 2 FR / (kt A),

    then slips with F = -FR up to theta = pi; the second half is antisymmetric.  Then

        Re F1 = (kt A / pi) (theta* - sin(2 theta*) / 2),
        Im F1 = (4 FR / pi) (1 - FR / (kt A)),

    i.e. k_eq = (kt / pi)(theta* - sin(2 theta*)/2) and the dissipated energy per cycle is the
    area of the parallelogram loop, pi A Im F1 = 4 FR (A - FR/kt).

    Memoryless law, paper eq. (2): F = kt u for |u| < FR/kt, F = FR sgn(u') otherwise.  For
    A > FR/kt, with theta0 = arccos(FR / (kt A)) in (0, pi/2),

        Re F1 = (kt A / pi) (pi - 2 theta0 - sin(2 theta0)),
        Im F1 = (4 FR / pi) (1 - FR / (kt A)),

    the same dissipation as the hysteretic element (4 FR (A - FR/kt) per cycle) but a smaller
    equivalent stiffness (the force drops from kt u to the sliding value where |u| crosses
    FR/kt, instead of staying on the stick line).

    Parameters
    ----------
    amplitude : float or array_like
        A >= 0 (a complex amplitude U may be used through ``describing_function(abs(U), ...)``
        and F1 = N(|U|) U, see :meth:`DescribingFunction.complex_gain`).
    kt, FR : float
        Joint stiffness and threshold force (positive).
    law : {"hysteretic", "memoryless"}

    Returns
    -------
    DescribingFunction
    """
    kt, FR = _check_joint_params(kt, FR)
    if law not in ("hysteretic", "memoryless"):
        raise ParameterError(f"unknown elasto-slip law {law!r} for the closed-form describing function; choose "
                             f"'hysteretic' or 'memoryless'")
    A = np.asarray(amplitude, dtype=float)
    if np.any(~np.isfinite(A)) or np.any(A < 0):
        raise ParameterError("amplitude must be finite and non-negative")
    a_lim = FR / kt
    slip = A > a_lim
    As = np.where(slip, A, 2.0 * a_lim)  # safe value where not slipping
    r = a_lim / As  # FR / (kt A) in (0, 1)
    # cancellation-free forms: theta* = 2 arcsin(sqrt r), pi - 2 theta0 = 2 arcsin r, and
    # theta - sin(2 theta)/2 = g(2 theta)/2, pi - 2 theta0 - sin(2 theta0) = g(2 arcsin r), g(x) = x - sin x
    k_slip, d_slip = slip_gains(law, np.clip(r, 0.0, 1.0), As, kt, FR, np.arcsin, np.sqrt, _x_minus_sin)
    F1 = np.where(slip, As * (k_slip + 1j * d_slip), kt * A + 0j)
    with np.errstate(invalid="ignore", divide="ignore"):
        k_eq = np.where(A > 0, F1.real / np.where(A > 0, A, 1.0), kt)
        k_diss = np.where(A > 0, F1.imag / np.where(A > 0, A, 1.0), 0.0)
    return DescribingFunction(A, F1, k_eq, k_diss, np.pi * A * F1.imag, law)


def _x_minus_sin(x):
    """x - sin(x) without cancellation for small x (Taylor series below 0.5)."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 0.5
    xs = np.where(small, x, 0.0)
    x2 = xs * xs
    series = xs * x2 / 6.0 * (1 - x2 / 20.0 * (1 - x2 / 42.0 * (1 - x2 / 72.0 * (1 - x2 / 110.0 * (1 - x2 / 156.0)))))
    return np.where(small, series, x - np.sin(x))


def jenkins_force_samples(u, kt: float, FR: float, w0: float = 0.0, periods: int = 2) -> np.ndarray:
    """Force of the hysteretic Jenkins element along a sampled periodic deflection (return mapping).

    For each sample: elastic predictor F = kt (u_i - w), corrector F <- clip(F, -FR, FR),
    slider update w = u_i - F / kt.  This is exact for the element when u is monotone between
    samples (the slider state only depends on the extremal values of u).  The march runs
    ``periods`` times over the samples (the loop has settled after the first period of
    loading) and returns the forces of the last pass.

    Parameters
    ----------
    u : array_like, shape (N,)
        Deflection samples over one period.
    kt, FR : float
    w0 : float
        Initial slider position.
    periods : int
        Number of passes (>= 1).
    """
    kt, FR = _check_joint_params(kt, FR)
    u = np.asarray(u, dtype=float).ravel()
    return np.array(jenkins_march(u.tolist(), kt, FR, float(w0), periods, lambda f: min(max(f, -FR), FR)), float)


def slider_positions(model, q: np.ndarray) -> np.ndarray:
    """Slider positions w of the model's hysteretic joints along displacement samples q (one
    period, shape (N, n_dof)): w = u - F / kt with F the element's periodic steady state marched
    along u = a . q (:func:`jenkins_force_samples`). Shape (N, n_internal)."""
    a = model.numeric_matrices()["a"]
    cols = []
    for j, joint in enumerate(model.joints):
        if joint.n_internal == 0:
            continue
        if getattr(joint, "law", None) not in ("hysteretic", "smoothed"):  # pragma: no cover - no other joints
            raise ParameterError(f"cannot reconstruct the internal state of {joint.describe()}")
        u = q @ a[:, j]
        kt, FR = model.param("kt"), model.param("FR")
        cols.append(u - jenkins_force_samples(u, kt, FR) / kt)
    return np.column_stack(cols) if cols else np.zeros((len(q), 0))


def memoryless_force_samples(u, ud, kt: float, FR: float) -> np.ndarray:
    """Paper eq. (2): F = kt u for |u| < FR/kt, F = FR sgn(u') otherwise (sample by sample)."""
    kt, FR = _check_joint_params(kt, FR)
    u = np.asarray(u, dtype=float)
    ud = np.asarray(ud, dtype=float)
    return np.where(np.abs(u) < FR / kt, kt * u, FR * np.sign(ud))


def first_harmonic(F, axis: int = -1) -> np.ndarray:
    """F1 = (2/N) sum_i F_i e^{-i theta_i} for uniform samples theta_i = 2 pi i / N over one period
    (the rectangle rule of F1 = (1/pi) int F e^{-i theta} dtheta), so F ~ Re(F1 e^{i theta})."""
    F = np.asarray(F, dtype=float)
    N = F.shape[axis]
    return 2.0 / N * np.fft.fft(F, axis=axis).take(1, axis=axis)


# ======================================================================================
# 2. Event-driven integration
# ======================================================================================

STICK = 0
#: number of Taylor terms used for partial steps and event location (||A h|| <= 1/2 -> 1e-25)
_TAYLOR_TERMS = 24
#: block length (number of uniform steps propagated with one matrix product)
_BLOCK = 64


@dataclass(frozen=True)
class JointEvent:
    """A switching (or section) event.

    Attributes
    ----------
    time : float
    kind : str
        ``"stick-slip"`` (|F| reached FR), ``"slip-stick"`` (u' reversed) or ``"section"``
        (Poincare section crossing; ``joint`` is -1).
    joint : int
        Joint index (attachment order of the model), -1 for a section event.
    direction : int
        Slip direction s = sign(F) of the slip phase that starts (stick-slip) or ends
        (slip-stick); the crossing direction for a section.
    state : ndarray
        State y = [q, q', w] at the event (after the switch).
    """

    time: float
    kind: str
    joint: int
    direction: int
    state: np.ndarray

    def __repr__(self) -> str:
        j = f", joint={self.joint}" if self.joint >= 0 else ""
        return f"JointEvent(t={self.time:.12g}, {self.kind}{j}, s={self.direction:+d})"


class JenkinsPhases:
    """Phase-wise linear form y' = A_m y + b_m of a mechanical model with hysteretic Jenkins joints.

    For the equation of motion M q'' + C q' + K q + sum_j a_j F_j = f_ext with y = [q, q', w]:

    * joint j in stick (mode 0):   F_j = kt_j (a_j^T q - w_j),   w_j' = 0;
    * joint j in slip s = +-1:     F_j = s FR_j,                 w_j' = a_j^T q'.

    The augmented matrix Atil_m = [[A_m, b_m], [0, 0]] acts on z = [y, 1]; every event function
    is affine in y, h(y) = c^T z.  Matrices, Taylor powers and the block propagators
    exp(Atil h)^k (k = 1..64) are cached per mode.

    Parameters
    ----------
    model : MechanicalModel
        All attachments must be :class:`~casquealer.joints.ElastoSlipJoint` with the
        hysteretic law.  The joint parameters are read by the names ``kt`` and ``FR``.
    h_max : float, optional
        Largest uniform step of the event search grid.  Default: min(0.5 / ||Atil||_1,
        2 pi / (40 omega_max)) over the all-stick and all-slip modes, so that no event pair
        (a sign change and back) fits into one step except at grazing.
    """

    def __init__(self, model, h_max: float | None = None, h_exact: float | None = None):
        from .mechanical import MechanicalModel

        if not isinstance(model, MechanicalModel):
            raise ParameterError(f"event-driven integration needs a MechanicalModel, got {type(model).__name__}")
        if not model.attachments:
            raise ParameterError("the model has no joints; nothing to switch (use a smooth integrator)")
        for att in model.attachments:
            j = att.joint
            if not (isinstance(j, ElastoSlipJoint) and j.law == "hysteretic"):
                raise ParameterError(
                    f"event-driven integration supports hysteretic ElastoSlipJoint joints only; "
                    f"joint {att.name!r} is {j.describe()}")
        self.model = model
        mats = model.numeric_matrices()
        self.M = mats["M"]
        self.C = mats["C"]
        self.K = mats["K"]
        self.f_ext = mats["f_ext"]
        self.a = mats["a"].reshape(model.n_dof, -1)
        self.n = model.n_dof
        self.nj = self.a.shape[1]
        self.N = 2 * self.n + self.nj
        self.kt = np.full(len(model.attachments), model.param("kt"))
        self.FR = np.full(len(model.attachments), model.param("FR"))
        self.Minv = np.linalg.inv(self.M)
        self._cache: dict = {}
        ref = []
        for m in ((STICK,) * self.nj, (1,) * self.nj):
            At = self.augmented(m)
            ref.append((np.linalg.norm(At, 1), np.max(np.abs(np.linalg.eigvals(At[:-1, :-1])))))
        norm1 = max(r[0] for r in ref)
        om = max(max(r[1] for r in ref), 1e-12)
        h = min(0.5 / norm1, 2.0 * np.pi / (40.0 * om))
        self.h = float(h if h_max is None else min(h, float(h_max)))
        if h_exact is not None:
            self.h = float(h_exact)
        if not self.h > 0:
            raise ParameterError(f"h_max must be positive, got {h_max}")

    # -- index helpers ----------------------------------------------------------------
    def iq(self) -> slice:
        return slice(0, self.n)

    def iv(self) -> slice:
        return slice(self.n, 2 * self.n)

    def iw(self, j: int) -> int:
        return 2 * self.n + j

    def deflection(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, u', w) of all joints for a state y (or states, last axis)."""
        y = np.asarray(y)
        q, v, w = y[..., :self.n], y[..., self.n:2 * self.n], y[..., 2 * self.n:]
        return q @ self.a, v @ self.a, w

    def joint_force(self, y: np.ndarray) -> np.ndarray:
        """Spring forces kt (u - w) of all joints (equal to the joint force in both phases)."""
        u, _, w = self.deflection(y)
        return self.kt * (u - w)

    # -- matrices per mode ------------------------------------------------------------
    def augmented(self, mode: Sequence[int]) -> np.ndarray:
        """Atil_m = [[A_m, b_m], [0, 0]] of the phase ``mode`` (0 stick, +-1 slip per joint)."""
        n, N = self.n, self.N
        At = np.zeros((N + 1, N + 1))
        At[:n, n:2 * n] = np.eye(n)
        Ks = self.K.copy()
        force_c = self.f_ext.astype(float).copy()
        Bw = np.zeros((n, self.nj))
        for j, s in enumerate(mode):
            aj = self.a[:, j]
            if s == STICK:
                Ks += self.kt[j] * np.outer(aj, aj)
                Bw[:, j] = self.kt[j] * aj
            else:
                force_c -= s * self.FR[j] * aj
                At[2 * n + j, n:2 * n] = aj
        At[n:2 * n, :n] = -self.Minv @ Ks
        At[n:2 * n, n:2 * n] = -self.Minv @ self.C
        At[n:2 * n, 2 * n:N] = self.Minv @ Bw
        At[n:2 * n, N] = self.Minv @ force_c
        return At

    def field(self, y: np.ndarray, mode: Sequence[int]) -> np.ndarray:
        """Vector field f_m(y) = A_m y + b_m of the phase ``mode``."""
        return (self.augmented(mode) @ np.append(y, 1.0))[:-1]

    def events(self, mode: Sequence[int]) -> tuple[np.ndarray, list[tuple[str, int, int]]]:
        """Event rows c (h = c . z, an event fires when h crosses 0 upwards) and their meaning."""
        n, N = self.n, self.N
        rows, meta = [], []
        for j, s in enumerate(mode):
            aj = self.a[:, j]
            if s == STICK:
                for sgn in (1, -1):  # h = sgn kt (u - w) - FR
                    c = np.zeros(N + 1)
                    c[:n] = sgn * self.kt[j] * aj
                    c[2 * n + j] = -sgn * self.kt[j]
                    c[N] = -self.FR[j]
                    rows.append(c)
                    meta.append(("stick-slip", j, sgn))
            else:  # h = -s u'
                c = np.zeros(N + 1)
                c[n:2 * n] = -s * aj
                rows.append(c)
                meta.append(("slip-stick", j, s))
        return np.array(rows), meta

    def data(self, mode: tuple[int, ...]) -> dict:
        d = self._cache.get(mode)
        if d is None:
            At = self.augmented(mode)
            K = _TAYLOR_TERMS
            pw = np.empty((K + 1,) + At.shape)
            pw[0] = np.eye(At.shape[0])
            for k in range(1, K + 1):
                pw[k] = At @ pw[k - 1]
            E = scipy.linalg.expm(At * self.h)
            P = np.empty((_BLOCK,) + At.shape)
            P[0] = E
            for k in range(1, _BLOCK):
                P[k] = E @ P[k - 1]
            rows, meta = self.events(mode)
            d = dict(A=At, powers=pw, E=E, P=P, rows=rows, meta=meta,
                     fact=np.array([1.0 / math.factorial(k) for k in range(K + 1)]))
            self._cache[mode] = d
        return d

    def propagator(self, mode: tuple[int, ...], tau: float) -> np.ndarray:
        """exp(Atil_m tau) (Taylor series for 0 <= tau <= h, powers of the step otherwise)."""
        d = self.data(mode)
        if tau < 0:
            raise ValueError("negative propagation time")
        nfull = int(math.floor(tau / self.h * (1 + 1e-14)))
        rem = tau - nfull * self.h
        if rem < 0:
            rem = 0.0
        Phi = np.tensordot(d["fact"] * rem ** np.arange(_TAYLOR_TERMS + 1), d["powers"], axes=1)
        while nfull > 0:
            k = min(nfull, _BLOCK)
            Phi = d["P"][k - 1] @ Phi
            nfull -= k
        return Phi

    # -- consistent initial phase -----------------------------------------------------
    def initial_mode(self, y: np.ndarray, project: bool = False) -> tuple[tuple[int, ...], np.ndarray]:
        """Phase of each joint at state y, and y with w projected onto |kt (u - w)| <= FR.

        |F| < FR: stick.  |F| = FR (relative tolerance 1e-10) with s = sign F: slip s if the
        element is being loaded further (s u' > 0, or u' = 0 and s u'' > 0), stick otherwise.
        |F| > FR is inadmissible: an error, unless ``project`` (then w <- u - s FR / kt, the
        return mapping).
        """
        y = np.array(y, dtype=float).ravel()
        if y.shape != (self.N,):
            raise ParameterError(f"state must have {self.N} entries [q, q', w], got {y.shape[0]}")
        if not np.all(np.isfinite(y)):
            raise ParameterError("state must be finite")
        mode = []
        for j in range(self.nj):
            u = self.a[:, j] @ y[:self.n]
            F = self.kt[j] * (u - y[self.iw(j)])
            s = 1 if F >= 0 else -1
            if abs(F) > self.FR[j] * (1 + 1e-10):
                if not project:
                    raise ParameterError(
                        f"inadmissible state: joint {j} force |kt (u - w)| = {abs(F):.6g} exceeds FR = {self.FR[j]:.6g}")
            if abs(F) >= self.FR[j] * (1 - 1e-10):
                y[self.iw(j)] = u - s * self.FR[j] / self.kt[j]
                ud = self.a[:, j] @ y[self.iv()]
                vscale = 1e-12 * (1.0 + np.linalg.norm(y[self.iv()], np.inf))
                if s * ud > vscale:
                    mode.append(s)
                    continue
                if s * ud >= -vscale:
                    f = self.field(y, (STICK,) * self.nj)
                    udd = self.a[:, j] @ f[self.iv()]
                    if s * udd > 0:
                        mode.append(s)
                        continue
            mode.append(STICK)
        return tuple(mode), y

    def stays_stuck(self, y: np.ndarray, mode: Sequence[int]) -> bool:
        """True when, from state y with every joint stuck, no joint can ever slip again.

        In stick the motion is linear, x' = A_r x + B w + c with x = [q, q'] and w frozen.  If
        A_r is Hurwitz, V(e) = e^T P e with A_r^T P + P A_r = -I (e = x - x_eq(w)) decreases, and
        |F_j - F_j,eq| = |g_j . e| <= sqrt(g_j^T P^{-1} g_j V).  So the joints stick forever when
        |F_j,eq| + sqrt(g_j^T P^{-1} g_j V(e)) < FR_j for every j: the motion decays to the
        stuck equilibrium x_eq(w).
        """
        if any(m != STICK for m in mode):
            return False
        lyap = self._cache.get("_lyapunov")
        if lyap is None:
            At = self.augmented((STICK,) * self.nj)
            n2 = 2 * self.n
            Ar = At[:n2, :n2]
            if np.max(np.linalg.eigvals(Ar).real) >= 0:
                lyap = False
            else:
                P = scipy.linalg.solve_continuous_lyapunov(Ar.T, -np.eye(n2))
                G = np.zeros((self.nj, n2))
                G[:, :self.n] = (self.kt[:, None] * self.a.T)
                Pinv = np.linalg.inv(P)
                gPg = np.einsum("ji,ik,jk->j", G, Pinv, G)
                lyap = dict(Ar=Ar, B=At[:n2, n2:self.N], c=At[:n2, self.N], P=P, G=G, gPg=gPg)
            self._cache["_lyapunov"] = lyap
        if lyap is False:
            return False
        n2 = 2 * self.n
        w = y[n2:]
        x_eq = -np.linalg.solve(lyap["Ar"], lyap["B"] @ w + lyap["c"])
        e = y[:n2] - x_eq
        V = float(e @ lyap["P"] @ e)
        F_eq = self.kt * (self.a.T @ x_eq[:self.n] - w)
        return bool(np.all(np.abs(F_eq) + np.sqrt(lyap["gPg"] * V) < self.FR * (1 - 1e-9)))

    def energy(self, y: np.ndarray) -> np.ndarray:
        """E = 1/2 q'^T M q' + 1/2 q^T K_sym q + 1/2 sum_j kt_j (u_j - w_j)^2 (states along the last axis)."""
        y = np.asarray(y, dtype=float)
        q, v = y[..., :self.n], y[..., self.n:2 * self.n]
        Ks = 0.5 * (self.K + self.K.T)
        F = self.joint_force(y)
        return 0.5 * np.einsum("...i,ij,...j->...", v, self.M, v) + 0.5 * np.einsum("...i,ij,...j->...", q, Ks, q) \
            + 0.5 * np.sum(F**2 / self.kt, axis=-1)


def saltation_matrix(f_minus: np.ndarray, f_plus: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Saltation matrix S = I + (f+ - f-) n^T / (n^T f-) of a transversal event h(y) = 0.

    Derivation: a perturbation dy of the state just before the event shifts the event time by
    dt = -n^T dy / (n^T f-); afterwards the state differs by dy + (f- - f+) dt, whence S.

    Parameters
    ----------
    f_minus, f_plus : ndarray
        Vector fields before and after the switch, evaluated at the event state.
    n : ndarray
        Gradient of the event function h.
    """
    den = float(n @ f_minus)
    if den == 0.0:
        raise ConvergenceError("grazing event (n . f- = 0): saltation matrix undefined")
    return np.eye(len(f_minus)) + np.outer(f_plus - f_minus, n) / den


@dataclass
class EventTrajectory:
    """Result of :func:`simulate_event_driven`.

    Attributes
    ----------
    times : ndarray, shape (K,)
        Output times (uniform when ``n_out`` was given, otherwise the search grid plus events).
    states : ndarray, shape (K, n)
        States y = [q, q', w] at ``times``.
    modes : ndarray of int, shape (K, n_joints)
        Phase of each joint at ``times`` (0 stick, +1/-1 slip), right-continuous.
    events : list of JointEvent
        Switching (and section) events in time order.
    state_names : list of str
    stm : ndarray or None
        State-transition matrix d y(t_end) / d y(t0) with saltation matrices (``stm=True``).
    final_mode : tuple of int
    """

    times: np.ndarray
    states: np.ndarray
    modes: np.ndarray
    events: list
    state_names: list
    phases: JenkinsPhases = field(repr=False)
    knot_times: np.ndarray = field(repr=False)
    knot_states: np.ndarray = field(repr=False)
    knot_modes: np.ndarray = field(repr=False)
    stm: np.ndarray | None = None
    final_mode: tuple = ()
    wall_time: float = 0.0

    @property
    def t_end(self) -> float:
        return float(self.knot_times[-1])

    @property
    def y_end(self) -> np.ndarray:
        return self.knot_states[-1].copy()

    def joint_events(self) -> list:
        """Switching events only (no section crossings)."""
        return [e for e in self.events if e.kind != "section"]

    def sample(self, t) -> np.ndarray:
        """Exact states at arbitrary times t in [t0, t_end] (matrix exponential from the last knot)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        kt = self.knot_times
        if np.any(t < kt[0] - 1e-12) or np.any(t > kt[-1] + 1e-12):
            raise ParameterError(f"sample times must lie in [{kt[0]}, {kt[-1]}]")
        idx = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 1)
        out = np.empty((len(t), self.phases.N))
        for i, (ti, k) in enumerate(zip(t, idx)):
            mode = tuple(int(m) for m in self.knot_modes[k])
            z = np.append(self.knot_states[k], 1.0)
            out[i] = (self.phases.propagator(mode, max(0.0, ti - kt[k])) @ z)[:-1]
        return out

    def rates(self, t) -> np.ndarray:
        """Right-continuous time derivatives y'(t) = A_m y + b_m (phase m active just after t)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        Y = self.sample(t)
        idx = np.clip(np.searchsorted(self.knot_times, t, side="right") - 1, 0, len(self.knot_times) - 1)
        return np.array([self.phases.field(y, tuple(int(m) for m in self.knot_modes[k])) for y, k in zip(Y, idx)])

    def column(self, name: str) -> np.ndarray:
        """Output samples of one named state (e.g. ``"x"``, ``"z_dot"``, ``"w"``)."""
        return self.states[:, self.state_names.index(name)]


def _first_true(mask: np.ndarray) -> int:
    """Index of the first True entry of a 1-D mask, or -1."""
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else -1


class _Runner:
    """Block-stepping event-driven propagation on a uniform grid (internal)."""

    def __init__(self, ph: JenkinsPhases, section=None, max_events: int = 1_000_000, section_dir: int = 0):
        self.ph = ph
        self.section = section  # (row c over z, direction) or None
        self.max_events = max_events
        self.section_dir = section_dir

    def _rows(self, mode):
        d = self.ph.data(mode)
        rows, meta = d["rows"], list(d["meta"])
        if self.section is not None:
            rows = np.vstack([rows, self.section[None, :]])
            meta.append(("section", -1, 0))
        return rows, meta

    def _locate(self, mode, rows_k, z_a, tau_b):
        """Root tau in (0, tau_b] of h(tau) = c . exp(Atil tau) z_a (h(0) <= 0 < h(tau_b)).

        h is evaluated by its Taylor polynomial sum_k (c . Atil^k z_a) tau^k / k! (exact to
        rounding for ||Atil tau|| <= 1/2); bracketed Newton iteration (bisection fallback).
        """
        d = self.ph.data(mode)
        coef = ((d["powers"] @ z_a) @ rows_k * d["fact"]).tolist()
        # drop negligible high-order terms
        mag = [abs(ck) * tau_b**k for k, ck in enumerate(coef)]
        top = max(mag) if mag else 0.0
        K = len(coef)
        while K > 2 and mag[K - 1] < 1e-18 * top:
            K -= 1
        coef = coef[:K][::-1]  # highest order first (Horner)

        def hd(tau):
            v, dv = coef[0], 0.0
            for ck in coef[1:]:
                dv = dv * tau + v
                v = v * tau + ck
            return v, dv

        lo, hi = 0.0, float(tau_b)
        hlo, _ = hd(lo)
        hhi, _ = hd(hi)
        tau = hi * (-hlo) / (hhi - hlo) if hhi > hlo else 0.5 * hi
        tau = min(max(tau, 0.0), hi)
        for _ in range(100):
            val, der = hd(tau)
            if val > 0:
                hi = tau
            else:
                lo = tau
            new = tau - val / der if der != 0 else 0.5 * (lo + hi)
            if not (lo <= new <= hi):
                new = 0.5 * (lo + hi)
            if abs(new - tau) <= 2e-16 * max(tau_b, abs(new)) or hi - lo <= 2e-16 * tau_b:
                tau = new
                break
            tau = new
        return min(max(tau, 0.0), float(tau_b))

    def _leaving(self, mode, c, z, tol):
        """True if h = c . z is ~0 (|h| <= tol) and moves to h > 0: the first derivative that
        changes h by more than tol within one step h_grid decides (up to the 2nd)."""
        d = self.ph.data(mode)
        A = d["A"]
        hs = self.ph.h
        Az = A @ z
        dh = c @ Az
        if abs(dh) * hs > tol:
            return dh > 0
        ddh = c @ (A @ Az)
        if abs(ddh) * hs * hs / 2 > tol:
            return ddh > 0
        return False

    def run(self, z, mode, t0, t_end, *, record_every=None, stm=False, stop_on_section=False):
        """Propagate z (augmented state) from t0 to t_end.

        Returns dict with final z, mode, t, events, knots (times, states, modes), output
        (times, states, modes), stm and 'stopped' (True when stopped at a section event).
        """
        ph = self.ph
        h = ph.h
        N = ph.N
        z = np.array(z, dtype=float)
        t = float(t0)
        grid0 = t
        events = []
        knots = _Rec(N, ph.nj)
        out = _Rec(N, ph.nj)
        knots.add1(t, z, mode)
        record = record_every is not None
        if record:
            out.add1(t, z, mode)
        Phi = np.eye(N) if stm else None
        rows, meta = self._rows(mode)
        armed = self._arm(mode, rows, meta, z)
        immediate = armed.pop("immediate", None)
        armed = armed["armed"]
        stopped = False
        n_events = 0
        last_section_t = t
        while True:
            if immediate is not None:
                k = immediate
                immediate = None
                tau_ev, z_ev, t_ev = 0.0, z, t
            else:
                if t >= t_end - 1e-13 * max(1.0, abs(t_end)):
                    break
                d = ph.data(mode)
                # grid points strictly after t (relative tolerance), up to _BLOCK of them, capped by t_end
                i0 = math.floor((t - grid0) / h + 1e-9) + 1
                g_times = grid0 + h * np.arange(i0, i0 + _BLOCK)
                g_times = g_times[g_times < t_end - 1e-13 * max(1.0, abs(t_end))]
                seg_t = list(g_times)
                if len(g_times) < _BLOCK:
                    seg_t.append(t_end)
                seg_t = np.array(seg_t)
                # propagate
                first_dt = seg_t[0] - t
                P0 = d["E"] if abs(first_dt - h) <= 1e-12 * h else ph.propagator(mode, first_dt)
                z1 = P0 @ z
                ng = len(g_times)
                if ng >= 2:
                    Zg = np.empty((len(seg_t), N + 1))
                    Zg[0] = z1
                    Zg[1:ng] = d["P"][:ng - 1] @ z1
                    if len(seg_t) > ng:
                        Zg[ng] = ph.propagator(mode, seg_t[ng] - seg_t[ng - 1]) @ Zg[ng - 1]
                elif ng == 1:
                    Zg = np.empty((len(seg_t), N + 1))
                    Zg[0] = z1
                    if len(seg_t) > 1:
                        Zg[1] = ph.propagator(mode, seg_t[1] - seg_t[0]) @ z1
                else:
                    Zg = z1[None, :]
                H = Zg @ rows.T  # (m, n_events)
                tolH = 1e-10 * (np.abs(Zg) @ np.abs(rows).T) + self._tol0[None, :]
                # rearm disarmed functions where they go clearly negative; find first firing
                fire_row = np.full(len(rows), -1)
                for k in range(len(rows)):
                    if armed[k]:
                        start = 0
                    else:
                        r = _first_true(H[:, k] < -tolH[:, k])
                        if r < 0:
                            continue
                        start = r + 1
                    r = _first_true(H[start:, k] > 0)
                    if r >= 0:
                        fire_row[k] = start + r
                cand = np.flatnonzero(fire_row >= 0)
                if cand.size == 0:
                    # accept the whole block
                    for k in range(len(rows)):
                        if not armed[k] and np.any(H[:, k] < -tolH[:, k]):
                            armed[k] = True
                    if stm:
                        Phi_blk = P0[:N, :N]
                        if ng >= 2:
                            Phi_blk = d["P"][ng - 2][:N, :N] @ Phi_blk
                        if len(seg_t) > ng and ng >= 1:
                            Phi_blk = ph.propagator(mode, seg_t[ng] - seg_t[ng - 1])[:N, :N] @ Phi_blk
                        Phi = Phi_blk @ Phi
                    self._record(seg_t, Zg, mode, grid0, h, record_every, out, knots)
                    t = float(seg_t[-1])
                    z = Zg[-1].copy()
                    continue
                # earliest root among candidates
                best = None
                for k in cand:
                    r = fire_row[k]
                    z_a = z if r == 0 else Zg[r - 1]
                    t_a = t if r == 0 else float(seg_t[r - 1])
                    tau = self._locate(mode, rows[k], z_a, float(seg_t[r]) - t_a)
                    te = t_a + tau
                    if best is None or te < best[0]:
                        best = (te, k, r, t_a, z_a, tau)
                t_ev, k, r, t_a, z_a, tau_ev = best
                # accept rows before r
                if r > 0:
                    self._record(seg_t[:r], Zg[:r], mode, grid0, h, record_every, out, knots)
                    for kk in range(len(rows)):
                        if not armed[kk] and np.any(H[:r, kk] < -tolH[:r, kk]):
                            armed[kk] = True
                Ptau = ph.propagator(mode, tau_ev)
                z_ev = Ptau @ z_a
                if stm:
                    Phi_blk = P0[:N, :N]
                    if r >= 2:
                        Phi_blk = d["P"][r - 2][:N, :N] @ Phi_blk
                    if r == 0:
                        Phi_blk = np.eye(N)
                    Phi = Ptau[:N, :N] @ Phi_blk @ Phi
            # ---- process event k at t_ev, state z_ev ----
            n_events += 1
            if n_events > self.max_events:
                raise ConvergenceError(f"event-driven integration: more than {self.max_events} events "
                                       f"(chattering or Zeno behaviour near t = {t_ev:.6g})")
            kind, j, s = meta[k]
            c = rows[k]
            if kind == "section":
                t, z = t_ev, z_ev
                last_section_t = t
                events.append(JointEvent(t, "section", -1, int(self.section_dir), z[:-1].copy()))
                knots.add1(t, z, mode)
                if record and record_every == 0:
                    out.add1(t, z, mode)
                armed[k] = False
                if stop_on_section:
                    stopped = True
                    break
                continue
            new_mode = list(mode)
            znew = z_ev.copy()
            iw = ph.iw(j)
            u = ph.a[:, j] @ znew[:ph.n]
            if kind == "stick-slip":
                new_mode[j] = s
            else:
                new_mode[j] = STICK
            znew[iw] = u - s * ph.FR[j] / ph.kt[j]
            new_mode = tuple(new_mode)
            if stm:
                f_m = (ph.data(mode)["A"] @ z_ev)[:N]
                f_p = (ph.data(new_mode)["A"] @ znew)[:N]
                Phi = saltation_matrix(f_m, f_p, c[:N]) @ Phi
            t, z, mode = t_ev, znew, new_mode
            events.append(JointEvent(t, kind, j, int(s), z[:-1].copy()))
            knots.add1(t, z, mode)
            if record and record_every == 0:
                out.add1(t, z, mode)
            rows, meta = self._rows(mode)
            res = self._arm(mode, rows, meta, z, just_fired=(t == last_section_t))
            armed = res["armed"]
            immediate = res.get("immediate")
        if record and (out.last_t is None or out.last_t < t):
            out.add1(t, z, mode)
        if knots.last_t < t:
            knots.add1(t, z, mode)
        return dict(z=z, mode=mode, t=t, events=events, stm=Phi, stopped=stopped,
                    knots=knots.arrays(), out=out.arrays())

    def _arm(self, mode, rows, meta, z, just_fired=True):
        """Arming flags after a phase start: functions at ~0 are disarmed unless leaving."""
        H = rows @ z
        # zero tolerance: rounding of c . z plus a tiny fraction of its change over one step
        d = self.ph.data(mode)
        Az = d["A"] @ z
        tol = 1e-10 * (np.abs(rows) @ (np.abs(d["E"]) @ np.abs(z)) + self.ph.h * (np.abs(rows) @ np.abs(Az)))
        armed = np.ones(len(rows), dtype=bool)
        immediate = None
        for k, (kind, j, s) in enumerate(meta):
            if kind == "section":
                # a section fires on an upward crossing: armed only once strictly negative; at
                # ~0 (a joint switch exactly on the section) it fires now if it is leaving
                armed[k] = bool(H[k] < -tol[k])
                if (abs(H[k]) <= tol[k] and immediate is None and not just_fired
                        and self._leaving(mode, rows[k], z, tol[k])):
                    immediate = k
                continue
            if H[k] > tol[k]:
                raise ConvergenceError(f"event-driven integration: inconsistent phase start ({kind} of joint {j} "
                                       f"already past its switching surface, h = {H[k]:.3e})")
            if abs(H[k]) <= tol[k]:
                if self._leaving(mode, rows[k], z, tol[k]) and immediate is None:
                    immediate = k
                else:
                    armed[k] = False
        self._tol0 = tol
        return {"armed": armed, "immediate": immediate}

    def _record(self, seg_t, Zg, mode, grid0, h, record_every, out, knots):
        if record_every is None:
            return
        if record_every == 0:
            sel = slice(None)
        else:
            idx = np.rint((seg_t - grid0) / h)
            on_grid = np.abs(seg_t - (grid0 + idx * h)) <= 1e-9 * h
            sel = on_grid & (idx.astype(np.int64) % record_every == 0)
            if not np.any(sel):
                return
        out.add(seg_t[sel], Zg[sel, :-1], mode)
        knots.add(seg_t[sel], Zg[sel, :-1], mode)


class _Rec:
    """Chunked recorder of (time, state, mode) rows."""

    def __init__(self, N, nj):
        self.N, self.nj = N, nj
        self.t, self.z, self.m = [], [], []
        self.last_t = None

    def add1(self, t, z, mode):
        self.add(np.array([float(t)]), np.asarray(z)[None, :self.N], mode)

    def add(self, t, Z, mode):
        if len(t) == 0:
            return
        self.t.append(np.asarray(t, dtype=float))
        self.z.append(np.array(Z[:, :self.N], dtype=float))
        self.m.append(np.tile(np.asarray(mode, dtype=int), (len(t), 1)))
        self.last_t = float(t[-1])

    def arrays(self):
        if not self.t:
            return np.zeros(0), np.zeros((0, self.N)), np.zeros((0, self.nj), dtype=int)
        return np.concatenate(self.t), np.concatenate(self.z), np.concatenate(self.m)


def _section_row(ph: JenkinsPhases, section) -> tuple[np.ndarray, int] | tuple[None, int]:
    """Section spec -> (row c over z, direction).  ``(name_or_index, direction)`` means the
    state crosses 0 in ``direction`` (+1 upwards, -1 downwards); ``(vector c, offset, direction)``
    means c . y + offset crosses 0."""
    if section is None:
        return None, 0
    names = ph.model.state_names
    if len(section) == 2:
        which, direction = section
        c = np.zeros(ph.N + 1)
        idx = names.index(which) if isinstance(which, str) else int(which)
        c[idx] = 1.0
    elif len(section) == 3:
        vec, off, direction = section
        c = np.append(np.asarray(vec, dtype=float).ravel(), float(off))
        if c.shape != (ph.N + 1,):
            raise ParameterError(f"section vector must have {ph.N} entries")
    else:
        raise ParameterError("section must be (state, direction) or (vector, offset, direction)")
    if direction not in (1, -1):
        raise ParameterError("section direction must be +1 or -1")
    return direction * c, int(direction)


def _make_runner(ph, section, max_events):
    row, direction = _section_row(ph, section)
    return _Runner(ph, row, max_events, direction)


def _phases(model, h_max, h_exact=None) -> JenkinsPhases:
    cache = model._shared.setdefault("_jenkins_phases", {})
    key = (type(model), tuple(model.param_vector()), h_max, h_exact)
    ph = cache.get(key)
    if ph is None:
        if len(cache) > 64:
            cache.clear()
        ph = cache[key] = JenkinsPhases(model, h_max, h_exact)
    return ph


def simulate_event_driven(model, y0, t_end: float, n_out: int | None = None, *, t0: float = 0.0,
                          h_max: float | None = None, section=None, stm: bool = False,
                          project: bool = True, max_events: int = 1_000_000, dense: bool = True) -> EventTrajectory:
    """Event-driven simulation of a mechanical model with hysteretic Jenkins joints.

    Every smooth phase (each joint in stick, slip+ or slip-) is the linear ODE
    y' = A_m y + b_m, propagated exactly by z(t + tau) = exp(Atil_m tau) z(t), z = [y, 1], on a
    uniform search grid of step h (block products of exp(Atil_m h)).  Events

    * stick -> slip(s):  h = s kt (u - w) - FR crosses 0 upwards (|F| reaches FR),
    * slip(s) -> stick:  h = -s u' crosses 0 upwards (the relative velocity reverses),

    are detected by sign changes on the grid and located by Newton's method (bracketed) on
    the Taylor polynomial of c . exp(Atil tau) z, to rounding accuracy.  At each switch w is
    set to u - s FR / kt (it already is, to rounding).

    Parameters
    ----------
    model : MechanicalModel
        With hysteretic :class:`~casquealer.joints.ElastoSlipJoint` joints (any number).
    y0 : array_like
        Initial state [q, q', w] (``model.state_names``).  With ``project`` (default) a slider
        force above FR is projected onto the threshold (return mapping), else it is an error.
    t_end : float
        Final time (> t0).
    n_out : int, optional
        Number of uniform output samples on [t0, t_end] (the search step is reduced to divide
        their spacing).  Default: all grid points and event points.
    t0 : float
    h_max : float, optional
        Upper bound of the search step (see :class:`JenkinsPhases`).
    section : tuple, optional
        Record Poincare-section crossings as ``"section"`` events: ``(state, direction)`` for a
        state crossing 0 (e.g. ``("x_dot", -1)``: maxima of x), or ``(c, offset, direction)``.
    stm : bool
        Also compute the state-transition matrix dy(t_end)/dy(t0) (phase transition matrices
        times saltation matrices).
    max_events : int
        Guard against chattering (raises :class:`~casquealer.errors.ConvergenceError`).
    dense : bool
        With ``False`` (and no ``n_out``) only the start, the events and the end are stored
        (fast: for shooting and monodromy); :meth:`EventTrajectory.sample` still works.

    Returns
    -------
    EventTrajectory
    """
    import time as _time

    t_end = float(t_end)
    if not t_end > t0:
        raise ParameterError(f"t_end must exceed t0 = {t0}, got {t_end}")
    if n_out is not None and int(n_out) < 2:
        raise ParameterError("n_out must be at least 2")
    start = _time.perf_counter()
    ph = _phases(model, h_max)
    every = None
    if n_out is not None:
        spacing = (t_end - t0) / (int(n_out) - 1)
        k = max(1, math.ceil(spacing / ph.h - 1e-9))
        ph = _phases(model, h_max, spacing / k)
        every = k
    mode, y = ph.initial_mode(y0, project=project)
    runner = _make_runner(ph, section, max_events)
    if every is None:
        every = 0 if dense else None
    res = runner.run(np.append(y, 1.0), mode, float(t0), t_end, record_every=every, stm=stm)
    ot, oz, om = res["out"] if every is not None else res["knots"]
    if n_out is not None and len(ot) != int(n_out):
        # the final point may be appended twice by rounding; sample exactly instead
        traj_k = res["knots"]
        tmp = EventTrajectory(ot, oz, om, res["events"], list(model.state_names), ph, *traj_k)
        ot = np.linspace(t0, t_end, int(n_out))
        oz = tmp.sample(ot)
        om = traj_k[2][np.clip(np.searchsorted(traj_k[0], ot, side="right") - 1, 0, len(traj_k[0]) - 1)]
    kt_, kz_, km_ = res["knots"]
    return EventTrajectory(ot, oz, om, res["events"], list(model.state_names), ph, kt_, kz_, km_,
                           stm=res["stm"], final_mode=res["mode"], wall_time=_time.perf_counter() - start)


def mechanical_energy(model, states) -> np.ndarray:
    """E = 1/2 q'^T M q' + 1/2 q^T K_sym q + 1/2 sum_j (kt_j (u_j - w_j))^2 / kt_j along states.

    Its rate is dE/dt = q'^T f_ext - q'^T C q' - q'^T K_anti q - sum_j F_j w_j', with
    K_anti = (K - K^T)/2 the circulatory (friction-induced) part and F_j w_j' = FR_j |u_j'| >= 0
    the power dissipated by the sliders.
    """
    return _phases(model, None).energy(states)


# ======================================================================================
# Steady state by simulation
# ======================================================================================


@dataclass
class PeriodicSteadyState:
    """Outcome of :func:`simulate_to_periodic`.

    Attributes
    ----------
    status : str
        ``"periodic"`` (converged on the Poincare section), ``"equilibrium"`` (the motion
        decays in stick; the joints stay stuck for ever), ``"diverged"`` or ``"not converged"``
        (t_max reached).
    period : float
        Period from the interpolated (event-located) section crossing times (nan unless periodic).
    y0 : ndarray
        State on the section (start of the last period).
    t0 : float
        Time of that crossing.
    multiplicity : int
        Number of section crossings per period (1 for a simple orbit).
    crossing_times, crossing_states : ndarray
        All section crossings.
    section_error : float
        max-norm difference of the last two section states one period apart (relative to the
        state's max-norm).
    orbit : EventTrajectory or None
        One period from y0, sampled with ``n_samples`` points.
    t_simulated : float
    n_events : int
        Number of joint switching events simulated.
    refined : EventOrbit or None
        The shooting-polished orbit (``refine=True``).
    """

    status: str
    period: float
    y0: np.ndarray
    t0: float
    multiplicity: int
    crossing_times: np.ndarray
    crossing_states: np.ndarray
    section_error: float
    orbit: EventTrajectory | None
    t_simulated: float
    n_events: int
    wall_time: float = 0.0
    refined: "EventOrbit | None" = None

    def amplitude(self, name: str) -> float:
        """Half peak-to-peak amplitude of a state over the sampled period (nan if not periodic)."""
        if self.orbit is None:
            return float("nan")
        x = self.orbit.column(name)
        return 0.5 * float(x.max() - x.min())


def simulate_to_periodic(model, y0, *, t_max: float = 5000.0, section=("x_dot", -1), tol: float = 1e-9,
                         max_multiplicity: int = 4, n_samples: int = 1000, h_max: float | None = None,
                         max_events: int = 10_000_000, max_norm: float = 1e8,
                         refine: bool = False) -> PeriodicSteadyState:
    """Simulate (event-driven) until the motion is periodic on a Poincare section.

    The section crossings y_k (default: maxima of x, ``x' = 0`` downwards) are located as
    events.  The motion is declared periodic with multiplicity p <= ``max_multiplicity``
    when ||y_k - y_{k-p}||_inf <= tol * ||y_k||_inf; the period is t_k - t_{k-p} (event-located
    crossing times, not grid-interpolated).  It is declared ``"equilibrium"`` as soon as
    :meth:`JenkinsPhases.stays_stuck` proves (Lyapunov bound of the linear stick dynamics) that
    no joint will slip again, so the motion decays to a stuck equilibrium, and ``"diverged"``
    when ||y||_inf exceeds ``max_norm`` on the section.  With ``refine`` a periodic state is
    polished by :func:`event_driven_orbit` (multipliers included) into ``result.refined``.

    Parameters
    ----------
    model : MechanicalModel
    y0 : array_like
        Initial state (w projected if inadmissible).
    t_max : float
        Longest simulated time.
    section : tuple
        See :func:`simulate_event_driven`.
    tol : float
        Relative convergence tolerance on the section.
    max_multiplicity : int
    n_samples : int
        Samples of the returned period.
    max_norm : float
        Divergence threshold.
    refine : bool
        Also shoot for the exact orbit (:class:`EventOrbit` in ``refined``).

    Returns
    -------
    PeriodicSteadyState
    """
    import time as _time

    start = _time.perf_counter()
    ph = _phases(model, h_max)
    mode, y = ph.initial_mode(y0, project=True)
    runner = _make_runner(ph, section, max_events)
    z = np.append(y, 1.0)
    t = 0.0
    ct, cs = [], []
    n_events = 0
    status = "not converged"
    period, mult, err = float("nan"), 0, float("nan")
    while t < t_max:
        res = runner.run(z, mode, t, t_max, record_every=None, stop_on_section=True)
        z, mode, t = res["z"], res["mode"], res["t"]
        nje = sum(1 for e in res["events"] if e.kind != "section")
        n_events += nje
        if not res["stopped"]:
            break
        ct.append(t)
        cs.append(z[:-1].copy())
        k = len(ct) - 1
        scale = max(np.linalg.norm(cs[k], np.inf), 1e-300)
        for p in range(1, max_multiplicity + 1):
            if k - p < 0:
                break
            e = np.linalg.norm(cs[k] - cs[k - p], np.inf) / scale
            if ct[k] - ct[k - p] > 10 * ph.h and e <= tol and (k - 2 * p < 0 or np.linalg.norm(cs[k - p] - cs[k - 2 * p], np.inf) / scale <= 100 * tol):
                status, period, mult, err = "periodic", ct[k] - ct[k - p], p, e
                break
        if status == "periodic":
            break
        if ph.stays_stuck(z[:-1], mode):
            status = "equilibrium"
            break
        if not np.linalg.norm(z[:-1], np.inf) <= max_norm:
            status = "diverged"
            break
    if status == "not converged" and ph.stays_stuck(z[:-1], mode):
        status = "equilibrium"
    orbit = None
    if status == "periodic":
        orbit = simulate_event_driven(model, z[:-1], ct[-1] + period, n_out=n_samples, t0=ct[-1], h_max=h_max,
                                      project=False)
    y_last = cs[-1] if cs else z[:-1]
    refined = None
    if refine and status == "periodic":
        refined = event_driven_orbit(model, y_last, period, h_max=h_max, n_samples=n_samples)
    return PeriodicSteadyState(status, period, np.array(y_last), ct[-1] if ct else t, mult, np.array(ct),
                               np.array(cs).reshape(len(cs), ph.N), err, orbit, t, n_events,
                               _time.perf_counter() - start, refined)


# ======================================================================================
# 3. Monodromy, Floquet multipliers, shooting
# ======================================================================================


def _floquet(Phi: np.ndarray, saltations=(), margin: float = 1e-9, n_neutral: int = 0) -> FloquetResult:
    """:class:`~casquealer.floquet.FloquetResult` of a saltation monodromy: ``n_neutral`` slider
    directions of joints that stick all period are set aside as neutral; ``stable`` needs every
    other nontrivial |mu| < 1 - max(margin, 10 |mu_trivial - 1| + 1e-9)."""
    return FloquetResult.from_monodromy(Phi, "event-driven saltation monodromy", n_neutral=n_neutral,
                                        saltation=saltations, margin=margin)


def _n_stuck_joints(ph: JenkinsPhases, traj: EventTrajectory) -> int:
    """Joints without any switching event (and stuck) over the trajectory."""
    slipped = {e.joint for e in traj.joint_events()}
    start = traj.knot_modes[0]
    return sum(1 for j in range(ph.nj) if j not in slipped and start[j] == STICK)


def monodromy(model, y0, T: float, *, h_max: float | None = None, n_out: int | None = None) -> EventTrajectory:
    """Event-driven integration of one period [0, T] with the state-transition matrix.

    The monodromy matrix (``result.stm``) is the exact product

        Phi = exp(A_{m_K} tau_K) S_K ... S_1 exp(A_{m_0} tau_0)

    of the phase transition matrices and the saltation matrices S_k (see
    :func:`saltation_matrix`) of the switching events.
    """
    return simulate_event_driven(model, y0, T, n_out=n_out, h_max=h_max, stm=True, project=False,
                                 dense=n_out is not None)


def _saltations_of(traj: EventTrajectory) -> list:
    ph = traj.phases
    out = []
    prev_mode = tuple(int(m) for m in traj.knot_modes[0])
    for e in traj.events:
        if e.kind == "section":
            continue
        j, s = e.joint, e.direction
        new_mode = list(prev_mode)
        new_mode[j] = s if e.kind == "stick-slip" else STICK
        new_mode = tuple(new_mode)
        rows, meta = ph.events(prev_mode)
        k = meta.index((e.kind, j, s))
        f_m = ph.field(e.state, prev_mode)
        f_p = ph.field(e.state, new_mode)
        out.append(saltation_matrix(f_m, f_p, rows[k][:ph.N]))
        prev_mode = new_mode
    return out


def saltation_multipliers(model, y0, T: float, *, h_max: float | None = None, margin: float = 1e-9) -> FloquetResult:
    """Floquet multipliers of the periodic orbit through y0 with period T (saltation monodromy).

    Parameters
    ----------
    model : MechanicalModel
    y0 : array_like
        A point of the orbit (state [q, q', w]).
    T : float
        Period.
    margin : float
        ``stable`` requires max |mu_nontrivial| < 1 - max(margin, 10 |mu_trivial - 1| + 1e-9)
        (:meth:`casquealer.floquet.FloquetResult.from_monodromy`).

    Returns
    -------
    FloquetResult
    """
    traj = monodromy(model, y0, T, h_max=h_max)
    return _floquet(traj.stm, _saltations_of(traj), margin, _n_stuck_joints(traj.phases, traj))


@dataclass
class EventOrbit:
    """A periodic orbit of the non-smooth model found by shooting (:func:`event_driven_orbit`).

    Attributes
    ----------
    y0 : ndarray
        Initial point (all joints stuck, phase condition f(y_ref) . (y0 - y_ref) = 0).
    T : float
        Period.
    events : list of JointEvent
        Switching events of one period (times in [0, T)).
    trajectory : EventTrajectory
        One period sampled at ``n_samples`` uniform times.
    residual : float
        ||y(T) - y0||_inf at the solution.
    iterations : int
    floquet : FloquetResult
    history : list of float
        Residual per Newton iteration.
    """

    y0: np.ndarray
    T: float
    events: list
    trajectory: EventTrajectory
    residual: float
    iterations: int
    floquet: FloquetResult
    history: list
    params: dict
    wall_time: float = 0.0

    @property
    def multipliers(self) -> np.ndarray:
        return self.floquet.multipliers

    @property
    def stable(self) -> bool:
        return self.floquet.stable

    @property
    def frequency(self) -> float:
        """Angular frequency 2 pi / T."""
        return 2.0 * np.pi / self.T

    def amplitude(self, name: str) -> float:
        """Half peak-to-peak amplitude of a state over the period (dense sampling + extremum polish)."""
        traj = self.trajectory
        i = traj.state_names.index(name)
        x = traj.states[:, i]
        vals = []
        for k in (int(np.argmax(x)), int(np.argmin(x))):
            km, kp = max(k - 1, 0), min(k + 1, len(x) - 1)
            from scipy.optimize import minimize_scalar

            sgn = -1.0 if k == int(np.argmax(x)) else 1.0
            r = minimize_scalar(lambda t: sgn * traj.sample(t)[0, i], bounds=(traj.times[km], traj.times[kp]),
                                method="bounded", options={"xatol": 1e-12})
            vals.append(float(traj.sample(r.x)[0, i]))
        return 0.5 * (vals[0] - vals[1])

    def summary(self) -> str:
        return (f"T = {self.T:.10g} (omega = {self.frequency:.8g}), x amp = {self.amplitude('x'):.8g}, "
                f"residual {self.residual:.2e}, {len(self.events)} events/period; {self.floquet}")


def _stick_start(ph: JenkinsPhases, model, y, T, h_max):
    """A point of the (approximate) orbit with every joint stuck, away from the thresholds:
    the middle of the longest all-stick interval within one period of simulation."""
    mode, y = ph.initial_mode(y, project=True)
    F = ph.joint_force(y)
    if all(m == STICK for m in mode) and np.all(np.abs(F) < 0.9 * ph.FR):
        return y
    traj = simulate_event_driven(model, y, 2.0 * T, h_max=h_max, project=True)
    ev = [e for e in traj.joint_events()]
    # intervals of all-stick
    best, t_prev, stuck = None, 0.0, all(m == STICK for m in mode)
    cur = list(mode)
    for e in ev + [None]:
        t_e = traj.t_end if e is None else e.time
        if stuck and t_e - t_prev > 0 and (best is None or t_e - t_prev > best[1] - best[0]):
            best = (t_prev, t_e)
        if e is None:
            break
        cur[e.joint] = e.direction if e.kind == "stick-slip" else STICK
        stuck = all(m == STICK for m in cur)
        t_prev = e.time
    if best is None:
        raise ConvergenceError("event_driven_orbit: the joints never stick along the guess; a start with all "
                               "joints stuck is needed for the shooting (pure slip orbits are not supported)")
    return traj.sample(0.5 * (best[0] + best[1]))[0]


def event_driven_orbit(model, guess_y0, guess_T: float, *, tol: float = 1e-11, max_iter: int = 30,
                       n_samples: int = 1001, h_max: float | None = None, margin: float = 1e-9) -> EventOrbit:
    """Periodic orbit of the non-smooth model by shooting with exact (saltation) sensitivities.

    Unknowns (y0, T); equations

        y(T; y0) - y0 = 0,        f(y_ref) . (y0 - y_ref) = 0,

    solved by Newton's method with the Jacobian [[Phi - I, f(y(T))], [f(y_ref)^T, 0]], Phi the
    saltation monodromy (:func:`monodromy`).  The start y0 is taken where all joints stick
    (the flow map is smooth there; a start on a slip phase would sit on the switching
    surface): if the guess is not such a point, the guess is first simulated for 2 T and the
    middle of its longest all-stick interval becomes y_ref.  Steps that would push the start
    over a slip threshold are halved.

    Parameters
    ----------
    model : MechanicalModel
        With hysteretic Jenkins joints.
    guess_y0 : array_like
        A state near the orbit (e.g. :attr:`PeriodicSteadyState.y0`).
    guess_T : float
        Period guess.
    tol : float
        Convergence when ||y(T) - y0||_inf <= tol * max(1, ||y0||_inf) and the phase residual
        is below the same bound.
    max_iter : int
    n_samples : int
        Uniform samples of the returned period.
    margin : float
        Smallest stability margin of the :class:`~casquealer.floquet.FloquetResult`.

    Returns
    -------
    EventOrbit

    Raises
    ------
    ConvergenceError
        When Newton's method does not converge.
    """
    import time as _time

    start = _time.perf_counter()
    T = float(guess_T)
    if not T > 0:
        raise ParameterError(f"guess_T must be positive, got {guess_T}")
    ph = _phases(model, h_max)
    y_ref = _stick_start(ph, model, np.asarray(guess_y0, dtype=float), T, h_max)
    f_ref = ph.field(y_ref, (STICK,) * ph.nj)
    y0 = y_ref.copy()
    N = ph.N
    history = []

    def shoot(y, T_):
        return simulate_event_driven(model, y, T_, h_max=h_max, stm=True, project=False, dense=False)

    def residual_of(tr, y):
        return np.append(tr.y_end - y, f_ref @ (y - y_ref))

    def newton_step(y, T_, tr, res):
        fT = ph.field(tr.y_end, tr.final_mode)
        Jm = np.zeros((N + 1, N + 1))
        Jm[:N, :N] = tr.stm - np.eye(N)
        Jm[:N, N] = fT
        Jm[N, :N] = f_ref
        # least squares: a joint that never slips leaves a neutral slider direction (family of
        # orbits, multiplier 1 twice); the minimum-norm step then picks the nearest member
        dx = -np.linalg.lstsq(Jm, residual_of(tr, y), rcond=1e-13)[0]
        lam = 1.0
        for _ in range(30):
            y_new = y + lam * dx[:N]
            T_new = T_ + lam * dx[N]
            if T_new > 0 and np.all(np.abs(ph.joint_force(y_new)) < ph.FR):
                try:
                    tr_new = shoot(y_new, T_new)
                except ConvergenceError:
                    tr_new = None
                if tr_new is not None:
                    r_new = float(np.linalg.norm(residual_of(tr_new, y_new), np.inf))
                    if r_new < res or lam < 1e-3:
                        return y_new, T_new, tr_new, r_new
            lam *= 0.5
        return None

    traj = shoot(y0, T)
    res = float(np.linalg.norm(residual_of(traj, y0), np.inf))
    history.append(res)
    it = 0
    while res > tol * max(1.0, np.linalg.norm(y0, np.inf)):
        it += 1
        if it > max_iter:
            raise ConvergenceError(f"event_driven_orbit: Newton did not converge in {max_iter} iterations "
                                   f"(residual {history[-1]:.3e})")
        step = newton_step(y0, T, traj, res)
        if step is None:
            raise ConvergenceError("event_driven_orbit: line search failed (start pushed over a slip threshold)")
        y0, T, traj, res = step
        history.append(res)
    # polish: one more full Newton step, kept only if it lowers the residual (to rounding level)
    step = newton_step(y0, T, traj, res)
    if step is not None and step[3] < res:
        y0, T, traj, res = step
        history.append(res)
        it += 1
    residual = float(np.linalg.norm(traj.y_end - y0, np.inf))
    flo = _floquet(traj.stm, _saltations_of(traj), margin, _n_stuck_joints(ph, traj))
    sampled = simulate_event_driven(model, y0, T, n_out=n_samples, h_max=h_max, project=False)
    events = [e for e in traj.joint_events() if e.time < T * (1 - 1e-12)]
    return EventOrbit(y0, T, events, sampled, residual, it, flo, history, model.params,
                      _time.perf_counter() - start)
