"""The per-point mesh checks of a collocation orbit as compiled loops.

The same quantities as the numpy functions of :mod:`casquealer.periodic.collocation.mesh`, which
stay the pure-Python path (``CASQUEALER_KERNELS=python``, or no numba), to rounding:

* :func:`derivative_estimate`: |y^{(m+1)}| per interval from the jumps of the piecewise-constant
  m-th derivative P_i = sum_k Y_{i,k} l_k^{(m)} / h_i^m (AUTO-07p's estimate);
* :func:`crowding`: the largest number of points of the equidistributed mesh (the density
  max(d_i^{1/(m+1)}, 1e-3 mean) integrated and inverted, as ``equidistributed_mesh``) in one
  interval of the current mesh;
* :func:`largest_range`: max over the states of the peak-to-peak range of the node values.

Compiled by :func:`casquealer.core.kernels.compile_module_kernels` (see :func:`compiled`).
"""

from __future__ import annotations

import numpy as np

from casquealer.core.kernels import compile_module_kernels


def derivative_estimate(Y, mesh, dm, out):
    """|y^{(m+1)}|_i into ``out`` (N,) from the node values Y (N, m+1, n) on ``mesh`` (N+1,), dm
    (m+1,) the m-th derivatives of the Lagrange basis (``CollocationTable.dm``)."""
    N, k1, n = Y.shape
    m = k1 - 1
    jump = np.empty(N)  # at mesh point i+1, periodically
    prev = np.empty(n)
    cur = np.empty(n)
    for i in range(N + 1):
        ii = i % N
        h = mesh[ii + 1] - mesh[ii]
        hm = h
        for _ in range(m - 1):
            hm *= h
        for c in range(n):
            s = dm[0] * Y[ii, 0, c]
            for k in range(1, k1):
                s += dm[k] * Y[ii, k, c]
            cur[c] = s / hm
        if i > 0:
            big = 0.0
            for c in range(n):
                d = abs(cur[c] - prev[c])
                if d > big or d != d:
                    big = d
            hp = mesh[i] - mesh[i - 1]
            jump[i - 1] = big / (0.5 * (hp + h))
        for c in range(n):
            prev[c] = cur[c]
    for i in range(N):
        out[i] = 0.5 * (jump[i] + jump[i - 1])  # jump[-1]: the mesh point 0 = 1
    return out


def crowding(Y, mesh, dm, ntst):
    """Largest count of interior points of the ``ntst``-interval equidistributed mesh in one
    interval of ``mesh`` (``np.searchsorted(mesh, target, "right") - 1`` bins, as
    ``mesh_too_coarse``)."""
    N, k1, _ = Y.shape
    m = k1 - 1
    d = np.empty(N)
    derivative_estimate(Y, mesh, dm, d)
    rho = np.empty(N)
    mean = 0.0
    for i in range(N):
        rho[i] = d[i] ** (1.0 / (m + 1))
        mean += rho[i]
    floor = 1e-3 * max(mean / N, 1e-300)
    F = np.empty(N + 1)
    F[0] = 0.0
    for i in range(N):
        F[i + 1] = F[i] + max(rho[i], floor) * (mesh[i + 1] - mesh[i])
    step = F[N] / ntst
    counts = np.zeros(N, np.int64)
    k = 0
    for j in range(1, ntst):
        t = j * step
        while k < N - 1 and F[k + 1] <= t:
            k += 1
        x = mesh[k] + (t - F[k]) * ((mesh[k + 1] - mesh[k]) / (F[k + 1] - F[k]))
        b = k  # the interval of mesh holding x (rounding may put x on a neighbour's side)
        while b > 0 and x < mesh[b]:
            b -= 1
        while b < N - 1 and x >= mesh[b + 1]:
            b += 1
        counts[b] += 1
    most = 0
    for i in range(N):
        if counts[i] > most:
            most = counts[i]
    return most


def largest_range(Y):
    """max_s (max_k Y[k, s] - min_k Y[k, s]) of the node values Y (K, n) (nan if one is nan)."""
    K, n = Y.shape
    out = 0.0
    for s in range(n):
        lo = Y[0, s]
        hi = Y[0, s]
        for k in range(1, K):
            v = Y[k, s]
            if v < lo:
                lo = v
            if v > hi:
                hi = v
            if v != v:
                return v
        if hi - lo > out:
            out = hi - lo
    return out


def compiled():
    """(derivative_estimate, crowding, largest_range) compiled, the helper too
    (:func:`~casquealer.core.kernels.compile_module_kernels`: ``crowding`` calls ``derivative_estimate``)."""
    done = compile_module_kernels(globals(), _PYTHON.values())
    return done["derivative_estimate"], done["crowding"], done["largest_range"]


#: the plain Python functions, before any rebinding
_PYTHON = {f.__name__: f for f in (derivative_estimate, crowding, largest_range)}
