"""Reports over computed branches: method comparisons (paper Fig. 4 / Fig. 6) and Floquet reports.

Nothing here continues a branch: every function takes :class:`~casquealer.branch.Branch` results
(fresh or loaded from JSON) and tabulates, plots or writes them. The scripts
``scripts/compare_hb_collocation.py`` and ``scripts/floquet_report.py`` are thin wrappers.

Comparison of methods
    Branches computed with different discretisations have their points at different parameter
    values, so they are compared by interpolating each one at common parameter values. A branch
    is not a function of the parameter across a fold, so the interpolation is done on one
    *segment* between folds (:func:`branch_segment`), where the parameter is strictly monotone;
    the interpolant is a cubic spline through the segment's points (:func:`interpolate_segment`),
    and the interpolation error is estimated by the difference to the spline through every
    other point (which overestimates the error of the full spline, ~16x for a smooth curve).

Floquet report
    :func:`floquet_report` writes a Markdown file with the points (subsampled, plus every special
    point and stability change), the special points, the stability changes with their
    classification, for HB branches the points where Hill's method and the monodromy along the
    HB orbit disagree, and two figures: the multipliers in the complex plane and the bifurcation
    diagram with the Floquet verdict as line style.

Line styles (both figures): stable solid, unstable dashed, and *marginal* dotted -- a point
whose largest nontrivial multiplier lies within the accuracy margin of the unit circle
(``meta["marginal_points"]``; see :func:`casquealer.floquet.stability_tolerance`). ``Branch.stable``
is False for such points, but they are not known to be unstable, so they are drawn apart.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .branch import Branch, BranchPoint
from .errors import CasquealerError
from .io import write_csv
from .plotting import SPECIAL_MARKERS, runs_of_equal

__all__ = ["STABLE", "UNSTABLE", "MARGINAL", "NO_ORBIT", "UNKNOWN", "point_verdicts", "branch_segment",
           "interpolate_segment", "ComparisonTable", "BranchCorrector", "compare_branches", "MethodComparison", "compare_methods",
           "write_comparison", "fold_rows", "fold_markdown",
           "markdown_table", "draw_floquet_branch", "plot_branches", "report_indices", "point_rows",
           "hill_max_nontrivial", "plot_multipliers", "plot_floquet_bifurcation", "model_from_meta",
           "floquet_report"]

STABLE, UNSTABLE, MARGINAL, NO_ORBIT, UNKNOWN = "stable", "unstable", "marginal", "no orbit", "not computed"

LINESTYLES = {STABLE: "-", UNSTABLE: "--", MARGINAL: ":", NO_ORBIT: "-", UNKNOWN: "-"}
# marker, colour, abbreviation of special points and of stability changes (by kind)
MARKERS = {**SPECIAL_MARKERS, "unclassified": ("x", "k", "stability change (unclassified)")}
# branch colours of overlays (kept apart from the marker colours above)
METHOD_COLORS = ["C0", "C8", "C6", "C9", "C7"]


# -- verdicts and segments ---------------------------------------------------------------------------
def point_verdicts(branch: Branch) -> list[str]:
    """Floquet verdict of every point of a branch.

    Returns
    -------
    list of str
        ``"stable"``, ``"unstable"``, ``"marginal"`` (undecidable at the multipliers' accuracy,
        listed in ``meta["marginal_points"]``), ``"no orbit"`` (no multipliers: the equilibrium
        point where a branch ends on a Hopf point) or ``"not computed"`` (a branch without
        stability).
    """
    n = len(branch)
    if branch.stable is None or branch.multipliers is None:
        return [UNKNOWN] * n
    marginal = set(int(i) for i in branch.meta.get("marginal_points", []))
    out = []
    for i in range(n):
        if not np.all(np.isfinite(branch.multipliers[i])):
            out.append(NO_ORBIT)
        elif i in marginal:
            out.append(MARGINAL)
        else:
            out.append(STABLE if branch.stable[i] else UNSTABLE)
    return out


def branch_segment(branch: Branch, after_fold: int | None = None, before_fold: int | None = None) -> np.ndarray:
    """Indices of the points of a branch between two of its folds.

    Parameters
    ----------
    branch : Branch
    after_fold, before_fold : int or None
        Positions in ``branch.folds`` (negative counts from the end, e.g. ``-1`` the last fold);
        the segment starts after fold ``after_fold`` (None: at the first point) and ends before
        fold ``before_fold`` (None: at the last point). A fold with ``index = i`` lies between
        points i and i + 1.

    Returns
    -------
    ndarray of int
        The indices, in branch order. The parameter is checked to be strictly monotone on them.

    Raises
    ------
    CasquealerError
        If a requested fold does not exist, the segment has fewer than two points, or the
        parameter is not strictly monotone on it.
    """
    folds = sorted(branch.folds, key=lambda s: s.index)

    def fold(k):
        try:
            return folds[k]
        except IndexError:
            raise CasquealerError(f"the {branch.meta.get('method', '?')} branch has {len(folds)} fold(s); "
                                  f"fold {k} requested") from None

    lo = 0 if after_fold is None else fold(after_fold).index + 1
    hi = len(branch) - 1 if before_fold is None else fold(before_fold).index
    idx = np.arange(lo, hi + 1)
    if len(idx) < 2:
        raise CasquealerError(f"segment [{lo}, {hi}] of the branch has fewer than two points")
    d = np.diff(branch.param[idx])
    if not (np.all(d > 0) or np.all(d < 0)):
        bad = int(np.nonzero(np.sign(d) != np.sign(d[0]))[0][0]) + lo
        raise CasquealerError(f"{branch.param_name} is not monotone on points {lo}..{hi} of the "
                              f"{branch.meta.get('method', '?')} branch (turns near point {bad}): "
                              f"an unlocated fold?")
    return idx


def interpolate_segment(branch: Branch, idx: np.ndarray, values: Sequence[float],
                        quantity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic-spline interpolation of a per-point quantity on a monotone segment.

    Parameters
    ----------
    branch : Branch
    idx : ndarray of int
        Segment from :func:`branch_segment`.
    values : sequence of float
        Parameter values; those outside the segment's parameter range give NaN.
    quantity : ndarray (len(branch),)
        E.g. ``branch.amplitude("x")`` or ``branch.omega``.

    Returns
    -------
    (ndarray, ndarray)
        Interpolated values, and an error estimate: |spline through all points - spline through
        every other point| (an overestimate of the first one's error for a smooth quantity).
    """
    from scipy.interpolate import CubicSpline

    p, q = branch.param[idx], np.asarray(quantity, float)[idx]
    order = np.argsort(p)
    p, q = p[order], q[order]
    v = np.asarray(values, float)
    inside = (v >= p[0]) & (v <= p[-1])
    out, err = np.full(v.shape, np.nan), np.full(v.shape, np.nan)
    if len(p) < 4:
        out[inside] = np.interp(v[inside], p, q)
        return out, err
    full = CubicSpline(p, q)(v[inside])
    sub = np.unique(np.r_[np.arange(0, len(p), 2), len(p) - 1])
    half = CubicSpline(p[sub], q[sub])(v[inside]) if len(sub) >= 4 else np.interp(v[inside], p[sub], q[sub])
    out[inside], err[inside] = full, np.abs(full - half)
    return out, err


