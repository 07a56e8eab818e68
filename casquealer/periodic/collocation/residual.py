"""The collocation residual and Jacobian: point functions in CasADi, assembly in numpy, and the
symbolic residual for the solvers that differentiate it themselves (IPOPT, fold curves).

Everything except the model is linear in the node values with the constant tables of the
scheme, so one flat CasADi function evaluates f, the nonzeros of df/dy and df/dp_k at the N m
collocation points (:class:`_PointEval`) and numpy assembles residual and Jacobian
(:class:`_Assembler`): the linear part of the residual is a CSR product whose rows add their
terms in the order of the symbolic residual, and the Jacobian has a fixed pattern whose
constant entries are a template and whose model entries are written into it by index.
Residual and Jacobian agree with CasADi's Jacobian of the symbolic residual
(tests/test_collocation.py compares them). ``ca.jacobian`` of the whole symbolic residual is
slow (the dense phase row and T/parameter columns defeat CasADi's colouring), hence the
row-block Jacobian :meth:`CollocationCore.jacobian` for the symbolic route.
"""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casquealer.core.errors import ParameterError
from casquealer.core.evaluation import BufferEvaluator, jit_map, jit_requested
from casquealer.core.ipopt import feasibility_solver
from casquealer.core.kernels import compiled_kernels
from casquealer.core.system import System
from casquealer.periodic.collocation import residual_kernel
from casquealer.periodic.collocation.condensation import CondensedSolver, kinematic_states
from casquealer.periodic.collocation.scheme import SCHEMES, collocation_table


# ------------------------------------------------------------------------------------------
# fast residual and Jacobian: point functions in CasADi, assembly in numpy
# ------------------------------------------------------------------------------------------
class _PointEval:
    """f(y, p), the nonzeros of df/dy and optionally df/dp_k at K points through the buffer API:
    the point function compiled to C and mapped over the K points where a C compiler works
    (:func:`~casquealer.core.evaluation.jit_map`, ``jit`` True), else one flat SX function with the K
    copies of the point function inlined, on CasADi's virtual machine (the same outputs bit for bit).

    This is the only model-dependent work of a residual/Jacobian evaluation; everything else
    is linear in the node values with the constant tables of the scheme (:class:`_Assembler`).
    """

    def __init__(self, system: System, K: int, k: int | None):
        y, p = system.y, system.p
        f = system.rhs_expr
        Jf = ca.jacobian(f, y)
        spf = Jf.sparsity()
        self.n, self.K = y.numel(), K
        self.jrow = np.asarray(spf.row(), int)
        self.jcol = np.repeat(np.arange(self.n), np.diff(np.asarray(spf.colind(), int)))
        self.nnzj = len(self.jrow)
        outs = [f, Jf.nz[:]]
        if k is not None:
            fp = ca.jacobian(f, p[k])
            self.prow = np.asarray(fp.sparsity().row(), int)
            outs.append(ca.densify(fp))
        else:
            self.prow = np.zeros(0, int)
        self.jit = False
        self.fun = jit_map(y, p, outs, K) if jit_requested() else None
        if self.fun is not None:
            self.jit = True
        else:
            g = ca.Function("colloc_point", [y, p], outs)
            Ys = ca.SX.sym("Yc", self.n, K)
            calls = [g(Ys[:, c], p) for c in range(K)]
            cols = [ca.horzcat(*[cl[i] for cl in calls]) for i in range(len(outs))]
            self.fun = ca.Function("colloc_points", [Ys, p], cols)
        self.ev = BufferEvaluator(self.fun)
        self.Yc = self.ev.args[0].reshape(K, self.n)  # write the point values here
        self.p = self.ev.args[1]
        self.F = self.ev.res[0].reshape(K, self.n)
        self.J = self.ev.res[1].reshape(K, self.nnzj)
        self.Fp = self.ev.res[2].reshape(K, self.n) if k is not None else None

    def run(self) -> None:
        self.ev._ev()


def _jacobian_dependence(system: System) -> np.ndarray:
    """dep[s, t]: f_s depends on y_t (structural sparsity of df/dy)."""
    spf = ca.jacobian(system.rhs_expr, system.y).sparsity()
    n = system.n_states
    dep = np.zeros((n, n), bool)
    dep[np.asarray(spf.row(), int), np.repeat(np.arange(n), np.diff(np.asarray(spf.colind(), int)))] = True
    return dep


