"""Harmonic balance condensed onto the joints: large linear structures with a few nonlinear DOFs.

For a matrix model (:class:`~casquealer.models.matrix_model.MatrixModel`) the HB equations of paper
eq. (C.4), harmonic by harmonic in complex form (q(t) = Re sum_h q_h e^{i h omega t}, q_h = a_h - i b_h),

    H_h(omega) q_h + A f_h(u) = f_ext,h,   H_h(omega) = K + N - (h omega)^2 M + i h omega (D + G)

(eq. C.5; the paper prints m omega^2 M for (m omega)^2 M), are linear in the structural DOFs: with
the joint deflections u = A^T q as the unknowns, q_h = H_h^{-1} (f_ext,h - A f_h(u)) and

    r_h = u_h + R_h(omega) f_h(u) - A^T H_h^{-1} f_ext,h = 0,   R_h = A^T H_h(omega)^{-1} A,

a system of size (joints x coefficients) whatever n. The joint forces' coefficients f_h(u) come
from the AFT of the joint laws as in :mod:`casquealer.periodic.hb.equations` (CasADi, exact
derivatives in u, omega and the joint parameters); the receptances R_h from one sparse complex LU
of H_h per harmonic and evaluation (:class:`~casquealer.core.sparse_lu.SparseFactoriser`: banded
LAPACK for chain-like structures, SuperLU otherwise), with the exact derivatives

    dR_h/domega = -Y_h^T (dH_h/domega) Z_h,   dH_h/domega = -2 h^2 omega M + i h (D + G),
    dR_h/dp = -Y_h^T (dH_h/dp) Z_h   (a structural parameter, affine in the matrices),

Z_h = H_h^{-1} A and Y_h = H_h^{-T} A (the same LU). The constant term uses H_0 = K + N. Phase
condition and closures as the full HB. Stability: :mod:`casquealer.periodic.hb.condensed_hill`.
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casquealer.core.errors import CasquealerError, ConvergenceError, ParameterError
from casquealer.core.linear_solve import append_row, solve_linear
from casquealer.core.sparse_lu import SparseFactoriser
from casquealer.core.system import ParamSymbols
from casquealer.periodic.discretisation import PeriodicEquations
from casquealer.periodic.hb.equations import (
    FrequencyTail,
    coefficient_row,
    coefficients_from_samples,
    default_n_time,
    derivative_matrix,
    dft_matrices,
    fourier_basis,
    needs_constant,
    phase_normalised,
    positive_harmonics,
)
from casquealer.periodic.measures import N_MEASURE, signal_measures
from casquealer.periodic.orbit import PeriodicOrbit

__all__ = ["CondensedHBEquations", "CondensedResidual", "DynamicStiffness"]


class DynamicStiffness:
    """The structure of a matrix model at given parameter values: M, K + N, D + G and their
    derivatives stored on one common sparsity pattern, so that H_h(omega) is assembled by vector
    operations, and the last factorisations of H_h(omega) (module docstring)."""

    def __init__(self, model, values: dict):
        base = _aligned_structure(model)
        self.pattern, self.A, self.n = base["pattern"], model.connections, model.n
        self.factoriser = base["factoriser"]
        self.Ad = np.asarray(self.A.toarray(), float)
        k, c, m = base["K"].copy(), base["C"].copy(), base["M"].copy()
        for p, v in values.items():
            step = float(v) - model.base_params[p]
            if step:
                k += step * base["d"][p]["K"]
                c += step * base["d"][p]["C"]
                m += step * base["d"][p]["M"]
        self.k, self.c, self.m = k, c, m
        self.derivatives = base["d"]
        self.M, self.Cc = self.matrix(m), self.matrix(c)
        self._lus: dict = {}

    def matrix(self, data: np.ndarray) -> sp.csc_matrix:
        P = self.pattern
        return sp.csc_matrix((data, P.indices, P.indptr), shape=P.shape)

    def H_data(self, h: int, omega: float) -> np.ndarray:
        """The entries of H_h(omega) = K + N - (h omega)^2 M + i h omega (D + G) on the pattern (real
        for h = 0)."""
        if h == 0:
            return self.k
        hw = h * omega
        return (self.k - hw * hw * self.m) + 1j * hw * self.c

    def dH_dp(self, param: str, h: int, omega: float) -> sp.csc_matrix:
        """dH_h/dp = dK/dp + dN/dp - (h omega)^2 dM/dp + i h omega (dD/dp + dG/dp)."""
        d = self.derivatives[param]
        hw = h * omega
        return self.matrix((d["K"] - hw * hw * d["M"]) + 1j * hw * d["C"])

    def factor(self, h: int, omega: float):
        """The LU of H_h(omega) (real for h = 0, whatever omega); the last few are kept (a point's measures
        and stability reuse its own)."""
        key = (int(h), float(omega) if h else 0.0)
        if key not in self._lus:
            try:
                lu = self.factoriser.factor(self.H_data(h, omega))
            except RuntimeError as exc:
                raise ConvergenceError(f"condensed HB: the dynamic stiffness H_{h} is singular at omega = {omega:g} "
                                       f"({exc}): the linear structure without its joints resonates there") from None
            if len(self._lus) >= 8:
                self._lus.pop(next(iter(self._lus)))
            self._lus[key] = lu
        return self._lus[key]

    def solve(self, h: int, omega: float, B: np.ndarray, trans: str = "N") -> np.ndarray:
        """H_h(omega)^{-1} B (``trans="T"``: H_h^{-T} B). On a chain of very stiff springs and small
        masses (the embedded brake at n = 100 000: springs 1e9, masses 1e-5) the banded LU leaves
        residuals of about 1e-8 of the right-hand side, SuperLU about 1e-5 (measured); the corrector
        then reaches 1e-9, not always the default 1e-10 (README, matrix models)."""
        return self.factor(h, omega).solve(B, trans=trans)

    def dH_domega(self, h: int, omega: float, Z: np.ndarray) -> np.ndarray:
        """(dH_h/domega) Z."""
        if h == 0:
            return np.zeros_like(Z)
        return -2.0 * h * h * omega * (self.M @ Z) + 1j * h * (self.Cc @ Z)


def _aligned_structure(model) -> dict:
    """M, K + N, D + G and their derivatives as data arrays on one union sparsity pattern (built once
    per model structure)."""
    cache = model.structure_cache
    if "condensed_structure" not in cache:
        S = model.sparse_matrices(**{p: model.base_params[p] for p in model.structural_params})
        mats = {"M": S["M"], "K": S["K"] + S["N"], "C": S["D"] + S["G"]}
        derivs = {}
        for p in model.structural_params:
            d = model.derivative_matrices(p)
            z = sp.csc_matrix(S["M"].shape)
            derivs[p] = {"M": d.get("M", z), "K": d.get("K", z) + d.get("N", z), "C": d.get("D", z) + d.get("G", z)}
        union = sum(abs(X) for X in [*mats.values(), *(X for d in derivs.values() for X in d.values())])
        P = sp.csc_matrix(union)
        P.sort_indices()
        n = P.shape[0]
        cols = np.repeat(np.arange(n), np.diff(P.indptr))
        lin = cols.astype(np.int64) * n + P.indices

        def aligned(X):
            C = sp.coo_matrix(X)
            out = np.zeros(P.nnz)
            np.add.at(out, np.searchsorted(lin, C.col.astype(np.int64) * n + C.row), C.data)
            return out

        cache["condensed_structure"] = {"pattern": P, "factoriser": SparseFactoriser(P),
                                        **{k: aligned(X) for k, X in mats.items()},
                                        "d": {p: {k: aligned(X) for k, X in d.items()} for p, d in derivs.items()}}
    return cache["condensed_structure"]


class CondensedResidual:
    """The residual of the condensed HB in the form of the continuation engine (r, dense J)."""

    sparse = False
    has_data = True

    def __init__(self, equations: "CondensedHBEquations"):
        self.E = equations
        self.n = equations.n_x + 2
        self.m = equations.n_x + 1
        self.orbit_size = equations.n_x

    def evaluate(self, x: np.ndarray, data=None):
        return self.E.evaluate(np.asarray(x, float), data, jacobian=True)

    def residual(self, x: np.ndarray, data=None) -> np.ndarray:
        return self.E.evaluate(np.asarray(x, float), data, jacobian=False)[0]

    def solve_bordered(self, J, extra_rows: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        return solve_linear(append_row(J, np.ravel(extra_rows)), rhs)

    def tolerance_scale(self, x: np.ndarray) -> float:
        return max(1.0, float(np.max(np.abs(x[:self.orbit_size])))) if self.orbit_size else 1.0

    def ipopt_correct(self, *args, **kwargs):
        raise CasquealerError("the condensed HB is corrected by Newton's method (solver='newton'); IPOPT needs the "
                              "uncondensed HB (HarmonicBalance(..., condense=False))")


class CondensedHBEquations(FrequencyTail, PeriodicEquations):
    """HB of a matrix model condensed onto its joints (module docstring).

    Unknowns ``x = [joint coefficients, omega, param]``, the coefficients ordered as ``U[j, i]``
    (coefficient j = c0, a_h1, b_h1, ... of joint i), flattened row-major.

    Parameters
    ----------
    model : MatrixModel
    harmonics, constant, n_time, phase :
        As :class:`~casquealer.periodic.hb.equations.HBEquations`.
    phase_joint : int
        The joint of the ``phase="dof"`` condition and of a start's amplitude.
    param : str, optional
    """

    smooth_residual = True
    relative_tolerance = True
    model: Any  # a MatrixModel (not imported here: the models layer's class is duck-typed)
    method: Any

    def __init__(self, model, harmonics: Sequence[int] = (1,), constant: bool | None = None,
                 n_time: int | None = None, phase_joint: int = 0, phase: str = "integral",
                 param: str | None = None, method=None):
        if not hasattr(model, "connections"):
            raise CasquealerError("the condensed HB needs a matrix model (cq.MatrixModel)")
        if not model.attachments:
            raise CasquealerError("the condensed HB needs at least one joint")
        hs, has0 = positive_harmonics(harmonics)
        if constant is None:
            constant = needs_constant(model, has0, model.static_load)
        self.model, self.harmonics, self.constant = model, tuple(hs), bool(constant)
        self.n_joints = len(model.attachments)
        smooth = all(j.smooth for j in model.joints)
        self.n_time = int(n_time or default_n_time(hs, smooth))
        if self.n_time < 2 * max(hs) + 1:
            raise ParameterError(f"n_time = {self.n_time} cannot resolve harmonic {max(hs)} (needs > {2 * max(hs)})")
        if phase not in ("integral", "dof"):
            raise ParameterError(f"phase must be 'integral' or 'dof', got {phase!r}")
        self.phase, self.phase_dof = phase, int(phase_joint)
        if not 0 <= self.phase_dof < self.n_joints:
            raise ParameterError(f"phase joint {phase_joint!r} is not one of the {self.n_joints} joints")
        self.n_coef = (1 if self.constant else 0) + 2 * len(hs)
        self.n_x = self.n_coef * self.n_joints
        self.E, self.Ed, self.P = dft_matrices(self.harmonics, self.constant, self.n_time)
        if param is not None:
            model.param_index(param)
        self.param, self.method = param, method
        self._structure: tuple | None = None
        self.smooth_residual = smooth

    # -- bookkeeping ---------------------------------------------------------------------------------
    @property
    def n_coef_total(self) -> int:
        return self.n_x

    def coef_index(self, kind: str, h: int, joint: int) -> int:
        """Index in x of coefficient ``kind`` ('c', 'a' or 'b') of harmonic h of a joint."""
        return coefficient_row(kind, h, self.harmonics, self.constant) * self.n_joints + joint

    def coefficients(self, x: np.ndarray) -> np.ndarray:
        """Joint coefficient matrix U (n_coef, n_joints)."""
        return np.asarray(x[:self.n_x]).reshape(self.n_coef, self.n_joints)

    def _rows(self, h: int) -> tuple[int, int]:
        j = coefficient_row("a", h, self.harmonics, self.constant)
        return j, j + 1

    # -- the joint forces (AFT, CasADi) ------------------------------------------------------------------
    def _force_function(self) -> ca.Function:
        key = ("condensed_aft", self.harmonics, self.constant, self.n_time)
        cache = self.model.structure_cache
        if key not in cache:
            model = self.model
            c = ca.SX.sym("c", self.n_x)
            w = ca.SX.sym("w")
            p = ca.SX.sym("p", len(model.param_names))
            X = ca.reshape(c, self.n_joints, self.n_coef).T
            Us = ca.mtimes(ca.DM(self.E), X)
            Uds = w * ca.mtimes(ca.DM(self.Ed), X)
            psym = ParamSymbols(model.param_names, p)
            Fs = ca.horzcat(*[att.joint.periodic_force(Us[:, j], Uds[:, j], psym)
                              for j, att in enumerate(model.attachments)])
            F = ca.reshape(ca.mtimes(ca.DM(self.P), Fs).T, -1, 1)
            cache[key] = ca.Function("aft", [c, w, p], [F, ca.jacobian(F, c), ca.jacobian(F, w), ca.jacobian(F, p)])
        return cache[key]

    def structure_at(self, pv: np.ndarray) -> DynamicStiffness:
        """The :class:`DynamicStiffness` at the parameter vector pv (kept while its structural values stay)."""
        names = self.model.param_names
        sv = tuple(float(pv[names.index(k)]) for k in self.model.structural_params)
        if self._structure is None or self._structure[0] != sv:
            self._structure = (sv, DynamicStiffness(self.model, dict(zip(self.model.structural_params, sv))))
        return self._structure[1]

    def params_at(self, x: np.ndarray, data=None) -> np.ndarray:
        """The parameter vector of the point x (data: the continuation's parameter data, default the model's)."""
        n_p = len(self.model.param_names)
        pv = (self.model.param_vector() if data is None else np.asarray(data, float)[:n_p]).copy()
        if self.param is not None:
            pv[self.model.param_index(self.param)] = x[-1]
        return pv

    # -- the residual ---------------------------------------------------------------------------------------
    def evaluate(self, x: np.ndarray, data=None, jacobian: bool = True):
        """(r, J) of the condensed residual [r_h for every harmonic; phase condition] at
        x = [U, omega, param] (J: None without ``jacobian``)."""
        nj, nx = self.n_joints, self.n_x
        omega = float(x[nx])
        pv = self.params_at(x, data)
        S = self.structure_at(pv)
        F, dFc, dFw, dFp = (np.asarray(v, float) for v in self._force_function()(x[:nx], omega, pv))
        F, dFw = F.ravel(), dFw.ravel()
        U = x[:nx]
        r = np.empty(nx + 1)
        J: Any = np.zeros((nx + 1, nx + 2)) if jacobian else None
        structural = self.param is not None and self.param in self.model.structural_params
        dmats = self.model.derivative_matrices(self.param) if structural else {}
        ip = self.model.param_index(self.param) if self.param is not None else None
        terms = ([(0, 0, None)] if self.constant else []) + [(h,) + self._rows(h) for h in self.harmonics]
        for term in terms:
            h = term[0]
            if h == 0:
                ia = np.arange(nj)
                f = F[ia].astype(complex)
                df_c, df_w = dFc[ia].astype(complex), dFw[ia].astype(complex)
                df_p = dFp[ia].astype(complex)
                u = U[ia].astype(complex)
            else:
                ia = np.arange(term[1] * nj, term[1] * nj + nj)
                ib = ia + nj
                f = F[ia] - 1j * F[ib]
                df_c, df_w, df_p = dFc[ia] - 1j * dFc[ib], dFw[ia] - 1j * dFw[ib], dFp[ia] - 1j * dFp[ib]
                u = U[ia] - 1j * U[ib]
            Z = S.solve(h, omega, S.Ad)
            R = S.A.T @ Z
            res = u + R @ f
            fext = self.model.static_load if h == 0 else None
            if fext is not None and np.any(fext):
                z0 = S.solve(h, omega, fext)
                res = res - S.A.T @ z0
            if jacobian:
                Y = S.factor(h, omega).solve(S.Ad, trans="T")
                du = np.zeros((nj, nx), complex)
                if h == 0:
                    du[np.arange(nj), ia] = 1.0
                else:
                    du[np.arange(nj), ia] = 1.0
                    du[np.arange(nj), ib] = -1j
                Jc = du + R @ df_c
                Jw = R @ df_w + (-(Y.T @ S.dH_domega(h, omega, Z))) @ f
                Jp = R @ df_p[:, ip] if ip is not None else np.zeros(nj, complex)
                if dmats:
                    dH = S.dH_dp(str(self.param), h, omega)
                    dHZ = dH @ Z
                    Jp = Jp - (Y.T @ dHZ) @ f
                    if fext is not None and np.any(fext):
                        Jp = Jp + Y.T @ (dH @ z0)
            if h == 0:
                r[ia] = res.real
                if jacobian:
                    J[ia, :nx], J[ia, nx], J[ia, nx + 1] = Jc.real, Jw.real, Jp.real
            else:
                r[ia], r[ib] = res.real, -res.imag
                if jacobian:
                    J[ia, :nx], J[ia, nx], J[ia, nx + 1] = Jc.real, Jw.real, Jp.real
                    J[ib, :nx], J[ib, nx], J[ib, nx + 1] = -Jc.imag, -Jw.imag, -Jp.imag
        if self.phase == "integral":
            n_p = len(self.model.param_names)
            ref = self._shift_matrix() @ np.asarray(data, float)[n_p:n_p + nx]
            r[nx] = U @ ref
            if jacobian:
                J[nx, :nx] = ref
        else:
            k = self.coef_index("b", self.harmonics[0], self.phase_dof)
            r[nx] = U[k]
            if jacobian:
                J[nx, k] = 1.0
        return r, J

    def _shift_matrix(self) -> np.ndarray:
        return np.kron(derivative_matrix(self.harmonics, self.constant), np.eye(self.n_joints))

    def structure_coefficients(self, x: np.ndarray, dofs: np.ndarray | None = None) -> np.ndarray:
        """Complex amplitudes q_h of the structural DOFs (rows: the constant term if any, then each
        harmonic; columns: ``dofs``, default all) recovered from the joints' coefficients:
        q_h = H_h^{-1} (f_ext,h - A f_h)."""
        nj, nx = self.n_joints, self.n_x
        omega = float(x[nx])
        pv = self.params_at(x)
        S = self.structure_at(pv)
        F = np.asarray(self._force_function()(x[:nx], omega, pv)[0], float).ravel()
        rows = []
        if self.constant:
            rows.append(S.solve(0, omega, self.model.static_load - S.A @ F[:nj]))
        for h in self.harmonics:
            ja = self._rows(h)[0]
            f = F[ja * nj:(ja + 1) * nj] - 1j * F[(ja + 1) * nj:(ja + 2) * nj]
            rows.append(S.solve(h, omega, -(S.Ad @ f)))
        Q = np.array(rows)
        return Q if dofs is None else Q[:, dofs]

    # -- data, starts -------------------------------------------------------------------------------------
    def data_value(self, x_ref: np.ndarray, pv: np.ndarray | None = None) -> np.ndarray:
        pv = self.model.param_vector() if pv is None else np.asarray(pv, float)
        return np.concatenate([pv, np.asarray(x_ref, float)[:self.n_x]]) if self.phase == "integral" else pv

    def from_mode(self, phi_q: np.ndarray, amplitude: float) -> np.ndarray:
        """Joint coefficients of q(t) = amplitude Re(phi e^{i omega t}) (phi of unit norm) with the
        phase rotated so that the phase joint's deflection is a cosine."""
        phi = np.asarray(phi_q, complex)
        phi = phi / np.linalg.norm(phi)
        u = np.asarray(self.model.connections.T @ phi).ravel()
        k = self.phase_dof
        if abs(u[k]) < 1e-14:
            raise CasquealerError(f"joint {k} does not deflect in this mode; pick another phase joint")
        u = amplitude * u * (abs(u[k]) / u[k])
        c = np.zeros(self.n_x)
        h1 = self.harmonics[0]
        for i in range(self.n_joints):
            c[self.coef_index("a", h1, i)] = u[i].real
            c[self.coef_index("b", h1, i)] = -u[i].imag
        return c

    def from_samples(self, u: np.ndarray) -> np.ndarray:
        """Joint coefficients from uniform samples u (n, n_joints) of the joints' deflections."""
        return coefficients_from_samples(u, self.harmonics, self.constant, self.phase_dof).ravel()

    # -- measures -------------------------------------------------------------------------------------------
    def _dof_indices(self) -> np.ndarray:
        names = self.model.measured_dofs
        if len(names) == self.model.n:
            return np.arange(self.model.n)
        return np.asarray(self.model.joint_dofs)

    def measures(self, x: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """(first-harmonic amplitudes, half peak-to-peak, u_HB) at the model's measured DOFs, from the
        structure's coefficients recovered from the joints' (u_HB with the full first harmonic)."""
        n = n or N_MEASURE
        Q = self.structure_coefficients(x)
        dofs = self._dof_indices()
        th = 2 * np.pi * np.arange(n) / n
        B = fourier_basis(self.harmonics, self.constant, th)
        coef = self._real_coefficients(Q[:, dofs])
        first, peak, _ = signal_measures(B @ coef)
        q1 = Q[(1 if self.constant else 0) + self.harmonics.index(1)] if 1 in self.harmonics else np.zeros(Q.shape[1])
        nrm = np.linalg.norm(q1)
        a = np.asarray(self.model.connections[:, 0].toarray()).ravel()
        strain = float(abs(a @ q1) / nrm) if nrm > 0 else float("nan")
        return first, peak, strain

    def _real_coefficients(self, Q: np.ndarray) -> np.ndarray:
        rows = [Q[0].real] if self.constant else []
        for i in range(len(self.harmonics)):
            z = Q[(1 if self.constant else 0) + i]
            rows += [z.real, -z.imag]
        return np.array(rows)

    # -- the discretisation interface --------------------------------------------------------------------------
    def problem(self) -> CondensedResidual:  # type: ignore[override]
        return CondensedResidual(self)

    def symbolic(self):
        raise CasquealerError("the condensed HB has no symbolic residual (fold curves, extended systems): use "
                              "HarmonicBalance(..., condense=False) on a small model")

    @property
    def n_orbit_unknowns(self) -> int:
        return self.n_x

    def orbit_size(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(x[:-2]))

    def deviation(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x[:-2])

    def deviation_weights(self) -> np.ndarray:
        return np.ones(self.n_x)

    def max_abs(self, x: np.ndarray) -> float:
        return float(np.max(np.abs(x[:-2])))

    def defect(self, x: np.ndarray) -> float:
        """|u_H| / |u| of the highest harmonic of the joints' deflections (NaN for one harmonic)."""
        if len(self.harmonics) == 1:
            return float("nan")
        U = self.coefficients(x)
        return float(np.linalg.norm(U[-2:]) / max(np.linalg.norm(U), 1e-300))

    def shape(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x[:self.n_x])

    def invariant(self, param_weight: float, x0: np.ndarray):
        w = self.weights(param_weight)

        def weighted(x):
            U = self.coefficients(x)
            Z = np.array([U[self._rows(h)[0]] - 1j * U[self._rows(h)[1]] for h in self.harmonics])
            f = phase_normalised(Z, self.harmonics, self.phase_dof).ravel()
            v = np.concatenate([f.real, f.imag, np.asarray(x[-2:], float)])
            v[-2:] *= np.sqrt(w[-2:])
            return v
        return weighted

    def equilibrium_of(self, x: np.ndarray, value: float | None = None) -> np.ndarray:
        """The equilibrium (the origin without static load; else the constant term's structure)."""
        y = np.zeros(self.model.n_states)
        if np.any(self.model.static_load):
            y[:self.model.n] = self.structure_coefficients(x)[0].real
        return y

    def pack(self, orbit) -> np.ndarray:
        _, Y = orbit.sample(max(256, 4 * self.n_time))
        u = Y[:, :self.model.n] @ self.model.connections
        c = self.from_samples(np.asarray(u))
        value = orbit.system.param(str(self.param)) if orbit.system is not None else self.model.param(self.param)
        return np.concatenate([c, [2 * np.pi / orbit.period, value]])

    def orbit(self, x: np.ndarray) -> PeriodicOrbit:
        """The orbit of x with every structural DOF (recovered from the joints' coefficients): its
        Fourier series, evaluated exactly at any time (internal joint states zero)."""
        m = self.model if self.param is None else self.model.with_params(**{self.param: float(x[-1])})
        omega = float(x[-2])
        X = self._real_coefficients(self.structure_coefficients(x))
        nd = m.n_dof

        def state(tau):
            tau = np.atleast_1d(np.asarray(tau, float))
            th = 2 * np.pi * tau
            q = fourier_basis(self.harmonics, self.constant, th) @ X
            qd = omega * fourier_basis(self.harmonics, self.constant, th, derivative=True) @ X
            return np.hstack([q, qd, np.zeros((len(tau), m.n_states - 2 * nd))])

        tau = np.linspace(0.0, 1.0, 4 * max(self.harmonics) + 5)
        return PeriodicOrbit(m, tau, state(tau), 2 * np.pi / omega, "hb", {"harmonics": list(self.harmonics)},
                             interpolant=lambda t: state(t) if np.ndim(t) else state(t)[0])

    def x_layout(self) -> str:
        return (f"condensed HB joint coefficients ({self.n_coef} x {self.n_joints}, row-major: c0?, a_h, b_h per "
                f"harmonic), omega, {self.param}")

    def describe(self) -> dict:
        return {"harmonics": list(self.harmonics), "constant": self.constant, "n_time": self.n_time,
                "phase_dof": self.phase_dof, "phase": self.phase, "forces": "aft", "condense": True}

    def branch_stability(self, branch, datas: list):
        return self.method.branch_stability(self, branch, datas)


def condense_above(harmonics: Sequence[int]) -> int:
    """The number of DOFs above which HarmonicBalance condenses a matrix model by default: where the
    uncondensed HB would have more than ``CONDENSE_UNKNOWNS`` unknowns (n (2 len(harmonics) + 1))."""
    return int(CONDENSE_UNKNOWNS // (2 * sum(1 for h in harmonics if h > 0) + 1))


#: measured crossover (session 5; ms per point of 40-step branches of the embedded brake, uncondensed vs
#: condensed, medians of two interleaved runs): HB {1}: n = 100: 2.45 vs 4.54, n = 150: 8.8 vs 4.9;
#: HB {1,3,5}: n = 32: 2.9 vs 7.7, n = 64: 10.9 vs 7.4, n = 200: 144 vs 7.5. Both cross where the
#: uncondensed HB has 300 to 450 unknowns: its dense (n x coefficients)^2 Jacobian then costs more
#: than the condensed route's per-harmonic LUs
CONDENSE_UNKNOWNS = 350