def _segment_verdict(branch: Branch, idx: np.ndarray, value: float, verdicts: list[str]) -> str:
    """Verdict at an interpolated value: that of the two bracketing points, or 'a/b' if they differ."""
    p = branch.param[idx]
    order = np.argsort(p)
    ps, ids = p[order], idx[order]
    if not ps[0] <= value <= ps[-1]:
        return ""
    k = int(np.clip(np.searchsorted(ps, value), 1, len(ps) - 1))
    a, b = verdicts[ids[k - 1]], verdicts[ids[k]]
    return a if a == b else f"{a}/{b}"


# -- comparison of methods ---------------------------------------------------------------------------
@dataclass
class ComparisonTable:
    """Branches evaluated at common parameter values and compared with a reference branch.

    Attributes
    ----------
    param_name : str
    values : ndarray
        Parameter values of the rows.
    origin : float
        Subtracted from ``values`` in the distance column (the Hopf point; 0 for none).
    reference : str
        Name of the reference branch (e.g. "collocation").
    names : list of str
        Names of the compared branches.
    quantities : list of str
        E.g. ``["x_first", "x_peak", "omega"]``.
    mode : str
        ``"interpolated"`` (cubic spline on the segment) or ``"solved"`` (each branch's own
        equations solved at the value, :class:`BranchCorrector`).
    data : dict
        ``data[name][quantity]`` -> values at the rows (the reference included).
    rel : dict
        ``rel[name][quantity]`` -> (value - reference) / reference.
    interp_error : dict
        ``interp_error[name]`` -> per row the largest relative error over the quantities of the
        spline interpolant: in mode "interpolated" its estimate (:func:`interpolate_segment`),
        in mode "solved" its actual deviation from the solution.
    verdicts : dict
        ``verdicts[name]`` -> Floquet verdicts at the rows (from the bracketing points).
    newton : dict
        ``newton[name]`` -> per row (iterations, final residual) of the solve (mode "solved").
    """

    param_name: str
    values: np.ndarray
    origin: float
    reference: str
    names: list
    quantities: list
    mode: str = "interpolated"
    data: dict = field(default_factory=dict)
    rel: dict = field(default_factory=dict)
    interp_error: dict = field(default_factory=dict)
    verdicts: dict = field(default_factory=dict)
    newton: dict = field(default_factory=dict)

    @property
    def distance(self) -> np.ndarray:
        return self.values - self.origin

    def columns(self) -> dict[str, np.ndarray]:
        """Numeric columns for CSV: parameter, distance, each quantity per branch, relative
        differences, spline errors (see :attr:`interp_error`), Newton residuals."""
        cols = {self.param_name: self.values, f"{self.param_name}_minus_origin": self.distance}
        for name in [self.reference] + self.names:
            tag = _tag(name)
            for qn in self.quantities:
                cols[f"{qn}_{tag}"] = self.data[name][qn]
            if name != self.reference:
                for qn in self.quantities:
                    cols[f"rel_diff_{qn}_{tag}"] = self.rel[name][qn]
            cols[f"spline_err_rel_{tag}"] = self.interp_error[name]
            if name in self.newton:
                cols[f"newton_residual_{tag}"] = np.array([r for _, r in self.newton[name]], float)
        return cols

    def to_csv(self, path: str | Path, comment: str = "") -> Path:
        """Write :meth:`columns` to ``path``."""
        return write_csv(path, self.columns(), comment=comment or f"mode: {self.mode}")

    def markdown(self, quantity: str, distance: bool = True, unit: str = "") -> str:
        """Markdown table of one quantity: value of the reference, relative difference of each
        branch, largest spline error (see :attr:`interp_error`), Floquet verdicts."""
        pn = self.param_name
        head = ([f"{pn} - {pn}_HP"] if distance else []) + [pn, f"{quantity} {self.reference}" + (f" [{unit}]" if unit else "")]
        head += [f"rel. diff. {n}" for n in self.names]
        head += ["spline error est. (rel., max)" if self.mode == "interpolated" else "spline vs solution (rel., max)",
                 "Floquet verdict (" + ", ".join([self.reference] + self.names) + ")"]
        rows = []
        for k, v in enumerate(self.values):
            row = ([f"{self.distance[k]:.4g}"] if distance else []) + [f"{v:.6g}", _fmt(self.data[self.reference][quantity][k], ".7g")]
            row += [_fmt(self.rel[n][quantity][k], "+.3e") for n in self.names]
            errs = np.array([self.interp_error[n][k] for n in [self.reference] + self.names], float)
            row.append(_fmt(np.max(errs[np.isfinite(errs)]) if np.any(np.isfinite(errs)) else np.nan, ".1e"))
            row.append(", ".join(self.verdicts[n][k] or "-" for n in [self.reference] + self.names))
            rows.append(row)
        return markdown_table(head, rows)


def _tag(name: str) -> str:
    return re.sub(r"[^0-9a-zA-Z]+", "_", name).strip("_").lower()


def _fmt(v: float, spec: str) -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(float(v), spec)


