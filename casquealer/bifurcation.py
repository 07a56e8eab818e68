"""Bifurcations of periodic orbits along collocation branches: location, confirmation, switching.

A change of the Floquet verdict between two neighbouring branch points means a nontrivial
multiplier crossed the unit circle. It is located on the branch segment between them by
bisection on a test function evaluated on corrected orbits:

    psi_+(x) = prod_{k != trivial} (mu_k - 1)     (real multiplier through +1: fold or branch point)
    psi_-(x) = prod_{k != trivial} (mu_k + 1)     (through -1: period doubling)
    psi_c(x) = max_{complex k} |mu_k| - 1         (a complex pair: Neimark-Sacker)

where the trivial multiplier is the one whose eigenvector is most nearly parallel to the flow
f(y(0)) (not merely the one closest to 1, which fails exactly where a second multiplier
approaches 1). Orbits on the segment solve the collocation equations with the hyperplane
constraint d . W (x - x_i) = s, d the secant direction, and s is bisected.

A located point is classified: a +1 crossing where the parameter turns (tangent component
below 1e-3) is a fold; elsewhere a branch point (for the brake model, whose equations are
invariant under q -> -q, typically a symmetry-breaking pitchfork of cycles).

:func:`confirm_by_simulation` checks a change independently: from each side, the orbit is
perturbed along its most unstable Floquet direction and integrated for several periods; the
distance to the orbit grows on the unstable side and decays on the stable side.

:func:`switch_branch` starts the branch created at a branch point: the second null vector of
the collocation Jacobian (SVD) gives the direction, and the new branch is continued from a
point at distance h along it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .branch import Branch, BranchPoint
from .continuation import ContinuationOptions, _correct, continue_curve
from .errors import CasquealerError
from .floquet import FloquetResult

__all__ = ["StabilityChange", "locate_stability_changes", "confirm_by_simulation", "switch_branch",
           "branch_monodromy"]


@dataclass
class StabilityChange:
    """A located change of stability of periodic orbits on a branch."""

    kind: str              # "fold", "branch_point", "period_doubling", "neimark_sacker"
    value: float           # parameter at the located point
    between: tuple         # indices of the branch points on either side
    x: np.ndarray = field(repr=False)
    multipliers: np.ndarray = field(repr=False, default=None)
    tangent_param: float = float("nan")
    test_value: float = float("nan")
    confirmation: dict | None = None

    def to_dict(self) -> dict:
        return {"kind": self.kind, "value": self.value, "between": list(self.between),
                "tangent_param": self.tangent_param, "test_value": self.test_value,
                "multipliers_re": None if self.multipliers is None else self.multipliers.real.tolist(),
                "multipliers_im": None if self.multipliers is None else self.multipliers.imag.tolist(),
                "confirmation": self.confirmation}


def _trivial_index(f0: np.ndarray, V: np.ndarray) -> int:
    """The eigenvector (column of V) most nearly parallel to the flow f0: the trivial multiplier's."""
    cos = np.abs(V.conj().T @ f0) / (np.linalg.norm(V, axis=0) * max(np.linalg.norm(f0), 1e-300))
    return int(np.argmax(cos))


def _test_functions(M: np.ndarray, f0: np.ndarray) -> dict:
    mu, V = np.linalg.eig(M)
    k = _trivial_index(f0, V)
    rest = np.delete(mu, k)
    cplx = rest[np.abs(rest.imag) > 1e-8]
    return {"+1": float(np.real(np.prod(rest - 1.0))), "-1": float(np.real(np.prod(rest + 1.0))),
            "complex": float(np.max(np.abs(cplx)) - 1.0) if len(cplx) else -1.0, "mu": mu, "trivial": k}


