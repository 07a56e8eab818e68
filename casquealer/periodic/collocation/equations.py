"""Orthogonal collocation for periodic orbits of any :class:`~casquealer.system.System`.

The orbit of y' = f(y, p) with unknown period T is sought in normalised time tau = t / T on
[0, 1], where it satisfies

    dy/dtau = T f(y, p),        y(1) = y(0),        int_0^1 <y(tau), y_ref'(tau)> dtau = 0.

The last condition is AUTO's integral phase condition: it fixes the time shift of the orbit
relative to a reference orbit y_ref (the previous solution or the initial guess).

Discretisation
--------------
The mesh 0 = tau_0 < tau_1 < ... < tau_N = 1 (``ntst`` = N intervals, uniform or given) has
interval lengths h_i. On interval i the orbit is the polynomial of degree m (``ncol``)

    y(tau_i + h_i s) = sum_{k=0}^{m} Y_{i,k} l_k(s),     s in [0, 1],

with l_k the Lagrange basis on the nodes s_0 = 0 < s_1 < ... < s_m, where s_1..s_m are the m
Gauss-Legendre points (``scheme="gauss"``, superconvergent: error O(h^{2m}) at the mesh points)
or the Radau IIA points (``scheme="radau"``, s_m = 1, order 2m - 1), from
``casadi.collocation_points``. The equations are

    collocation   sum_k Y_{i,k} l_k'(s_j) - h_i T f(Y_{i,j}, p) = 0,   j = 1..m,
    continuity    sum_k Y_{i,k} l_k(1) - Y_{i+1,0} = 0,   (Y_{N,0} := Y_{0,0}: periodicity)
    phase         sum_i sum_j w_j <Y_{i,j}, sum_k Yref_{i,k} l_k'(s_j)> = 0,

where w_j are the quadrature weights of the collocation points (the h_i of the quadrature and
the 1/h_i of the derivative cancel). That is N(m+1)n + 1 equations for the N(m+1)n values Y
and T: a square system at fixed parameters; one equation short (a curve) when a parameter
is free.

Unknown layout
--------------
``x = [Y_{0,0}, Y_{0,1}, ..., Y_{0,m}, Y_{1,0}, ..., Y_{N-1,m}, T, param]``, each Y_{i,k} a block
of n states: the value of state s at node k of interval i is ``x[(i*(m+1) + k)*n + s]``. T is
``x[N(m+1)n]`` and the free parameter (continuation form only) is ``x[-1]``. The data vector
of the continuation form is ``[Yref (same layout as Y), the other parameters (in
System.param_names order without the free one), h (N interval lengths)]``.

What evaluates the residual is built once per (system structure, ntst, ncol, scheme) and
cached in ``system.structure_cache`` (shared by all parameter variants of a model): parameters, the
reference orbit and the mesh are inputs, so changing any of them (continuation, mesh
adaptation) never rebuilds anything.
"""

from __future__ import annotations

from typing import Any, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp

from casquealer.core.errors import ConvergenceError, ParameterError
from casquealer.core.system import System
from casquealer.equilibria.equilibrium import equilibrium_inside
from casquealer.models.smoothing import project_sliders
from casquealer.periodic.collocation.mesh import (
    adapt_mesh,
    check_mesh,
    interval_defects,
    largest_node_range,
    mesh_too_coarse,
    node_times,
    nodes_on_mesh,
    orbit_from_nodes,
)
from casquealer.periodic.collocation.problem import CollocationProblem
from casquealer.periodic.collocation.residual import collocation_core
from casquealer.periodic.collocation.solve import (
    DEFAULT_SOLVER,
    SOLVERS,
    check_orbit_solution,
    newton_collocation,
    solve_ipopt_fixed,
)
from casquealer.periodic.discretisation import PeriodicEquations
from casquealer.periodic.measures import N_MEASURE, joint_direction, signal_measures_many
from casquealer.periodic.orbit import PeriodicOrbit


