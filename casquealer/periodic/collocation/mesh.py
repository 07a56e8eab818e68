"""Collocation meshes and node values: checks, node times, orbits to and from node values,
and mesh adaptation by equidistribution (de Boor, as AUTO does).

Mesh adaptation re-distributes the mesh so that h_i^{m+1} |y^{(m+1)}| is equidistributed:
|y^{(m+1)}| on each interval is estimated from the jumps of the piecewise-constant m-th
derivative of the collocation polynomials between neighbouring intervals, the new mesh
equidistributes the integral of |y^{(m+1)}|^{1/(m+1)}, and the orbit is re-interpolated onto
it and solved again. On the relaxation oscillation of Van der Pol at mu = 5 with N = 40, m = 4
one pass brings the period error from 3e-3 (uniform mesh) to 3e-8; further passes do not
improve it (the estimate is noisy), so one pass is the useful setting.
"""

from __future__ import annotations

import functools

import numpy as np

from casquealer.core.errors import ParameterError
from casquealer.core.kernels import compiled_kernels
from casquealer.core.system import System
from casquealer.periodic.collocation import mesh_kernel
from casquealer.periodic.collocation.scheme import CollocationTable, collocation_table
from casquealer.periodic.orbit import PeriodicOrbit


# ------------------------------------------------------------------------------------------
# mesh and node values
# ------------------------------------------------------------------------------------------
def check_mesh(mesh, ntst: int) -> np.ndarray:
    if mesh is None:
        return np.linspace(0.0, 1.0, ntst + 1)
    mesh = np.asarray(mesh, float).ravel()
    if len(mesh) != ntst + 1:
        raise ParameterError(f"mesh must have ntst + 1 = {ntst + 1} points, got {len(mesh)}")
    if abs(mesh[0]) > 1e-14 or abs(mesh[-1] - 1.0) > 1e-14 or np.any(np.diff(mesh) <= 0):
        raise ParameterError("mesh must increase strictly from 0 to 1")
    mesh = mesh.copy()
    mesh[0], mesh[-1] = 0.0, 1.0
    return mesh


def node_times(mesh: np.ndarray, tab: CollocationTable) -> np.ndarray:
    """Normalised times of all nodes, shape (N, m+1): mesh[i] + h[i] * s_k."""
    h = np.diff(mesh)
    return mesh[:-1, None] + h[:, None] * tab.nodes[None, :]


def orbit_nodes(orbit: PeriodicOrbit) -> tuple[np.ndarray, np.ndarray, CollocationTable]:
    """Node values Y (N, m+1, n) and mesh of a collocation orbit, read from its samples."""
    info = orbit.info
    try:
        N, m, scheme = int(info["ntst"]), int(info["ncol"]), info["scheme"]
        mesh = np.asarray(info["mesh"], float)
    except KeyError:
        raise ParameterError(f"orbit from method {orbit.method!r} carries no collocation mesh") from None
    tab = collocation_table(m, scheme)
    n = orbit.n_states
    Y = np.empty((N, m + 1, n))
    if tab.radau:
        Y[:, :m] = orbit.y[:-1].reshape(N, m, n)
        Y[:, m] = orbit.y[m::m]
    else:
        Y[:] = orbit.y[:-1].reshape(N, m + 1, n)
    return Y, mesh, tab


def orbit_from_nodes(system: System, Y: np.ndarray, T: float, mesh: np.ndarray, tab: CollocationTable,
                      info: dict) -> PeriodicOrbit:
    N, m1, n = Y.shape
    m = m1 - 1
    tn = node_times(mesh, tab)
    if tab.radau:
        t = np.r_[tn[:, :m].ravel(), 1.0]
        y = np.vstack([Y[:, :m].reshape(N * m, n), Y[-1, m][None, :]])
        k = m
    else:
        t = np.r_[tn.ravel(), 1.0]
        y = np.vstack([Y.reshape(N * m1, n), (tab.end @ Y[-1])[None, :]])
        k = m1
    defect = interval_defects(Y, mesh, tab)
    info = dict(info, ntst=N, ncol=m, scheme=tab.scheme, mesh=mesh.copy(), interp_nodes=k, defect=defect,
                defect_max=float(defect.max()))
    return PeriodicOrbit(system, t, y, T, "collocation", info)


def nodes_on_mesh(orbit: PeriodicOrbit, mesh: np.ndarray, tab: CollocationTable) -> np.ndarray:
    """Values of ``orbit`` at the nodes of (mesh, tab), shape (N, m+1, n); exact copy when the
    orbit is a collocation orbit on the same mesh and scheme."""
    info = orbit.info
    if (orbit.method == "collocation" and info.get("ncol") == tab.ncol and info.get("scheme") == tab.scheme
            and len(info.get("mesh", ())) == len(mesh) and np.allclose(info["mesh"], mesh, rtol=0, atol=1e-15)):
        return orbit_nodes(orbit)[0]
    tn = node_times(mesh, tab)
    return orbit(tn.ravel()).reshape(tn.shape[0], tn.shape[1], orbit.n_states)


