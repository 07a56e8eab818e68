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
