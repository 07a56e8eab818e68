"""Figures in the paper's style (matplotlib, non-interactive backend).

Every function takes computed results, draws them, and writes the figure to ``path`` (PNG,
and PDF too when ``pdf=True``). Nothing here computes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_eigenvalue_sweep", "plot_hopf_curves", "save_figure"]

PARAM_LABELS = {"mu": r"$\mu$", "kx": r"$k_x$ [N/mm]", "ky": r"$k_y$ [N/mm]", "kz": r"$k_z$ [N/mm]",
                "kln": r"$k_{lin}$ [N/mm]", "kt": r"$k_t$ [N/mm]", "FR": r"$F_R$ [N]", "dx": r"$d_x$ [Ns/mm]",
                "knl": r"$k_{nl}$ [N/mm$^3$]"}


def label(name: str) -> str:
    """Axis label of a parameter, with the paper's symbol and unit where known."""
    return PARAM_LABELS.get(name, name)


def save_figure(fig, path: str | Path, pdf: bool = False) -> Path:
    """Write ``fig`` to ``path`` (PNG) and optionally a PDF beside it; close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    if pdf:
        fig.savefig(path.with_suffix(".pdf"), bbox_inches="tight")
    plt.close(fig)
    return path


def plot_eigenvalue_sweep(sweep, hopf: Sequence = (), path: str | Path = "fig02.png", pdf: bool = False,
                          title: str | None = None) -> Path:
    """Paper Fig. 2: (a) imaginary and (b) real parts of all eigenvalues vs the swept parameter.

    Only eigenvalues with Im >= 0 are drawn (the others are their conjugates); Hopf points are
    marked on both panels.
    """
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(10, 4))
    lam = sweep.eigenvalues
    v = sweep.values
    for k in range(lam.shape[1]):
        sel = lam[:, k].imag >= -1e-12
        ax_a.plot(v[sel], np.abs(lam[sel, k].imag), ".", ms=1.5, color="k")
        ax_b.plot(v[sel], lam[sel, k].real, ".", ms=1.5, color="k")
    ax_b.axhline(0.0, color="0.6", lw=0.8)
    for hp in hopf:
        ax_a.plot(hp.value, hp.omega, "o", mfc="none", color="C3")
        ax_b.plot(hp.value, 0.0, "o", mfc="none", color="C3")
        ax_b.annotate(f"HP {hp.value:.4g}", (hp.value, 0.0), textcoords="offset points", xytext=(4, 6), color="C3")
    ax_a.set_xlabel(label(sweep.param))
    ax_b.set_xlabel(label(sweep.param))
    ax_a.set_ylabel(r"$\Im(\lambda)$ [rad/s]")
    ax_b.set_ylabel(r"$\Re(\lambda)$ [1/s]")
    ax_a.set_title("(a)")
    ax_b.set_title("(b)")
    if title:
        fig.suptitle(title)
    return save_figure(fig, path, pdf)


def plot_hopf_curves(curves: Sequence, family: str, path: str | Path = "fig03.png", pdf: bool = False,
                     bounds: dict | None = None) -> Path:
    """Paper Fig. 3: Hopf curves in a parameter plane for several values of ``family``.

    Left: the curves in 3-D (p1, p2, family value) with their projections on the p1-family and
    p2-family planes; right: the curves in the p1-p2 plane.
    """
    fig = plt.figure(figsize=(12, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    values = sorted({c.fixed.get(family, np.nan) for c in curves})
    colors = {val: f"C{i}" for i, val in enumerate(values)}
    p1n, p2n = curves[0].params if curves else ("p1", "p2")
    lo1 = bounds[p1n][1] if bounds and p1n in bounds else None
    drawn = set()
    for c in curves:
        val = c.fixed.get(family, np.nan)
        col = colors[val]
        lab = None if val in drawn else f"{family} = {val:g}"
        drawn.add(val)
        z = np.full_like(c.p1, val)
        ax3.plot(c.p1, c.p2, z, color=col, lw=1.5)
        ax3.plot(c.p1, np.full_like(c.p1, 0.0 if not bounds else bounds[p2n][1]), z, color=col, lw=0.8, ls=":")
        ax3.plot(np.full_like(c.p2, 0.0 if lo1 is None else lo1), c.p2, z, color=col, lw=0.8, ls=":")
        ax2.plot(c.p1, c.p2, color=col, lw=1.5, label=lab)
    ax3.set_xlabel(label(p1n))
    ax3.set_ylabel(label(p2n))
    ax3.set_zlabel(label(family))
    ax2.set_xlabel(label(p1n))
    ax2.set_ylabel(label(p2n))
    if bounds:
        ax2.set_xlim(*bounds[p1n])
        ax2.set_ylim(*bounds[p2n])
    ax2.legend(fontsize=8)
    ax2.set_title("Hopf curves (unstable equilibrium inside)")
    return save_figure(fig, path, pdf)


#: marker, colour, abbreviation of special points (by kind)
SPECIAL_MARKERS = {"hopf": ("o", "C3", "HP"), "fold": ("s", "C1", "FP"), "branch_point": ("D", "C2", "BP"),
                   "period_doubling": ("v", "C4", "PD"), "neimark_sacker": ("^", "C5", "NS")}


def runs_of_equal(labels) -> list[tuple[int, int, object]]:
    """(start, stop inclusive, label) runs of equal labels, neighbouring runs sharing a point (so
    that line segments drawn per run join up)."""
    out, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            out.append((start, min(i, len(labels) - 1), labels[start]))
            start = i
    return out


def draw_branch(ax, branch, dof: str = "x", kind: str = "first", color=None, label: str | None = None,
                lw: float = 1.4, mark_special: bool = True):
    """Draw one branch's amplitude vs parameter on ``ax``.

    Stable parts solid, unstable dashed once Floquet stability is known (``branch.stable``);
    otherwise one solid line. Folds, Hopf points and other special points are marked.
    """
    p, a = branch.param, branch.amplitude(dof, kind)
    if branch.stable is None:
        line, = ax.plot(p, a, "-", color=color, lw=lw, label=label)
        color = line.get_color()
    else:
        # 0 unstable (dashed), 1 stable (solid), 2 marginal: undecidable at the method's accuracy (dotted)
        state = np.asarray(branch.stable, int)
        state[list(branch.meta.get("marginal_points", []))] = 2
        first = True
        for i, j, st in runs_of_equal(state):
            line, = ax.plot(p[i:j + 1], a[i:j + 1], {0: "--", 1: "-", 2: ":"}[st], color=color, lw=lw,
                            label=label if first else None)
            color, first = line.get_color(), False
    if mark_special:
        for s in branch.special:
            if s.kind not in SPECIAL_MARKERS:
                continue
            m, c, _ = SPECIAL_MARKERS[s.kind]
            idx = min(max(s.index, 0), len(p) - 1)
            y = a[idx] if s.kind != "hopf" else 0.0
            if s.kind == "fold":
                y = _amp_at(branch, s, dof, kind)
            ax.plot(s.value, y, m, mfc="none", color=c, ms=7)
    return color


def _amp_at(branch, s, dof, kind):
    """Amplitude at a located special point (stored with it, else from the neighbours of its index)."""
    stored = s.info.get("amplitudes", {}).get(kind, {}).get(dof)
    if stored is not None:
        return stored
    i = min(max(s.index, 0), len(branch.param) - 2)
    a = branch.amplitude(dof, kind)
    return float(0.5 * (a[i] + a[i + 1]))


def draw_equilibrium(ax, sweep_or_none, param_range):
    """Zero-amplitude line: solid where the equilibrium is stable, dashed where unstable."""
    if sweep_or_none is None:
        return
    v, unst = sweep_or_none.values, sweep_or_none.unstable
    for i, j, u in runs_of_equal(unst):
        ax.plot(v[i:j + 1], np.zeros(j - i + 1), "--" if u else "-", color="k", lw=1.2)


def plot_bifurcation(branches, path, dof: str = "x", kind: str = "first", labels=None, equilibrium=None,
                     xlim=None, ylim=None, logx: bool = False, title: str | None = None, pdf: bool = False,
                     ylabel: str | None = None, ax=None):
    """Bifurcation diagram: amplitude of ``dof`` vs the continuation parameter for several branches.

    ``equilibrium`` is a :class:`~casquealer.linear.Sweep` for the zero-amplitude line."""
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
    labels = labels or [None] * len(branches)
    for br, lab in zip(branches, labels):
        draw_branch(ax, br, dof, kind, label=lab)
    draw_equilibrium(ax, equilibrium, None)
    pname = branches[0].param_name if branches else ""
    ax.set_xlabel(label(pname))
    what = "first-harmonic amplitude" if kind == "first" else "half peak-to-peak"
    ax.set_ylabel(ylabel or f"${dof}_{{amp}}$ [mm] ({what})")
    if logx:
        ax.set_xscale("log")
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    if any(labels):
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    if any(b.stable is None for b in branches):
        ax.text(0.01, 0.99, "stability not computed: one line style", transform=ax.transAxes, va="top", fontsize=7,
                color="0.4")
    else:
        ax.text(0.01, 0.99, "Floquet: stable solid, unstable dashed, marginal dotted", transform=ax.transAxes,
                va="top", fontsize=7, color="0.4")
    if own:
        return save_figure(fig, path, pdf)
    return None
