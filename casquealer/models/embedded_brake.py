"""The paper's 3-DOF brake module embedded in a chain of n structural DOFs (``BrakeModel.embedded``),
a :class:`~casquealer.models.matrix_model.MatrixModel` (its own module so that importing the brake
model does not import scipy.sparse)."""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from casquealer.core.errors import ParameterError
from casquealer.models.brake import TABLE_B1
from casquealer.models.joints.base import Joint
from casquealer.models.joints.laws import joint_from_record
from casquealer.models.joints.polynomial import PolynomialJoint
from casquealer.models.matrix_model import MatrixJoint, MatrixModel

__all__ = ["EmbeddedBrakeModel"]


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
