"""Floquet multipliers of periodic orbits: eigenvalues of the monodromy matrix.

For an orbit y*(t) of y' = f(y, p) with period T, the monodromy matrix is M = Phi(T), where
Phi' = J(y*(t)) Phi, Phi(0) = I, J = df/dy. Its eigenvalues are the Floquet multipliers; one
of them is exactly 1 for an autonomous system (the direction f(y*(0)) along the orbit), and
the distance of the computed one from 1 is the accuracy diagnostic. The orbit is
asymptotically stable when all the others lie strictly inside the unit circle.

Three ways to get M:

``"condensation"`` (collocation orbits; the default for them)
    The linearised collocation equations of interval i, at fixed T,
        sum_k dY_{i,k} l_k'(s_j) - h_i T J(Y_{i,j}) dY_{i,j} = 0,   j = 1..m,
    are solved for the inner values dY_{i,1..m} in terms of dY_{i,0} (a small dense solve per
    interval), and continuity dY_{i+1,0} = sum_k l_k(1) dY_{i,k} gives the interval transfer
    matrix dY_{i+1,0} = T_i dY_{i,0}. Then M = T_{N-1} ... T_1 T_0. This is the monodromy of
    the same Gauss (or Radau) collocation discretisation the orbit solves, so its trivial
    multiplier is 1 to the solver's accuracy and the cost is negligible (no integration).
``"augmented"`` (every orbit; the default for HB and simulation orbits)
    CVODES (Adams, exact AD Jacobian) integrates the augmented plain ODE
        y' = f(y),  Phi' = J(y) Phi,   y(0) = orbit(0), Phi(0) = I
    over one period, n + n^2 states, no sensitivity machinery. For an HB orbit this
    integrates along the true flow from a point of the HB orbit, so it inherits the HB
    truncation error in the starting point and in T.
``"sensitivity"``
    ``jacobian(xf, x0)`` of a CVODES integrator over one period, i.e. CVODES forward
    sensitivities with n directions at once.

What we found about CVODES sensitivities (casadi 3.8.2): the reported bug (casadi issue #4383:
a wrong Jacobian when >= 3 parameter directions are requested jointly) reproduces here on its
minimal example (an ODE in p and t: 0.768/0.232/0.232 instead of 0.5/0.5/0.5), and setting
``quad_err_con=True`` makes that example correct. For the monodromy, where the seeds are on
x0 and the ODE is autonomous, the joint n-direction Jacobian agreed with the augmented
integration and with condensation in our tests (Van der Pol, Hopf normal form, brake model:
see tests/test_floquet.py), with and without ``quad_err_con``. Because that agreement is an
observation and not a guarantee, the integration route used by default is ``"augmented"``,
which involves no sensitivity code at all; ``"sensitivity"`` is kept (with
``quad_err_con=True``) for the cross-check test.

Measured (2-core machine, warm caches, median of 20), time per orbit and the relative
difference of the monodromy matrices:

    ======================  ============  =========  ===========  =========================
    orbit (N, m = 4)        condensation  augmented  sensitivity  |M_cond - M_aug| / |M_aug|
    ======================  ============  =========  ===========  =========================
    Van der Pol, N = 40     0.44 ms       2.2 ms     7.5 ms       (trivial err 2e-11)
    Van der Pol, N = 80     0.78 ms       2.8 ms     7.3 ms       6e-12
    brake kx = 20, N = 40   1.5 ms        4.3 ms     14 ms        2e-9
    brake kx = 20, N = 80   2.2 ms        4.1 ms     14 ms        3e-11
    ======================  ============  =========  ===========  =========================

(sensitivity vs augmented: 4e-11 to 7e-11 relative). Condensation cost is dominated by N
batched 24 x 24 LAPACK solves (brake, m = 4); :meth:`casquealer.collocation.CollocationProblem.monodromy`
gives the same matrix from a Jacobian the continuation already has.

Stability decision: the nontrivial multipliers come from the same matrix as the trivial one,
so their error is of the order of ``trivial_error`` = |mu_trivial - 1|. The orbit is called
``stable`` when every nontrivial |mu| < 1 - tol and ``unstable`` when some |mu| > 1 + tol, with
tol = 10 * trivial_error + 1e-9; in between the point is ``marginal`` (not decidable at this
accuracy -- refine the mesh or the integrator tolerance).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import casadi as ca
import numpy as np

from .errors import ConvergenceError, ParameterError
from .orbit import PeriodicOrbit

__all__ = ["FloquetResult", "floquet_multipliers", "monodromy_condensation", "monodromy_integration",
           "MultiplierCrossing", "classify_multiplier_crossing", "stability_tolerance"]

METHODS = ("auto", "condensation", "augmented", "sensitivity")


def stability_tolerance(trivial_error: float) -> float:
    """Margin around the unit circle inside which a multiplier is undecidable: 10 |mu_1 - 1| + 1e-9."""
    return 10.0 * float(trivial_error) + 1e-9


@dataclass
class FloquetResult:
    """Floquet multipliers of one orbit (smooth or non-smooth).

    Attributes
    ----------
    multipliers : ndarray, complex (n,)
        All eigenvalues of the monodromy matrix, sorted by modulus, descending.
    trivial : complex
        The multiplier closest to 1 (exactly 1 in exact arithmetic).
    trivial_error : float
        |trivial - 1|, the accuracy diagnostic.
    nontrivial : ndarray, complex
        The others (without the ``neutral`` ones), sorted by modulus, descending.
    max_nontrivial_abs : float
        Largest |mu| among the nontrivial multipliers (also readable as ``max_nontrivial``).
    tol : float
        Stability margin (:func:`stability_tolerance`, or a larger ``margin`` given to
        :meth:`from_monodromy`).
    stable, unstable, marginal : bool
        All nontrivial |mu| < 1 - tol; some |mu| > 1 + tol; neither.
    monodromy : ndarray (n, n)
        The monodromy matrix at the orbit's point tau = 0.
    method : str
        "condensation", "augmented", "sensitivity", "event-driven saltation monodromy", ...
    time : float
        Wall time of the computation (s).
    n_zero : int
        Multipliers with |mu| < 1e-10 (for a non-smooth orbit with Jenkins joints: one exact
        zero per slipping joint, the slider reset by the saltation matrix).
    saltation : list of ndarray
        The saltation matrices of the switching events, in time order (event-driven orbits).
    neutral : ndarray, complex
        Multipliers (~1) of known neutral directions, excluded from ``nontrivial`` and from the
        verdict: e.g. the slider of a Jenkins joint that sticks during the whole period (the orbit
        belongs to a family parametrised by the slider position).
    """

    multipliers: np.ndarray
    trivial: complex
    trivial_error: float
    nontrivial: np.ndarray
    max_nontrivial_abs: float
    tol: float
    stable: bool
    unstable: bool
    marginal: bool
    monodromy: np.ndarray = field(repr=False)
    method: str = ""
    time: float = 0.0
    n_zero: int = 0
    saltation: list = field(default_factory=list, repr=False)
    neutral: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=complex))

    @classmethod
    def from_monodromy(cls, M: np.ndarray, method: str = "", elapsed: float = 0.0, *, n_neutral: int = 0,
                       saltation: Sequence[np.ndarray] = (), margin: float | None = None) -> "FloquetResult":
        """Multipliers mu = eig(M): the trivial one is the closest to 1; with ``n_neutral`` > 0 the
        next ``n_neutral`` closest to 1 are set aside as ``neutral``; the verdict uses
        tol = max(stability_tolerance(|mu_trivial - 1|), margin)."""
        mu = np.linalg.eigvals(M).astype(complex)
        mu = mu[np.lexsort((-mu.imag, -np.abs(mu)))]
        k, rest = split_trivial(mu)
        trivial = complex(mu[k])
        err = float(abs(trivial - 1.0))
        neutral = np.zeros(0, dtype=complex)
        if n_neutral:
            idx = np.sort(np.argsort(np.abs(rest - 1.0), kind="stable")[:int(n_neutral)])
            neutral, rest = rest[idx], np.delete(rest, idx)
        mx = float(np.max(np.abs(rest))) if len(rest) else 0.0
        tol = stability_tolerance(err) if margin is None else max(float(margin), stability_tolerance(err))
        stable = bool(mx < 1.0 - tol)
        unstable = bool(mx > 1.0 + tol)
        return cls(mu, trivial, err, rest, mx, tol, stable, unstable, not (stable or unstable), np.asarray(M),
                   method, elapsed, int(np.sum(np.abs(mu) < 1e-10)), list(saltation), neutral)

    @property
    def max_nontrivial(self) -> float:
        """Alias of :attr:`max_nontrivial_abs` (the name the event-driven code used)."""
        return self.max_nontrivial_abs

    def __str__(self) -> str:
        mus = ", ".join(f"{m.real:+.6f}{m.imag:+.6f}j |{abs(m):.6f}|" for m in self.multipliers)
        verdict = "stable" if self.stable else ("unstable" if self.unstable else "marginal")
        return (f"Floquet multipliers [{mus}]; trivial error {self.trivial_error:.2e}; "
                f"max |mu| nontrivial {self.max_nontrivial_abs:.6f} -> {verdict}")

    def exponents(self, period: float) -> np.ndarray:
        """Floquet exponents lambda = log(mu) / T (principal branch of the logarithm)."""
        return np.log(self.multipliers.astype(complex)) / float(period)

    def to_dict(self) -> dict:
        return {"multipliers_re": self.multipliers.real.tolist(), "multipliers_im": self.multipliers.imag.tolist(),
                "trivial_error": self.trivial_error, "max_nontrivial_abs": self.max_nontrivial_abs,
                "tol": self.tol, "stable": self.stable, "unstable": self.unstable, "method": self.method,
                "n_zero": self.n_zero, "neutral_re": self.neutral.real.tolist(), "neutral_im": self.neutral.imag.tolist()}


# ------------------------------------------------------------------------------------------
# (a) condensation of the collocation equations
# ------------------------------------------------------------------------------------------
def monodromy_condensation(orbit: PeriodicOrbit) -> np.ndarray:
    """Monodromy matrix of a collocation orbit as the product of interval transfer matrices.

    With A_i = [D[k, j] I - h_i T delta_kj J(Y_{i,j})]_{j=1..m, k=1..m} (mn x mn) and
    B_i = [D[0, j] I]_j (mn x n), the inner values are dY_in = -A_i^{-1} B_i dY_{i,0} and
    T_i = l_0(1) I + sum_{k>=1} l_k(1) (-A_i^{-1} B_i)_k; M = T_{N-1} ... T_0.
    """
    from .collocation import orbit_nodes

    if orbit.system is None:
        raise ParameterError("the orbit has no system: give one to PeriodicOrbit.from_dict")
    Y, mesh, tab = orbit_nodes(orbit)
    N, m1, n = Y.shape
    m = m1 - 1
    T = orbit.period
    h = np.diff(mesh)
    pv = orbit.system.param_vector()
    Yc = Y[:, 1:, :].reshape(N * m, n)
    Jf = orbit.system.jacobian_many(Yc, pv).reshape(N, m, n, n)  # Jf[i, j] = J(Y_{i,j+1})
    eye = np.eye(n)
    # A[i]: rows (j, s), cols (k, s'), j, k = 1..m
    A = np.einsum("kj,ab->jakb", tab.D[1:, :], eye)[None].repeat(N, axis=0)  # (N, m, n, m, n)
    for j in range(m):
        A[:, j, :, j, :] -= (h * T)[:, None, None] * Jf[:, j]
    A = A.reshape(N, m * n, m * n)
    B = np.einsum("j,ab->jab", tab.D[0, :], eye).reshape(m * n, n)
    S = -np.linalg.solve(A, np.broadcast_to(B, (N, m * n, n)))  # (N, mn, n)
    S = S.reshape(N, m, n, n)
    Ti = tab.end[0] * eye[None] + np.einsum("k,ikab->iab", tab.end[1:], S)
    M = eye.copy()
    for i in range(N):
        M = Ti[i] @ M
    return M


# ------------------------------------------------------------------------------------------
# (b) integration of the variational equations
# ------------------------------------------------------------------------------------------
def _augmented_integrator(system, rtol: float, atol: float) -> ca.Function:
    key = ("floquet_augmented", float(rtol), float(atol))
    cache = system._shared
    if key not in cache:
        n = system.n_states
        y = system.y
        Phi = ca.SX.sym("Phi", n, n)
        tau = ca.SX.sym("tau")
        J = ca.jacobian(system.rhs_expr, y)
        ode = tau * ca.vertcat(system.rhs_expr, ca.vec(ca.mtimes(J, Phi)))
        cache[key] = ca.integrator("variational", "cvodes",
                                   {"x": ca.vertcat(y, ca.vec(Phi)), "p": ca.vertcat(system.p, tau), "ode": ode},
                                   0.0, 1.0, {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams",
                                              "max_num_steps": 500000})
    return cache[key]


def _sensitivity_function(system, rtol: float, atol: float, quad_err_con: bool) -> ca.Function:
    key = ("floquet_sensitivity", float(rtol), float(atol), bool(quad_err_con))
    cache = system._shared
    if key not in cache:
        tau = ca.SX.sym("tau")
        opts = {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams", "max_num_steps": 500000,
                "fsens_err_con": True}
        if quad_err_con:
            opts["quad_err_con"] = True
        F = ca.integrator("flow", "cvodes", {"x": system.y, "p": ca.vertcat(system.p, tau),
                                             "ode": tau * system.rhs_expr}, 0.0, 1.0, opts)
        x0 = ca.MX.sym("x0", system.n_states)
        p = ca.MX.sym("p", system.p.numel() + 1)
        xf = F(x0=x0, p=p)["xf"]
        cache[key] = ca.Function("monodromy_sens", [x0, p], [xf, ca.jacobian(xf, x0)])
    return cache[key]


def monodromy_integration(orbit: PeriodicOrbit, method: str = "augmented", rtol: float = 1e-11,
                          atol: float = 1e-12, quad_err_con: bool = True, tau0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Monodromy matrix Phi(T) by integrating the variational equations from y = orbit(tau0).

    Phi' = J(y(t)) Phi, Phi(0) = I, along y' = f(y), over one period T of the orbit.

    Parameters
    ----------
    method : {"augmented", "sensitivity"}
        Plain CVODES on the augmented (n + n^2)-state ODE, or CVODES forward sensitivities of
        the flow map (``jacobian(xf, x0)``, n directions jointly).
    quad_err_con : bool
        Passed to CVODES for ``"sensitivity"`` (the work-around of casadi issue #4383).

    Returns
    -------
    M : ndarray (n, n)
    y_end : ndarray (n,)
        y(T); |y(T) - y(0)| measures how periodic the orbit is for the true flow.
    """
    if orbit.system is None:
        raise ParameterError("the orbit has no system: give one to PeriodicOrbit.from_dict")
    system = orbit.system
    n = system.n_states
    y0 = np.asarray(orbit(tau0), float)
    pT = np.r_[system.param_vector(), orbit.period]
    try:
        if method == "augmented":
            F = _augmented_integrator(system, rtol, atol)
            z = np.asarray(F(x0=np.r_[y0, np.eye(n).ravel(order="F")], p=pT)["xf"]).ravel()
            return z[n:].reshape(n, n, order="F"), z[:n]
        if method == "sensitivity":
            xf, M = _sensitivity_function(system, rtol, atol, quad_err_con)(y0, pT)
            return np.asarray(M), np.asarray(xf).ravel()
    except RuntimeError as exc:
        raise ConvergenceError(f"Floquet: integration of the variational equations failed: "
                               f"{str(exc).splitlines()[-1][:300]}") from None
    raise ParameterError(f"unknown integration method {method!r}; use 'augmented' or 'sensitivity'")


