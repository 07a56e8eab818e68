"""Second-order mechanical models M q'' + C q' + K q + f_nl(q, q') = f_ext with joints.

Paper eq. (3) with C = D + G and K = K + N. The nonlinear force is the sum over joints of
``a_j * F_j(u_j, u_j')`` with joint deflection u_j = a_j . q along the joint direction a_j,
which makes every joint passive. The first-order state is y = [q, q', w] with w the joints'
internal states (e.g. slider positions); y' = f(y, p) follows from the pieces above.

Solvers only use the pieces exposed here (mass, damping and stiffness matrices, external
force, joint directions and force laws), so any mechanical system with a few joints -- a
reduced finite-element model, a Van der Pol oscillator -- plugs in the same way.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from casquealer.core.errors import ParameterError
from casquealer.core.system import ParamSymbols, System, shared_cached
from casquealer.models.joints.base import Joint


@dataclass(frozen=True)
class JointAttachment:
    """A joint acting along a direction a(p) in DOF space (u = a . q, force a * F)."""

    joint: Joint
    direction: Callable[[ParamSymbols], ca.SX]
    name: str = "joint"


class MechanicalModel(System):
    """Base class of second-order models with joints.

    Subclasses set ``dof_names``, ``base_params`` and implement :meth:`mass_matrix`,
    :meth:`damping_matrix`, :meth:`stiffness_matrix`, :meth:`external_force` and
    :meth:`_attachments`, each taking the parameter symbols and returning SX.
    """

    dof_names: list[str]
    base_params: dict[str, float] = {}
    base_positive: tuple[str, ...] = ()
    base_nonnegative: tuple[str, ...] = ()

    def __init__(self, **overrides: float):
        self.attachments: list[JointAttachment] = list(self._attachments())
        replace = getattr(self, "_joint_replacement", None)
        if replace is not None:
            self.attachments = [JointAttachment(replace(a.joint), a.direction, a.name) for a in self.attachments]
        defaults = dict(self.base_params)
        positive, nonnegative = list(self.base_positive), list(self.base_nonnegative)
        for att in self.attachments:
            defaults.update(att.joint.param_defaults)
            positive.extend(att.joint.positive_params)
            nonnegative.extend(getattr(att.joint, "nonnegative_params", ()))
        self.param_defaults = defaults
        self.positive_params = tuple(positive)
        self.nonnegative_params = tuple(nonnegative)
        internal = [f"{att.name}.{w}" if len(self.attachments) > 1 else w
                    for att in self.attachments for w in att.joint.internal_names]
        self.state_names = list(self.dof_names) + [f"{d}_dot" for d in self.dof_names] + internal
        super().__init__(**overrides)

    def with_joints(self, replace: Callable[[Joint], Joint]) -> "MechanicalModel":
        """The same model with every joint j replaced by ``replace(j)`` (same class, directions and
        parameter values; parameters the new joints add take their defaults). It is a new symbolic
        model with caches of its own: build it once and derive parameter variants with
        :meth:`with_params` (e.g. :func:`casquealer.smoothing.smoothed` caches it)."""
        new = copy.copy(self)
        new.__dict__ = {k: v for k, v in self.__dict__.items() if not k.startswith("_")}
        new._replace_joints(replace)
        MechanicalModel.__init__(new, **self.params)
        return new

    def _replace_joints(self, replace: Callable[[Joint], Joint]) -> None:
        """Hook of :meth:`with_joints`: make :meth:`__init__` build the attachments with the new
        joints. Models that keep their joints as attributes (BrakeModel.joint) replace those."""
        self._joint_replacement = replace

    # -- pieces a subclass defines ------------------------------------------------------
    def mass_matrix(self, p: ParamSymbols) -> ca.SX:
        raise NotImplementedError

    def damping_matrix(self, p: ParamSymbols) -> ca.SX:
        """C = D + G (viscous damping plus gyroscopic)."""
        raise NotImplementedError

    def stiffness_matrix(self, p: ParamSymbols) -> ca.SX:
        """K + N (elastic stiffness plus circulatory, non-symmetric part from friction)."""
        raise NotImplementedError

    def external_force(self, p: ParamSymbols) -> ca.SX:
        return ca.SX.zeros(self.n_dof)

    def _attachments(self) -> Sequence[JointAttachment]:
        return ()

    # -- derived symbolic pieces -------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return len(self.dof_names)

    @property
    def n_internal(self) -> int:
        return sum(att.joint.n_internal for att in self.attachments)

    @property
    def joints(self) -> list[Joint]:
        return [att.joint for att in self.attachments]

    def dof_index(self, name: str) -> int:

        try:
            return self.dof_names.index(name)
        except ValueError:
            raise ParameterError(f"unknown degree of freedom {name!r}; known: {', '.join(self.dof_names)}") from None

    def joint_directions(self, p: ParamSymbols) -> ca.SX:
        """Matrix whose columns are the joint directions a_j, shape (n_dof, n_joints)."""
        if not self.attachments:
            return ca.SX(self.n_dof, 0)
        return ca.horzcat(*[ca.SX(att.direction(p)) for att in self.attachments])

    def _split_internal(self, w: ca.SX) -> list[ca.SX]:
        out, k = [], 0
        for att in self.attachments:
            n = att.joint.n_internal
            out.append(w[k:k + n])
            k += n
        return out

    def joint_forces(self, u: ca.SX, ud: ca.SX, w: ca.SX, p: ParamSymbols) -> ca.SX:
        """Joint forces F_j(u_j, u_j', w_j) for deflections u (column, one entry per joint)."""
        ws = self._split_internal(w)
        return ca.vertcat(*[att.joint.force(u[j], ud[j], ws[j], p) for j, att in enumerate(self.attachments)])

    def nonlinear_force(self, q: ca.SX, qd: ca.SX, w: ca.SX, p: ParamSymbols) -> ca.SX:
        """f_nl(q, q', w) = sum_j a_j F_j(a_j.q, a_j.q', w_j)."""
        if not self.attachments:
            return ca.SX.zeros(self.n_dof)
        A = self.joint_directions(p)
        return ca.mtimes(A, self.joint_forces(ca.mtimes(A.T, q), ca.mtimes(A.T, qd), w, p))

    def mass_solve(self, force: ca.SX, p: ParamSymbols) -> ca.SX:
        """M^{-1} force, the accelerations of eq. (3)."""
        M = self.mass_matrix(p)
        return ca.solve(M, force) if self.n_dof > 1 else force / M

    def _build_rhs(self, y, p):
        n = self.n_dof
        q, qd, w = y[:n], y[n:2 * n], y[2 * n:]
        force = self.external_force(p) - ca.mtimes(self.damping_matrix(p), qd) \
            - ca.mtimes(self.stiffness_matrix(p), q) - self.nonlinear_force(q, qd, w, p)
        parts = [qd, self.mass_solve(force, p)]
        if self.n_internal:
            A = self.joint_directions(p)
            u, ud = ca.mtimes(A.T, q), ca.mtimes(A.T, qd)
            ws = self._split_internal(w)
            parts += [att.joint.internal_rhs(u[j], ud[j], ws[j], p) for j, att in enumerate(self.attachments)]
        return ca.vertcat(*parts)

    @shared_cached
    def matrices(self) -> ca.Function:
        """CasADi function p -> (M, C, K, f_ext, A_joint), the linear pieces of eq. (3)."""
        p = self.psym
        return ca.Function(
            "matrices", [self.p],
            [ca.SX(self.mass_matrix(p)), ca.SX(self.damping_matrix(p)), ca.SX(self.stiffness_matrix(p)),
             ca.SX(self.external_force(p)), self.joint_directions(p)],
            ["p"], ["M", "C", "K", "f_ext", "a"])

    def numeric_matrices(self, **overrides: float) -> dict[str, np.ndarray]:
        """Numeric M, C, K, f_ext and joint directions at the current parameters."""
        out = self.matrices(p=self.param_vector(**overrides))
        return {k: np.asarray(v) if k in ("M", "C", "K", "a") else np.asarray(v).ravel() for k, v in out.items()}

    # -- linearisation -----------------------------------------------------------------------
    def linear_matrices_expr(self, p: ParamSymbols) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(M, C_lin, K_lin) with the joints replaced by their linearisation about u = 0."""
        M, C, K = self.mass_matrix(p), self.damping_matrix(p), self.stiffness_matrix(p)
        for att in self.attachments:
            a = ca.SX(att.direction(p))
            aa = ca.mtimes(a, a.T)
            K = K + aa * att.joint.linear_stiffness(p)
            C = C + aa * att.joint.linear_damping(p)
        return M, C, K

    @shared_cached
    def _linearization(self) -> ca.Function:
        n = self.n_dof
        M, C, K = self.linear_matrices_expr(self.psym)
        Minv = ca.inv(M)
        A = ca.blockcat([[ca.SX.zeros(n, n), ca.SX.eye(n)], [-ca.mtimes(Minv, K), -ca.mtimes(Minv, C)]])
        return ca.Function("A_lin", [self.p], [A], ["p"], ["A"])

    def linearization(self) -> ca.Function:
        """CasADi function p -> A (2n x 2n) of the mechanical states linearised about q = 0.

        Uses each joint's own k_lin and d_lin (paper Sec. 2.2: both joints add a stiffness
        k_lin); internal joint states are frozen (a stuck slider) and not part of A.
        """
        return self._linearization

    def joint_deflection(self, q: np.ndarray, **overrides: float) -> np.ndarray:
        """Joint deflections u_j = a_j . q for numeric displacements q (complex allowed)."""
        a = self.numeric_matrices(**overrides)["a"]
        return a.T @ np.asarray(q)
