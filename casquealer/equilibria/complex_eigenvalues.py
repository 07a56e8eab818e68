"""Complex eigenvalue analysis (CEA) of large structures: the squeal engineer's linear stability.

The equilibrium q = 0 of M q'' + C q' + K q = 0 -- the matrix model with its joints linearised
about u = 0 (k_lin, d_lin, paper Sec. 2.2), C = D + G + sum d_lin a a^T, K = K + N + sum k_lin a a^T
-- has the eigenvalues of the first-order pencil

    [[0, I], [-K, -C]] z = lambda [[I, 0], [0, M]] z,    z = [phi, lambda phi],

i.e. the quadratic problem (lambda^2 M + lambda C + K) phi = 0. The eigenvalues near a shift
sigma are those of largest modulus of (A - sigma B)^{-1} B (shift-invert Arnoldi,
:func:`scipy.sparse.linalg.eigs`), whose action needs one sparse complex LU of the n x n matrix
Q(sigma) = K + sigma C + sigma^2 M (:func:`scipy.sparse.linalg.splu`): (A - sigma B) [q; v] = B [w1; w2]
gives Q(sigma) q = -(M w2 + (C + sigma M) w1), v = w1 + sigma q. Shifts sigma = i omega across a
frequency band find the modes nearest the imaginary axis there; a mode with Re(lambda) > 0 is
unstable (squeal). Hopf points: the parameter values where the growth rate of a mode of the band
changes sign (bracketed on a grid, refined by Brent's method on Re(lambda) of the tracked mode).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from casquealer.core.errors import CasquealerError, ConvergenceError, ParameterError
from casquealer.core.serialization import write_csv
from casquealer.core.system import System
from casquealer.equilibria.hopf import HopfPoint, normalise_mode
from casquealer.equilibria.linear import check_range

__all__ = ["ComplexMode", "CEAResult", "complex_eigenvalues", "cea_hopf_points", "linear_structure", "is_large",
           "band_around"]


def is_large(model: System) -> bool:
    """Whether the model is a matrix model above its symbolic limit (linear stability by CEA only)."""
    return getattr(model, "n", 0) > getattr(model, "symbolic_limit", math.inf)


def band_around(omega: float, width: float = 0.5) -> tuple[float, float]:
    """The band (1 - width, 1 + width) omega around a frequency."""
    return (max(0.0, (1 - width) * abs(omega)), (1 + width) * abs(omega))


def linear_structure(model: System, **overrides: float) -> tuple[sp.csc_matrix, sp.csc_matrix, sp.csc_matrix,
                                                                 sp.csc_matrix]:
    """(M, C_lin, K_lin, A) of a mechanical model linearised about q = 0 (A: the joints' connection
    vectors as columns): sparse from a matrix model's own pieces, or from any MechanicalModel's
    linearised matrices."""
    m: Any = model
    if hasattr(m, "linear_pieces"):
        L = m.linear_pieces(**overrides)
        return L["M"], L["C"], L["K"], m.connections
    if not hasattr(model, "linear_matrices_expr"):
        raise CasquealerError(f"complex eigenvalue analysis needs a mechanical model (M, C, K); {model.describe()} "
                              f"is a first-order system: use cq.eigenvalues")
    import casadi as ca

    key = "cea_linear_pieces"
    cache = model.structure_cache
    if key not in cache:
        M, C, K = model.linear_matrices_expr(model.psym)
        cache[key] = ca.Function("lin", [model.p], [ca.densify(M), ca.densify(C), ca.densify(K)])
    M, C, K = (sp.csc_matrix(np.asarray(v)) for v in cache[key](model.param_vector(**overrides)))
    a = m.numeric_matrices(**overrides)["a"]
    return M, C, K, sp.csc_matrix(a)


@dataclass
class ComplexMode:
    """One eigenvalue of the linearised structure and its mode.

    Attributes
    ----------
    eigenvalue : complex
        lambda (Im > 0: one of each conjugate pair).
    shape : ndarray, complex (n,)
        Displacement part phi, scaled to unit norm with its largest component real and positive.
    joint_shape : ndarray, complex (n_joints,)
        The joints' deflections a_j . phi in this mode.
    residual : float
        |Q(lambda) phi| / (|M| |lambda|^2 + |C| |lambda| + |K|), the accuracy of the pair.
    """

    eigenvalue: complex
    shape: np.ndarray = field(repr=False)
    joint_shape: np.ndarray
    residual: float

    @property
    def frequency(self) -> float:
        """Angular frequency Im(lambda) (rad/s)."""
        return float(self.eigenvalue.imag)

    @property
    def growth_rate(self) -> float:
        """Re(lambda) (1/s): > 0 for an unstable (squealing) mode."""
        return float(self.eigenvalue.real)

    @property
    def damping_ratio(self) -> float:
        """-Re(lambda) / |lambda| (negative: unstable)."""
        return float(-self.eigenvalue.real / abs(self.eigenvalue)) if self.eigenvalue != 0 else 0.0

    @property
    def unstable(self) -> bool:
        return self.growth_rate > 0


@dataclass
class CEAResult:
    """Modes of a complex eigenvalue analysis, sorted by growth rate (descending).

    Attributes
    ----------
    modes : list of ComplexMode
    band : (lo, hi)
        The frequency band searched (rad/s).
    params : dict
        The model's parameters.
    n_dof : int
    complete : bool
        False when some shift returned as many modes in the band as it was asked for (the band may
        hold more: raise ``k``).
    """

    modes: list
    band: tuple
    params: dict
    n_dof: int
    complete: bool = True

    @property
    def unstable(self) -> list:
        """The unstable modes (growth rate > 0)."""
        return [m for m in self.modes if m.unstable]

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.array([m.eigenvalue for m in self.modes], complex)

    def table(self) -> str:
        """Plain-text table: frequency, growth rate, damping ratio and |joint deflection| per mode."""
        lines = [f"{'omega [rad/s]':>14}  {'f [Hz]':>10}  {'growth [1/s]':>13}  {'damping':>10}  {'|u_joint|':>10}  "
                 f"unstable"]
        for m in self.modes:
            u = float(np.max(np.abs(m.joint_shape))) if len(m.joint_shape) else float("nan")
            lines.append(f"{m.frequency:14.6f}  {m.frequency / (2 * math.pi):10.5f}  {m.growth_rate:13.6e}  "
                         f"{m.damping_ratio:10.3e}  {u:10.4f}  {'yes' if m.unstable else 'no'}")
        if not self.complete:
            lines.append("(the band may hold more modes than were computed: raise k)")
        return "\n".join(lines)

    def to_csv(self, path) -> Path:
        """Write frequency, growth rate, damping ratio and the joint deflections of every mode."""
        cols = {"omega": [m.frequency for m in self.modes], "growth_rate": [m.growth_rate for m in self.modes],
                "damping_ratio": [m.damping_ratio for m in self.modes]}
        for j in range(len(self.modes[0].joint_shape) if self.modes else 0):
            cols[f"joint{j}_re"] = [m.joint_shape[j].real for m in self.modes]
            cols[f"joint{j}_im"] = [m.joint_shape[j].imag for m in self.modes]
        return write_csv(path, {k: np.asarray(v) for k, v in cols.items()},
                         comment=f"complex eigenvalue analysis, band {self.band[0]:g}..{self.band[1]:g} rad/s")


class ShiftInvert:
    """The shift-invert operator (A - sigma B)^{-1} B of the first-order pencil (module docstring)."""

    def __init__(self, M, C, K, sigma: complex):
        self.M, self.C, self.sigma = M, C, complex(sigma)
        Q = sp.csc_matrix(K + self.sigma * C + self.sigma ** 2 * M, dtype=complex)
        try:
            self.lu = spla.splu(Q)
        except RuntimeError as exc:
            raise ConvergenceError(f"complex eigenvalue analysis: K + sigma C + sigma^2 M is singular at sigma = "
                                   f"{self.sigma:g} ({exc}); move the band") from None
        self.n = M.shape[0]

    def matvec(self, w: np.ndarray) -> np.ndarray:
        w1, w2 = w[:self.n], w[self.n:]
        q = -self.lu.solve(np.asarray(self.M @ w2 + self.C @ w1 + self.sigma * (self.M @ w1), complex))
        return np.concatenate([q, w1 + self.sigma * q])

    def operator(self) -> spla.LinearOperator:
        return spla.LinearOperator((2 * self.n, 2 * self.n), matvec=self.matvec, dtype=complex)


def _modes_near(M, C, K, A, sigma: complex, k: int, tol: float = 1e-12) -> list:
    n = M.shape[0]
    k = int(min(k, 2 * n - 2))
    if k < 1:
        raise ParameterError("the model is too small for shift-invert eigenvalues: use cq.eigenvalues")
    op = ShiftInvert(M, C, K, sigma)
    v0 = np.random.default_rng(12345).standard_normal(2 * n).astype(complex)  # reproducible start
    nu, Z = spla.eigs(op.operator(), k=k, which="LM", tol=tol, v0=v0, ncv=min(2 * n, max(2 * k + 1, 20)))
    out = []
    scale = [spla.norm(X, 1) if X.nnz else 0.0 for X in (M, C, K)]
    for j in range(len(nu)):
        lam = sigma + 1.0 / nu[j]
        phi = normalise_mode(Z[:n, j], n)
        r = float(np.linalg.norm((K @ phi) + lam * (C @ phi) + lam ** 2 * (M @ phi), 1)
                  / (scale[0] * abs(lam) ** 2 + scale[1] * abs(lam) + scale[2]))
        out.append(ComplexMode(complex(lam), phi, np.asarray(A.T @ phi).ravel(), r))
    return out


def complex_eigenvalues(model: System, band: Sequence[float] | None = None, k: int = 8, shifts: int = 1,
                        **overrides: float) -> CEAResult:
    """The modes of the linearised structure with frequencies in ``band`` (module docstring).

    Parameters
    ----------
    model : MatrixModel or MechanicalModel
    band : (lo, hi), optional
        Angular frequencies (rad/s), lo >= 0; default: the ``k`` modes nearest zero frequency.
    k : int
        Modes asked for at each shift.
    shifts : int
        Shifts i omega spread evenly across the band (more for a wide band).
    **overrides
        Parameter values.

    Returns
    -------
    CEAResult
        Modes with Im(lambda) > 0 in the band (one of each conjugate pair), growth rate descending.
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ParameterError(f"k must be a whole number >= 1, got {k!r}")
    if isinstance(shifts, bool) or not isinstance(shifts, (int, np.integer)) or shifts < 1:
        raise ParameterError(f"shifts must be a whole number >= 1, got {shifts!r}")
    M, C, K, A = linear_structure(model, **overrides)
    if band is None:
        lo, hi, centres = 0.0, math.inf, [0.0]
    else:
        if len(band) != 2:
            raise ParameterError(f"band must be (lo, hi) in rad/s, got {band!r}")
        lo, hi = (float(b) for b in band)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ParameterError(f"band must be finite with 0 <= lo < hi, got ({lo}, {hi})")
        w = (hi - lo) / shifts
        centres = [lo + w * (i + 0.5) for i in range(shifts)]
    modes: list = []
    complete = True
    for c in centres:
        found = _modes_near(M, C, K, A, 1j * c, k)
        inside = [m for m in found if m.frequency > 0 and lo <= m.frequency <= hi]
        if band is not None and len([m for m in found if lo <= abs(m.frequency) <= hi]) >= k:
            complete = False
        for m in inside:
            if not any(abs(m.eigenvalue - o.eigenvalue) <= 1e-8 * max(1.0, abs(o.eigenvalue)) for o in modes):
                modes.append(m)
    modes.sort(key=lambda m: -m.growth_rate)
    return CEAResult(modes, (lo, hi), dict(model.params, **overrides), M.shape[0], complete)


