"""Whole-joint models: a scalar force law F(u, u') in the joint deflection u.

A joint declares its own parameters (names and defaults), its force law as a CasADi
expression, and its linearisation about the unstrained state u = 0 (k_lin, d_lin), which is
what linear stability uses. A joint with memory carries internal states ``w`` with their own
evolution law; the mechanical model appends them to its state vector.

Paper references: eq. (1) polynomial joint, eq. (2) elasto-slip joint, Table B.1 values.
"""

from __future__ import annotations

import casadi as ca

from .errors import ParameterError

__all__ = ["Joint", "PolynomialJoint", "ElastoSlipJoint", "CoulombSlider", "jenkins_march", "DEFAULT_EPS", "check_eps"]

#: default sharpness parameter of the smoothed elasto-slip law, chosen from the convergence table
#: of benchmarks/bench_smoothing_convergence.py: at eps = 1e-2 the kt = 60 isola's folds are within 5e-5 of the
#: event-driven ones and the orbits' periods within 2e-6, amplitudes within 4e-4 (small unstable
#: orbit; 2e-7 for the large one) -- better than HB {1,3,5} -- while whole branches stay cheap to
#: continue; eps = 1e-3 is ~100 x more accurate (errors O(eps^2)) but needs ~5 x more steps
DEFAULT_EPS = 1e-2


def check_eps(eps) -> float:
    """``eps`` as a positive finite float, else ParameterError."""
    try:
        value = float(eps)
    except (TypeError, ValueError):
        raise ParameterError(f"eps must be a number, got {eps!r}") from None
    if not (value > 0 and value < float("inf")):
        raise ParameterError(f"the smoothing parameter eps must be positive and finite, got {eps!r}")
    return value


class Joint:
    """Base class of joint force laws.

    Subclasses define ``param_defaults`` and :meth:`force`; joints with memory also set
    ``internal_names`` and :meth:`internal_rhs`.
    """

    param_defaults: dict[str, float] = {}
    positive_params: tuple[str, ...] = ()
    #: names of internal states (e.g. the slider position of a Jenkins element)
    internal_names: tuple[str, ...] = ()
    #: True when the force is a smooth function of (u, u', w), so AD derivatives are classical
    smooth: bool = True

    @property
    def n_internal(self) -> int:
        return len(self.internal_names)

    def force(self, u: ca.SX, ud: ca.SX, w: ca.SX, p) -> ca.SX:
        """Joint force F(u, u', w; p). ``w`` is the internal state (empty for memoryless joints)."""
        raise NotImplementedError

    def internal_rhs(self, u: ca.SX, ud: ca.SX, w: ca.SX, p) -> ca.SX:
        """Evolution law w' = g(u, u', w; p) of the internal states (memoryless: empty)."""
        return ca.SX(0, 1)

    def periodic_force(self, U: ca.SX, Ud: ca.SX, p) -> ca.SX:
        """Force samples over one period of a periodic motion sampled uniformly (U, U' columns).

        Used by the AFT of harmonic balance. Memoryless joints evaluate the force law sample by
        sample; joints with memory override this to march their internal state to the
        periodic steady state.
        """
        none = ca.SX(0, 1)
        return ca.vertcat(*[self.force(U[i], Ud[i], none, p) for i in range(U.shape[0])])

    def linear_stiffness(self, p) -> ca.SX:
        """Stiffness k_lin of the joint linearised about u = 0 (paper Sec. 2.2)."""
        raise NotImplementedError

    def linear_damping(self, p) -> ca.SX:
        """Viscous damping d_lin of the joint linearised about u = 0."""
        raise NotImplementedError

    #: name of the parameter that sets k_lin (used for the paper's k_lin axis in Fig. 3)
    linear_stiffness_param: str = ""

    def smoothed(self, eps: float | None = None) -> "Joint":
        """This joint with its non-smooth force law regularised by ``eps`` (see
        :mod:`casquealer.smoothing`); smooth joints return themselves."""
        if self.smooth:
            return self
        raise ParameterError(f"{self.describe()} is not smooth and has no smoothed form")

    def describe(self) -> str:
        return type(self).__name__


class PolynomialJoint(Joint):
    """Polynomial stiffness joint, paper eq. (1): F = kln*u + knl*u**3 + dln*u'."""

    param_defaults = {"kln": 10.0, "knl": 5.0, "dln": 0.02}
    linear_stiffness_param = "kln"

    def force(self, u, ud, w, p):
        return p["kln"] * u + p["knl"] * u**3 + p["dln"] * ud

    def linear_stiffness(self, p):
        return p["kln"]

    def linear_damping(self, p):
        return p["dln"]


