"""Floquet multipliers of a periodic orbit, by the method that suits it.

``"condensation"`` (collocation orbits; the default for them): the linearised collocation
equations of each mesh interval, at fixed T, are solved for the inner values in terms of the
interval's first node value, which gives the interval transfer matrix T_i; M = T_{N-1} ... T_0
(:class:`~casquealer.periodic.collocation.condensation.CondensedSolver`, the same condensation
the Newton steps use). This is the monodromy of the collocation discretisation the orbit
solves, so its trivial multiplier is 1 to the solver's accuracy. The multipliers are the
eigenvalues of that product, computed without forming it where forming it would be inaccurate
(:func:`casquealer.core.matrix_products.product_eigenvalues`: eig of M while its partial
products stay small, else the block periodic Schur form of the T_i, accurate for multipliers
of any size), and the trivial one is the multiplier whose eigenvector is aligned with
f(y(0)). ``"augmented"`` and ``"sensitivity"`` (every orbit):
:mod:`casquealer.periodic.variational`.

A result that cannot be relied on (non-finite multipliers, failed eigen-solver, large trivial
error) is returned with ``trusted=False`` and the reason in ``note``, never as an exception.
"""

from __future__ import annotations

import time

import numpy as np

from casquealer.core.errors import ParameterError
from casquealer.core.matrix_products import ROUTES, partial_products, product_eigenvalues
from casquealer.periodic.collocation.equations import CollocationEquations
from casquealer.periodic.collocation.mesh import orbit_nodes
from casquealer.periodic.floquet import FloquetResult
from casquealer.periodic.orbit import PeriodicOrbit
from casquealer.periodic.variational import monodromy_integration

METHODS = ("auto", "condensation", "augmented", "sensitivity")


def floquet_multipliers(orbit: PeriodicOrbit, method: str = "auto", **options) -> FloquetResult:
    """Floquet multipliers of a periodic orbit.

    Parameters
    ----------
    orbit : PeriodicOrbit
        Any orbit with its system (collocation, HB, simulation).
    method : {"auto", "condensation", "augmented", "sensitivity"}
        ``"auto"``: condensation for collocation orbits, the augmented variational ODE
        otherwise (see the module docstring).
    **options
        ``rtol``, ``atol``, ``quad_err_con`` for the integration methods; ``route`` ("auto",
        "product", "periodic") for condensation (:func:`collocation_floquet`).

    Returns
    -------
    FloquetResult
        ``trusted=False`` (reason in ``note``) where the multipliers could not be computed or
        relied on.
    """
    if method not in METHODS:
        raise ParameterError(f"unknown Floquet method {method!r}; choose one of {', '.join(METHODS)}")
    if method == "auto":
        method = "condensation" if orbit.method == "collocation" and "ntst" in orbit.info else "augmented"
    t0 = time.perf_counter()
    if method == "condensation":
        extra = set(options) - {"route"}
        if extra:
            raise ParameterError(f"condensation takes no options but route, got {', '.join(sorted(extra))}")
        return collocation_floquet(orbit, **options)
    M, _ = monodromy_integration(orbit, method, **options)
    return FloquetResult.from_monodromy(M, method, time.perf_counter() - t0)


def collocation_floquet(orbit: PeriodicOrbit, route: str = "auto") -> FloquetResult:
    """Floquet multipliers of a collocation orbit from its interval transfer matrices
    (:func:`collocation_transfer_matrices`) by
    :func:`~casquealer.core.matrix_products.product_eigenvalues` with ``flow`` = f(y(0)), so that
    the trivial multiplier is the one whose eigenvector is aligned with the orbit; ``route``:
    "auto" (eig of the formed product where that is safe, else the block periodic Schur form),
    "product" or "periodic". ``monodromy`` of the result is the formed product where it is
    finite (nan-filled otherwise)."""
    if route not in ROUTES:
        raise ParameterError(f"unknown route {route!r}; choose one of {', '.join(ROUTES)}")
    t0 = time.perf_counter()
    try:
        Ts = collocation_transfer_matrices(orbit)
    except np.linalg.LinAlgError as exc:
        return FloquetResult.from_multipliers(np.full(orbit.n_states, np.nan), "condensation", time.perf_counter() - t0,
                                              note=f"transfer matrices failed: {exc}")
    y0 = orbit.y[0]  # the node value at tau = 0
    flow = orbit.system.rhs_many(np.asarray(y0, float)[None, :], orbit.system.param_vector())[0]  # buffered call
    mu, info = product_eigenvalues(Ts, flow, method=route)
    M = info.product if info.product is not None else partial_products(Ts)[0][-1]
    return FloquetResult.from_multipliers(mu, "condensation", time.perf_counter() - t0, trivial_index=info.trivial_index,
                                          log_abs=info.log_abs, monodromy=M if np.all(np.isfinite(M)) else None,
                                          trusted=info.safe, note=info.message)


def collocation_transfer_matrices(orbit: PeriodicOrbit) -> np.ndarray:
    """Interval transfer matrices T_i (N, n, n) of a collocation orbit: its collocation equations
    at fixed T, linearised and condensed (:meth:`CondensedSolver.transfer_matrices`)."""
    if orbit.system is None:
        raise ParameterError("the orbit has no system: give one to PeriodicOrbit.from_dict")
    Y, mesh, tab = orbit_nodes(orbit)
    col = CollocationEquations(orbit.system, Y.shape[0], tab.ncol, tab.scheme, mesh=mesh)
    asm = col.core.assembler(col.system, "fixed")
    x = np.r_[Y.ravel(), orbit.period]
    _, Jnz = asm(x, np.r_[Y.ravel(), col.system.param_vector(), np.diff(col.mesh)])
    return asm.condensed.transfer_matrices(Jnz)


def collocation_monodromy(orbit: PeriodicOrbit) -> np.ndarray:
    """Monodromy matrix of a collocation orbit: the product of the interval transfer matrices of
    its collocation equations at fixed T (:meth:`CondensedSolver.monodromy`); inf/nan where it
    overflows. Its eigenvalues lose accuracy long before that (eps ||M|| absolute): for the
    multipliers use :func:`floquet_multipliers` / :func:`collocation_floquet`."""
    return partial_products(collocation_transfer_matrices(orbit))[0][-1].copy()
