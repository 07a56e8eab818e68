"""Spectral test functions of periodic orbits: counts of nontrivial Floquet multipliers outside the
unit circle and the test functions of their crossings (:mod:`casquealer.continuation.spectral_events`).

Kinds of crossing of a nontrivial multiplier mu (the trivial one, whose eigenvector is the flow
direction, split off):

- ``"+1"``: a real multiplier through +1 -- a fold of cycles where the parameter turns, else a
  branch point (BP; for a system with a symmetry typically a symmetry-breaking pitchfork); test
  function psi_+ = log mu of the real positive multiplier nearest +1;
- ``"-1"``: a real multiplier through -1 -- a period doubling (PD); psi_- = log |mu| of the real
  negative multiplier nearest -1;
- ``"complex"``: a complex pair through the unit circle -- a Neimark-Sacker (torus) bifurcation
  (NS); psi_NS = log |mu| of the pair nearest the circle.

Counts: real multipliers > 1, real multipliers < -1, complex multipliers with |mu| > 1 (a pair
counts two). Two real multipliers meeting outside the circle and leaving the real axis (or the
reverse) change the real count by -2 and the complex count by +2 with the number outside
unchanged: a merge, not a Neimark-Sacker point; a neutral saddle (two real multipliers with
product 1, e.g. mu = -16.8 and -0.06) crosses nothing either.

A point's counts are trusted (``decidable``) when its multipliers are finite and none lies within
the stability tolerance of the unit circle (:mod:`casquealer.periodic.floquet`: the band widens
with the trivial multiplier's error, so an inaccurate orbit decides only what its accuracy allows).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from casquealer.continuation.spectral_events import SpectralTests, Spectrum
from casquealer.periodic.floquet import FloquetResult

__all__ = ["FloquetTests", "floquet_spectrum", "CROSSING_KINDS"]

#: the special-point kind of each crossing away from a fold
CROSSING_KINDS = {"+1": "branch_point", "-1": "period_doubling", "complex": "neimark_sacker"}


def floquet_spectrum(result: FloquetResult | None) -> Spectrum | None:
    """Counts and test functions of one orbit's multipliers (module docstring); None without a result.
    On Python numbers: an orbit has a handful of multipliers, and numpy's per-call cost would
    exceed the arithmetic."""
    if result is None:
        return None
    mus = np.asarray(result.nontrivial, complex).tolist()
    finite = [z for z in mus if math.isfinite(z.real) and math.isfinite(z.imag)]
    counts = [0, 0, 0]
    nearest = [math.nan, math.nan, math.nan]  # log|mu| nearest 0 per kind (the first of equals)
    near = False
    for z in finite:
        a = abs(z)
        logabs = math.log(a) if a > 0 else -math.inf
        if abs(z.imag) <= 1e-10 * max(1.0, a):
            if z.real == 0:
                kind = -1  # mu = 0: of no kind
            else:
                kind = 0 if z.real > 0 else 1
        else:
            kind = 2
        if kind >= 0:
            if logabs > 0:
                counts[kind] += 1
            if math.isnan(nearest[kind]) or abs(logabs) < abs(nearest[kind]):
                nearest[kind] = logabs
        near = near or abs(logabs) <= result.tol
    tests = {"+1": nearest[0], "-1": nearest[1], "complex": nearest[2]}
    decidable = len(finite) == len(mus) and len(finite) > 0 and not near
    return Spectrum(tuple(counts), tests, decidable, result)


class FloquetTests(SpectralTests):
    """Spectral tests of periodic orbits; ``floquet(x, data) -> FloquetResult or None`` computes the
    multipliers of a point of the curve."""

    kinds = ("+1", "-1", "complex")
    sizes = (1, 1, 2)
    merges = ((-2, 0, 2), (0, -2, 2))
    fold_kind = "+1"

    #: a complex multiplier within this distance of +-1 is watched by :meth:`moved_too_far` ...
    NEAR = 0.5
    #: ... and the step split when it moved more than this fraction of that distance
    MOVE = 0.3

    def __init__(self, floquet: Callable[[np.ndarray, Any], FloquetResult | None]):
        self.floquet = floquet

    def moved_too_far(self, a: Spectrum, b: Spectrum) -> bool:
        """A complex multiplier near +1 or -1 that moved more than ``MOVE`` times its distance to
        them: the pair can reach the real axis there, one real multiplier cross the circle and
        come back (two branch points or period doublings), and the pair leave again -- all
        inside one step with the same counts at both ends (the paper's kx family does this
        between kx = 32.66 and 32.92)."""
        mu_a, mu_b = ([z for z in np.asarray(s.payload.nontrivial, complex).tolist()
                       if math.isfinite(z.real) and math.isfinite(z.imag)] for s in (a, b))
        if not mu_b:
            return False
        for m in mu_a:
            if not m.imag > 1e-10 * max(1.0, abs(m)):
                continue
            mb = min(mu_b, key=lambda z: abs(z - m))  # the first of equally near ones
            d = min(abs(m - 1), abs(m + 1), abs(mb - 1), abs(mb + 1))
            if d < self.NEAR and abs(mb - m) > self.MOVE * d:
                return True
        return False

    def spectrum(self, x: np.ndarray, data: Any) -> Spectrum | None:
        try:
            return floquet_spectrum(self.floquet(x, data))
        except (np.linalg.LinAlgError, ValueError, RuntimeError, ArithmeticError):
            return None