def _tracked(model: System, param: str, value: float, omega: float, k: int = 4) -> ComplexMode:
    """The rightmost of the ``k`` modes nearest i omega at param = value (the one that crosses: a max of
    continuous growth rates is continuous, so Brent's method brackets the crossing)."""
    M, C, K, A = linear_structure(model, **{param: value})
    found = [m for m in _modes_near(M, C, K, A, 1j * omega, k) if m.frequency > 0]
    if not found:
        raise ConvergenceError(f"no mode near omega = {omega:g} at {param} = {value:g}")
    return max(found, key=lambda m: m.growth_rate)


def cea_hopf_points(model: System, param: str, bounds: Sequence[float], band: Sequence[float] | None = None,
                    n: int = 41, k: int = 8, xtol: float = 1e-12) -> list[HopfPoint]:
    """Hopf points in ``param`` from the complex eigenvalue analysis: the band's modes at ``n`` values
    across ``bounds``, each sign change of a mode's growth rate (modes matched from value to value by
    the nearest eigenvalue) refined by Brent's method on the growth rate of the mode nearest the
    crossing's frequency. Works for any n (sparse), unlike :func:`~casquealer.equilibria.hopf_search.hopf_points`.

    Returns
    -------
    list of HopfPoint
        Sorted by parameter value; eigenvector [phi, i omega phi] of the first-order state
        (internal joint states zero).
    """
    from scipy.optimize import brentq

    lo, hi = sorted(check_range(param, bounds, n))
    model.param_index(param)
    values = np.linspace(lo, hi, int(n))
    results = [complex_eigenvalues(model, band, k, **{param: v}) for v in values]
    points: list[HopfPoint] = []
    for a in range(len(values) - 1):
        for m in results[a].modes:
            nxt = results[a + 1].modes
            if not nxt:
                continue
            other = min(nxt, key=lambda o: abs(o.eigenvalue - m.eigenvalue))
            if (m.growth_rate > 0) == (other.growth_rate > 0):
                continue
            om = 0.5 * (m.frequency + other.frequency)
            if (_tracked(model, param, values[a], om).growth_rate > 0) == \
                    (_tracked(model, param, values[a + 1], om).growth_rate > 0):
                continue  # a mode crosses while another near it stays unstable: not a change of stability

            def growth(v, om=om):
                return _tracked(model, param, v, om).growth_rate

            try:
                v = brentq(growth, values[a], values[a + 1], xtol=xtol, rtol=4 * np.finfo(float).eps)
            except ValueError:
                continue
            mode = _tracked(model, param, v, om)
            h = 1e-6 * max(1.0, abs(v))
            speed = (growth(v + h, mode.frequency) - growth(v - h, mode.frequency)) / (2 * h)
            base = model.with_params(**{param: v})
            nd = len(mode.shape)
            vec = np.zeros(base.n_states, complex)
            vec[:nd], vec[nd:2 * nd] = mode.shape, 1j * mode.frequency * mode.shape
            if not any(abs(p.value - v) < 1e-9 * max(1.0, abs(v)) for p in points):
                points.append(HopfPoint(param, float(v), mode.frequency, vec, 1 if speed > 0 else -1, float(speed),
                                        base, abs(mode.growth_rate)))
    return sorted(points, key=lambda hp: hp.value)