class _Segment:
    """Orbits on the branch segment between two stored points, by a hyperplane-constrained corrector."""

    def __init__(self, problem, col, xa, xb, data, weights, tol):
        self.problem, self.col = problem, col
        self.xa, self.data, self.w = xa, data, weights
        d = xb - xa
        self.length = float(np.sqrt(np.dot(d * weights, d)))
        self.d = d / self.length
        self.opt = ContinuationOptions(newton_tol=tol)

    def point(self, s: float) -> np.ndarray:
        c = self.d * self.w
        guess = self.xa + s * self.d
        x, st, _ = _correct(self.problem, self.data, guess, c, float(np.dot(c, self.xa)) + s, self.opt)
        if not st["converged"]:
            raise CasquealerError(f"locating a bifurcation: corrector failed at s = {s:.3g} (|F| = {st['residual']:.2e})")
        return x

    def monodromy(self, x):
        """(monodromy matrix, f(y(0))) of the orbit x."""
        M = self.problem.monodromy_at(x, self.data)
        sysx = self.col.system_at(x)
        y0 = self.col.unpack(x)[0][0, 0]
        return M, np.asarray(sysx.rhs(y0, sysx.param_vector())).ravel()


def locate_stability_changes(branch: Branch, model, tol: float = 1e-10, max_bisections: int = 40) -> list:
    """Locate every change of the Floquet verdict on a collocation ``branch`` of ``model``.

    Returns :class:`StabilityChange` s (also stored in ``branch.meta["located_changes"]``).
    Folds already located by the continuation are recognised (the +1 crossing there is the
    fold itself).
    """
    from .periodic import branch_collocation, branch_orbit

    if branch.meta.get("method") != "collocation" or branch.stable is None:
        raise CasquealerError("locate_stability_changes needs a collocation branch with Floquet multipliers")
    mesh_index = branch.meta["options"].get("mesh_index")
    out = []
    marginal = set(branch.meta.get("marginal_points", []))
    idx = [i for i in range(len(branch)) if not np.isnan(branch.multipliers[i]).any() and i not in marginal]
    for i, j in zip(idx[:-1], idx[1:]):
        if branch.stable[i] == branch.stable[j]:
            continue
        # the segment between the two points on point i's mesh (re-meshed branches: point j re-expressed on it)
        col = branch_collocation(branch, model, i)
        problem = col.problem()
        w = col.weights(1.0)
        w[-1] = (10.0 / max(np.ptp(branch.param), 1e-12)) ** 2
        xa, xb = branch.x[i], branch.x[j]
        if mesh_index is not None and mesh_index[i] != mesh_index[j]:
            xb = col.pack(branch_orbit(branch, model, j))  # its parameter: point j's
        data = col.data_value(xa)
        seg = _Segment(problem, col, xa, xb, data, w, tol)
        ta, tb = _test_functions(*seg.monodromy(xa)), _test_functions(*seg.monodromy(xb))
        kind = next((k for k in ("+1", "-1", "complex") if np.sign(ta[k]) != np.sign(tb[k])), None)
        if kind is None:
            out.append(StabilityChange("unclassified", float(0.5 * (xa[-1] + xb[-1])), (i, j), xa))
            continue
        lo, hi, g_lo = 0.0, seg.length, ta[kind]
        x_mid, tf = xa, ta
        for _ in range(max_bisections):
            s = 0.5 * (lo + hi)
            x_mid = seg.point(s)
            tf = _test_functions(*seg.monodromy(x_mid))
            g = tf[kind]
            if np.sign(g) == np.sign(g_lo):
                lo, g_lo = s, g
            else:
                hi = s
            if hi - lo < 1e-10 * seg.length:
                break
        tp = float(abs(seg.d[-1]))  # parameter component of the (unit, weighted) secant
        # the engine locates every turning point of the parameter; a +1 crossing elsewhere is a
        # branch point (the tangent there is not unique, so its parameter component decides nothing)
        near_fold = any(abs(f.value - x_mid[-1]) < 1e-6 * max(1.0, abs(f.value)) for f in branch.folds)
        if kind == "+1":
            name = "fold" if near_fold else "branch_point"
        else:
            name = {"-1": "period_doubling", "complex": "neimark_sacker"}[kind]
        out.append(StabilityChange(name, float(x_mid[-1]), (i, j), x_mid,
                                   tf["mu"][np.argsort(-np.abs(tf["mu"]))], tp, tf[kind]))
    branch.meta["located_changes"] = [c.to_dict() for c in out]
    for c in out:
        if c.kind in ("branch_point", "period_doubling", "neimark_sacker"):
            branch.special.append(BranchPoint(c.kind, c.value, c.between[0], c.x, {"located": True,
                                                                                    "tangent_param": c.tangent_param}))
    return out