class BranchCorrector:
    """Solutions of a branch's own discretisation at a prescribed parameter value.

    Rebuilds the discretisation from ``branch.meta`` (HB: harmonics, constant term, AFT samples,
    phase DOF; collocation: N, m, scheme on the uniform mesh that :func:`~casquealer.periodic.continue_collocation`
    uses) and solves it by Newton's method with the parameter fixed, from a guess interpolated
    linearly between two branch points. The amplitude measures are computed exactly as on the
    branch (:func:`~casquealer.periodic.signal_measures` on 512 samples), so a solve at a branch
    point's own parameter reproduces that point.

    Parameters
    ----------
    branch : Branch
    model : System
        The model the branch was computed for (its parameters are reset from ``branch.meta``).
    """

    def __init__(self, branch: Branch, model):
        self.branch, self.method = branch, branch.meta.get("method")
        self.base = model.with_params(**branch.meta.get("params", {}))
        self.param = branch.param_name
        opts = branch.meta.get("options", {})
        if self.method == "hb":
            from .hb import HarmonicBalance

            self.hb = HarmonicBalance.from_options(self.base, opts)
            self.problem = self.hb.continuation_problem(self.param)
        elif self.method == "collocation":
            from .periodic import branch_collocation

            self.col = branch_collocation(branch, model)
            self.base = self.col.system
            self.problem = self.col.problem()
        else:
            raise CasquealerError(f"cannot solve points of a {self.method!r} branch")
        if branch.x.shape[1] != self.problem.n:
            raise CasquealerError(f"the {self.method} branch's unknowns ({branch.x.shape[1]}) do not match the "
                                  f"rebuilt discretisation ({self.problem.n})")

    def _data(self, x_ref: np.ndarray) -> np.ndarray:
        """Fixed data of the residual: parameters and the phase reference (the guess itself)."""
        if self.method == "collocation":
            return self.col.data_value(x_ref)
        return self.hb.data_value(self.base.param_vector(), x_ref)

    def omega(self, x: np.ndarray) -> float:
        """Angular frequency of a solution vector."""
        return float(x[-2]) if self.method == "hb" else float(2 * np.pi / x[-2])

    def measures(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(first-harmonic amplitudes, half peak-to-peak, u_HB) of a solution vector, as on the branch."""
        return (self.hb if self.method == "hb" else self.col).measures(x)

    def solve(self, value: float, i: int, j: int | None = None, tol: float = 1e-10,
              max_iter: int = 25) -> tuple[np.ndarray, int, float]:
        """Solve at ``param = value`` from the guess interpolated between points i and j.

        Returns
        -------
        (x, iterations, residual)
            ``residual`` is the final max-norm of the residual; NaN-filled x if Newton fails.
        """
        X, p = self.branch.x, self.branch.param
        j = i if j is None else j
        t = 0.0 if p[j] == p[i] else (value - p[i]) / (p[j] - p[i])
        x = (1 - t) * X[i] + t * X[j]
        x[-1] = value
        data = self._data(x)
        e = np.zeros(len(x))
        e[-1] = 1.0
        res = np.inf
        for it in range(1, max_iter + 1):
            r, J = self.problem.evaluate(x, data)
            res = float(np.max(np.abs(r)))
            if res <= tol:
                return x, it - 1, res
            dx = self.problem.solve_bordered(J, e, np.r_[-r, 0.0])
            if not np.all(np.isfinite(dx)):
                break
            x = x + dx
        r = self.problem.residual(x, data)
        res = float(np.max(np.abs(r)))
        if res <= 10 * tol:
            return x, max_iter, res
        return np.full_like(x, np.nan), max_iter, res


def compare_branches(reference: Branch, others: Mapping[str, Branch], values: Sequence[float], *,
                     reference_name: str = "collocation", dof: str = "x", origin: float = 0.0,
                     after_fold: int | None = None, before_fold: int | None = None,
                     kinds: Sequence[str] = ("first", "peak"), model=None) -> ComparisonTable:
    """Evaluate branches at common parameter values and compare them with a reference.

    Every branch is evaluated on its own segment ``branch_segment(b, after_fold, before_fold)``
    (the same fold positions for all, e.g. ``after_fold=-1`` for the part past the last fold):
    by a cubic spline through the segment's points (no ``model``), or -- with ``model`` -- by
    solving the branch's own equations at each value (:class:`BranchCorrector`, started from
    the linear interpolation between the two bracketing points), which removes the
    interpolation error; the spline's deviation from that solution is then reported.

    Parameters
    ----------
    reference : Branch
        The reference (collocation).
    others : mapping name -> Branch
        The compared branches (e.g. ``{"HB {1}": b1, "HB {1,3,5}": b3}``).
    values : sequence of float
        Parameter values of the rows (absolute, not distances).
    reference_name : str
    dof : str
        DOF whose amplitudes are compared.
    origin : float
        Reported distances are ``values - origin`` (the Hopf point).
    after_fold, before_fold : int or None
        See :func:`branch_segment`.
    kinds : sequence of str
        Amplitude kinds ("first", "peak"); the frequency omega is always compared.
    model : System, optional
        The model of the branches: solve at the values instead of interpolating.

    Returns
    -------
    ComparisonTable
        Relative differences ``(value - reference) / reference``, signed.
    """
    values = np.asarray(values, float)
    quantities = [f"{dof}_{k}" for k in kinds] + ["omega"]
    tab = ComparisonTable(reference.param_name, values, float(origin), reference_name, list(others), quantities,
                          mode="interpolated" if model is None else "solved")
    for name, br in [(reference_name, reference)] + list(others.items()):
        if br.param_name != reference.param_name:
            raise CasquealerError(f"branch {name!r} is in {br.param_name}, the reference in {reference.param_name}")
        idx = branch_segment(br, after_fold, before_fold)
        spline, errs = {}, []
        for qn in quantities:
            arr = br.omega if qn == "omega" else br.amplitude(dof, qn.split("_", 1)[1])
            spline[qn], err = interpolate_segment(br, idx, values, arr)
            with np.errstate(invalid="ignore", divide="ignore"):
                errs.append(err / np.abs(spline[qn]))
        if model is None:
            tab.data[name] = spline
            tab.interp_error[name] = _rowmax(errs)
        else:
            tab.data[name], tab.newton[name] = _solve_rows(BranchCorrector(br, model), idx, values, quantities, dof)
            with np.errstate(invalid="ignore", divide="ignore"):
                tab.interp_error[name] = _rowmax([np.abs(spline[q] - tab.data[name][q]) / np.abs(tab.data[name][q])
                                                  for q in quantities])
        verdicts = point_verdicts(br)
        tab.verdicts[name] = [_segment_verdict(br, idx, v, verdicts) for v in values]
    for name in others:
        with np.errstate(invalid="ignore", divide="ignore"):
            tab.rel[name] = {qn: (tab.data[name][qn] - tab.data[reference_name][qn]) / tab.data[reference_name][qn]
                             for qn in quantities}
    return tab


def _rowmax(arrays: list[np.ndarray]) -> np.ndarray:
    A = np.vstack(arrays)
    out = np.full(A.shape[1], np.nan)
    ok = np.any(np.isfinite(A), axis=0)
    out[ok] = np.nanmax(A[:, ok], axis=0)
    return out


def _solve_rows(corr: BranchCorrector, idx: np.ndarray, values: np.ndarray, quantities: list[str], dof: str):
    """Quantities of the solutions at ``values`` on a segment (NaN outside it or if Newton fails)."""
    br = corr.branch
    p = br.param[idx]
    order = np.argsort(p)
    ps, ids = p[order], idx[order]
    k_dof = br.dofs.index(dof)
    data = {q: np.full(len(values), np.nan) for q in quantities}
    info = []
    for r, v in enumerate(values):
        if not ps[0] <= v <= ps[-1]:
            info.append((0, np.nan))
            continue
        k = int(np.clip(np.searchsorted(ps, v), 1, len(ps) - 1))
        x, it, res = corr.solve(v, int(ids[k - 1]), int(ids[k]))
        info.append((it, res))
        if not np.all(np.isfinite(x)):
            continue
        first, peak, _ = corr.measures(x)
        for q in quantities:
            data[q][r] = corr.omega(x) if q == "omega" else (first if q.endswith("_first") else peak)[k_dof]
    return data, info


def _omega_at(branch: Branch, s: BranchPoint) -> float:
    """Angular frequency of a located special point from its unknowns (HB: omega; collocation: T)."""
    if "omega" in s.info:
        return float(s.info["omega"])
    if branch.meta.get("method") == "collocation":
        return float(2 * np.pi / s.x[-2])
    return float(s.x[-2])


def fold_rows(branches: Mapping[str, Branch], reference: str | None = None, dof: str = "x",
              kind: str = "first") -> list[dict]:
    """The located folds of several branches, with differences to the reference branch's folds.

    Parameters
    ----------
    branches : mapping name -> Branch
    reference : str, optional
        Name of the reference branch; the k-th fold of every branch is compared with the k-th
        fold of the reference (folds sorted by position on the branch).
    dof, kind : str
        Amplitude at the fold (stored with the located fold).

    Returns
    -------
    list of dict
        Keys ``method, fold, param, omega, amplitude, dparam, rel_amplitude`` (the last two
        relative to the reference; NaN without one).
    """
    ref = sorted(branches[reference].folds, key=lambda s: s.index) if reference else []
    rows = []
    for name, br in branches.items():
        for k, s in enumerate(sorted(br.folds, key=lambda s: s.index)):
            amp = s.info.get("amplitudes", {}).get(kind, {}).get(dof, np.nan)
            row = {"method": name, "fold": k + 1, "param": float(s.value), "omega": _omega_at(br, s),
                   "amplitude": float(amp), "dparam": np.nan, "rel_amplitude": np.nan}
            if k < len(ref):
                r = ref[k]
                r_amp = r.info.get("amplitudes", {}).get(kind, {}).get(dof, np.nan)
                row["dparam"] = float(s.value - r.value)
                row["rel_amplitude"] = float((amp - r_amp) / r_amp) if r_amp else np.nan
            rows.append(row)
    return rows


def fold_markdown(rows: list[dict], param_name: str, dof: str = "x", reference: str = "collocation") -> str:
    """Markdown table of :func:`fold_rows`."""
    head = ["method", "fold", param_name, "omega [rad/s]", f"{dof}_amp [mm]", f"{param_name} - {param_name}({reference})",
            f"rel. diff. {dof}_amp"]
    body = [[r["method"], str(r["fold"]), f"{r['param']:.8g}", f"{r['omega']:.7g}", _fmt(r["amplitude"], ".6g"),
             _fmt(r["dparam"], "+.2e"), _fmt(r["rel_amplitude"], "+.3e")] for r in rows]
    return markdown_table(head, body)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table (cells are strings; ``|`` in cells is escaped)."""
    esc = lambda c: str(c).replace("|", "\\|")  # noqa: E731
    lines = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