# ------------------------------------------------------------------------------------------
# public class
# ------------------------------------------------------------------------------------------
class CollocationEquations(PeriodicEquations):
    """The collocation equations of periodic orbits of ``system`` on a mesh (bound form of the
    :class:`~casquealer.periodic.collocation.method.Collocation` descriptor).

    Parameters
    ----------
    system : System
        The model (its parameter values are the fixed parameters).
    ntst, ncol : int
        Number of mesh intervals N and polynomial degree m (collocation points per interval).
    scheme : {"gauss", "radau"}
        Gauss-Legendre (default) or Radau IIA collocation points.
    param : str, optional
        Name of a free (continuation) parameter: then :attr:`x` ends with it and
        :attr:`residual` has one equation fewer than unknowns.
    mesh : array (N+1,), optional
        Mesh points 0 = tau_0 < ... < tau_N = 1 (default uniform).

    Notes
    -----
    Use with the continuation engine::

        col = CollocationEquations(model, 40, 4, param="kx")
        prob = col.problem()     # a CasadiResidual; CasadiResidual(col.x, col.residual, col.data)
                                 # works too but its Jacobian construction is much slower
        x0 = col.pack(orbit)                      # [Y, T, kx] from any PeriodicOrbit
        res = continue_curve(prob, x0, col.param_index, data=col.data_value(orbit),
                             update_data=col.update_data, weights=col.weights())
        orbits = [col.orbit(x) for x in res.x]
    """

    def __init__(self, system: System, ntst: int = 40, ncol: int = 4, scheme: str = "gauss",
                 param: str | None = None, mesh: Sequence[float] | None = None, method=None):
        self.system = system
        self.method = method
        self.core = collocation_core(system, ntst, ncol, scheme)
        self.tab = self.core.tab
        self.ntst, self.ncol, self.scheme = self.core.N, self.core.m, self.tab.scheme
        self.mesh = check_mesh(mesh, self.ntst)
        self.param = param
        self.param_k = system.param_index(param) if param is not None else None

    # -- sizes and symbols ------------------------------------------------------------------
    @property
    def n_y(self) -> int:
        """Number of node values N (m+1) n."""
        return self.core.nY

    @property
    def period_index(self) -> int:
        return self.core.nY

    @property
    def param_index(self) -> int | None:
        """Index of the free parameter in x (the last entry), or None."""
        return None if self.param is None else self.core.nY + 1

    @property
    def x(self) -> ca.SX:
        """Symbolic unknowns [Y, T] or, with a free parameter, [Y, T, param]."""
        if self.param is None:
            return ca.vertcat(self.core.Y, self.core.T)
        return self.core.free_symbols(self.param_k)[0]

    @property
    def data(self) -> ca.SX:
        """Symbolic data: [Yref, p, h] (fixed parameters) or [Yref, p without param, h]."""
        if self.param is None:
            return ca.vertcat(self.core.Yref, *self.core.psyms, self.core.h)
        return self.core.free_symbols(self.param_k)[1]

    @property
    def residual(self) -> ca.SX:
        """Symbolic residual (collocation, continuity, periodicity, phase), N(m+1)n + 1 equations."""
        return self.core.residual

    @property
    def model(self) -> System:
        return self.system

    def problem(self) -> CollocationProblem:
        """The residual for :func:`~casquealer.continuation.engine.continue_curve` (cached per system
        structure, mesh size, scheme and free parameter)."""
        key = ("problem", self.param_k)
        if key not in self.core._funcs:
            self.core._funcs[key] = CollocationProblem(self)
        return self.core._funcs[key]

    # -- numeric packing --------------------------------------------------------------------
    def nodes_of(self, orbit: PeriodicOrbit) -> np.ndarray:
        """Values of an orbit at this discretisation's nodes, shape (N, m+1, n)."""
        if orbit.n_states != self.core.n:
            raise ParameterError(f"orbit has {orbit.n_states} states, the system {self.core.n}")
        return nodes_on_mesh(orbit, self.mesh, self.tab)

    def pack(self, orbit: PeriodicOrbit) -> np.ndarray:
        """Numeric x for an orbit of any method (re-interpolated onto the mesh)."""
        x = np.r_[self.nodes_of(orbit).ravel(), orbit.period]
        if self.param is not None:
            value = orbit.system.param(self.param) if orbit.system is not None else self.system.param(self.param)
            x = np.r_[x, value]
        return x

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, float, float | None]:
        """(Y of shape (N, m+1, n), T, param value or None) from x."""
        x = np.asarray(x, float).ravel()
        Y = x[:self.core.nY].reshape(self.ntst, self.ncol + 1, self.core.n)
        return Y, float(x[self.core.nY]), (float(x[-1]) if self.param is not None else None)

    def data_value(self, ref: PeriodicOrbit | np.ndarray, system: System | None = None) -> np.ndarray:
        """Numeric data for a reference orbit (a PeriodicOrbit or an x vector) and the fixed
        parameters of ``system`` (default: this discretisation's system)."""
        Yref = self.nodes_of(ref).ravel() if isinstance(ref, PeriodicOrbit) else np.asarray(ref, float)[:self.core.nY]
        pv = (system or self.system).param_vector()
        if self.param is not None:
            pv = np.delete(pv, self.param_k)
        return np.r_[Yref, pv, np.diff(self.mesh)]

    def update_data(self, x: np.ndarray, data: Any = None) -> np.ndarray:
        """New data after an accepted point x: the phase reference becomes x's orbit (the fixed
        parameters and the mesh, the rest of :meth:`data_value`, are this discretisation's)."""
        nY = self.core.nY
        tail = self.__dict__.get("_data_tail")
        if tail is None or tail[0] is not self.system or tail[1] is not self.mesh:
            tail = self._data_tail = (self.system, self.mesh, self.data_value(np.zeros(nY))[nY:])
        out = np.empty(nY + len(tail[2]))
        out[:nY] = np.asarray(x, float).ravel()[:nY]
        out[nY:] = tail[2]
        return out

    def weights(self, param_weight: float = 1.0) -> np.ndarray:
        """Arclength weights: node values weighted by their share of the period (so the norm
        approximates the L2 norm of the orbit), T and the parameter by 1 (or ``param_weight``)."""
        wn = np.diff(self.mesh)[:, None, None] * np.ones((1, self.ncol + 1, self.core.n)) / (self.ncol + 1)
        w = np.r_[wn.ravel(), 1.0]
        return np.r_[w, param_weight] if self.param is not None else w

    def system_at(self, x: np.ndarray) -> System:
        """The system with the free parameter set from x."""
        if self.param is None:
            return self.system
        return self.system.with_params(**{self.param: float(np.asarray(x).ravel()[-1])})

    def orbit(self, x: np.ndarray, info: dict | None = None) -> PeriodicOrbit:
        """PeriodicOrbit from x (free parameter applied to the system)."""
        Y, T, _ = self.unpack(x)
        return orbit_from_nodes(self.system_at(x), Y, T, self.mesh, self.tab, info or {})

    def samples(self, x: np.ndarray, n: int = 256) -> np.ndarray:
        """Uniform samples Y(tau_k), tau_k = k / n, of the orbit x, shape (n, n_states): the
        values of ``self.orbit(x).sample(n)[1]`` (the orbit's piecewise interpolation), from one
        product with a cached sparse matrix instead of building the orbit (for amplitude
        measures along a branch)."""
        x = np.asarray(x, float).ravel()
        return self._sampler(n) @ x[:self.core.nY].reshape(-1, self.core.n)

    def _sampler(self, n: int) -> sp.csr_matrix:
        """The sample matrix of :meth:`_sample_matrix` for n samples, built once."""
        cache = self.__dict__.setdefault("_samplers", {})
        if int(n) not in cache:
            cache[int(n)] = self._sample_matrix(int(n))
        return cache[int(n)]

    def measures(self, x: np.ndarray, n: int | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """(first-harmonic amplitudes, half peak-to-peak, u_HB) of the orbit x: the displacement
        part (the DOFs of a mechanical model, else every state) of :meth:`samples`."""

        first, peak, strain = self.measures_many(np.asarray(x, float)[None], n)
        return first[0], peak[0], float(strain[0])

    def measures_many(self, X: np.ndarray, n: int | None = None,
                      chunk: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`measures` of the orbits X (P, len(x)) on this mesh, ``chunk`` at a time: their
        samples from one sparse product, the measures from
        :func:`~casquealer.periodic.measures.signal_measures_many`."""
        ndof = getattr(self.system, "n_dof", self.system.n_states)
        if "_joint_direction" not in self.__dict__:  # at the system's parameters: computed once
            self._joint_direction = joint_direction(self.system)
        key, nn = int(n or N_MEASURE), self.core.n
        S = self._sampler(key)
        X = np.asarray(X, float).reshape(len(X), -1)
        parts = []
        for lo in range(0, len(X), chunk):
            nodes = X[lo:lo + chunk, :self.core.nY].reshape(-1, self.core.nY // nn, nn)[:, :, :ndof]  # (P, rows, d)
            P, rows = nodes.shape[0], nodes.shape[1]
            q = (S @ nodes.transpose(1, 0, 2).reshape(rows, P * ndof)).reshape(key, P, ndof)
            parts.append(signal_measures_many(q.transpose(1, 0, 2), self._joint_direction))
        if not parts:
            return np.zeros((0, ndof)), np.zeros((0, ndof)), np.zeros(0)
        return tuple(np.concatenate([p[i] for p in parts]) for i in range(3))  # type: ignore[return-value]

    def _sample_matrix(self, n: int) -> sp.csr_matrix:
        """B with samples = B @ (node values, (N (m+1), n_states)), replicating
        :func:`orbit_from_nodes` (stored rows as combinations of the nodes) and
        ``PeriodicOrbit._eval_piecewise`` (Lagrange weights on the stored times)."""
        N, m, tab = self.ntst, self.ncol, self.tab
        nn = N * (m + 1)
        tn = node_times(self.mesh, tab)
        if tab.radau:
            t = np.r_[tn[:, :m].ravel(), 1.0]
            rows = [sp.eye(nn, format="csr")[[i * (m + 1) + j for i in range(N) for j in range(m)]],
                    sp.csr_matrix(([1.0], ([0], [nn - 1])), shape=(1, nn))]
            kk = m
        else:
            t = np.r_[tn.ravel(), 1.0]
            rows = [sp.eye(nn, format="csr"),
                    sp.csr_matrix((tab.end, (np.zeros(m + 1, int), (N - 1) * (m + 1) + np.arange(m + 1))), shape=(1, nn))]
            kk = m + 1
        R = sp.vstack(rows, format="csr")  # stored orbit rows from the node values
        s = np.arange(n) / n
        n_int = (len(t) - 1) // kk
        idx = np.clip(np.searchsorted(t[::kk], s, side="right") - 1, 0, n_int - 1)
        cols = idx[:, None] * kk + np.arange(kk + 1)[None, :]
        nodes = t[cols]
        diff = s[:, None] - nodes
        L = np.empty_like(nodes)
        for a in range(kk + 1):
            others = [b for b in range(kk + 1) if b != a]
            L[:, a] = np.prod(diff[:, others] / (nodes[:, [a]] - nodes[:, others]), axis=1)
        Lm = sp.csr_matrix((L.ravel(), cols.ravel(), np.arange(0, L.size + 1, kk + 1)), shape=(n, len(t)))
        return (Lm @ R).tocsr()

    # -- the discretisation interface (casquealer.periodic.discretisation) ---------------------------
    def symbolic(self):
        return self.x, self.data, self.residual

    def param_slots(self, names) -> list[int]:
        """Data = [Yref, parameters without the free one, h]: the slots of the named parameters."""
        k1 = self.param_k
        ks = [self.system.param_index(n) for n in names]
        return [self.n_y + (k if k1 is None or k < k1 else k - 1) for k in ks]

    def omega(self, x: np.ndarray) -> float:
        return float(2 * np.pi / x[self.n_y])

    def orbit_size(self, x: np.ndarray) -> float:
        """The largest peak-to-peak range of any state over the nodes."""
        return largest_node_range(np.asarray(x[:self.n_y]).reshape(-1, self.core.n))

    def equilibrium_of(self, x: np.ndarray, value: float | None = None) -> np.ndarray:
        """The equilibrium the orbit x surrounds, at the parameter ``value`` (default x's)
        (:func:`~casquealer.equilibria.equilibrium.equilibrium_inside`; cached for the last few values)."""
        pval = float(x[-1]) if value is None else float(value)
        cache = self.__dict__.setdefault("_equilibria", {})
        yeq = cache.get(pval)
        if yeq is None:
            if len(cache) > 8:
                cache.clear()
            Y = np.asarray(x[:self.n_y]).reshape(-1, self.core.n)
            yeq = cache[pval] = equilibrium_inside(self.system.with_params(**{self.param: pval}), self.param,
                                                   Y.mean(axis=0), self.orbit_size(x))
        return yeq

    def deviation(self, x: np.ndarray) -> np.ndarray:
        """The node values about their mean (:meth:`shape`): near a Hopf point the mean is the
        equilibrium to second order in the amplitude, and unlike a root of f it cannot jump to
        another equilibrium between two points of a large orbit."""
        return self.shape(x)

    def deviation_weights(self) -> np.ndarray:
        return self.weights()[:self.n_y]

    def max_abs(self, x: np.ndarray) -> float:
        return float(np.max(np.abs(x[:self.n_y])))

    def defect(self, x: np.ndarray) -> float:
        """The largest interval defect h_i^{m+1} |y^{(m+1)}|_i of x
        (:func:`~casquealer.periodic.collocation.mesh.interval_defects`)."""
        Y, _, _ = self.unpack(x)
        return float(interval_defects(Y, self.mesh, self.tab).max())

    def shape(self, x: np.ndarray) -> np.ndarray:
        """The node values about their mean (the sign flips onto the half-period-shifted copy)."""
        Y = np.asarray(x[:self.n_y], float).reshape(-1, self.core.n)
        if "_mean_row" not in self.__dict__:
            self._mean_row = np.full(len(Y), 1.0 / len(Y))
        return (Y - self._mean_row @ Y).ravel()  # the mean as one matrix-vector product

    #: the collocation residual is smooth (non-smooth joints are smoothed first)
    smooth_residual = True

    def invariant(self, param_weight: float, x0: np.ndarray):
        return collocation_invariant(self, param_weight, leading_state(self, x0))

    def at_equilibrium(self, x: np.ndarray, value: float, omega: float) -> np.ndarray:
        yeq = self.equilibrium_of(x, value)
        x = x.copy()
        nY, n = self.n_y, self.core.n
        x[:nY] = np.tile(yeq, nY // n)
        x[nY], x[-1] = 2 * np.pi / omega, value
        return x

    def describe(self) -> dict:
        """The settings as a plain record (the branch's ``meta["options"]``), with the actual mesh."""
        m = self.method
        return {"ntst": self.ntst, "ncol": self.ncol, "scheme": self.scheme, "mesh": self.mesh.tolist(),
                "adapt": getattr(m, "adapt", None), "remesh": getattr(m, "remesh", None)}

    def describe_branch(self, point_equations: list | None) -> tuple[dict, dict]:
        """The record with the mesh of every point (``meshes``, ``mesh_index``) when the mesh was
        re-adapted along the branch, and the number of re-meshings."""
        rec = self.describe()
        if point_equations is None:
            return rec, {}
        meshes, index = [], []
        for e in point_equations:
            k = next((j for j, mj in enumerate(meshes) if mj is e.mesh), None)
            if k is None:
                meshes.append(e.mesh)
                k = len(meshes) - 1
            index.append(k)
        rec["meshes"] = [mj.tolist() for mj in meshes]
        rec["mesh_index"] = index
        return rec, {"remeshes": len(meshes) - 1}

    # -- the mesh along a branch -------------------------------------------------------------------
    def rediscretise_monitor(self, min_steps: int = 12):
        """Monitor ``(x, k) -> bool``: the mesh has become too coarse for the orbit x
        (:func:`~casquealer.periodic.collocation.mesh.mesh_too_coarse`: the mesh that equidistributes
        its error estimate, as AUTO-07p adapts, crowds one interval of this mesh). Not within
        ``min_steps`` of the segment's start, nor on a step whose parameter increment changed sign
        (a fold, which the engine locates on steps no monitor stopped)."""
        state: dict = {"n": 0, "prev": None, "dp": None}
        ip = len(self.weights(1.0)) - 1

        def monitor(x, k):
            prev, state["prev"] = state["prev"], x
            state["n"] += 1
            if prev is None or state["n"] < min_steps:
                return False
            dp, dp_prev = float(x[ip] - prev[ip]), state["dp"]
            state["dp"] = dp
            if dp_prev is None or dp * dp_prev <= 0:
                return False
            return mesh_too_coarse(self.unpack(x)[0], self.mesh, self.tab)
        return monitor

    def on_mesh(self, mesh: np.ndarray) -> "CollocationEquations":
        """The same discretisation on another mesh."""
        return CollocationEquations(self.system, self.ntst, self.ncol, self.scheme, param=self.param, mesh=mesh,
                                    method=self.method)

    def rediscretise(self, x: np.ndarray, tangent: np.ndarray):
        """The equations on the mesh :func:`~casquealer.periodic.collocation.mesh.adapt_mesh` makes for
        the orbit x, with x re-solved on it at its parameter (directly, else through the mesh halfway
        between) and the tangent re-interpolated like an orbit; None when the orbit cannot be carried
        over."""
        orbit = self.orbit(x)
        target = adapt_mesh(orbit)
        for steps in ([target], [0.5 * (self.mesh + target), target]):
            try:
                current = orbit
                for mesh in steps:
                    current = self.on_mesh(mesh).fixed_orbit(current)
            except ConvergenceError:
                continue
            new = self.on_mesh(target)
            t_fake = self.orbit(np.r_[tangent[:self.n_y], 1.0, x[-1]])
            t_new = new.pack(t_fake)
            t_new[-2:] = tangent[self.n_y], tangent[-1]
            return new, new.pack(current), t_new
        return None

    def unresolved(self, x: np.ndarray) -> str | None:
        """Why the orbit x, which :meth:`rediscretise` could not carry onto the mesh that
        equidistributes its error, is no longer resolved by this mesh's N intervals: it does not
        re-solve (fixed parameter) on the adapted mesh of 2N intervals either. None when it does
        (the orbit is there, only the carrying-over failed)."""
        orbit = self.orbit(x)
        finer = CollocationEquations(self.system, 2 * self.ntst, self.ncol, self.scheme, param=self.param,
                                     mesh=adapt_mesh(orbit, 2 * self.ntst), method=self.method)
        try:
            finer.fixed_orbit(orbit)
        except ConvergenceError:
            where = f" at {self.param} = {float(x[-1]):.10g}" if self.param else ""
            return (f"unresolved: the orbit{where} (period {float(x[self.n_y]):.6g}) cannot be carried onto a mesh "
                    f"that equidistributes its error, nor re-solved on {2 * self.ntst} intervals: {self.ntst} no "
                    "longer resolve it (continue from here with a larger ntst)")
        return None

    def fixed_orbit(self, orbit: PeriodicOrbit, tol: float = 1e-9, max_iter: int = 40) -> PeriodicOrbit:
        """The orbit re-solved on this mesh with the free parameter fixed at the orbit's value (sliders
        of a smoothed joint projected onto their admissible range first)."""
        system = orbit.system if orbit.system is not None else self.system
        fixed = CollocationEquations(system, self.ntst, self.ncol, self.scheme, mesh=self.mesh)
        Y = project_sliders(system, fixed.nodes_of(orbit))
        guess = fixed.orbit(np.r_[Y.ravel(), orbit.period])
        return fixed.solve(guess, tol=tol * max(1.0, float(np.max(np.abs(orbit.y)))), max_iter=max_iter)

    def x_layout(self) -> str:
        return (f"collocation node values (N={self.ntst} intervals x {self.ncol + 1} nodes x {self.core.n} states), "
                f"T, {self.param}")

    # -- fixed-parameter solve -------------------------------------------------------------------
    def solve(self, guess: PeriodicOrbit, solver: str = DEFAULT_SOLVER, tol: float = 1e-10, max_iter: int = 30,
              reference: PeriodicOrbit | None = None, trivial_tol: float = 1e-6, *, step_tol: float | None = None,
              max_rises: int | None = None) -> PeriodicOrbit:
        """Solve the collocation equations at the system's fixed parameters.

        Parameters
        ----------
        guess : PeriodicOrbit
            Initial orbit (any method), re-interpolated onto the mesh.
        solver : {"newton", "ipopt"}
        tol : float
            Convergence tolerance on |F|_inf.
        reference : PeriodicOrbit, optional
            Phase reference (default: the guess).
        trivial_tol : float
            A solution whose largest peak-to-peak range of any state is below
            ``trivial_tol * max(1, |mean|_inf)`` is a collapsed (equilibrium) solution and raises.
        step_tol, max_rises : float or None, int or None
            Newton only: also converged when the update is below ``step_tol`` (1 + |x|_inf) with
            |F|_inf <= 1e3 tol (the residual at its rounding floor); stopped when the residual has
            grown ``max_rises`` times (:func:`~casquealer.core.newton.newton`). Default: neither.

        Raises
        ------
        ConvergenceError
            The solver did not converge (with its reason and residual), or the solution is
            trivial, or the period is not positive.
        """
        if solver not in SOLVERS:
            raise ParameterError(f"unknown collocation solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        Yg = self.nodes_of(guess)
        Yref = Yg if reference is None else self.nodes_of(reference)
        x0 = np.r_[Yg.ravel(), guess.period]
        data = np.r_[Yref.ravel(), self.system.param_vector(), np.diff(self.mesh)]
        if solver == "newton":
            asm = self.core.assembler(self.system, "fixed")
            x, st = newton_collocation(asm, x0, data, tol, max_iter, asm.condensed, step_tol, max_rises)
        else:
            x, st = solve_ipopt_fixed(self.core, x0, data, tol, max(max_iter, 100))
        label = f"collocation ({st['solver']}, ntst={self.ntst}, ncol={self.ncol})"
        if not st["converged"]:
            raise ConvergenceError(f"{label} did not converge: {st['reason']} (|F|_inf = {st['residual']:.2e} after "
                                   f"{st['iterations']} iterations)")
        Y, T, _ = self.unpack(x)
        check_orbit_solution(Y, T, label, trivial_tol)
        st.pop("residual_history", None)
        return orbit_from_nodes(self.system, Y, T, self.mesh, self.tab, st)


def collocation_invariant(col, param_weight: float, k: int, n: int = 64, n_harm: int = 8):
    """Time-shift-invariant features of a collocation solution x = [Y, T, param], to recognise a
    closed branch (an isola comes back with another phase).

    From n uniform samples of the orbit, the one-sided Fourier coefficients C_h (h = 0..n_harm)
    of every state are rotated by (conj(C_{1,k}) / |C_{1,k}|)^h, k the state with the largest
    first harmonic in the start orbit (:func:`leading_state`); scaled by sqrt(2) for h >= 1 so
    that, by Parseval, their norm approximates the L2 norm of the orbit like the arclength weights
    of the node values; T and the parameter (times sqrt(param_weight)) are appended. The features
    do not depend on the mesh, so orbits on different meshes compare.
    """
    nY = col.n_y
    scale = np.r_[1.0, np.full(n_harm, np.sqrt(2.0))][:, None]

    def invariant(x):
        C = np.fft.rfft(col.samples(x, n), axis=0)[: n_harm + 1] / n
        z1 = C[1, k]
        rot = np.conj(z1) / abs(z1) if abs(z1) > 0 else 1.0
        F = scale * C * rot ** np.arange(n_harm + 1)[:, None]
        return np.concatenate([F.real.ravel(), F.imag.ravel(), [x[nY], x[-1] * np.sqrt(param_weight)]])
    return invariant


def leading_state(col, x: np.ndarray) -> int:
    """The state with the largest first harmonic in the orbit x."""
    return int(np.argmax(np.abs(np.fft.rfft(col.samples(x, 64), axis=0)[1])))