def floquet_multipliers(orbit: PeriodicOrbit, method: str = "auto", **options) -> FloquetResult:
    """Floquet multipliers of a periodic orbit.

    Parameters
    ----------
    orbit : PeriodicOrbit
        Any orbit with its system (collocation, HB, simulation).
    method : {"auto", "condensation", "augmented", "sensitivity"}
        ``"auto"``: condensation for collocation orbits, the augmented variational ODE
        otherwise (see the module docstring).
    **options
        ``rtol``, ``atol``, ``quad_err_con`` for the integration methods.

    Returns
    -------
    FloquetResult
    """
    if method not in METHODS:
        raise ParameterError(f"unknown Floquet method {method!r}; choose one of {', '.join(METHODS)}")
    if method == "auto":
        method = "condensation" if orbit.method == "collocation" and "ntst" in orbit.info else "augmented"
    t0 = time.perf_counter()
    if method == "condensation":
        if options:
            raise ParameterError(f"condensation takes no options, got {', '.join(options)}")
        M = monodromy_condensation(orbit)
    else:
        M, _ = monodromy_integration(orbit, method, **options)
    if not np.all(np.isfinite(M)):
        raise ConvergenceError(f"Floquet ({method}): the monodromy matrix is not finite")
    return FloquetResult.from_monodromy(M, method, time.perf_counter() - t0)