# -- figures -----------------------------------------------------------------------------------------
def draw_floquet_branch(ax, branch: Branch, dof: str = "x", kind: str = "first", color=None, lw: float = 1.4,
                        mark_special: bool = True, mark_changes: bool = True) -> str:
    """Draw a branch's amplitude vs parameter with the Floquet verdict as line style.

    Stable solid, unstable dashed, marginal dotted (see the module docstring); special points
    (Hopf points, folds) and stability changes that are not folds (branch points, Neimark-Sacker,
    period doubling, from ``meta["stability_changes"]``) are marked.

    Returns
    -------
    str
        The colour used.
    """
    p, a = branch.param, branch.amplitude(dof, kind)
    verdicts = point_verdicts(branch)
    # the equilibrium end point (no multipliers) is drawn in the style of its neighbour
    for i, v in enumerate(verdicts):
        if v == NO_ORBIT and len(verdicts) > 1:
            verdicts[i] = verdicts[i - 1] if i > 0 else verdicts[1]
    for i, j, v in runs_of_equal(verdicts):
        line, = ax.plot(p[i:j + 1], a[i:j + 1], LINESTYLES[v], color=color, lw=lw)
        color = line.get_color()
    if mark_special:
        for s in branch.special:
            if s.kind not in MARKERS:
                continue
            m, c, _ = MARKERS[s.kind]
            y = s.info.get("amplitudes", {}).get(kind, {}).get(dof)
            if y is None:
                i = min(max(s.index, 0), len(p) - 1)
                y = 0.0 if s.kind == "hopf" else a[i]
            ax.plot(s.value, y, m, mfc="none", color=c, ms=7, zorder=5)
    if mark_changes:
        for ch in branch.meta.get("stability_changes", []):
            if ch.get("kind") == "fold":
                continue
            m, c, _ = MARKERS.get(ch.get("kind"), MARKERS["unclassified"])
            i, j = ch["between"]
            ax.plot(ch["param"], 0.5 * (a[i] + a[j]), m, mfc="none", color=c, ms=7, zorder=5)
    return color


def _legend(ax, branches_colors: Mapping[str, str], branches: Sequence[Branch]):
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, lw=2, label=n) for n, c in branches_colors.items()]
    used = set()
    for br in branches:
        used |= set(point_verdicts(br))
    for v, txt in ((STABLE, "stable (Floquet)"), (UNSTABLE, "unstable (Floquet)"),
                   (MARGINAL, "marginal: |mu| within the accuracy margin of 1")):
        if v in used:
            handles.append(Line2D([], [], color="0.3", ls=LINESTYLES[v], label=txt))
    kinds = {s.kind for br in branches for s in br.special}
    kinds |= {c.get("kind") for br in branches for c in br.meta.get("stability_changes", [])}
    for k, (m, c, txt) in MARKERS.items():
        if k in kinds:
            handles.append(Line2D([], [], ls="none", marker=m, mfc="none", color=c, label=txt))
    ax.legend(handles=handles, fontsize=7, loc="best")


def _autoscale_y(ax, branches: Sequence[Branch], dof: str, kind: str, xlim):
    """y range of the branches' points inside xlim (from zero when they come close to it)."""
    lo, hi = xlim
    ys = np.concatenate([b.amplitude(dof, kind)[(b.param >= lo) & (b.param <= hi)] for b in branches])
    ys = ys[np.isfinite(ys)]
    if not len(ys):
        return
    bot, top = float(ys.min()), float(ys.max())
    if bot < 0.25 * top:
        bot = 0.0
    pad = 0.05 * (top - bot) if top > bot else 0.05 * max(abs(top), 1.0)
    ax.set_ylim(bot - pad, top + pad)


