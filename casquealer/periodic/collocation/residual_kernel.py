"""The collocation residual and Jacobian values from the point-function outputs, as one compiled loop.

The same sums as :class:`_Assembler <casquealer.periodic.collocation.residual>` (forms "fixed" and
"free"), in the same order: the linear part sum_k Y_{i,k} l_k'(s_j) (and the continuity rows) as a
CSR product, minus h_i T f(Y_{i,j}); the phase row sum_{i,j} w_j sum_s Y_{i,j,s} Yref'_{i,j,s}; the
Jacobian values written into the constant template (compiled by
:func:`casquealer.core.kernels.compile_kernel`).
"""

from __future__ import annotations

from casquealer.core.kernels import compile_kernel


def assemble(Y, T, h, F, Jpts, Fp, prow, lin_ptr, lin_idx, lin_val, dref, w, template, jf_const,
             idx_jf, idx_T, idx_p, idx_ph, r, v):
    """Residual ``r`` (nY + 1) and Jacobian nonzeros ``v`` of the collocation equations (module
    docstring); F, Jpts, Fp: the point function's outputs (N m points, the parameter's column Fp
    may have zero rows for the "fixed" form)."""
    N, m, nnzj = idx_jf.shape
    n = idx_T.shape[2]
    nb = (m + 1) * n
    nY = N * nb
    for row in range(nY):
        s = 0.0
        for t in range(lin_ptr[row], lin_ptr[row + 1]):
            s += lin_val[t] * Y[lin_idx[t]]
        r[row] = s
    for t in range(v.shape[0]):
        v[t] = template[t]
    phase = 0.0
    for i in range(N):
        hT = h[i] * T
        for j in range(m):
            K = i * m + j
            dot = 0.0
            for s in range(n):
                r[i * nb + j * n + s] -= hT * F[K, s]
                dot += Y[i * nb + (j + 1) * n + s] * dref[i, j, s]
                v[idx_T[i, j, s]] = -h[i] * F[K, s]
                v[idx_ph[i, j, s]] = w[j] * dref[i, j, s]
            phase += dot * w[j]
            for q in range(nnzj):
                v[idx_jf[i, j, q]] = jf_const[i, j, q] - hT * Jpts[K, q]
            if Fp.shape[0] > 0:
                for q in range(prow.shape[0]):
                    v[idx_p[i, j, q]] = -hT * Fp[K, prow[q]]
    r[nY] = phase


def compiled_assemble():
    """:func:`assemble` compiled."""
    return compile_kernel(assemble)
