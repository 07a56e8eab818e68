"""Branches of periodic solutions: the front doors over the continuation engine.

:func:`continue_hb` (harmonic balance) discretises the periodic orbit, picks the start (a Hopf
point, a simulated or previously computed orbit), and hands the residual to
:func:`casquealer.continuation.continue_curve`; the result is a :class:`~casquealer.branch.Branch`.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np

from .branch import Branch, BranchPoint
from .continuation import ContinuationOptions, continue_curve
from .errors import CasquealerError, ParameterError
from .hb import HarmonicBalance
from .linear import HopfPoint
from .mechanical import MechanicalModel

__all__ = ["continue_hb"]


def _check_bounds(param: str, bounds):
    if bounds is None:
        return None
    lo, hi = (float(b) for b in bounds)
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise ParameterError(f"bounds of {param!r} must be finite with lo < hi, got ({lo}, {hi})")
    return lo, hi


def _options(param, bounds, ds, ds_max, max_steps, method, solver, progress, label, tol):
    return ContinuationOptions(ds=ds, ds_max=ds_max, ds_min=1e-7, max_steps=max_steps, bounds=bounds,
                               newton_tol=tol, method=method, solver=solver, progress=progress,
                               label=label, close_tol=1e-4)


def _param_weights(n_x: int, bounds, base_model, param) -> np.ndarray:
    """Arclength weights: unknowns in their units, the parameter scaled so that its whole range
    counts as an arclength of 10 (so step lengths mean the same for mu and for kx)."""
    w = np.ones(n_x)
    width = (bounds[1] - bounds[0]) if bounds else max(1.0, abs(base_model.param(param)))
    w[-1] = (10.0 / width) ** 2
    return w


def _orbit_samples(start: Any, n: int):
    """(q samples (n, n_dof), omega) from an orbit-like start: a PeriodicOrbit or (t, Y) of one period."""
    if hasattr(start, "sample") and hasattr(start, "period"):
        _, Y = start.sample(n)
        return Y, 2 * np.pi / start.period
    if isinstance(start, tuple) and len(start) == 2:
        t, Y = (np.asarray(v, float) for v in start)
        T = t[-1] - t[0]
        if T <= 0:
            raise CasquealerError("a (t, Y) start must cover one period with increasing t")
        tau = np.linspace(t[0], t[-1], n, endpoint=False)
        Yu = np.column_stack([np.interp(tau, t, Y[:, j]) for j in range(Y.shape[1])])
        return Yu, 2 * np.pi / T
    raise CasquealerError(f"cannot start a branch from {type(start).__name__}: give a HopfPoint, a PeriodicOrbit "
                          f"or a (t, Y) tuple of one period")


def continue_hb(model: MechanicalModel, param: str, start: Any, harmonics: Sequence[int] = (1,),
                bounds: tuple[float, float] | None = None, *, n_time: int | None = None,
                constant: bool | None = None, phase_dof: str | None = None, direction: int | str = +1,
                ds: float = 0.02, ds_max: float = 2.0, max_steps: int = 2000, amplitude_bound: float | None = None,
                start_amplitude: float = 1e-3, method: str = "arclength", solver: str = "newton",
                tol: float = 1e-10, progress: bool | None = None, stability: bool = True) -> Branch:
    """Continue a branch of periodic solutions in ``param`` by harmonic balance.

    Parameters
    ----------
    model : MechanicalModel
        The model; its parameters (other than ``param``) are held fixed.
    param : str
        Continuation parameter.
    start : HopfPoint, PeriodicOrbit or (t, Y)
        Where the branch starts. At a Hopf point the first point is the orbit
        ``start_amplitude * Re(phi e^{i omega t})`` (paper eq. C.13) corrected with its amplitude
        fixed and the parameter free; the branch then grows away from the equilibrium. From an
        orbit (simulated steady state, collocation, another branch's point), the Fourier
        coefficients of its samples are the first guess, corrected with the parameter fixed.
    harmonics : sequence of int
        E.g. ``[1]`` (the paper), ``[1, 3, 5]``, ``range(0, 8)``.
    bounds : (lo, hi), optional
        Parameter interval; the branch stops on its edges.
    direction : +1, -1 or "both"
        For starts that are not Hopf points: direction of the parameter; "both" continues each
        way and joins the two halves (a closed branch is recognised either way).
    amplitude_bound : float, optional
        Stop when the largest displacement amplitude exceeds this.
    method : {"arclength", "natural"}
        Pseudo-arclength (default; passes folds) or natural-parameter continuation (paper
        Fig. C.11; stops at the first fold, ``stop_reason == "fold"``).
    solver : {"newton", "ipopt"}
        Corrector, see :class:`~casquealer.continuation.ContinuationOptions`.
    stability : bool
        Compute Floquet multipliers at every point (:func:`hb_branch_stability`): monodromy along
        the HB orbit, with Hill's method alongside; sets ``branch.multipliers``, ``branch.stable``.

    Returns
    -------
    Branch
        With amplitudes, u_HB, folds (``branch.folds``), the stop reason and timings.
    """
    if not isinstance(model, MechanicalModel):
        raise CasquealerError("continue_hb needs a MechanicalModel")
    model.param_index(param)
    bounds = _check_bounds(param, bounds)
    t_build = time.perf_counter()
    from_hopf = isinstance(start, HopfPoint)
    if from_hopf:
        base = model.with_params(**start.model.params)
        phi = start.eigenvector[: model.n_dof]
        k = phase_dof if phase_dof is not None else int(np.argmax(np.abs(phi)))
        hb = HarmonicBalance(base, harmonics, constant, n_time, k)
        c0 = hb.from_mode(phi, start.omega, start_amplitude)
        omega0 = start.omega
    else:
        if hasattr(start, "system") and isinstance(start.system, MechanicalModel):
            base = model.with_params(**start.system.params)
        else:
            base = model
        hb0 = HarmonicBalance(base, harmonics, constant, n_time, 0)
        Y, omega0 = _orbit_samples(start, max(256, 4 * hb0.n_time))
        q = Y[:, : model.n_dof]
        first = np.abs(np.fft.rfft(q, axis=0)[1])
        k = phase_dof if phase_dof is not None else int(np.argmax(first))
        hb = HarmonicBalance(base, harmonics, constant, n_time, k)
        c0 = hb.from_samples(q)
    problem = hb.continuation_problem(param)
    build_time = time.perf_counter() - t_build

    pv = base.param_vector()
    x0 = np.concatenate([c0, [omega0, base.param(param)]])
    if bounds is not None and not bounds[0] <= x0[-1] <= bounds[1]:
        raise ParameterError(f"the start ({param} = {x0[-1]:g}) lies outside the bounds {bounds}")
    guess_norm = np.linalg.norm(c0)

    def start_check(x):
        if np.linalg.norm(x[:-2]) < 1e-6 * guess_norm:
            return ("the start point collapsed to the equilibrium (trivial solution q = 0): no periodic "
                    "solution near the guess")
        return None

    n_x = len(x0)
    weights = _param_weights(n_x, bounds, base, param)
    i_amp = hb.coef_index("a", hb.harmonics[0], hb.phase_dof)
    label = f"HB {list(hb.harmonics)} in {param}"
    opt = _options(param, bounds, ds, ds_max, max_steps, method, solver, progress, label, tol)

    def monitor(x, k_):
        # the phase condition makes a_{h1,k} > 0 on the branch; a sign change means the branch
        # went through zero amplitude, i.e. it met the equilibrium at a Hopf point (beyond it
        # lies the half-period-shifted copy of the same branch)
        if x[i_amp] <= 0 < state["prev"]:
            return "returned to the equilibrium (Hopf point)"
        state["prev"] = x[i_amp]
        if amplitude_bound is not None and np.max(np.abs(hb.coefficients(x))) > amplitude_bound:
            return f"amplitude above {amplitude_bound:g}"
        return None

    t0 = time.perf_counter()
    runs = []
    if from_hopf:
        state = {"prev": c0[i_amp]}
        runs.append(continue_curve(problem, x0, n_x - 1, direction=+1, options=opt, weights=weights, data=pv,
                                   monitor=monitor, start_index=i_amp, start_check=start_check))
    else:
        if direction not in (+1, -1, "both"):
            raise ParameterError(f"direction must be +1, -1 or 'both', got {direction!r}")
        dirs = (+1, -1) if direction == "both" else (direction,)
        for d in dirs:
            state = {"prev": c0[i_amp]}
            runs.append(continue_curve(problem, x0, n_x - 1, direction=d, options=opt, weights=weights, data=pv,
                                       monitor=monitor, start_check=start_check))
            if runs[-1].closed:
                break
    elapsed = time.perf_counter() - t0
    br = _assemble_hb_branch(hb, param, runs, base, build_time, elapsed, from_hopf, start, i_amp, bounds)
    if stability:
        hb_branch_stability(br, base, hb)
    return br


def hb_branch_stability(branch: Branch, model: MechanicalModel, hb: HarmonicBalance | None = None) -> Branch:
    """Floquet multipliers at every point of an HB branch (in place; returns the branch).

    ``branch.multipliers`` are from the variational equations along the HB orbit (they inherit
    the HB truncation error, measured by ``branch.trivial_error``); Hill's method is computed
    alongside and ``meta["hill_disagreements"]`` lists the points where the two disagree on
    the largest nontrivial modulus (by more than 1e-3) or on the verdict. Points where the
    truncation error could overturn the verdict are listed in ``meta["uncertain_points"]``.
    Changes of stability between consecutive points are classified from the multipliers and
    recorded in ``meta["stability_changes"]``.
    """
    from .hb_floquet import hb_floquet

    t0 = time.perf_counter()
    opts = branch.meta["options"]
    if hb is None:
        hb = HarmonicBalance(model, opts["harmonics"], opts["constant"], opts["n_time"], opts["phase_dof"])
    n = len(branch)
    ns = model.n_states
    mult = np.full((n, ns), np.nan + 0j)
    hill = np.full((n, ns), np.nan + 0j)
    stable = np.zeros(n, bool)
    triv = np.full(n, np.nan)
    maxabs = np.full(n, np.nan)
    disagree, uncertain = [], []
    for i in range(n):
        x = branch.x[i]
        if not np.any(x[:-2]):  # the Hopf end point (zero amplitude): equilibrium, no orbit
            continue
        m = model.with_params(**{branch.param_name: x[-1]})
        f = hb_floquet(hb, x[:-2], x[-2], m)
        mult[i], hill[i], stable[i], triv[i] = f.monodromy, f.hill, f.stable, f.trivial_error
        maxabs[i] = f.max_nontrivial_abs
        if not f.agree:
            disagree.append(i)
        if f.info["uncertain"]:
            uncertain.append(i)
    branch.multipliers, branch.stable, branch.trivial_error = mult, stable, triv
    branch.meta.update({
        "stability_method": "Floquet multipliers, monodromy along the HB orbit (CVODES); Hill's method alongside",
        "hill_multipliers": {"re": hill.real.tolist(), "im": hill.imag.tolist()},
        "max_nontrivial_abs": maxabs.tolist(),
        "hill_disagreements": disagree,
        "uncertain_points": uncertain,
        "floquet_time": time.perf_counter() - t0,
    })
    branch.meta["stability_changes"] = _stability_changes(branch)
    return branch


def _stability_changes(branch: Branch) -> list[dict]:
    """Where the Floquet verdict changes along a branch, with the multiplier that crossed the unit
    circle: "+1" (fold if the parameter turns there, else a branch point), "-1" (period
    doubling) or "complex" (Neimark-Sacker)."""
    out = []
    mult = branch.multipliers
    folds = [f.index for f in branch.folds]
    for i in range(len(branch) - 1):
        a, b = mult[i], mult[i + 1]
        if np.isnan(a).any() or np.isnan(b).any() or branch.stable[i] == branch.stable[i + 1]:
            continue
        crossing = _crossing_kind(a, b)
        kind = {"+1": "fold" if any(abs(i - k) <= 1 for k in folds) else "branch_point",
                "-1": "period_doubling", "complex": "neimark_sacker"}.get(crossing, "unclassified")
        out.append({"index": i, "param": float(0.5 * (branch.param[i] + branch.param[i + 1])), "crossing": crossing,
                    "kind": kind, "from": "stable" if branch.stable[i] else "unstable"})
    return out


def _crossing_kind(a: np.ndarray, b: np.ndarray) -> str:
    """Which multiplier crossed the unit circle between two sets (trivial one removed)."""
    def nontrivial(m):
        return np.delete(m, int(np.argmin(np.abs(m - 1.0))))

    na, nb = nontrivial(a), nontrivial(b)
    ia = int(np.argmax(np.abs(na)))
    ib = int(np.argmax(np.abs(nb)))
    z = nb[ib] if abs(nb[ib]) > abs(na[ia]) else na[ia]  # the one outside the unit circle
    if abs(z.imag) > 1e-6 * max(1.0, abs(z)):
        return "complex"
    return "+1" if z.real > 0 else "-1"


def _end_hopf_point(base, param, x_prev, x_end, i_amp):
    """The Hopf point where a branch met the equilibrium, between two points whose phase-DOF
    amplitude changed sign: the zero of the amplitude by linear interpolation, refined on the
    equilibrium by :func:`~casquealer.linear.hopf_points` in a small bracket around it."""
    from .linear import hopf_points

    lam = x_prev[i_amp] / (x_prev[i_amp] - x_end[i_amp])
    p_est = x_prev[-1] + lam * (x_end[-1] - x_prev[-1])
    half = max(abs(x_end[-1] - x_prev[-1]), 1e-6 * max(1.0, abs(p_est)))
    hps = hopf_points(base, param, (p_est - 2 * half, p_est + 2 * half), n=21)
    if hps:
        hp = min(hps, key=lambda h: abs(h.value - p_est))
        return hp.value, hp.omega
    return p_est, x_prev[-2] + lam * (x_end[-2] - x_prev[-2])


def _criticality(base, param: str, p_h: float, X: np.ndarray) -> str:
    """Super- or subcritical from the side of the Hopf point the branch grows into: a branch on
    the side where the equilibrium is unstable is supercritical (generic Hopf bifurcation)."""
    from .linear import eigenvalues

    off = X[:, -1] - p_h
    moved = np.nonzero(np.abs(off) > 1e-7 * max(1.0, abs(p_h)))[0]
    if len(moved) == 0:
        return "degenerate"
    side = np.sign(off[moved[0]])
    probe = p_h + side * 1e-4 * max(1.0, abs(p_h))
    unstable_there = eigenvalues(base, **{param: probe}).real.max() > 0
    return "supercritical" if unstable_there else "subcritical"


def _assemble_hb_branch(hb: HarmonicBalance, param: str, runs, base, build_time, elapsed, from_hopf, start,
                        i_amp, bounds) -> Branch:
    if len(runs) == 2:
        X = np.vstack([runs[1].x[::-1], runs[0].x[1:]])
        stats = runs[1].stats[::-1] + runs[0].stats[1:]
        offset = len(runs[1].x) - 1
        special = [BranchPoint(s.kind, s.value, offset - s.index - 1 if s.index > 0 else offset, s.x, s.info)
                   for s in runs[1].special] + \
                  [BranchPoint(s.kind, s.value, s.index + offset, s.x, s.info) for s in runs[0].special]
        stop = f"{runs[1].stop_reason} / {runs[0].stop_reason}"
    else:
        X, stats = runs[0].x, runs[0].stats
        special = [BranchPoint(s.kind, s.value, s.index, s.x, s.info) for s in runs[0].special]
        stop = runs[0].stop_reason
    closed = any(r.closed for r in runs)
    n_x = X.shape[1]
    if from_hopf:
        p_h = float(start.value if start.param == param else base.param(param))
        special.insert(0, BranchPoint("hopf", p_h, 0, X[0], {"omega": float(start.omega),
                                                             "criticality": _criticality(base, param, p_h, X),
                                                             "note": "branch starts at this Hopf point"}))
        if "returned to the equilibrium" in stop:
            # the last point lies past the equilibrium (mirrored copy): replace it by the Hopf point
            value, omega = _end_hopf_point(base, param, X[-2], X[-1], i_amp)
            X = X[:-1].copy()
            stats = stats[:-1]
            x_h = np.zeros_like(X[-1])
            x_h[-2:] = omega, value
            X = np.vstack([X, x_h])
            stats.append({"iterations": 0, "residual": 0.0, "converged": True, "note": "Hopf point (equilibrium)"})
            special.append(BranchPoint("hopf", float(value), len(X) - 1, x_h,
                                       {"omega": float(omega), "note": "branch ends on the equilibrium"}))
    dofs = base.dof_names
    for s in special:
        a = hb.amplitudes(s.x)
        s.info["amplitudes"] = {k: {d: float(v[j]) for j, d in enumerate(dofs)} for k, v in a.items()}
    amps = {"first": {d: np.empty(len(X)) for d in dofs}, "peak": {d: np.empty(len(X)) for d in dofs}}
    strain = np.empty(len(X))
    for i, x in enumerate(X):
        a = hb.amplitudes(x)
        for j, d in enumerate(dofs):
            amps["first"][d][i] = a["first"][j]
            amps["peak"][d][i] = a["peak"][j]
        strain[i] = hb.joint_strain(x)
    meta = {
        "method": "hb",
        "model": base.describe(),
        "model_class": type(base).__name__,
        "joints": [j.describe() for j in base.joints],
        "params": base.params,
        "options": hb.describe(),
        "stop_reason": stop,
        "closed": closed,
        "build_time": build_time,
        "continuation_time": elapsed,
        "x_layout": f"HB coefficients ({hb.layout.n_coef} x {hb.layout.n_dof}, row-major: c0?, a_h, b_h per harmonic), omega, {param}",
    }
    return Branch(param, X[:, n_x - 1].copy(), X[:, n_x - 2].copy(), X, amps, strain,
                  [{k: v for k, v in s.items() if k != "residual_history"} for s in stats], special, meta)