def plot_branches(branches: Mapping[str, Branch], path: str | Path, *, dof: str = "x", kind: str = "first",
                  panels: Sequence[dict] | None = None, equilibrium=None, title: str | None = None,
                  pdf: bool = False) -> Path:
    """Overlay of several branches (one colour each, Floquet line styles), one or more panels.

    Parameters
    ----------
    branches : mapping name -> Branch
    path : path of the PNG
    dof, kind : amplitude drawn
    panels : sequence of dict, optional
        One dict per panel with optional ``xlim`` (y is autoscaled to the branches' points in
        it), ``ylim``, ``title``, ``logy``; default one panel over everything.
    equilibrium : Sweep, optional
        Draws the zero-amplitude line, solid where the equilibrium is stable, dashed where not.
    """
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from .plotting import draw_equilibrium, label, save_figure

    panels = list(panels or [{}])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.4), squeeze=False)
    brs = list(branches.values())
    for ax, spec in zip(axes[0], panels):
        colors = {}
        for k, (name, br) in enumerate(branches.items()):
            colors[name] = draw_floquet_branch(ax, br, dof, kind, color=METHOD_COLORS[k % len(METHOD_COLORS)])
        draw_equilibrium(ax, equilibrium, None)
        ax.set_xlabel(label(brs[0].param_name))
        what = "first harmonic" if kind == "first" else "half peak-to-peak"
        ax.set_ylabel(f"${dof}_{{amp}}$ [mm] ({what})")
        if spec.get("logy"):
            ax.set_yscale("log")
        if "xlim" in spec:
            ax.set_xlim(*spec["xlim"])
            if "ylim" not in spec and not spec.get("logy"):
                _autoscale_y(ax, brs, dof, kind, spec["xlim"])
        if "ylim" in spec:
            ax.set_ylim(*spec["ylim"])
        if "title" in spec:
            ax.set_title(spec["title"], fontsize=9)
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.grid(alpha=0.25)
    _legend(axes[0][0], colors, brs)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path, pdf)


# -- HB vs collocation study ------------------------------------------------------------------------
def _hb_name(harmonics: Sequence[int]) -> str:
    return "HB {" + ",".join(str(int(h)) for h in harmonics) + "}"


@dataclass
class MethodComparison:
    """Branches of one start computed by HB (several harmonic sets) and collocation, compared.

    Attributes
    ----------
    name : str
        Short tag ("mu", "kx") used in file names.
    param_name : str
    origin : float
        The Hopf point the branches start from.
    branches : dict
        name -> Branch, the collocation reference first.
    reference : str
        Name of the collocation branch.
    table : ComparisonTable
    folds : list of dict
        :func:`fold_rows` of all branches.
    segment : str
        Which part of the branches the table interpolates on (text).
    timings : dict
        name -> wall time of the continuation including Floquet multipliers (s).
    """

    name: str
    param_name: str
    origin: float
    branches: dict
    reference: str
    table: ComparisonTable
    folds: list
    segment: str
    timings: dict

    def branch_lines(self) -> list[str]:
        """One Markdown bullet per branch: points, folds, stop reason, time, Floquet summary."""
        out = []
        for name, br in self.branches.items():
            v = point_verdicts(br)
            ch = br.meta.get("stability_changes", [])
            chs = "; ".join(f"{c['kind']} ({c['crossing']}) near {self.param_name} = {c['param']:.6g}, "
                            f"{c['from']} -> {'unstable' if c['from'] == 'stable' else 'stable'}" for c in ch) or "none"
            out.append(f"- **{name}** ({br.meta.get('options')}): {len(br)} points in {self.timings.get(name, float('nan')):.1f} s, "
                       f"folds at {', '.join(f'{f.value:.6g}' for f in br.folds) or 'none'}, stop: {br.stop_reason}; "
                       f"{v.count(STABLE)} stable / {v.count(UNSTABLE)} unstable / {v.count(MARGINAL)} marginal points, "
                       f"max |mu_1 - 1| = {np.nanmax(br.trivial_error):.1e}; stability changes: {chs}")
        return out

    def markdown(self, dof: str = "x") -> str:
        """Tables of the comparison (x amplitude first harmonic, half peak-to-peak, omega) and folds."""
        t = self.table
        dist = self.origin != 0.0
        how = ("Each branch's own equations solved at the value (Newton, parameter fixed, started from the "
               "interpolation between the two bracketing points) on " if t.mode == "solved" else
               "Cubic-spline interpolation on ")
        L = [f"{how}{self.segment}; rel. diff. = (branch - {self.reference}) / {self.reference}; "
             f"verdicts are those of the two branch points bracketing the value.", ""]
        L += [f"**{dof} amplitude (first harmonic)**", "", t.markdown(f"{dof}_first", dist, "mm"), ""]
        if f"{dof}_peak" in t.quantities:
            L += [f"**{dof} amplitude (half peak-to-peak)**", "", t.markdown(f"{dof}_peak", dist, "mm"), ""]
        L += ["**frequency omega**", "", t.markdown("omega", dist, "rad/s"), ""]
        L += ["**folds**", "", fold_markdown(self.folds, self.param_name, dof, self.reference), ""]
        return "\n".join(L)


def compare_methods(model, param: str, start, bounds: tuple[float, float], values: Sequence[float], *,
                    name: str | None = None, harmonic_sets: Sequence[Sequence[int]] = ((1,), (1, 3, 5)),
                    ntst: int = 40, ncol: int = 4, after_fold: int | None = -1, before_fold: int | None = None,
                    dof: str = "x", ds_max: float = 2.0, segment: str | None = None,
                    solve: bool = True, extra_ntst: Sequence[int] = ()) -> MethodComparison:
    """Continue one branch by collocation and by HB with each harmonic set, and compare them.

    Parameters
    ----------
    model : MechanicalModel
    param : str
    start : HopfPoint
        Start of all branches.
    bounds : (lo, hi)
    values : sequence of float
        Parameter values of the comparison rows.
    harmonic_sets : sequence of sequences of int
    ntst, ncol : int
        Collocation mesh (the reference).
    after_fold, before_fold : int or None
        Segment of the branches interpolated on (:func:`branch_segment`); default the part past
        the last fold.
    dof : str
    ds_max : float
        Largest arclength step of all continuations.
    segment : str, optional
        Description of the segment for the report.
    solve : bool
        Solve each branch's equations at the values (default) instead of interpolating only
        (see :func:`compare_branches`).
    extra_ntst : sequence of int
        Further collocation meshes compared with the reference like the HB branches (a check of
        the reference's discretisation error, e.g. ``(80,)``).

    Returns
    -------
    MethodComparison
    """
    import time

    from .periodic import continue_collocation, continue_hb

    branches, timings = {}, {}
    ref = f"collocation N={ntst} m={ncol}"
    t0 = time.perf_counter()
    branches[ref] = continue_collocation(model, param, start=start, ntst=ntst, ncol=ncol, bounds=bounds, ds_max=ds_max)
    timings[ref] = time.perf_counter() - t0
    for n in extra_ntst:
        key = f"collocation N={int(n)} m={ncol}"
        t0 = time.perf_counter()
        branches[key] = continue_collocation(model, param, start=start, ntst=int(n), ncol=ncol, bounds=bounds,
                                             ds_max=ds_max)
        timings[key] = time.perf_counter() - t0
    for hs in harmonic_sets:
        t0 = time.perf_counter()
        branches[_hb_name(hs)] = continue_hb(model, param, start=start, harmonics=list(hs), bounds=bounds, ds_max=ds_max)
        timings[_hb_name(hs)] = time.perf_counter() - t0
    others = {k: b for k, b in branches.items() if k != ref}
    origin = float(start.value)
    table = compare_branches(branches[ref], others, values, reference_name=ref, dof=dof, origin=origin,
                             after_fold=after_fold, before_fold=before_fold, model=model if solve else None)
    if segment is None:
        a = "the first point" if after_fold is None else f"fold {after_fold}"
        b = "the last point" if before_fold is None else f"fold {before_fold}"
        segment = f"each branch's part from {a} to {b}"
    return MethodComparison(name or param, param, origin, branches, ref, table, fold_rows(branches, ref, dof), segment,
                            timings)