# ------------------------------------------------------------------------------------------
# crossings of the unit circle between two orbits of a branch
# ------------------------------------------------------------------------------------------
@dataclass(eq=False)
class MultiplierCrossing:
    """A change of the number of nontrivial multipliers outside the unit circle.

    Attributes
    ----------
    kind : {"+1", "-1", "complex"}
        Where the unit circle was crossed: at +1 (fold or branch point of cycles), at -1
        (period doubling), or by a complex pair (Neimark-Sacker).
    direction : {"out", "in"}
        The multiplier(s) left the unit circle ("out": loss of stability) or entered it.
    before, after : ndarray, complex
        The crossing multiplier(s) before and after (one, or a conjugate pair).
    at : complex
        Estimate of the crossing point on the unit circle (linear interpolation of the
        multiplier in its modulus).
    n_outside_before, n_outside_after : int
        Nontrivial multipliers with |mu| > 1 on each side.
    """

    kind: str
    direction: str
    before: np.ndarray
    after: np.ndarray
    at: complex
    n_outside_before: int
    n_outside_after: int

    def __eq__(self, other) -> bool:
        """``crossing == "+1"`` compares the kind (so the result reads like the kind string)."""
        if isinstance(other, str):
            return self.kind == other
        return self is other

    __hash__ = object.__hash__

    def __str__(self) -> str:
        names = {"+1": "real multiplier through +1 (fold or branch point)", "-1": "multiplier through -1 (period doubling)",
                 "complex": "complex pair through the unit circle (Neimark-Sacker)"}
        return f"{names[self.kind]}, {'leaving' if self.direction == 'out' else 'entering'} at {self.at:.4g}"


