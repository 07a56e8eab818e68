"""The 3-DOF minimal brake model with one joint (paper Sec. 2.1, Appendix A and B).

DOFs q = [x, y, z]; the friction module (x, y) is coupled to the substructure z through a
joint acting along a = [cos(alpha), sin(alpha), 1]:

    M = diag(M, M, m),  D = diag(dx, dy, dz),  G = 0,  f_ext = [0, -F_stat, 0]
    K = [[kx, -ky*mu/2, 0], [-ky*mu/2, ky, 0], [0, 0, kz]]
    N = [[0, -ky*mu/2, 0], [ky*mu/2, 0, 0], [0, 0, 0]]

Sign convention: the joint deflection is u = a . q = cos(alpha) x + sin(alpha) y + z and the
joint force enters as a * F(u, u'). The paper's eq. (5) writes the strain as
-(cos(alpha) x + sin(alpha) y) + z; the map z -> -z carries one convention into the other and
leaves eigenvalues, amplitudes and |u| unchanged.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from casquealer.models.joints.base import Joint
from casquealer.models.joints.laws import joint_from_record, paper_joint
from casquealer.models.joints.polynomial import PolynomialJoint
from casquealer.models.mechanical import JointAttachment, MechanicalModel

if TYPE_CHECKING:
    from casquealer.models.embedded_brake import EmbeddedBrakeModel

#: Table B.1 of the paper (units N, mm, kg, s); joint parameters live on the joints.
TABLE_B1 = {
    "M": 1.0, "m": 1.0,
    "kx": 11.0, "ky": 20.0, "kz": 100.0,
    "dx": 0.02, "dy": 0.02, "dz": 0.02,
    "mu": 0.65, "F_stat": 0.0, "alpha": 0.7853981633974483,  # pi/4
}


class BrakeModel(MechanicalModel):
    """Minimal brake model of paper eq. (3) with one joint.

    Parameters
    ----------
    joint : Joint
        A :class:`~casquealer.joints.PolynomialJoint` or :class:`~casquealer.joints.ElastoSlipJoint`
        (or any other :class:`~casquealer.joints.Joint`).
    **overrides
        Parameter values by name (Table B.1 names: M, m, kx, ky, kz, dx, dy, dz, mu, F_stat,
        alpha, and the joint's: kln, knl, dln or kt, FR).
    """

    dof_names = ["x", "y", "z"]
    base_params = TABLE_B1
    base_positive = ("M", "m")
    base_nonnegative = ("dx", "dy", "dz", "mu")

    def __init__(self, joint: Joint | None = None, **overrides: float):
        self.joint = PolynomialJoint() if joint is None else joint
        super().__init__(**overrides)

    @classmethod
    def paper(cls, joint: str = "polynomial", **overrides: float) -> "BrakeModel":
        """The paper's set-up (Table B.1) with ``"polynomial"`` or ``"elasto-slip"`` joint.

        ``"elasto-slip"`` is the hysteretic Jenkins element; ``"elasto-slip-memoryless"`` is
        eq. (2) of the paper as printed.
        """
        return cls(paper_joint(joint), **overrides)

    @classmethod
    def embedded(cls, n: int = 1000, coupling: float = 1e4, joint: str | Joint = "polynomial",
                 **overrides: float) -> "EmbeddedBrakeModel":
        """The paper's brake module embedded in a flexible substructure of n DOFs, as a
        :class:`~casquealer.models.matrix_model.MatrixModel` (:class:`EmbeddedBrakeModel`): the
        substructure DOF z becomes a chain of n - 2 masses whose end-to-end stiffness is
        ``coupling``; as ``coupling`` grows the chain moves rigidly and the standalone model (and its
        Hopf points) is recovered. Parameters kx and mu (structural) and the joint's."""
        from casquealer.models.embedded_brake import EmbeddedBrakeModel

        return EmbeddedBrakeModel(n, coupling, paper_joint(joint) if isinstance(joint, str) else joint, **overrides)

    def _replace_joints(self, replace):
        self.joint = replace(self.joint)

    def _attachments(self):
        return [JointAttachment(self.joint, lambda p: ca.vertcat(ca.cos(p["alpha"]), ca.sin(p["alpha"]), 1.0))]

    def mass_matrix(self, p):
        return ca.diag(ca.vertcat(p["M"], p["M"], p["m"]))

    def damping_matrix(self, p):
        return ca.diag(ca.vertcat(p["dx"], p["dy"], p["dz"]))

    def stiffness_matrix(self, p):
        kx, ky, kz, mu = p["kx"], p["ky"], p["kz"], p["mu"]
        K = ca.SX(3, 3)
        K[0, 0], K[0, 1], K[1, 0], K[1, 1], K[2, 2] = kx, -ky * mu / 2, -ky * mu / 2, ky, kz
        N = ca.SX(3, 3)
        N[0, 1], N[1, 0] = -ky * mu / 2, ky * mu / 2
        return K + N

    def external_force(self, p):
        return ca.vertcat(0.0, -p["F_stat"], 0.0)

    def describe(self) -> str:
        return f"BrakeModel({self.joint.describe()}, " + ", ".join(f"{k}={v:g}" for k, v in self.params.items()) + ")"

    def record(self) -> dict:
        return dict(super().record(), joint=self.joint.record())

    @classmethod
    def from_record(cls, record: dict) -> "BrakeModel":
        return cls(joint_from_record(record["joint"]), **record.get("params", {}))