def confirm_by_simulation(branch: Branch, model, change: StabilityChange, periods: int = 30,
                          rel_perturbation: float = 1e-4) -> dict:
    """Independent check of a stability change by time integration on both sides of it.

    For the branch points on either side, the orbit's state at tau = 0 is perturbed along the
    eigenvector of its largest nontrivial Floquet multiplier (real part, scaled to
    ``rel_perturbation`` of the orbit size) and integrated for ``periods`` periods with CVODES;
    the growth of the distance to the orbit (closest sample) per period is compared with the
    multiplier. Returns a dict per side with the measured growth factor per period, the
    predicted |mu|, and whether simulation agrees with the Floquet verdict.
    """
    from .periodic import branch_collocation
    from .simulate import simulate

    result = {}
    for side, i in (("before", change.between[0]), ("after", change.between[1])):
        col = branch_collocation(branch, model, i)
        x = branch.x[i]
        orbit = col.orbit(x)
        fr = FloquetResult.from_monodromy(branch_monodromy(col, x), "condensation")
        mu, V = np.linalg.eig(fr.monodromy)
        sysx = orbit.system
        y0 = orbit(0.0)
        f0 = np.asarray(sysx.rhs(y0, sysx.param_vector())).ravel()
        k_triv = _trivial_index(f0, V)
        cand = [k for k in range(len(mu)) if k != k_triv]
        k = max(cand, key=lambda kk: abs(mu[kk]))
        v = np.real(V[:, k]) if abs(np.real(V[:, k])).max() > 1e-12 else np.imag(V[:, k])
        _, Ys = orbit.sample(2048)
        size = float(np.max(np.ptp(Ys, axis=0)))
        d0 = rel_perturbation * size
        y_start = y0 + d0 * v / np.linalg.norm(v)
        T = orbit.period
        t, Y = simulate(sysx, y_start, periods * T, n_out=periods + 1)

        def dist(y):
            return float(np.min(np.linalg.norm(Ys - y[None, :], axis=1)))

        d_end = dist(Y[-1])
        growth = (max(d_end, 1e-300) / d0) ** (1.0 / periods)
        predicted = float(abs(mu[k]))
        agrees = (growth > 1.0) == (not fr.stable) if abs(predicted - 1.0) > 1e-3 else None
        result[side] = {"index": int(i), "param": float(x[-1]), "stable_floquet": bool(fr.stable),
                        "max_nontrivial_abs": predicted, "growth_per_period_simulated": growth,
                        "periods": periods, "agrees": agrees}
    change.confirmation = result
    return result


def branch_monodromy(col, x: np.ndarray) -> np.ndarray:
    """Monodromy matrix of the collocation orbit x (condensation of its Jacobian)."""
    return col.problem().monodromy_at(x, col.data_value(x))


def _secondary_stability(br: Branch, problem, datas) -> Branch:
    """Floquet multipliers (condensation) on every point of a switched branch."""
    from .periodic import collocation_stability

    return collocation_stability(br, problem, datas, "Floquet multipliers: condensation")