def split_trivial(mults: Sequence[complex]) -> tuple[int, np.ndarray]:
    """(index of the trivial multiplier -- the one closest to 1 --, the other multipliers)."""
    mults = np.asarray(mults, complex).ravel()
    k = int(np.argmin(np.abs(mults - 1.0)))
    return k, np.delete(mults, k)


def max_nontrivial_abs(mults: Sequence[complex]) -> float:
    """Largest |mu| of the multipliers other than the trivial one (0 if there are none)."""
    rest = split_trivial(mults)[1]
    return float(np.max(np.abs(rest))) if len(rest) else 0.0


def classify_multiplier_crossing(mults_before: Sequence[complex], mults_after: Sequence[complex],
                                 angle_tol: float = 0.1) -> MultiplierCrossing | None:
    """Which nontrivial multiplier crossed the unit circle between two neighbouring orbits.

    The trivial multiplier (closest to 1) is removed from each set; the remaining multipliers
    are matched before/after by minimal total distance (Hungarian assignment); a matched pair
    whose modulus passes 1 has crossed. The crossing point is
    ``at = a + s (b - a)`` with s = (1 - |a|) / (|b| - |a|), pushed onto the unit circle. It is
    classified by its argument: |arg(at)| < angle_tol -> "+1", |arg(at)| > pi - angle_tol -> "-1",
    else "complex" (a real multiplier near +1 can come out with a small imaginary part when it
    meets the trivial one, hence the angular tolerance).

    Returns None when no multiplier crossed (the count of multipliers outside is unchanged
    and no matched pair crossed). When several crossed, the one whose crossing changes the
    count most (a complex pair counts two) is returned.
    """
    from scipy.optimize import linear_sum_assignment

    a = split_trivial(mults_before)[1]
    b = split_trivial(mults_after)[1]
    if len(a) != len(b):
        raise ParameterError(f"multiplier sets differ in size: {len(a) + 1} and {len(b) + 1}")
    n_out_a = int(np.count_nonzero(np.abs(a) > 1.0))
    n_out_b = int(np.count_nonzero(np.abs(b) > 1.0))
    cost = np.abs(a[:, None] - b[None, :])
    ia, ib = linear_sum_assignment(cost)
    crossed = [(a[i], b[j]) for i, j in zip(ia, ib) if (abs(a[i]) - 1.0) * (abs(b[j]) - 1.0) < 0]
    if not crossed:
        return None
    groups: list[list[tuple[complex, complex]]] = []
    for pair in crossed:  # group conjugates
        for g in groups:
            if abs(g[0][0] - np.conj(pair[0])) < 1e-6 * max(1.0, abs(pair[0])) and abs(pair[0].imag) > 0:
                g.append(pair)
                break
        else:
            groups.append([pair])
    groups.sort(key=len, reverse=True)
    g = groups[0]
    ai, bi = g[0]
    s = (1.0 - abs(ai)) / (abs(bi) - abs(ai))
    at = ai + s * (bi - ai)
    at = at / abs(at) if at != 0 else complex(1.0)
    ang = abs(math.atan2(at.imag, at.real))
    if ang < angle_tol:
        kind = "+1"
    elif ang > math.pi - angle_tol:
        kind = "-1"
    else:
        kind = "complex"
    if kind != "complex":
        at = complex(np.sign(at.real))
    direction = "out" if abs(bi) > abs(ai) else "in"
    return MultiplierCrossing(kind, direction, np.array([p[0] for p in g]), np.array([p[1] for p in g]), at,
                              n_out_a, n_out_b)