def write_comparison(comp: MethodComparison, out_dir: str | Path, panels: Sequence[dict] | None = None,
                     equilibrium=None, title: str | None = None, dof: str = "x") -> list[Path]:
    """Files of one :class:`MethodComparison`: each branch as JSON and CSV, the table and the
    folds as CSV, and the overlay figure ``{name}_branches.png``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for bname, br in comp.branches.items():
        tag = f"{comp.name}_{_tag(bname)}"
        files += [br.save(out / f"{tag}.json"), br.save(out / f"{tag}.csv")]
    files.append(comp.table.to_csv(out / f"{comp.name}_comparison.csv",
                                   comment=f"{comp.param_name} branches interpolated on {comp.segment}; "
                                           f"reference {comp.reference}; rel_diff = (value - ref) / ref"))
    cols = {k: np.array([r[k] for r in comp.folds], float) for k in ("fold", "param", "omega", "amplitude", "dparam",
                                                                    "rel_amplitude")}
    methods = "; ".join(f"{i}: {r['method']}" for i, r in enumerate(comp.folds))
    files.append(write_csv(out / f"{comp.name}_folds.csv", cols, comment=f"folds in {comp.param_name}, rows: {methods}"))
    files.append(plot_branches(comp.branches, out / f"{comp.name}_branches.png", dof=dof, panels=panels,
                               equilibrium=equilibrium, title=title))
    return files


# -- Floquet report ----------------------------------------------------------------------------------
def report_indices(branch: Branch, max_rows: int = 40) -> list[int]:
    """Points of a branch for a report table: ~``max_rows`` evenly spaced, plus the points on
    both sides of every special point and of every stability change, and the first and last."""
    n = len(branch)
    keep = set(np.unique(np.round(np.linspace(0, n - 1, min(max_rows, n))).astype(int)).tolist())
    for s in branch.special:
        keep.add(int(np.clip(s.index, 0, n - 1)))
        if s.kind == "fold":
            keep.add(int(min(s.index + 1, n - 1)))
    for ch in branch.meta.get("stability_changes", []):
        keep.update(int(i) for i in ch["between"])
    keep.update({0, n - 1})
    return sorted(keep)


def hill_max_nontrivial(branch: Branch) -> np.ndarray | None:
    """Largest nontrivial |multiplier| by Hill's method per point of an HB branch (None otherwise).

    The trivial multiplier is the one closest to 1, as for the monodromy multipliers."""
    hill = branch.meta.get("hill_multipliers")
    if not hill:
        return None
    H = np.asarray(hill["re"], float) + 1j * np.asarray(hill["im"], float)
    from .floquet import max_nontrivial_abs

    return np.array([max_nontrivial_abs(row) if np.all(np.isfinite(row)) and len(row) > 1 else np.nan for row in H])


def _notes(branch: Branch) -> dict[int, list[str]]:
    notes: dict[int, list[str]] = {}
    for s in branch.special:
        tag = MARKERS.get(s.kind, (None, None, s.kind))[2]
        if s.kind == "fold":
            notes.setdefault(s.index, []).append(f"{tag} {branch.param_name} = {s.value:.8g} follows")
        else:
            notes.setdefault(int(np.clip(s.index, 0, len(branch) - 1)), []).append(f"{tag} {branch.param_name} = {s.value:.8g}")
    for ch in branch.meta.get("stability_changes", []):
        i, j = ch["between"]
        notes.setdefault(int(i), []).append(f"stability change ({ch['kind']}) to point {j}")
    return notes


def point_rows(branch: Branch, indices: Sequence[int], dof: str = "x", kind: str = "first") -> list[dict]:
    """Per-point data of a report table.

    Returns
    -------
    list of dict
        Keys ``index, param, omega, period, amplitude, max_abs`` (largest nontrivial |multiplier|),
        ``trivial_error, verdict, hill_max_abs`` (HB branches; NaN otherwise) and ``note``.
    """
    verdicts = point_verdicts(branch)
    mx = np.asarray(branch.meta.get("max_nontrivial_abs", np.full(len(branch), np.nan)), float)
    triv = branch.trivial_error if branch.trivial_error is not None else np.full(len(branch), np.nan)
    hill = hill_max_nontrivial(branch)
    amp = branch.amplitude(dof, kind)
    notes = _notes(branch)
    rows = []
    for i in indices:
        rows.append({"index": int(i), "param": float(branch.param[i]), "omega": float(branch.omega[i]),
                     "period": float(2 * np.pi / branch.omega[i]), "amplitude": float(amp[i]),
                     "max_abs": float(mx[i]), "trivial_error": float(triv[i]), "verdict": verdicts[i],
                     "hill_max_abs": float(hill[i]) if hill is not None else np.nan,
                     "note": "; ".join(notes.get(int(i), []))})
    return rows


def plot_multipliers(branch: Branch, path: str | Path, zoom: float = 0.25) -> Path:
    """Floquet multipliers of every point in the complex plane, coloured by the parameter.

    Left: all multipliers with the unit circle; right: a window of half-width ``zoom`` around
    +1, where folds and branch points cross.
    """
    import matplotlib.pyplot as plt

    from .plotting import label, save_figure

    if branch.multipliers is None:
        raise CasquealerError("the branch has no Floquet multipliers (continued with stability=False?)")
    M = branch.multipliers
    ok = np.all(np.isfinite(M), axis=1)
    P = np.repeat(branch.param[:, None], M.shape[1], axis=1)
    z, c = M[ok].ravel(), P[ok].ravel()
    fig, axes = plt.subplots(1, 2, figsize=(11, 5), layout="constrained")
    th = np.linspace(0, 2 * np.pi, 400)
    for ax in axes:
        ax.plot(np.cos(th), np.sin(th), "k-", lw=0.8)
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0, color="0.7", lw=0.5)
        sc = ax.scatter(z.real, z.imag, c=c, s=6, cmap="viridis")
        ax.set_xlabel(r"Re $\mu$")
        ax.set_ylabel(r"Im $\mu$")
        ax.set_aspect("equal", adjustable="box")
    r = max(1.05, float(np.max(np.abs(z))) * 1.05) if len(z) else 1.05
    axes[0].set_xlim(-r, r)
    axes[0].set_ylim(-r, r)
    axes[0].set_title(f"Floquet multipliers, {len(branch)} points ({branch.meta.get('method', '?')})", fontsize=9)
    axes[1].set_xlim(1 - zoom, 1 + zoom)
    axes[1].set_ylim(-zoom, zoom)
    axes[1].set_title("detail near +1", fontsize=9)
    fig.colorbar(sc, ax=axes, label=f"{label(branch.param_name)} (branch parameter)", shrink=0.85)
    return save_figure(fig, path)


def plot_floquet_bifurcation(branch: Branch, path: str | Path, model=None, dof: str = "x",
                             kind: str = "first") -> Path:
    """Bifurcation diagram of one branch as the paper draws it, with the Floquet verdict as line
    style (stable solid, unstable dashed, marginal dotted), and the largest nontrivial
    |multiplier| along the branch. ``model`` (optional) adds the equilibrium's zero line."""
    import matplotlib.pyplot as plt

    from .plotting import draw_equilibrium, label, save_figure

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.4))
    color = draw_floquet_branch(ax, branch, dof, kind)
    if model is not None:
        from .linear import sweep

        lo, hi = float(branch.param.min()), float(branch.param.max())
        pad = 0.05 * (hi - lo) if hi > lo else 0.05 * max(abs(lo), 1.0)
        draw_equilibrium(ax, sweep(model, branch.param_name, (lo - pad, hi + pad), 201), None)
    ax.set_xlabel(label(branch.param_name))
    ax.set_ylabel(f"${dof}_{{amp}}$ [mm] ({'first harmonic' if kind == 'first' else 'half peak-to-peak'})")
    _legend(ax, {branch.meta.get("method", "branch"): color}, [branch])
    ax.grid(alpha=0.25)
    mx = np.asarray(branch.meta.get("max_nontrivial_abs", np.full(len(branch), np.nan)), float)
    verdicts = point_verdicts(branch)
    for v, m, c in ((STABLE, "o", "C0"), (UNSTABLE, "x", "C3"), (MARGINAL, ".", "0.5")):
        sel = np.array([w == v for w in verdicts])
        if sel.any():
            ax2.plot(branch.param[sel], mx[sel], m, ms=3, color=c, label=v)
    hill = hill_max_nontrivial(branch)
    if hill is not None:
        ax2.plot(branch.param, hill, "-", lw=0.6, color="C1", label="Hill's method")
    ax2.axhline(1.0, color="k", lw=0.8)
    ax2.set_xlabel(label(branch.param_name))
    ax2.set_ylabel(r"largest nontrivial $|\mu|$")
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.25)
    return save_figure(fig, path)


