"""Amplitude measures of periodic orbits, the same for every discretisation: first-harmonic
amplitude and half peak-to-peak per DOF, and the nonlinear joint strain u_HB (paper eq. 6),
from uniform samples of one period (HB: its Fourier series; collocation: its piecewise
polynomial), so that branches computed by different methods overlay.
"""

from __future__ import annotations

import functools
from typing import Sequence

import numpy as np

N_MEASURE = 512  # uniform samples per period for the amplitude measures


def signal_measures(q: np.ndarray, a: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Amplitude measures from uniform samples q (n, n_dof) of one period.

    Returns (first-harmonic amplitude per DOF, half peak-to-peak per DOF, u_HB), where the
    first harmonic is 2|DFT_1|/n (exact for trigonometric polynomials of degree < n/2), the
    peaks are refined by a parabola through the largest sample and its neighbours, and
    u_HB = |a . q_1| / ||q_1|| (paper eq. 6) with q_1 the complex first-harmonic amplitudes
    (NaN without joint direction ``a`` or for a zero orbit).
    """
    first, peak, strain = signal_measures_many(np.asarray(q)[None], a)
    return first[0], peak[0], float(strain[0])


def signal_measures_many(q: np.ndarray, a: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`signal_measures` of P orbits at once from their samples q (P, n, n_dof): arrays
    (P, n_dof), (P, n_dof) and (P,)."""
    P, n, d = q.shape
    row = _first_harmonic_row(n)  # DFT_1 alone, not the whole transform, as two real products
    Q1 = (2.0 / n) * ((row.real @ q) + 1j * (row.imag @ q))
    first = np.abs(Q1)
    # the maxima then the minima of every column: the parabola through the extreme sample and its neighbours
    k = np.concatenate([np.argmax(q, axis=1), np.argmin(q, axis=1)], axis=1)
    cols = (np.arange(2 * d) % d)[None, :]
    rows = np.arange(P)[:, None]
    y0, y1, y2 = q[rows, (k - 1) % n, cols], q[rows, k, cols], q[rows, (k + 1) % n, cols]
    den = y0 - 2 * y1 + y2
    flat = den == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        ext = np.where(flat, y1, y1 - 0.125 * (y2 - y0) ** 2 / np.where(flat, 1.0, den))
    peak = 0.5 * (ext[:, :d] - ext[:, d:])
    nrm = np.linalg.norm(Q1, axis=1)
    strain = np.full(P, np.nan)
    if a is not None:
        some = nrm > 0
        strain[some] = np.abs(Q1[some] @ a) / nrm[some]
    return first, peak, strain


@functools.lru_cache(maxsize=8)
def _first_harmonic_row(n: int) -> np.ndarray:
    """exp(-2 pi i k / n), k = 0..n-1: the row of the DFT that gives the first harmonic."""
    row = np.exp(-2j * np.pi * np.arange(n) / n)
    row.flags.writeable = False
    return row


def joint_direction(model) -> np.ndarray | None:
    """Direction a of the model's first joint at its parameters (None without joints)."""
    return model.numeric_matrices()["a"][:, 0] if getattr(model, "attachments", None) else None


def amplitude_info(dofs: Sequence[str], first: np.ndarray, peak: np.ndarray) -> dict:
    """The amplitudes of a special point as stored in its ``info["amplitudes"]``."""
    return {"first": dict(zip(dofs, map(float, first))), "peak": dict(zip(dofs, map(float, peak)))}
