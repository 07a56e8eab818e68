"""Van der Pol oscillator x'' - mu (1 - x^2) x' + x = 0 as a one-DOF mechanical model.

It proves that the solvers are not brake-specific: M = 1, C = -mu (negative damping, the
self-excitation), K = 1, and the nonlinear force mu x^2 x' is a "joint" along a = [1].
The equilibrium x = 0 has eigenvalues mu/2 +- i sqrt(1 - mu^2/4): a Hopf point at mu = 0.
For mu = 1 the limit cycle has period 6.663286859... (literature value).
"""

from __future__ import annotations

import casadi as ca

from .joints import Joint
from .mechanical import JointAttachment, MechanicalModel

__all__ = ["VanDerPol"]


class VanDerPolDamping(Joint):
    """The Van der Pol nonlinearity F = mu u^2 u' (no linear part)."""

    param_defaults: dict[str, float] = {}

    def force(self, u, ud, w, p):
        return p["mu"] * u**2 * ud

    def linear_stiffness(self, p):
        return ca.SX(0.0)

    def linear_damping(self, p):
        return ca.SX(0.0)


class VanDerPol(MechanicalModel):
    """Van der Pol oscillator with parameter ``mu`` (default 1)."""

    dof_names = ["x"]
    base_params = {"mu": 1.0}

    def _attachments(self):
        return [JointAttachment(VanDerPolDamping(), lambda p: ca.SX(1.0), name="vdp")]

    def mass_matrix(self, p):
        return ca.SX(1.0)

    def damping_matrix(self, p):
        return -p["mu"] * ca.SX.eye(1)

    def stiffness_matrix(self, p):
        return ca.SX.eye(1)
