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

__all__ = ["Joint", "PolynomialJoint", "ElastoSlipJoint"]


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
    law : {"hysteretic", "memoryless"}
        ``"hysteretic"`` (default) is the Jenkins element: the slider position ``w`` is an
        internal state, F = kt*(u - w), |F| <= FR, and w moves (w' = u') only while the spring
        force sits at the threshold and is loaded further. ``"memoryless"`` is eq. (2) of the
        paper as printed: F = kt*u for |u| < FR/kt, F = FR*sgn(u') otherwise.

    Both laws linearise, about the unstrained stuck state, to stiffness kt and no damping,
    which is why the paper's linear results hold for this joint and the polynomial one alike.
    The non-smooth laws are written with ``if_else``; their AD derivatives are those of the
    active branch (exact almost everywhere).
    """

    param_defaults = {"kt": 10.0, "FR": 5.0}
    positive_params = ("kt", "FR")
    smooth = False
    linear_stiffness_param = "kt"
    laws = ("hysteretic", "memoryless")

    def __init__(self, law: str = "hysteretic"):
        if law not in self.laws:
            raise ParameterError(f"unknown elasto-slip law {law!r}; choose one of {', '.join(self.laws)}")
        self.law = law
        self.internal_names = ("w",) if law == "hysteretic" else ()

    def force(self, u, ud, w, p):
        kt, FR = p["kt"], p["FR"]
        if self.law == "memoryless":
            return ca.if_else(ca.fabs(u) < FR / kt, kt * u, FR * ca.sign(ud))
        return kt * (u - w[0])

    def internal_rhs(self, u, ud, w, p):
        if self.law == "memoryless":
            return ca.SX(0, 1)
        F = p["kt"] * (u - w[0])
        slipping = ca.logic_and(ca.fabs(F) >= p["FR"], F * ud > 0)
        return ca.if_else(slipping, ud, 0.0)

    def periodic_force(self, U, Ud, p):
        """Hysteretic law: return mapping (elastic predictor kt (u - w), corrector: clip to +-FR,
        slider w = u - F / kt) marched over two periods from w = 0; the second period's forces
        are returned, by when the loop has settled (one period of loading suffices for the
        Jenkins element). Memoryless law: sample by sample."""
        if self.law == "memoryless":
            return super().periodic_force(U, Ud, p)
        kt, FR = p["kt"], p["FR"]
        n = U.shape[0]
        w = ca.SX(0.0)
        out = []
        for sweep_ in range(2):
            for i in range(n):
                F = ca.fmin(ca.fmax(kt * (U[i] - w), -FR), FR)
                w = U[i] - F / kt
                if sweep_ == 1:
                    out.append(F)
        return ca.vertcat(*out)

    def linear_stiffness(self, p):
        return p["kt"]

    def linear_damping(self, p):
        return ca.SX(0.0)

    def describe(self) -> str:
        return f"ElastoSlipJoint(law={self.law!r})"