# ------------------------------------------------------------------------------------------
# mesh adaptation
# ------------------------------------------------------------------------------------------
def derivative_estimate(Y: np.ndarray, mesh: np.ndarray, tab: CollocationTable) -> np.ndarray:
    """|y^{(m+1)}| per interval (N,), from the jumps of the piecewise-constant m-th derivative
    P_i = sum_k Y_{i,k} l_k^{(m)} / h_i^m of the collocation polynomials between neighbouring
    intervals: |P_{i+1} - P_i|_inf / ((h_i + h_{i+1}) / 2) at mesh point i+1 (periodically),
    averaged to the intervals (as AUTO estimates it). Compiled loops where the kernels are
    (:func:`~casquealer.periodic.collocation.mesh_kernel.derivative_estimate`)."""
    if compiled_kernels():
        return compiled_mesh_kernels()[0](_contiguous(Y), _contiguous(mesh), tab.dm, np.empty(Y.shape[0]))
    m = tab.ncol
    h = mesh[1:] - mesh[:-1]
    hm = h.copy()  # h^m and sum_k in the kernel's order: the sum cancels heavily on short intervals
    for _ in range(m - 1):
        hm *= h
    P = tab.dm[0] * Y[:, 0, :]
    for k in range(1, m + 1):
        P += tab.dm[k] * Y[:, k, :]
    P /= hm[:, None]
    D = np.empty_like(P)  # P_{i+1} - P_i, periodically
    np.subtract(P[1:], P[:-1], out=D[:-1])
    np.subtract(P[0], P[-1], out=D[-1])
    hh = np.empty_like(h)
    np.add(h[:-1], h[1:], out=hh[:-1])
    hh[-1] = h[-1] + h[0]
    jump = np.abs(D).max(axis=1) / (0.5 * hh)  # at mesh point i+1
    out = np.empty_like(jump)
    np.add(jump[1:], jump[:-1], out=out[1:])
    out[0] = jump[0] + jump[-1]
    return 0.5 * out


@functools.lru_cache(maxsize=1)
def compiled_mesh_kernels() -> tuple:
    """(derivative_estimate, crowding, largest_range) of :mod:`.mesh_kernel`, compiled once."""
    return mesh_kernel.compiled()


def _contiguous(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def largest_node_range(Y: np.ndarray) -> float:
    """max over the states of the peak-to-peak range of the node values Y (K, n)."""
    if compiled_kernels():
        return float(compiled_mesh_kernels()[2](_contiguous(Y)))
    return float(np.max(Y.max(axis=0) - Y.min(axis=0)))


def interval_defects(Y: np.ndarray, mesh: np.ndarray, tab: CollocationTable) -> np.ndarray:
    """The defect estimate of every mesh interval, h_i^{m+1} |y^{(m+1)}|_i (:func:`derivative_estimate`):
    the size of the leading error term of degree-m collocation on the interval, the quantity
    :func:`adapt_mesh` equidistributes."""
    return np.diff(mesh) ** (tab.ncol + 1) * derivative_estimate(Y, mesh, tab)


def adapt_mesh(orbit: PeriodicOrbit, ntst: int | None = None) -> np.ndarray:
    """A new mesh that equidistributes h_i^{m+1} |y^{(m+1)}| for a collocation orbit.

    The m-th derivative of the collocation polynomial on interval i is the constant
    P_i = sum_k Y_{i,k} l_k^{(m)} / h_i^m; |y^{(m+1)}| at mesh point i+1 is estimated by
    |P_{i+1} - P_i|_inf / ((h_i + h_{i+1}) / 2) (periodically), averaged to the intervals. The new
    mesh points equidistribute the piecewise-constant density |y^{(m+1)}|^{1/(m+1)} (with a
    floor of 1e-3 of its mean so that flat parts keep some points).
    """
    Y, mesh, tab = orbit_nodes(orbit)
    return equidistributed_mesh(Y, mesh, tab, ntst)


#: points of the equidistributed mesh in one interval of the current mesh that make it too coarse
REMESH_CROWDING = 3


def mesh_too_coarse(Y: np.ndarray, mesh: np.ndarray, tab: CollocationTable) -> bool:
    """Whether the mesh is too coarse for the node values Y (N, m+1, n): the mesh that
    equidistributes their error estimate (:func:`equidistributed_mesh`, as AUTO-07p adapts) puts
    :data:`REMESH_CROWDING` or more of its points into one interval of ``mesh`` (compiled loops
    where the kernels are: :func:`~casquealer.periodic.collocation.mesh_kernel.crowding`)."""
    if compiled_kernels():
        return bool(compiled_mesh_kernels()[1](_contiguous(Y), _contiguous(mesh), tab.dm, Y.shape[0]) >= REMESH_CROWDING)
    target = equidistributed_mesh(Y, mesh, tab)
    counts = np.bincount(np.searchsorted(mesh, target[1:-1], side="right") - 1, minlength=len(mesh) - 1)
    return bool(counts.max() >= REMESH_CROWDING)


def equidistributed_mesh(Y: np.ndarray, mesh: np.ndarray, tab: CollocationTable, ntst: int | None = None) -> np.ndarray:
    """:func:`adapt_mesh` from the node values Y (N, m+1, n) on ``mesh`` directly."""
    N, m = Y.shape[0], tab.ncol
    ntst = N if ntst is None else int(ntst)
    h = np.diff(mesh)
    d = derivative_estimate(Y, mesh, tab)
    rho = d ** (1.0 / (m + 1))
    rho = np.maximum(rho, 1e-3 * max(float(rho.mean()), 1e-300))
    F = np.empty(len(mesh))  # [0, cumsum(rho h)]
    F[0] = 0.0
    np.cumsum(rho * h, out=F[1:])
    targets = np.arange(ntst + 1) * (F[-1] / ntst)  # np.linspace(0, F[-1], ntst + 1), without its overhead
    targets[-1] = F[-1]
    new = np.interp(targets, F, mesh)
    new[0], new[-1] = 0.0, 1.0
    return new