class ElastoSlipJoint(Joint):
    """Elasto-slip joint: a spring kt in series with a Coulomb slider of threshold FR.

    Parameters
    ----------
    law : {"hysteretic", "memoryless", "smoothed"}
        ``"hysteretic"`` (default) is the Jenkins element: the slider position ``w`` is an
        internal state, F = kt*(u - w), |F| <= FR, and w moves (w' = u') only while the spring
        force sits at the threshold and is loaded further. ``"memoryless"`` is eq. (2) of the
        paper as printed: F = kt*u for |u| < FR/kt, F = FR*sgn(u') otherwise. ``"smoothed"`` is
        the Bouc--Wen-type regularisation of the Jenkins element with sharpness parameter
        ``eps`` (see below); it adds the model parameter ``eps``.
    eps : float, optional
        Default value of the parameter ``eps`` of the smoothed law (only with ``law="smoothed"``;
        default :data:`DEFAULT_EPS`). Must be positive.

    Notes
    -----
    Smoothed law (``law="smoothed"``). With the normalised force f = F / FR = kt (u - w) / FR,

        F = kt (u - w),      w' = u' H(u' f) |f|^n,      n = 2 + 1 / eps,

    H the Heaviside step. Equivalently F' = kt u' (1 - H(u' f) |f|^n): the Bouc--Wen element
    with beta = gamma = 1/2 (A = 1), which is the Jenkins element's force--deflection loop with its
    stick-to-slip corners rounded. Unloading (u' f < 0) is exactly elastic, as in the Jenkins
    element; on loading the slider creeps at the rate |f|^n, so |F| approaches FR from below
    and never exceeds it (|f| <= 1 is invariant). Starting on the stick line at f = 0 and
    loading, the force lags the elastic-perfectly-plastic value most at the corner, by
    FR ln(2) / n ~ 0.69 eps FR, over a deflection range of the same relative size: ``eps`` is
    the relative width of the rounded corner. As eps -> 0 (n -> infinity), |f|^n -> 0 for
    |f| < 1 (stick) and the creep rate becomes w' = u' at |f| = 1 (slip): the Jenkins element.

    The smoothing is chosen so that the limit is the rate-independent element and nothing is
    introduced that needs a velocity or time scale: the right-hand side is analytic except on
    u' f = 0, where w' has the kink the Jenkins element itself has at slip-to-stick (u' = 0)
    -- any smooth law at u' = 0 would be rate dependent. The exponent n = 2 + 1/eps keeps the
    law twice differentiable at f = 0 for every eps > 0.

    All laws linearise, about the unstrained stuck state, to stiffness kt and no damping,
    which is why the paper's linear results hold for this joint and the polynomial one alike.
    The non-smooth laws are written with ``if_else``; their AD derivatives are those of the
    active branch (exact almost everywhere).
    """

    param_defaults = {"kt": 10.0, "FR": 5.0}
    positive_params = ("kt", "FR")
    smooth = False
    linear_stiffness_param = "kt"
    laws = ("hysteretic", "memoryless", "smoothed")

    def __init__(self, law: str = "hysteretic", eps: float | None = None):
        if law not in self.laws:
            raise ParameterError(f"unknown elasto-slip law {law!r}; choose one of {', '.join(self.laws)}")
        self.law = law
        self.internal_names = ("w",) if law in ("hysteretic", "smoothed") else ()
        if law == "smoothed":
            eps = DEFAULT_EPS if eps is None else check_eps(eps)
            # instance attributes: the smoothed law has the extra parameter eps (always positive)
            self.param_defaults = {**type(self).param_defaults, "eps": eps}
            self.positive_params = (*type(self).positive_params, "eps")
            self.smooth = True
        elif eps is not None:
            raise ParameterError(f"eps is a parameter of the smoothed law only, not of law={law!r}")

    def smoothed(self, eps: float | None = None) -> "ElastoSlipJoint":
        """The smoothed (Bouc--Wen-type) version of the hysteretic element, ``law="smoothed"``.

        The hysteretic law maps to the smoothed law with parameter ``eps``; a smoothed law is
        returned with the new default eps. The memoryless law (paper eq. 2) has force jumps in
        u' whose regularisation would need a velocity scale: it raises ParameterError.
        """
        if self.law == "memoryless":
            raise ParameterError("the memoryless elasto-slip law (paper eq. 2) has no smoothed form here; use the "
                                 "hysteretic Jenkins element (law='hysteretic')")
        return ElastoSlipJoint("smoothed", eps)

    def force(self, u, ud, w, p):
        kt, FR = p["kt"], p["FR"]
        if self.law == "memoryless":
            return ca.if_else(ca.fabs(u) < FR / kt, kt * u, FR * ca.sign(ud))
        return kt * (u - w[0])

    def internal_rhs(self, u, ud, w, p):
        if self.law == "memoryless":
            return ca.SX(0, 1)
        F = p["kt"] * (u - w[0])
        if self.law == "smoothed":
            f = F / p["FR"]
            n = 2.0 + 1.0 / p["eps"]
            # |f|^n as (f^2)^(n/2); the 1e-300 keeps d/d(eps) finite at f = 0 (0 * log(1e-300) = 0)
            return ca.if_else(ud * f > 0, ud, 0.0) * (f * f + 1e-300) ** (0.5 * n)
        slipping = ca.logic_and(ca.fabs(F) >= p["FR"], F * ud > 0)
        return ca.if_else(slipping, ud, 0.0)

    def periodic_force(self, U, Ud, p):
        """Hysteretic law: return mapping (elastic predictor kt (u - w), corrector: clip to +-FR,
        slider w = u - F / kt) marched over two periods from w = 0; the second period's forces
        are returned, by when the loop has settled (one period of loading suffices for the
        Jenkins element). Memoryless law: sample by sample. The smoothed law is meant for
        collocation (HB uses the exact hysteretic AFT instead) and raises ParameterError."""
        if self.law == "memoryless":
            return super().periodic_force(U, Ud, p)
        if self.law == "smoothed":
            raise ParameterError("harmonic balance of the smoothed elasto-slip law is not provided: the AFT of the "
                                 "hysteretic law is exact, use ElastoSlipJoint('hysteretic') for HB")
        kt, FR = p["kt"], p["FR"]
        F = jenkins_march([U[i] for i in range(U.shape[0])], kt, FR, ca.SX(0.0), 2,
                          lambda f: ca.fmin(ca.fmax(f, -FR), FR))
        return ca.vertcat(*F)

    def linear_stiffness(self, p):
        return p["kt"]

    def linear_damping(self, p):
        return ca.SX(0.0)

    def describe(self) -> str:
        return f"ElastoSlipJoint(law={self.law!r})"  # eps, for the smoothed law, is a model parameter