def model_from_meta(meta: dict):
    """Rebuild the model of a saved branch when its description allows it (the brake model with a
    polynomial or elasto-slip joint, Van der Pol); None otherwise."""
    from .brake import BrakeModel
    from .vanderpol import VanDerPol

    cls, params = meta.get("model_class"), meta.get("params") or {}
    try:
        if cls == "BrakeModel":
            desc = meta.get("model", "")
            if "PolynomialJoint" in desc:
                joint = "polynomial"
            elif "law='hysteretic'" in desc:
                joint = "elasto-slip"
            elif "law='memoryless'" in desc:
                joint = "elasto-slip-memoryless"
            else:
                return None
            return BrakeModel.paper(joint, **params)
        if cls == "VanDerPol":
            return VanDerPol().with_params(**params)
    except Exception:  # a description this function does not know: no model, no zero line
        return None
    return None


def _fold_side_verdicts(branch: Branch, verdicts: list[str], s: BranchPoint) -> str:
    """Verdicts of the nearest decidable points on each side of a fold (index distance in brackets)."""
    n = len(branch)

    def nearest(rng):
        for k in rng:
            if verdicts[k] in (STABLE, UNSTABLE):
                return f"{verdicts[k]} (point {k})"
        return "none decidable"

    return f"{nearest(range(s.index, -1, -1))} / {nearest(range(s.index + 1, n))}"


