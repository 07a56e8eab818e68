"""Matrix models: a linear structure given by sparse matrices of any size n, with a few joints.

Paper eq. (3), M q'' + (D + G) q' + (K + N) q + sum_j a_j F_j(a_j . q, a_j . q') = f_ext, with the
matrices given numerically (scipy sparse, or files: :mod:`casquealer.models.matrix_files`) as a
finite-element code exports them, and each joint attached through a connection vector a_j (or a
pair of DOFs, a_j = e_i - e_k, or one DOF tied to the ground, a_j = e_i) with any joint law of
:mod:`casquealer.models.joints`. Friction coupling is part of K + N (the circulatory N).

Parameters. The joints' parameters (kln, knl, ...) act through their force laws. Structural
parameters act affinely: every matrix is given at the parameters' default values p_bar, with its
derivatives dX/dp_i, so X(p) = X + sum_i (p_i - p_bar_i) dX/dp_i (a stiffness scaled by a design
variable, a friction coefficient in N).

The model is a :class:`~casquealer.models.mechanical.MechanicalModel`: linear stability, HB,
collocation and Floquet accept it as they accept the 3-DOF brake. The symbolic first-order form
(collocation, shooting, simulation, monodromy, dense eigenvalues) is built only up to
:attr:`MatrixModel.symbolic_limit` DOFs (``benchmarks/bench_matrix_models.py`` measures why);
above it the sparse numeric pieces serve the condensed harmonic balance
(:mod:`casquealer.periodic.hb.condensed`) and the complex eigenvalue analysis
(:mod:`casquealer.equilibria.complex_eigenvalues`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.core.system import ParamSymbols, shared_cached
from casquealer.models.joints.base import Joint
from casquealer.models.joints.laws import joint_from_record
from casquealer.models.matrix_files import MATRIX_NAMES, as_sparse, checked_matrices, read_manifest, write_manifest
from casquealer.models.mechanical import JointAttachment, MechanicalModel

__all__ = ["MatrixJoint", "MatrixModel", "SYMBOLIC_LIMIT", "sparse_to_dm"]

#: largest number of DOFs for which the symbolic first-order model is built (see the module docstring)
SYMBOLIC_LIMIT = 200


def sparse_to_dm(A: sp.spmatrix) -> ca.DM:
    """A CasADi DM with the sparsity of the scipy matrix A."""
    A = sp.csc_matrix(A)
    A.sort_indices()
    return ca.DM(ca.Sparsity(A.shape[0], A.shape[1], A.indptr.tolist(), A.indices.tolist()), A.data.tolist())


@dataclass(frozen=True)
class MatrixJoint:
    """A joint of a matrix model: its law and where it acts.

    Parameters
    ----------
    joint : Joint
        Any joint law (:class:`~casquealer.models.joints.polynomial.PolynomialJoint`, ...).
    connection : int, (int, int), (int, None), or a vector of length n
        The DOF tied to the ground (u = q_i), a tuple of two DOFs (u = q_i - q_k), or the connection
        vector a (u = a . q; a list, an array or a scipy sparse vector).
    name : str
    """

    joint: Joint
    connection: Any
    name: str = "joint"

    def vector(self, n: int) -> sp.csc_matrix:
        """The connection vector a as an n x 1 sparse column."""
        c = self.connection
        if not isinstance(c, (int, np.integer, tuple)):
            a = as_sparse(c, f"connection of {self.name}")
            if a.shape == (1, n):
                a = a.T
            if a.shape != (n, 1):
                raise ParameterError(f"connection vector of {self.name} has shape {a.shape}, the model {n} DOFs")
            if not np.all(np.isfinite(a.data)):
                raise ParameterError(f"connection vector of {self.name} has non-finite entries")
            if a.nnz == 0 or not np.any(a.data):
                raise ParameterError(f"connection vector of {self.name} is zero")
            return sp.csc_matrix(a)
        pair = [c] if isinstance(c, (int, np.integer)) else list(c)
        rows, vals = [], []
        for k, (i, s) in enumerate(zip(pair, (1.0, -1.0))):
            if i is None and k == 1:
                continue
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= int(i) < n:
                raise ParameterError(f"joint {self.name}: DOF {i!r} is not an index in 0..{n - 1}")
            rows.append(int(i))
            vals.append(s)
        if len(rows) == 2 and rows[0] == rows[1]:
            raise ParameterError(f"joint {self.name}: the pair of DOFs must be two different DOFs, got {pair}")
        return sp.csc_matrix((vals, (rows, [0] * len(rows))), shape=(n, 1))


class MatrixModel(MechanicalModel):
    """A structure of sparse M, D, G, K, N (any size n) with joints (module docstring).

    Parameters
    ----------
    M, K : sparse matrix or array (n x n)
        Mass (symmetric, positive diagonal) and stiffness at the default parameter values.
    D, G, N : optional
        Damping, gyroscopic and circulatory matrices (default zero).
    joints : sequence of MatrixJoint
    derivatives : mapping, optional
        ``{param: {"K": dK/dparam, ...}}``: the structural parameters and the matrices they act on.
    defaults : mapping, optional
        ``{param: value}``: the values at which the matrices are given (one per structural parameter).
    f_ext : array (n,), optional
        Static load.
    dof_names : sequence of str, optional
        Default ``q0, q1, ...``.
    **overrides
        Parameter values (structural or joint parameters).
    """

    base_nonnegative = ()
    #: largest n of the symbolic first-order model (collocation, shooting, Floquet, dense eigenvalues)
    symbolic_limit = SYMBOLIC_LIMIT

    def __init__(self, M, K, D=None, G=None, N=None, joints: Sequence[MatrixJoint] = (), *,
                 derivatives: Mapping[str, Mapping[str, Any]] | None = None,
                 defaults: Mapping[str, float] | None = None, f_ext=None,
                 dof_names: Sequence[str] | None = None, **overrides: float):
        mats = checked_matrices({"M": M, "D": D, "G": G, "K": K, "N": N})
        n = mats["M"].shape[0]
        self._mats = mats
        derivatives, defaults = dict(derivatives or {}), dict(defaults or {})
        if set(derivatives) != set(defaults):
            raise ParameterError(f"every structural parameter needs its derivatives and its default value: "
                                 f"derivatives of {sorted(derivatives)}, defaults of {sorted(defaults)}")
        self._derivs: dict[str, dict[str, sp.csc_matrix]] = {}
        for p, dm in derivatives.items():
            own = {}
            for name, X in dm.items():
                if name not in MATRIX_NAMES:
                    raise ParameterError(f"derivative of {name!r} w.r.t. {p!r}: not one of {', '.join(MATRIX_NAMES)}")
                A = as_sparse(X, f"d{name}/d{p}")
                if A.shape != (n, n) or not np.all(np.isfinite(A.data)):
                    raise ParameterError(f"d{name}/d{p} must be a finite {n} x {n} matrix, got shape {A.shape}")
                if name == "M" and A.nnz and abs(A - A.T).max() > 1e-10 * abs(A).max():
                    raise ParameterError(f"dM/d{p} must be symmetric")
                own[name] = A
            self._derivs[p] = own
        self.base_params = {p: float(v) for p, v in defaults.items()}
        self.dof_names = [f"q{i}" for i in range(n)] if dof_names is None else [str(d) for d in dof_names]
        if len(self.dof_names) != n or len(set(self.dof_names)) != n:
            raise ParameterError(f"dof_names must be {n} distinct names, got {len(self.dof_names)}")
        if f_ext is None:
            self._f_ext = np.zeros(n)
        else:
            self._f_ext = np.asarray(f_ext, float).ravel()
            if self._f_ext.shape != (n,) or not np.all(np.isfinite(self._f_ext)):
                raise ParameterError(f"f_ext must be {n} finite values")
        self._matrix_joints = list(joints)
        for j in self._matrix_joints:
            if not isinstance(j, MatrixJoint):
                raise ParameterError(f"joints must be MatrixJoint(joint, connection), got {j!r}")
            clash = set(j.joint.param_defaults) & set(self.base_params)
            if clash:
                raise ParameterError(f"parameter names {sorted(clash)} are both structural and of joint {j.name}")
        self._vectors = [j.vector(n) for j in self._matrix_joints]
        self._source: str | None = None
        super().__init__(**overrides)

    # -- construction from files ---------------------------------------------------------------------
    @classmethod
    def load(cls, manifest: str, **overrides: float) -> "MatrixModel":
        """The model of a JSON manifest (:func:`~casquealer.models.matrix_files.read_manifest`)."""
        spec = read_manifest(manifest)
        joints = []
        for i, j in enumerate(spec["joints"]):
            law = dict(j)
            where = law.pop("vector", None)
            if where is None:
                where = law.pop("dofs", law.pop("dof", None))
            else:
                law.pop("dofs", None)
            if where is None:
                raise CasquealerError(f"{manifest!r}: joint {i} needs dofs (one DOF or a pair) or vector")
            if isinstance(where, list):
                where = tuple(where)
            name = law.pop("name", f"joint{i}" if len(spec["joints"]) > 1 else "joint")
            joints.append(MatrixJoint(joint_from_record({"law": law.pop("law", None), **law}), where, name))
        model = cls(**spec["matrices"], joints=joints, derivatives=spec["derivatives"], defaults=spec["defaults"],
                    f_ext=spec["f_ext"], dof_names=spec["dof_names"], **{**spec["params"], **overrides})
        model._source = spec["source"]
        return model

    def save(self, folder) -> str:
        """Write the model as files (``.npz`` matrices and a ``model.json`` manifest, which
        :meth:`load` and ``casquealer cea`` read) with the current parameter values; returns the
        manifest's path."""
        joints = [dict(j.joint.record(), name=j.name, vector=a) for j, a in zip(self._matrix_joints, self._vectors)]
        path = write_manifest(folder, self._mats, joints, self.params, self._derivs, self.base_params, self._f_ext,
                              self.dof_names if self.n <= 1000 else None)
        return str(path)

    def with_joints(self, replace) -> "MatrixModel":
        """The same model with every joint j replaced by ``replace(j)`` (see
        :meth:`MechanicalModel.with_joints`); the matrices are shared."""
        new = copy.copy(self)
        new.__dict__ = {k: v for k, v in self.__dict__.items() if k not in ("_shared", "_values", "attachments")}
        new._replace_joints(replace)
        MechanicalModel.__init__(new, **self.params)
        return new

    def _replace_joints(self, replace) -> None:
        self._matrix_joints = [MatrixJoint(replace(j.joint), j.connection, j.name) for j in self._matrix_joints]

    def _attachments(self):
        out = []
        for j, a in zip(self._matrix_joints, self._vectors):
            out.append(JointAttachment(j.joint, lambda p, a=a: ca.SX(sparse_to_dm(a)), j.name))
        return out

    # -- numeric sparse pieces --------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of DOFs."""
        return self._mats["M"].shape[0]

    @property
    def structural_params(self) -> list[str]:
        """Parameters acting on the matrices (affinely)."""
        return list(self._derivs)

    def sparse_matrices(self, **overrides: float) -> dict[str, sp.csc_matrix]:
        """M, D, G, K, N at the current (or overridden) parameter values, as CSC matrices."""
        vals = dict(self.params, **overrides)
        out = {}
        for name in MATRIX_NAMES:
            X = self._mats[name]
            for p, dm in self._derivs.items():
                if name in dm and vals[p] != self.base_params[p]:
                    X = X + (float(vals[p]) - self.base_params[p]) * dm[name]
            out[name] = sp.csc_matrix(X)
        return out

    def derivative_matrices(self, param: str) -> dict[str, sp.csc_matrix]:
        """dX/dparam of the matrices a structural parameter acts on (empty for a joint parameter)."""
        self.param_index(param)
        return dict(self._derivs.get(param, {}))

    @property
    def connections(self) -> sp.csc_matrix:
        """Connection vectors a_j as columns (n x n_joints)."""
        if not self._vectors:
            return sp.csc_matrix((self.n, 0))
        return sp.csc_matrix(sp.hstack(self._vectors))

    @property
    def static_load(self) -> np.ndarray:
        """f_ext (n,)."""
        return self._f_ext.copy()

    @property
    def joint_dofs(self) -> np.ndarray:
        """Indices of the DOFs the joints act on (sorted): where amplitudes are measured."""
        A = self.connections
        return np.unique(A.nonzero()[0]) if A.nnz else np.zeros(0, int)

    @property
    def measured_dofs(self) -> list[str]:
        """Names of the DOFs whose amplitudes a branch records (the joints' DOFs; all for small n)."""
        if self.n <= self.symbolic_limit:
            return list(self.dof_names)
        return [self.dof_names[i] for i in self.joint_dofs]

    @shared_cached
    def _joint_linear_function(self) -> ca.Function:
        p = self.psym
        k = ca.vertcat(*[ca.SX(att.joint.linear_stiffness(p)) for att in self.attachments]) if self.attachments \
            else ca.SX(0, 1)
        d = ca.vertcat(*[ca.SX(att.joint.linear_damping(p)) for att in self.attachments]) if self.attachments \
            else ca.SX(0, 1)
        return ca.Function("joint_linear", [self.p], [k, d])

    def linear_pieces(self, **overrides: float) -> dict[str, sp.csc_matrix]:
        """M, C_lin = D + G + sum_j d_lin,j a_j a_j^T and K_lin = K + N + sum_j k_lin,j a_j a_j^T of the
        joints linearised about u = 0 (paper Sec. 2.2), as CSC matrices."""
        S = self.sparse_matrices(**overrides)
        k, d = (np.asarray(v, float).ravel() for v in self._joint_linear_function(self.param_vector(**overrides)))
        A = self.connections
        return {"M": S["M"], "C": sp.csc_matrix(S["D"] + S["G"] + A @ sp.diags(d) @ A.T),
                "K": sp.csc_matrix(S["K"] + S["N"] + A @ sp.diags(k) @ A.T)}

    # -- the symbolic pieces of a MechanicalModel (small n) -------------------------------------------------
    def _sx(self, name: str, p: ParamSymbols) -> ca.SX:
        X = ca.SX(sparse_to_dm(self._mats[name]))
        for par, dm in self._derivs.items():
            if name in dm:
                X = X + (p[par] - self.base_params[par]) * ca.SX(sparse_to_dm(dm[name]))
        return X

    def mass_matrix(self, p):
        return self._sx("M", p)

    def damping_matrix(self, p):
        return self._sx("D", p) + self._sx("G", p)

    def stiffness_matrix(self, p):
        return self._sx("K", p) + self._sx("N", p)

    def external_force(self, p):
        return ca.SX(ca.DM(self._f_ext))

    def check_symbolic(self, what: str = "the symbolic first-order model") -> None:
        """Raise a CasquealerError when n exceeds :attr:`symbolic_limit`."""
        if self.n > self.symbolic_limit:
            raise CasquealerError(
                f"{what} of a matrix model is built only up to {self.symbolic_limit} DOFs (this one has {self.n}): "
                f"collocation, shooting, simulation, monodromy and dense eigenvalues are for small models; use "
                f"cq.HarmonicBalance (condensed onto the joints) and cq.complex_eigenvalues / cq.cea_hopf_points")

    def _mass_inverse(self, p: ParamSymbols):
        """(kind, value): the mass matrix's inverse where M is constant (diagonal: its reciprocals)."""
        if any("M" in dm for dm in self._derivs.values()):
            return "solve", self.mass_matrix(p)
        M = self._mats["M"]
        if (M - sp.diags(M.diagonal())).nnz == 0 or not np.any((M - sp.diags(M.diagonal())).data):
            return "diag", ca.DM(1.0 / M.diagonal())
        return "dense", ca.DM(np.linalg.inv(M.toarray()))

    def _apply_mass_inverse(self, kind, Minv, force):
        if kind == "solve":
            return ca.solve(Minv, force)
        if kind == "diag":
            return force * Minv
        return ca.mtimes(Minv, force)

    def mass_solve(self, force: ca.SX, p: ParamSymbols) -> ca.SX:
        """M^{-1} force with the inverse kept (diagonal or dense) instead of a symbolic solve."""
        kind, Minv = self._mass_inverse(p)
        return self._apply_mass_inverse(kind, Minv, force)

    def _build_rhs(self, y, p):
        self.check_symbolic()
        return super()._build_rhs(y, p)

    @shared_cached
    def _linearization(self) -> ca.Function:
        self.check_symbolic("the dense linearisation")
        n = self.n
        M, C, K = self.linear_matrices_expr(self.psym)
        kind, Minv = self._mass_inverse(self.psym)
        lower = ca.horzcat(-self._apply_mass_inverse(kind, Minv, K), -self._apply_mass_inverse(kind, Minv, C))
        A = ca.vertcat(ca.horzcat(ca.SX(n, n), ca.SX.eye(n)), lower)
        return ca.Function("A_lin", [self.p], [A], ["p"], ["A"])

    # -- description -----------------------------------------------------------------------------------------
    def describe(self) -> str:
        joints = ", ".join(f"{j.name}: {j.joint.describe()}" for j in self._matrix_joints)
        vals = ", ".join(f"{k}={v:g}" for k, v in self.params.items())
        return f"{type(self).__name__}(n={self.n}, joints=[{joints}], {vals})"

    def record(self) -> dict:
        rec = super().record()
        if self._source is not None:
            rec["source"] = self._source
        return rec

    @classmethod
    def from_record(cls, record: dict) -> "MatrixModel":
        if record.get("source") is None:
            raise CasquealerError("a matrix model given as matrices cannot be rebuilt from a file: give the model "
                                  "(e.g. Branch.load(path, model=...)), or build it from a manifest (MatrixModel.load)")
        return cls.load(record["source"], **record.get("params", {}))
