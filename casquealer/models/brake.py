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

import math

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casquealer.core.errors import ParameterError
from casquealer.models.joints.base import Joint
from casquealer.models.joints.laws import joint_from_record, paper_joint
from casquealer.models.joints.polynomial import PolynomialJoint
from casquealer.models.matrix_model import MatrixJoint, MatrixModel
from casquealer.models.mechanical import JointAttachment, MechanicalModel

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


class EmbeddedBrakeModel(MatrixModel):
    """The 3-DOF brake module of paper Sec. 2.1 embedded in a chain of n structural DOFs.

    DOFs q = [x, y, z_1, ..., z_N], N = n - 2. The friction module (x, y; masses M, stiffness and
    friction coupling K + N of Table B.1, dampers dx, dy) is joined to the substructure node z_1 by
    the joint along a = cos(alpha) e_x + sin(alpha) e_y + e_{z_1}. The substructure of the paper
    (mass m, spring kz to the ground, damper dz) becomes a chain of N masses m/N joined by springs
    (N - 1) * coupling (the chain's end-to-end stiffness is ``coupling``), each with a damper dz/N to
    the ground, and the spring kz grounds the far node z_N. With coupling -> infinity the chain
    moves as one rigid mass m on kz: the standalone :class:`BrakeModel` (n = 3 is that model
    exactly). Structural parameters kx and mu act affinely on K and N; alpha, ky, kz and the masses
    are fixed at their Table B.1 values (or given once as keyword arguments of the constructor).

    Parameters
    ----------
    n : int
        Number of DOFs (>= 3).
    coupling : float
        End-to-end stiffness of the substructure chain (N mm^-1).
    joint : Joint
    **overrides
        Values of kx, mu, the joint parameters; and (fixed) M, m, ky, kz, dx, dy, dz, alpha.
    """

    FIXED = ("M", "m", "ky", "kz", "dx", "dy", "dz", "alpha")

    def __init__(self, n: int = 1000, coupling: float = 1e4, joint: Joint | None = None, **overrides: float):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
            raise ParameterError(f"n must be a whole number >= 3, got {n!r}")
        coupling = float(coupling)
        if not math.isfinite(coupling) or coupling <= 0:
            raise ParameterError(f"coupling must be a positive stiffness, got {coupling!r}")
        fixed = {k: float(overrides.pop(k, TABLE_B1[k])) for k in self.FIXED}
        if overrides.pop("F_stat", 0.0):
            raise ParameterError("the embedded brake model has no static load (F_stat = 0)")
        self.n_structure, self.coupling, self.fixed = int(n), coupling, fixed
        self.joint = PolynomialJoint() if joint is None else joint
        nc = int(n) - 2
        M_, m, ky, kz = fixed["M"], fixed["m"], fixed["ky"], fixed["kz"]
        kx, mu = TABLE_B1["kx"], TABLE_B1["mu"]
        kappa = coupling * (nc - 1)
        mass = np.r_[M_, M_, np.full(nc, m / nc)]
        damp = np.r_[fixed["dx"], fixed["dy"], np.full(nc, fixed["dz"] / nc)]
        main = np.r_[kx, ky, np.zeros(nc)]
        if nc > 1:
            main[2:] += 2 * kappa
            main[2] -= kappa
            main[-1] -= kappa
        main[-1] += kz
        off = np.r_[-ky * mu / 2, 0.0, np.full(nc - 1, -kappa)]
        K = sp.diags([off, main, off], [-1, 0, 1], shape=(n, n), format="csc")
        Nc = sp.csc_matrix(([-ky * mu / 2, ky * mu / 2], ([0, 1], [1, 0])), shape=(n, n))
        dK_dmu = sp.csc_matrix(([-ky / 2, -ky / 2], ([0, 1], [1, 0])), shape=(n, n))
        dN_dmu = sp.csc_matrix(([-ky / 2, ky / 2], ([0, 1], [1, 0])), shape=(n, n))
        dK_dkx = sp.csc_matrix(([1.0], ([0], [0])), shape=(n, n))
        a = sp.csc_matrix(([math.cos(fixed["alpha"]), math.sin(fixed["alpha"]), 1.0], ([0, 1, 2], [0, 0, 0])),
                          shape=(n, 1))
        names = ["x", "y"] + (["z"] if nc == 1 else [f"z{i + 1}" for i in range(nc)])
        super().__init__(sp.diags(mass, format="csc"), K, D=sp.diags(damp, format="csc"), N=Nc,
                         joints=[MatrixJoint(self.joint, a, "joint")],
                         derivatives={"kx": {"K": dK_dkx}, "mu": {"K": dK_dmu, "N": dN_dmu}},
                         defaults={"kx": kx, "mu": mu}, dof_names=names, **overrides)

    def _replace_joints(self, replace):
        super()._replace_joints(replace)
        self.joint = self._matrix_joints[0].joint

    def describe(self) -> str:
        vals = ", ".join(f"{k}={v:g}" for k, v in self.params.items())
        return f"EmbeddedBrakeModel(n={self.n}, coupling={self.coupling:g}, {self.joint.describe()}, {vals})"

    def record(self) -> dict:
        return {"class": type(self).__name__, "n": self.n, "coupling": self.coupling, "joint": self.joint.record(),
                "fixed": dict(self.fixed), "params": self.params}

    @classmethod
    def from_record(cls, record: dict) -> "EmbeddedBrakeModel":
        return cls(int(record["n"]), float(record["coupling"]), joint_from_record(record["joint"]),
                   **record.get("fixed", {}), **record.get("params", {}))