def floquet_report(branch: Branch, out_dir: str | Path, *, model=None, max_rows: int = 40, dof: str = "x",
                   kind: str = "first", source: str | None = None) -> Path:
    """Markdown Floquet report of a branch (HB or collocation), with two PNG figures.

    Writes ``floquet_report.md``, ``floquet_multipliers.png`` and ``floquet_bifurcation.png``
    into ``out_dir``.

    Parameters
    ----------
    branch : Branch
        With Floquet multipliers (``branch.multipliers``).
    out_dir : path
    model : System, optional
        For the equilibrium's zero-amplitude line in the bifurcation diagram; default rebuilt
        from ``branch.meta`` by :func:`model_from_meta` when possible.
    max_rows : int
        Approximate number of evenly spaced rows in the points table (special points and
        stability changes are added).
    dof, kind : str
        Amplitude reported and drawn.
    source : str, optional
        Where the branch came from (file name), for the header.

    Returns
    -------
    Path
        The Markdown file.
    """
    if branch.multipliers is None:
        raise CasquealerError("the branch has no Floquet multipliers: continue it with stability=True")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta, pn = branch.meta, branch.param_name
    model = model if model is not None else model_from_meta(meta)
    verdicts = point_verdicts(branch)
    counts = {v: verdicts.count(v) for v in (STABLE, UNSTABLE, MARGINAL, NO_ORBIT)}
    is_hb = meta.get("method") == "hb"

    f_mult = plot_multipliers(branch, out / "floquet_multipliers.png")
    f_bif = plot_floquet_bifurcation(branch, out / "floquet_bifurcation.png", model=model, dof=dof, kind=kind)

    L = [f"# Floquet report: {meta.get('method', '?')} branch in {pn}", ""]
    if source:
        L.append(f"- source: `{source}`")
    L += [f"- model: `{meta.get('model', '?')}`",
          f"- method: {meta.get('method', '?')}, options: `{meta.get('options', {})}`",
          f"- stability: {meta.get('stability_method', '?')}",
          f"- stop reason: {branch.stop_reason or '?'}" + (" (closed branch)" if branch.closed else ""),
          f"- {len(branch)} points, {pn} in [{branch.param.min():.8g}, {branch.param.max():.8g}]",
          f"- verdicts: {counts[STABLE]} stable, {counts[UNSTABLE]} unstable, {counts[MARGINAL]} marginal"
          + (f", {counts[NO_ORBIT]} without orbit (equilibrium end point)" if counts[NO_ORBIT] else ""),
          f"- largest trivial-multiplier error |mu_1 - 1|: {np.nanmax(branch.trivial_error):.3e}",
          "- timings: " + ", ".join(f"{k} {meta[k]:.3g} s" for k in ("build_time", "continuation_time", "floquet_time")
                                    if isinstance(meta.get(k), (int, float))),
          "",
          "A point is *stable* when every nontrivial multiplier satisfies |mu| < 1 - tol, *unstable* when one has "
          "|mu| > 1 + tol, and *marginal* otherwise, with tol = 10 |mu_1 - 1| + 1e-9 (mu_1 the trivial "
          "multiplier, whose distance from 1 measures the accuracy)."
          + (" For HB branches the multipliers come from the variational equations along the HB-reconstructed "
             "orbit and inherit its truncation error: a large |mu_1 - 1| means too few harmonics, not an "
             "unstable orbit." if is_hb else ""),
          "", f"Figures: `{f_mult.name}` (multipliers in the complex plane, colour = {pn}), `{f_bif.name}` "
          f"(bifurcation diagram: stable solid, unstable dashed, marginal dotted; largest nontrivial |mu|).", ""]

    # points
    idx = report_indices(branch, max_rows)
    rows = point_rows(branch, idx, dof, kind)
    head = ["#", pn, "omega [rad/s]", "period [s]", f"{dof}_amp [mm]", "max nontrivial abs(mu)", "abs(mu_1 - 1)",
            "verdict"] + (["Hill max abs(mu)"] if is_hb else []) + ["note"]
    body = []
    for r in rows:
        body.append([str(r["index"]), f"{r['param']:.10g}", f"{r['omega']:.10g}", f"{r['period']:.10g}",
                     f"{r['amplitude']:.8g}", _fmt(r["max_abs"], ".8f"), _fmt(r["trivial_error"], ".2e"), r["verdict"]]
                    + ([_fmt(r["hill_max_abs"], ".8f")] if is_hb else []) + [r["note"]])
    L += [f"## Points ({len(rows)} of {len(branch)})", "", markdown_table(head, body), ""]

    # special points
    L += ["## Special points", ""]
    sp_body = []
    for s in branch.special:
        amp = s.info.get("amplitudes", {}).get(kind, {}).get(dof, np.nan)
        om = _omega_at(branch, s) if len(s.x) >= 2 or "omega" in s.info else np.nan
        extra = []
        if "criticality" in s.info:
            extra.append(s.info["criticality"])
        if "note" in s.info:
            extra.append(s.info["note"])
        if s.kind == "fold":
            extra.append("Floquet verdict before / after: " + _fold_side_verdicts(branch, verdicts, s))
        sp_body.append([s.kind, f"{s.value:.10g}", str(s.index), _fmt(om, ".8g"), _fmt(amp, ".6g"), "; ".join(extra)])
    L += [markdown_table(["kind", pn, "after point", "omega [rad/s]", f"{dof}_amp [mm]", "info"], sp_body)
          if sp_body else "none", ""]

    # stability changes
    changes = meta.get("stability_changes", [])
    L += ["## Stability changes (Floquet)", ""]
    if changes:
        ch_body = []
        for ch in changes:
            i, j = ch["between"]
            at = ch.get("at")
            at_s = "n/a" if at is None else f"{at[0]:+.6f}{at[1]:+.6f}i (abs {abs(complex(*at)):.6f})"
            # a fold with index k lies between points k and k + 1
            near_fold = [f"{f.value:.8g}" for f in branch.folds if i <= f.index and f.index + 1 <= j]
            ch_body.append([f"{i}-{j}", f"{branch.param[i]:.8g} .. {branch.param[j]:.8g}", f"{ch['param']:.8g}",
                            f"{ch['from']} -> {'unstable' if ch['from'] == 'stable' else 'stable'}",
                            ch.get("crossing", "?"), ch.get("kind", "?"), at_s,
                            ", ".join(near_fold) or "none"])
        L += [markdown_table(["points", f"{pn} of the points", f"{pn} (midpoint)", "change", "crossing",
                              "classification", "crossing multiplier", "fold located in the bracket"], ch_body), ""]
        L += ["The change is located only to the bracket of neighbouring decidable points; the midpoint is "
              "reported. The classification is the library's (`meta['stability_changes']`): 'fold' there means a "
              "real multiplier through +1 with a fold within one point of the bracket; the last column says "
              "whether the located fold lies strictly inside the bracket.", ""]
    else:
        L += ["No change of the Floquet verdict between neighbouring decidable points.", ""]
    marginal = meta.get("marginal_points", [])
    if marginal:
        L += [f"Marginal points (verdict undecidable at the multipliers' accuracy): {_ranges(marginal)}.", ""]

    # Hill vs monodromy
    if is_hb:
        dis = meta.get("hill_disagreements", [])
        hill = hill_max_nontrivial(branch)
        mx = np.asarray(meta.get("max_nontrivial_abs"), float)
        L += ["## Hill's method vs monodromy along the HB orbit", ""]
        if dis:
            L += [f"{len(dis)} point(s) where the largest nontrivial |mu| differs by more than 1e-3 or the "
                  f"verdict differs:", ""]
            d_body = [[str(i), f"{branch.param[i]:.10g}", _fmt(mx[i], ".8f"), _fmt(hill[i], ".8f"),
                       _fmt(hill[i] - mx[i], "+.2e"), verdicts[i],
                       ("n/a" if not np.isfinite(hill[i]) else ("yes" if hill[i] < 1 else "no")),
                       _fmt(branch.trivial_error[i], ".2e")] for i in dis]
            L += [markdown_table(["#", pn, "monodromy max abs(mu)", "Hill max abs(mu)", "Hill - monodromy",
                                  "verdict (monodromy)", "Hill: max abs(mu) < 1?", "abs(mu_1 - 1)"], d_body), ""]
        else:
            L += ["No disagreement (largest nontrivial |mu| within 1e-3, same verdict) at any point.", ""]
    path = out / "floquet_report.md"
    path.write_text("\n".join(L))
    return path


def _ranges(idx: Sequence[int]) -> str:
    """'0, 23-40, 57' from a sorted list of indices."""
    idx = sorted(int(i) for i in idx)
    parts, start = [], None
    for k, i in enumerate(idx):
        if start is None:
            start = i
        if k == len(idx) - 1 or idx[k + 1] != i + 1:
            parts.append(str(start) if start == i else f"{start}-{i}")
            start = None
    return ", ".join(parts)