def _doubled_guess(col, x_pd: np.ndarray, h: float):
    """Orbit of period 2T through a period-doubling point: y(2s mod 1) + h delta(s), with
    delta(s) = Phi(2s) v on the first half and -Phi(2s - 1) v on the second (v: the Floquet
    eigenvector of the multiplier -1, Phi the variational flow along the orbit), which is
    continuous and 2T-periodic because Phi(1) v = -v."""
    from scipy.integrate import solve_ivp

    from .orbit import PeriodicOrbit

    orbit = col.orbit(x_pd)
    sysx = orbit.system
    M = branch_monodromy(col, x_pd)
    mu, V = np.linalg.eig(M)
    k = int(np.argmin(np.abs(mu + 1.0)))
    v = np.real(V[:, k])
    v /= np.linalg.norm(v)
    T = orbit.period
    Jf = sysx.rhs_jacobian
    pv = sysx.param_vector()

    def rhs(tau, d):
        return T * (np.asarray(Jf(orbit(tau), pv)) @ d)

    tau = np.linspace(0.0, 1.0, 401)
    sol = solve_ivp(rhs, (0.0, 1.0), v, t_eval=tau, rtol=1e-10, atol=1e-12, method="DOP853")
    D = sol.y.T                                   # Phi(tau) v, D[-1] ~ -v
    Yo = orbit(tau)
    s = np.r_[0.5 * tau[:-1], 0.5 + 0.5 * tau]
    scale = float(np.max(np.ptp(Yo, axis=0)))
    Y2 = np.vstack([Yo[:-1], Yo]) + h * scale * np.vstack([D[:-1], -D])
    guess = PeriodicOrbit(sysx, s, Y2, 2 * T, "period-doubling guess", {"pd_multiplier": complex(mu[k])})
    base_doubled = PeriodicOrbit(sysx, s, np.vstack([Yo[:-1], Yo]), 2 * T, "primary orbit traversed twice", {})
    return guess, base_doubled


def _switch_period_doubling(branch, model, change, h, max_steps, bounds, ds_max):
    """The period-2 branch born at a period doubling, by collocation on 2 ntst intervals."""
    from .measures import signal_measures
    from .periodic import _assemble, _merge, branch_collocation

    opts = branch.meta["options"]
    col = branch_collocation(branch, model)
    base = col.system
    guess, twice = _doubled_guess(col, change.x, h)
    col2 = branch_collocation(branch, model, ntst=2 * opts["ntst"])
    problem = col2.problem()
    x_twice = col2.pack(twice)
    x_twice[-1] = change.x[-1]
    x0 = col2.pack(guess)
    x0[-1] = change.x[-1]
    v = x0 - x_twice
    v[-2:] = 0.0
    v /= np.linalg.norm(v)
    w = col2.weights(1.0)
    lo_hi = bounds or (float(branch.param.min()), float(branch.param.max()))
    opt = ContinuationOptions(ds=h, ds_max=ds_max, ds_min=1e-8, max_steps=max_steps, bounds=lo_hi, newton_tol=1e-10,
                              label=f"period-2 branch from PD {branch.param_name} = {change.value:.6g}", close_tol=1e-5)
    data = col2.data_value(x_twice)
    runs = [continue_curve(problem, x0, col2.param_index, direction=+1, options=opt, weights=w, data=data,
                           update_data=col2.update_data, start_row=v)]
    X, stats, datas, special, stop, closed = _merge(runs)
    ndof = getattr(base, "n_dof", base.n_states)
    nY = col2.n_y

    def measure(x):
        return signal_measures(col2.samples(x, 1024)[:, :ndof], None)

    meta = {"options": dict(opts, ntst=2 * opts["ntst"]), "origin": {"period_doubling": change.value, "h": h}}
    br = _assemble("collocation", branch.param_name, base, X, stats, datas, special, stop, closed, measure,
                   lambda x: 2 * np.pi / x[nY], meta, False, None, (False, False), None)
    return _secondary_stability(br, problem, datas)


