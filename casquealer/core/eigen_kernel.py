"""What the product route of :mod:`casquealer.core.matrix_products` computes from LAPACK's dgeev of
a formed product, as one compiled loop.

From dgeev's packed real output (eigenvalues wr + i wi, left and right eigenvectors vl, vr with
a complex pair's vectors in two real columns), :func:`product_eigen_details` forms the complex
unit eigenvectors V (right) and U (left), the first-order error estimate of every eigenvalue
err_j = scale / |u_j^H v_j| (scale = n N eps max(g, 1), the condition number kappa_j =
1 / |u_j^H v_j| of unit vectors), log|mu_j|, and, with a flow direction f, the sine of the angle
between f and every eigenvector, |f/|f| - v_j (v_j^H f/|f|)|. The same quantities, in the same
order of summation, as the numpy code of
:func:`~casquealer.core.matrix_products.formed_product_eigenvalues`, which stays the pure-Python
path (``CASQUEALER_KERNELS=python``, or no numba).

Compiled by :func:`casquealer.core.kernels.compile_module_kernels` (see :func:`compiled`).
"""

from __future__ import annotations

import math

from casquealer.core.kernels import compile_module_kernels


def product_eigen_details(wr, wi, vl, vr, scale, flow, V, U, err, log_abs, align):
    """Fill V, U (n, n) complex, err, log_abs (n,) and, when ``flow`` has n entries, align (n,)
    from dgeev's wr, wi, vl, vr (module docstring). Returns max_j err_j / max(1, |mu_j|)."""
    n = wr.shape[0]
    j = 0
    while j < n:
        if wi[j] > 0 and j + 1 < n:  # a complex pair: v_j = vr_j + i vr_{j+1}, v_{j+1} = conj(v_j)
            for i in range(n):
                V[i, j] = complex(vr[i, j], vr[i, j + 1])
                V[i, j + 1] = complex(vr[i, j], -vr[i, j + 1])
                U[i, j] = complex(vl[i, j], vl[i, j + 1])
                U[i, j + 1] = complex(vl[i, j], -vl[i, j + 1])
            j += 2
        else:
            for i in range(n):
                V[i, j] = vr[i, j]
                U[i, j] = vl[i, j]
            j += 1
    worst = 0.0
    for j in range(n):
        d = U[0, j].conjugate() * V[0, j]
        for i in range(1, n):
            d += U[i, j].conjugate() * V[i, j]
        err[j] = scale / abs(d)
        a = abs(complex(wr[j], wi[j]))
        log_abs[j] = math.log(a) if a > 0 else -math.inf
        r = err[j] / max(1.0, a)
        if r > worst or r != r:
            worst = r
    if flow.shape[0] == n:
        nf = 0.0
        for i in range(n):
            nf += flow[i] * flow[i]
        nf = math.sqrt(nf)
        for j in range(n):
            if nf > 0:
                c = V[0, j].conjugate() * (flow[0] / nf)
                for i in range(1, n):
                    c += V[i, j].conjugate() * (flow[i] / nf)
                s = 0.0
                for i in range(n):
                    e = flow[i] / nf - V[i, j] * c
                    s += e.real * e.real + e.imag * e.imag
                align[j] = math.sqrt(s)
            else:
                align[j] = math.nan
    return worst


def compiled():
    """:func:`product_eigen_details` compiled (:func:`~casquealer.core.kernels.compile_module_kernels`)."""
    return compile_module_kernels(globals(), _PYTHON.values())["product_eigen_details"]


#: the plain Python functions, before any rebinding
_PYTHON = {f.__name__: f for f in (product_eigen_details,)}