def jenkins_march(u, kt, FR, w0, periods: int, clip) -> list:
    """Return mapping of the Jenkins element along the deflection samples ``u`` of one period:
    per sample the elastic predictor F = kt (u_i - w), the corrector F <- clip(F) to [-FR, FR],
    the slider w = u_i - F / kt; ``periods`` passes from w = w0, the forces of the last returned
    (the loop has settled after one period of loading). Symbolic (CasADi, ``clip`` with
    fmin/fmax) for the AFT, numeric for :func:`casquealer.jenkins.jenkins_force_samples`."""
    w, F = w0, []
    for _ in range(max(1, int(periods))):
        F = []
        for ui in u:
            f = clip(kt * (ui - w))
            w = ui - f / kt
            F.append(f)
    return F


class CoulombSlider(Joint):
    """Pure Coulomb slider of threshold FR: the elasto-slip joint's limit kt -> infinity (paper
    Sec. 3.2, a differential inclusion of Filippov type).

    F = FR sgn(u') while it slides; it sticks rigidly (u' = 0) while |F| < FR. Only its
    one-harmonic describing function is used (HB {1} with ``forces="describing"``: k_eq = 0,
    k_diss = 4 FR / (pi A), the limit of the Jenkins element's): it has no linearisation (stuck,
    it is a rigid constraint), so linear stability and Hopf points raise ParameterError, and
    :meth:`force` (FR sgn(u'), without the stick phase) is not a model for time integration.
    """

    param_defaults = {"FR": 5.0}
    positive_params = ("FR",)
    smooth = False

    def force(self, u, ud, w, p):
        return p["FR"] * ca.sign(ud)

    def linear_stiffness(self, p):
        raise ParameterError("a Coulomb slider has no linearisation (it sticks rigidly): use the elasto-slip "
                             "joint for linear stability")

    linear_damping = linear_stiffness

    def describe(self) -> str:
        return "CoulombSlider()"