class _Assembler:
    """Residual and Jacobian nonzeros of the collocation equations, assembled in numpy.

    Forms (unknowns x / data / rows, as in the module docstring):

    * ``"fixed"``: x = [Y, T], data = [Yref, p, h]; collocation, continuity, phase.
    * ``"free"`` (parameter k free): x = [Y, T, p_k], data = [Yref, p without p_k, h]; same rows.
    * ``"amp"``: as "free" with data + [Phi, yeq, eps] and the amplitude row (square).

    The Jacobian has a fixed pattern (:attr:`sparsity`, CSC): the constant entries of the
    scheme (l_k'(s_j), l_k(1), -1) are a template, the model-dependent ones are written into it
    by index from one :class:`_PointEval` call. Called as ``asm(x, data) -> [r, Jnz]``, like
    :class:`BufferEvaluator` of the equivalent CasADi function; sums are accumulated in the order
    of the symbolic residual (``CollocationCore.residual``), so the residual agrees with it to rounding.
    """

    def __init__(self, core: "CollocationCore", system: System, form: str, k: int | None = None):
        if form not in ("fixed", "free", "amp"):
            raise ValueError(form)
        tab = core.tab
        N, m, n, nY = core.N, core.m, core.n, core.nY
        self.N, self.m, self.n, self.nY, self.form, self.k = N, m, n, nY, form, k
        self.n_p = len(core.param_names)
        nb = (m + 1) * n
        self.pe = pe = core.point_eval(system, None if form == "fixed" else k)
        self.nrow = nY + 1 + (form == "amp")
        self.ncol = nY + 1 + (form != "fixed")
        self.D, self.end, self.w = tab.D, tab.end, tab.weights
        I = np.arange(N)[:, None, None]
        J = np.arange(m)[None, :, None]
        S = np.arange(n)[None, None, :]
        groups: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # collocation rows (i, j, s) = i nb + j n + s; node columns (i, k, s) = i nb + k n + s
        crow = I * nb + J * n + S  # (N, m, n)
        Kn = np.arange(m + 1)
        groups["D"] = (np.broadcast_to(crow[:, :, None, :], (N, m, m + 1, n)),
                       I[:, :, None] * nb + Kn[None, None, :, None] * n + S[:, :, None],
                       np.broadcast_to(tab.D.T[None, :, :, None], (N, m, m + 1, n)))
        q = np.arange(pe.nnzj)[None, None, :]
        groups["jf"] = (I * nb + J * n + pe.jrow[q], I * nb + (J + 1) * n + pe.jcol[q], np.zeros((N, m, pe.nnzj)))
        groups["T"] = (crow, np.full(crow.shape, nY), np.zeros(crow.shape))
        if form != "fixed":
            pr = pe.prow[None, None, :]
            groups["p"] = (I * nb + J * n + pr, np.full((N, m, len(pe.prow)), nY + 1), np.zeros((N, m, len(pe.prow))))
        krow = I[:, :, 0] * nb + m * n + np.arange(n)[None, :]  # continuity rows (N, n)
        groups["end"] = (np.broadcast_to(krow[:, None, :], (N, m + 1, n)),
                         I * nb + np.arange(m + 1)[None, :, None] * n + S[:, 0:1, :],
                         np.broadcast_to(tab.end[None, :, None], (N, m + 1, n)))
        groups["next"] = (krow, ((I[:, :, 0] + 1) % N) * nb + np.arange(n)[None, :], -np.ones((N, n)))
        inner_col = I * nb + (J + 1) * n + S  # (N, m, n)
        groups["ph"] = (np.full(inner_col.shape, nY), inner_col, np.zeros(inner_col.shape))
        if form == "amp":
            groups["amp"] = (np.full(inner_col.shape, nY + 1), inner_col, np.zeros(inner_col.shape))
        for g, (gr, gc, gv) in groups.items():
            shape = np.broadcast_shapes(np.shape(gr), np.shape(gc), np.shape(gv))
            groups[g] = tuple(np.broadcast_to(a, shape) for a in (gr, gc, gv))
        names = list(groups)
        rows = np.concatenate([np.ravel(groups[g][0]) for g in names]).astype(np.int64)
        cols = np.concatenate([np.ravel(groups[g][1]) for g in names]).astype(np.int64)
        vals = np.concatenate([np.ravel(groups[g][2]) for g in names])
        keys, inv = np.unique(cols * self.nrow + rows, return_inverse=True)  # CSC order
        self.nnz = len(keys)
        self.template = np.zeros(self.nnz)
        np.add.at(self.template, inv, vals)
        self.idx, o = {}, 0
        for g in names:
            size = np.size(groups[g][0])
            self.idx[g] = inv[o:o + size].reshape(np.shape(groups[g][0]))
            o += size
        self.indices = (keys % self.nrow).astype(np.int32)
        self.indptr = np.searchsorted(keys // self.nrow, np.arange(self.ncol + 1)).astype(np.int32)
        self.sparsity = ca.Sparsity(self.nrow, self.ncol, self.indptr.tolist(), self.indices.tolist())
        self.shape = (self.nrow, self.ncol)
        self.jf_const = self.template[self.idx["jf"]]
        self._cs: CondensedSolver | None = None
        self._kin = kinematic_states(_jacobian_dependence(system))
        self._tab = tab
        self._others = np.array([i for i in range(self.n_p) if i != k], int)
        self._dref_cache = None
        # the linear part of the main rows, sum_k Y_{i,k} l_k'(s_j) and sum_k Y_{i,k} l_k(1) - Y_{i+1,0},
        # as a CSR matrix whose rows list their terms in the order of the symbolic residual
        # (so its products agree with it to the last bit); and the per-point sum over states
        ent_c = [np.broadcast_to(I[:, :, None, :] * nb + Kn[None, None, :, None] * n + S[:, :, None, :],
                                 (N, m, m + 1, n)).transpose(0, 1, 3, 2),  # (i, j, s, k)
                 np.broadcast_to(tab.D.T[None, :, None, :], (N, m, n, m + 1))]
        kcols = np.concatenate([(I[:, 0, :, None] * nb + np.arange(m + 1)[None, None, :] * n
                                 + np.arange(n)[None, :, None]),
                                (((I[:, 0, :] + 1) % N) * nb + np.arange(n)[None, :])[:, :, None]], axis=2)
        kvals = np.broadcast_to(np.r_[tab.end, -1.0][None, None, :], (N, n, m + 2))
        lin_cols = np.concatenate([ent_c[0].reshape(N, m * n * (m + 1)), kcols.reshape(N, n * (m + 2))], axis=1)
        lin_vals = np.concatenate([ent_c[1].reshape(N, m * n * (m + 1)), kvals.reshape(N, n * (m + 2))], axis=1)
        lens = np.r_[np.full(m * n, m + 1), np.full(n, m + 2)]
        indptr = np.r_[0, np.cumsum(np.tile(lens, N))]
        self._lin = sp.csr_matrix((lin_vals.ravel(), lin_cols.ravel(), indptr), shape=(nY, nY))
        #: the compiled assembly (:mod:`.residual_kernel`) of the forms without the amplitude row
        self._kernel = residual_kernel.compiled_assemble() if compiled_kernels() and form != "amp" else None
        self._ssum = sp.csr_matrix((np.ones(N * m * n), np.arange(N * m * n), np.arange(0, N * m * n + 1, n)),
                                   shape=(N * m, N * m * n))

    @property
    def condensed(self) -> CondensedSolver:
        if self._cs is None:
            self._cs = CondensedSolver(self.N, self.m, self.n, self.sparsity, self._kin, self._tab)
        return self._cs

    def _unpack(self, x, data):
        N, m, n, nY, n_p = self.N, self.m, self.n, self.nY, self.n_p
        x = np.asarray(x, float).ravel()
        data = np.asarray(data, float).ravel()
        Y = x[:nY].reshape(N, m + 1, n)
        T = x[nY]
        p = self.pe.p  # written in place: the point function's parameter input
        if self.form == "fixed":
            p[:] = data[nY:nY + n_p]
            o = nY + n_p
        else:
            p[self._others] = data[nY:nY + n_p - 1]
            p[self.k] = x[nY + 1]
            o = nY + n_p - 1
        return Y, T, p, data[o:o + N], data, o + N

    def _points(self, Y, p):
        pe = self.pe
        pe.Yc.reshape(self.N, self.m, self.n)[...] = Y[:, 1:, :]
        pe.run()
        return pe.F.reshape(self.N, self.m, self.n)

    def _dref(self, Yref: np.ndarray) -> np.ndarray:
        """sum_k Yref_{i,k} l_k'(s_j), (N, m, n), kept for the last reference (it changes once
        per continuation point, not per Newton iteration)."""
        last = self._dref_cache
        if last is not None and np.array_equal(last[0], Yref):
            return last[1]
        dref = (self._lin @ Yref).reshape(self.N, self.m + 1, self.n)[:, :self.m, :]
        self._dref_cache = (Yref.copy(), dref)
        return dref

    def _residual(self, Y, T, h, F, data, o):
        N, m, n, nY = self.N, self.m, self.n, self.nY
        r = np.empty(self.nrow)
        main = r[:nY].reshape(N, m + 1, n)
        main[...] = (self._lin @ Y.reshape(nY)).reshape(N, m + 1, n)
        hT = h * T
        main[:, :m, :] -= hT[:, None, None] * F
        dref = self._dref(data[:nY])
        dots = self._ssum @ (Y[:, 1:, :] * dref).reshape(N * m * n)  # in order over the states
        r[nY] = np.cumsum(dots.reshape(N, m) * self.w)[-1]
        wdref = self.w[None, :, None] * dref
        aux = None
        if self.form == "amp":
            Phi = data[o:o + N * m * n].reshape(N, m, n)
            yeq = data[o + N * m * n:o + N * m * n + n]
            eps = data[o + N * m * n + n]
            hw = h[:, None] * self.w[None, :]
            num = _ordered_sum(Y[:, 1:, :] - yeq, Phi, hw)
            den = _ordered_sum(Phi, Phi, hw)
            r[nY + 1] = num / den - eps
            aux = (Phi, hw, den)
        return r, hT, wdref, aux

    def residual(self, x, data) -> np.ndarray:
        Y, T, p, h, data, o = self._unpack(x, data)
        F = self._points(Y, p)
        return self._residual(Y, T, h, F, data, o)[0]

    def __call__(self, x, data) -> list[np.ndarray]:
        Y, T, p, h, data, o = self._unpack(x, data)
        F = self._points(Y, p)
        if self._kernel is not None:
            return self._compiled(Y, T, h, data)
        r, hT, wdref, aux = self._residual(Y, T, h, F, data, o)
        pe, idx = self.pe, self.idx
        v = self.template.copy()
        v[idx["jf"]] = self.jf_const - hT[:, None, None] * pe.J.reshape(self.N, self.m, pe.nnzj)
        v[idx["T"]] = -h[:, None, None] * F
        if self.form != "fixed":
            v[idx["p"]] = -hT[:, None, None] * pe.Fp.reshape(self.N, self.m, self.n)[:, :, pe.prow]
        v[idx["ph"]] = wdref
        if aux is not None:
            Phi, hw, den = aux
            v[idx["amp"]] = hw[:, :, None] * Phi / den
        return [r, v]

    def _compiled(self, Y: np.ndarray, T: float, h: np.ndarray, data: np.ndarray) -> list[np.ndarray]:
        """[r, Jnz] by the compiled kernel, from the point function's outputs just computed."""
        pe, idx, lin = self.pe, self.idx, self._lin
        if not hasattr(self, "_kargs"):
            as_int = lambda a: np.ascontiguousarray(a, np.int64)  # noqa: E731
            empty = np.zeros((self.N, self.m, 0), np.int64)
            self._kargs = (as_int(pe.prow), as_int(lin.indptr), as_int(lin.indices), np.ascontiguousarray(lin.data))
            self._kidx = (as_int(idx["jf"]), as_int(idx["T"]), as_int(idx.get("p", empty)), as_int(idx["ph"]))
            self._no_fp = np.zeros((0, self.n))
        r, v = np.empty(self.nrow), np.empty(self.nnz)
        Fp = pe.Fp if pe.Fp is not None else self._no_fp
        self._kernel(Y.reshape(-1), float(T), np.ascontiguousarray(h), pe.F, pe.J, Fp, self._kargs[0], *self._kargs[1:],
                     np.ascontiguousarray(self._dref(data[:self.nY])), self.w, self.template,
                     np.ascontiguousarray(self.jf_const), *self._kidx, r, v)
        return [r, v]

    def csc(self, k: int, nz: np.ndarray) -> sp.csc_matrix:
        """The Jacobian as a CSC matrix (``k`` is ignored: for the :class:`BufferEvaluator` interface):
        a shallow copy of one pattern matrix with its own values (the index arrays are shared, and
        scipy never modifies those of a matrix in canonical form)."""
        if not hasattr(self, "_pattern_csc"):
            self._pattern_csc = sp.csc_matrix((np.zeros(self.nnz), self.indices, self.indptr), shape=self.shape)
            self._pattern_csc.has_canonical_format = True
        J = copy.copy(self._pattern_csc)
        J.data = np.asarray(nz, float)
        return J


def _ordered_sum(A: np.ndarray, B: np.ndarray, w: np.ndarray) -> float:
    """sum over (i, j) of w[..j] * (sum_s A[i,j,s] B[i,j,s]), each sum accumulated in order (as the
    symbolic residual does), w of shape (m,) or (N, m)."""
    dot = A[:, :, 0] * B[:, :, 0]
    for s in range(1, A.shape[2]):
        dot = dot + A[:, :, s] * B[:, :, s]
    terms = (w * dot).ravel()
    return float(np.cumsum(terms)[-1]) if len(terms) else 0.0


# ------------------------------------------------------------------------------------------
# the symbolic core, built once per (system structure, ntst, ncol, scheme)
# ------------------------------------------------------------------------------------------
class CollocationCore:
    """What one (system structure, ntst, ncol, scheme) shares: the symbols, the symbolic
    residual (built on first use: only the IPOPT route and the generic CasADi functions need
    it), the point functions and the numpy assemblers of the Newton route."""

    def __init__(self, system: System, ntst: int, ncol: int, scheme: str):
        if int(ntst) != ntst or ntst < 2:
            raise ParameterError(f"ntst must be an integer >= 2, got {ntst!r}")
        self.tab = tab = collocation_table(ncol, scheme)
        n, N, m = system.n_states, int(ntst), tab.ncol
        self.n, self.N, self.m = n, N, m
        self.param_names = list(system.param_names)
        self.nY = nY = N * (m + 1) * n
        self.Y = ca.SX.sym("Y", nY)
        self.T = ca.SX.sym("T")
        self.psyms = [ca.SX.sym(f"p_{name}") for name in self.param_names]
        self.Yref = ca.SX.sym("Yref", nY)
        self.h = ca.SX.sym("h", N)
        self.system = system
        self._sym: dict | None = None
        self._funcs: dict = {}

    def _symbolic(self) -> dict:
        """The symbolic residual (collocation, continuity, periodicity, phase)."""
        if self._sym is None:
            system, tab = self.system, self.tab
            n, N, m = self.n, self.N, self.m
            Y, T, Yref, h = self.Y, self.T, self.Yref, self.h
            p = ca.vertcat(*self.psyms)
            Ym = ca.reshape(Y, n, N * (m + 1))
            Yr = ca.reshape(Yref, n, N * (m + 1))
            inner = [i * (m + 1) + j for i in range(N) for j in range(1, m + 1)]
            Yc = Ym[:, inner]
            Fc = system.rhs.map(N * m)(Yc, ca.repmat(p, 1, N * m))
            D, end, w = ca.DM(tab.D), ca.DM(tab.end), tab.weights
            parts, phase = [], 0
            for i in range(N):
                Yi = Ym[:, i * (m + 1):(i + 1) * (m + 1)]
                col = ca.mtimes(Yi, D) - h[i] * T * Fc[:, i * m:(i + 1) * m]
                nxt = ((i + 1) % N) * (m + 1)
                cont = ca.mtimes(Yi, end) - Ym[:, nxt]
                parts += [ca.vec(col), cont]
                dref = ca.mtimes(Yr[:, i * (m + 1):(i + 1) * (m + 1)], D)
                for j in range(m):
                    phase += w[j] * ca.dot(Yi[:, j + 1], dref[:, j])
            main = ca.vertcat(*parts)
            self._sym = {"main": main, "phase": phase, "residual": ca.vertcat(main, phase)}
        return self._sym

    @property
    def main(self) -> ca.SX:
        return self._symbolic()["main"]

    @property
    def phase(self) -> ca.SX:
        return self._symbolic()["phase"]

    @property
    def residual(self) -> ca.SX:
        return self._symbolic()["residual"]

    def point_eval(self, system: System, k: int | None) -> _PointEval:
        """The point function at the N m collocation points (f, df/dy, df/dp_k), cached."""
        key = ("points", k)
        if key not in self._funcs:
            self._funcs[key] = _PointEval(system, self.N * self.m, k)
        return self._funcs[key]

    def assembler(self, system: System, form: str, k: int | None = None) -> _Assembler:
        """The numpy residual/Jacobian of ``form`` ("fixed", "free", "amp"), cached."""
        key = ("assembler", form, k)
        if key not in self._funcs:
            self._funcs[key] = _Assembler(self, system, form, k)
        return self._funcs[key]

    def jacobian(self, x: ca.SX) -> ca.SX:
        """d(residual)/dx, assembled row block by row block.

        ``ca.jacobian`` of the whole residual is slow here: the phase row is dense and so are the
        T and parameter columns, which defeats CasADi's one-sided colouring. The banded
        collocation/continuity block (forward mode, few colours) and the dense phase row (reverse
        mode) are differentiated separately, which is fast.
        """
        return ca.vertcat(ca.jacobian(self.main, x), ca.jacobian(self.phase, x))

    # -- functions, built lazily ------------------------------------------------------------
    def free_symbols(self, k: int):
        x = ca.vertcat(self.Y, self.T, self.psyms[k])
        data = ca.vertcat(self.Yref, *[s for i, s in enumerate(self.psyms) if i != k], self.h)
        return x, data

    def residual_function(self, x: ca.SX, data: ca.SX, extra: ca.SX | None = None,
                          extra_data: ca.SX | None = None, name: str = "g") -> ca.Function:
        """(x, data) -> residual (plus ``extra`` rows) as a Function whose Jacobian is supplied
        (``custom_jacobian``, assembled by row blocks), for solvers that differentiate it
        themselves (IPOPT): CasADi's own Jacobian of this whole residual is slow to build."""
        rows = [self.main, self.phase] + ([extra] if extra is not None else [])
        data_all = data if extra_data is None else ca.vertcat(data, extra_data)
        g = ca.vertcat(*rows)
        Jx = ca.vertcat(*[ca.jacobian(r, x) for r in rows])
        Jd = ca.vertcat(*[ca.jacobian(r, data_all) for r in rows])
        out = ca.SX.sym("g_out", g.numel())
        jac = ca.Function(f"jac_{name}", [x, data_all, out], [Jx, Jd])
        return ca.Function(name, [x, data_all], [g], {"custom_jacobian": jac, "jac_penalty": 0})

    def ipopt_solver(self, tol: float, max_iter: int) -> ca.Function:
        """IPOPT on the square feasibility problem F(x; data) = 0, zero objective.

        The primal step of a square equality-constrained problem does not depend on the
        Hessian of the Lagrangian, so the limited-memory approximation is used; the constraint
        Jacobian is the exact row-block one (``residual_function``).
        """
        key = ("ipopt", tol, max_iter)
        if key not in self._funcs:
            x = ca.vertcat(self.Y, self.T)
            data = ca.vertcat(self.Yref, *self.psyms, self.h)
            g = self.residual_function(x, data)
            X, P = ca.MX.sym("x", x.numel()), ca.MX.sym("p", data.numel())
            self._funcs[key] = feasibility_solver(X, P, g(X, P), tol, max_iter, True, "coll_ipopt")
        return self._funcs[key]


def collocation_core(system: System, ntst: int, ncol: int, scheme: str) -> CollocationCore:
    scheme = "radau" if scheme == "radau" else ("gauss" if scheme in SCHEMES else scheme)
    key = ("collocation_core", int(ntst), int(ncol), scheme)
    cache = system.structure_cache
    if key not in cache:
        cache[key] = CollocationCore(system, ntst, ncol, scheme)
    return cache[key]