def switch_branch(branch: Branch, model, change: StabilityChange, h: float = 1e-2, max_steps: int = 400,
                  bounds: tuple | None = None, ds_max: float = 0.5, stop_near: list | None = None) -> Branch:
    """Continue the branch that bifurcates at a located branch point or period doubling.

    At a period doubling the new branch has twice the period: its first orbit is the primary
    orbit traversed twice plus ``h`` (relative to the orbit size) times the Floquet mode of the
    multiplier -1 (:func:`_doubled_guess`), solved by collocation on twice the intervals on the
    hyperplane through that guess, and continued from there.

    The collocation Jacobian J (n-1 x n) at a branch point has a two-dimensional null space; one
    direction is the primary branch's tangent, the other (orthogonal to it, from the SVD of J)
    starts the secondary branch. The first point is corrected on the hyperplane v . (x - x_BP) = h
    and the new branch is continued in both directions from it. ``stop_near`` is a list of
    parameter values (e.g. the other branch points): the run stops when it comes back to the
    primary branch there.
    """
    from .periodic import _assemble, _merge, branch_collocation

    if change.kind == "period_doubling":
        return _switch_period_doubling(branch, model, change, h, max_steps, bounds, ds_max)
    if change.kind != "branch_point":
        raise CasquealerError(f"switch_branch needs a branch point or a period doubling, got {change.kind}")
    opts = branch.meta["options"]
    col = branch_collocation(branch, model)
    base = col.system
    problem = col.problem()
    x_bp = change.x
    data = col.data_value(x_bp)
    _, J = problem.evaluate(x_bp, data)
    _, sv, Vt = np.linalg.svd(J.toarray())
    w = col.weights(1.0)
    null = Vt[-2:].T  # J has n-1 rows: Vt[-1] spans its kernel, Vt[-2] belongs to the smallest singular value
    # the primary branch's direction there: the secant of its neighbouring points, in the null space
    i, j = change.between
    t_prim = null @ (null.T @ (branch.x[j] - branch.x[i]))
    t_prim /= np.linalg.norm(t_prim)
    v = null[:, 0] - np.dot(null[:, 0], t_prim) * t_prim
    v2 = null[:, 1] - np.dot(null[:, 1], t_prim) * t_prim
    v = v if np.linalg.norm(v) > np.linalg.norm(v2) else v2
    v /= np.linalg.norm(v)
    lo_hi = bounds or (float(branch.param.min()), float(branch.param.max()))
    opt = ContinuationOptions(ds=h, ds_max=ds_max, ds_min=1e-8, max_steps=max_steps, bounds=lo_hi, newton_tol=1e-10,
                              label=f"branch from BP {branch.param_name} = {change.value:.6g}", close_tol=1e-5)
    x0 = x_bp + h * v
    stops = list(stop_near or [])

    def monitor_factory():
        state = {"k": 0}

        def monitor(x, k):
            state["k"] += 1
            if state["k"] > 5 and any(abs(x[-1] - p) < 1e-4 * max(1.0, abs(p)) for p in stops):
                return "reached another branch point"
            return None
        return monitor

    runs = []
    for d in (+1, -1):
        runs.append(continue_curve(problem, x0, col.param_index, direction=d, options=opt, weights=w, data=data,
                                   update_data=col.update_data, monitor=monitor_factory(), start_row=v,
                                   tangent=None))
        if runs[-1].closed:
            break
    X, stats, datas, special, stop, closed = _merge(runs)
    nY = col.n_y
    measure = col.measures

    meta = {"options": opts, "origin": {"branch_point": change.value, "h": h, "singular_values": sv[-3:].tolist()}}
    br = _assemble("collocation", branch.param_name, base, X, stats, datas, special, stop, closed, measure,
                   lambda x: 2 * np.pi / x[nY], meta, False, None, (False, False), None)
    return _secondary_stability(br, problem, datas)
