"""Bifurcations found by spectral test functions along a continued curve, and located on its arc.

The *spectrum* of a point of a curve -- the eigenvalues of an equilibrium's Jacobian, the
nontrivial Floquet multipliers of a periodic orbit -- is summarised by

- integer **counts** per kind of crossing (eigenvalues in the unstable region, by whether they are
  real or a complex pair, on which side), and
- continuous **test functions** per kind: the signed distance of the critical eigenvalue (the one
  nearest the stability boundary among those of that kind) from the boundary, e.g.
  psi_+ = log mu for the real multiplier nearest +1, psi_H = Re lambda for the complex pair
  nearest the imaginary axis.

Between two neighbouring points of the curve (:func:`detect_crossings`):

- counts equal: nothing happened -- unless the parabola through a test function's values at three
  neighbouring points has both roots inside the step (a pair of crossings hidden between two
  points whose counts agree, e.g. a multiplier leaving the unit circle and coming back), or the
  eigenvalues moved far for their distance to where they could cross
  (:meth:`SpectralTests.moved_too_far`, e.g. a complex pair racing towards +1, where it can
  become real, cross and come back within the step); then the step is split (at the parabola's
  vertex, or at its middle) and both halves examined;
- counts differ by one *elementary crossing* (one real eigenvalue, one conjugate pair): a
  bifurcation of that kind, located on the arc by a safeguarded secant on its test function with
  the counts as the bracket (so a test function that jumps between eigenvalues cannot mislead it),
  unless it is the crossing of a fold the engine located in that step (``Crossing.at_fold``: the
  fold is that point already);
- counts differ by a *merge* (two real eigenvalues meeting and leaving the real axis outside the
  stable region: the number outside does not change): nothing;
- anything else (two crossings in one step): the step is split at its middle and both halves
  examined again, down to a minimal length; crossings that cannot be separated are reported as
  brackets.

Points of the arc between two stored points x_a, x_b solve F(x) = 0 with the hyperplane
d . W (x - x_a) = s, d the unit secant (:class:`ArcSegment`). The engine of the curve is not
involved: this runs on a finished curve and inserts the points it had to add.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from casquealer.continuation.corrector import correct
from casquealer.continuation.options import ContinuationOptions
from casquealer.core import interrupt

__all__ = ["Spectrum", "SpectralTests", "ArcSegment", "ArcPoint", "Crossing", "detect_crossings", "index_after"]


@dataclass
class Spectrum:
    """The spectral summary of one point.

    Attributes
    ----------
    counts : tuple of int
        Per kind of :attr:`SpectralTests.kinds`, the eigenvalues of that kind in the unstable region.
    tests : dict
        Test function per kind (NaN where no eigenvalue of that kind exists).
    decidable : bool
        The counts can be trusted at this point (no eigenvalue within the accuracy band of the
        stability boundary, the spectrum computed without failure).
    payload : any
        What the spectrum was computed from (a FloquetResult, the eigenvalues).
    """

    counts: tuple
    tests: dict
    decidable: bool = True
    payload: Any = field(default=None, repr=False)


class SpectralTests:
    """The crossings a kind of curve can have (subclasses: equilibria, periodic orbits).

    Attributes
    ----------
    kinds : tuple of str
        Kinds of crossing, in the order of :attr:`Spectrum.counts`.
    sizes : tuple of int
        Change of its count in one elementary crossing of each kind (1: a real eigenvalue, 2: a pair).
    merges : tuple of tuple of int
        Count changes that are no crossing (real eigenvalues meeting into a pair outside the
        stable region), with their negatives implied.
    """

    kinds: tuple = ()
    sizes: tuple = ()
    merges: tuple = ()
    #: the kind of crossing every turning point of the curve has (a real eigenvalue through 0, a real
    #: multiplier through +1), or None
    fold_kind: str | None = None

    def spectrum(self, x: np.ndarray, data: Any) -> Spectrum | None:
        """The spectrum at x (None: none can be computed, e.g. no orbit)."""
        raise NotImplementedError

    def moved_too_far(self, a: Spectrum, b: Spectrum) -> bool:
        """Whether eigenvalues moved so far between two points, for their distance to where a
        crossing can happen, that crossings may hide in the step although the counts agree (the
        step is then split). Default: never."""
        return False

    def crossings(self, a: Sequence[int], b: Sequence[int]) -> list[str] | None:
        """The kinds of the elementary crossings that take counts ``a`` to ``b``: [] for none (or a
        merge), [kind] for one, None when it takes more than one (split the step)."""
        d = tuple(int(bj) - int(aj) for aj, bj in zip(a, b))
        if not any(d):
            return []
        if any(d == tuple(m) or d == tuple(-v for v in m) for m in self.merges):
            return []
        changed = [j for j, v in enumerate(d) if v]
        if len(changed) == 1 and abs(d[changed[0]]) == self.sizes[changed[0]]:
            return [self.kinds[changed[0]]]
        return None


class ArcSegment:
    """Points of a curve F(x) = 0 between two of its points: Newton on F(x) = 0, d . W (x - x_a) = s
    with d the unit secant from x_a to x_b in the weighted norm W, s in [0, length]."""

    def __init__(self, problem, data, xa: np.ndarray, xb: np.ndarray, weights: np.ndarray,
                 options: ContinuationOptions):
        self.problem, self.data, self.w, self.opt = problem, data, np.asarray(weights, float), options
        self.xa = np.asarray(xa, float)
        d = np.asarray(xb, float) - self.xa
        self.length = float(math.sqrt(np.dot(d * self.w, d)))
        self.d = d / self.length if self.length > 0 else d
        self._known = [(0.0, self.xa), (self.length, np.asarray(xb, float))]

    def point(self, s: float) -> tuple[np.ndarray | None, dict]:
        """(x at arc position s or None, corrector statistics); the guess interpolates the nearest
        known points of the segment."""
        interrupt.check()
        known = sorted(self._known, key=lambda p: p[0])
        lo = max((p for p in known if p[0] <= s), key=lambda p: p[0], default=known[0])
        hi = min((p for p in known if p[0] >= s), key=lambda p: p[0], default=known[-1])
        lam = 0.0 if hi[0] == lo[0] else (s - lo[0]) / (hi[0] - lo[0])
        guess = lo[1] + lam * (hi[1] - lo[1])
        c = self.d * self.w
        x, st, _ = correct(self.problem, self.data, guess, c, float(np.dot(c, self.xa)) + s, self.opt)
        if not st["converged"]:
            return None, st
        off = x - (self.xa + s * self.d)
        if math.sqrt(float(np.dot(off * self.w, off))) > self.length:
            # not this arc: Newton went to another solution the hyperplane meets (the trivial
            # solution of a periodic-orbit discretisation, another branch)
            return None, dict(st, converged=False, reason="the corrected point left the arc")
        self._known.append((float(s), x))
        return x, st


@dataclass
class ArcPoint:
    """A point of the examined curve: its unknowns, arc position, spectrum, data, and whether it
    was added by the examination."""

    x: np.ndarray
    s: float
    spectrum: Spectrum | None
    data: Any = None
    inserted: bool = False
    stats: dict = field(default_factory=dict)


@dataclass
class Crossing:
    """A crossing found between points ``between`` of the examined curve (indices in the returned
    list of points).

    Attributes
    ----------
    kind : str
        One of :attr:`SpectralTests.kinds`.
    direction : int
        +1 when the count of that kind grows along the curve (loss of stability), -1 otherwise.
    x : ndarray
        The located point (or the bracket's first point when not located).
    spectrum : Spectrum or None
        At the located point.
    located : bool
        Located to the tolerance; False: only bracketed (``message`` says why).
    """

    kind: str
    direction: int
    x: np.ndarray
    spectrum: Spectrum | None
    between: tuple
    located: bool = True
    residual: float = float("nan")
    message: str = ""
    evaluations: int = 0
    #: the crossing of the fold the curve's engine located in this step (not located again: the fold is it)
    at_fold: bool = False


def _two_roots_inside(s3: Sequence[float], g3: Sequence[float], lo: float, hi: float) -> float | None:
    """The vertex of the parabola through (s3, g3) when both its roots lie strictly inside (lo, hi)."""
    s0, s1, s2 = s3
    g0, g1, g2 = g3
    if len({s0, s1, s2}) < 3:
        return None
    d01, d12 = (g1 - g0) / (s1 - s0), (g2 - g1) / (s2 - s1)
    a = (d12 - d01) / (s2 - s0)
    if a == 0.0:
        return None
    b = d01 - a * (s0 + s1)
    c = g0 - s0 * (a * s0 + b)
    disc = b * b - 4 * a * c
    if disc <= 0:
        return None
    r = math.sqrt(disc)
    roots = sorted(((-b - r) / (2 * a), (-b + r) / (2 * a)))
    if lo < roots[0] and roots[1] < hi:
        return -b / (2 * a)
    return None


def detect_crossings(points: list[ArcPoint], tests: SpectralTests, segment: Callable[[int, int], ArcSegment | None], *,
                     max_splits: int = 6, s_tol: float = 1e-10, max_evaluations: int = 60,
                     turning_points: Sequence[np.ndarray] = ()) -> tuple[list[ArcPoint], list[Crossing]]:
    """Examine every step of a curve for crossings (module docstring).

    Parameters
    ----------
    points : list of ArcPoint
        The stored points of the curve, in order, with their spectra (None: skipped).
    tests : SpectralTests
        Counts, crossing kinds and test functions of this kind of curve.
    segment : callable
        ``segment(a, b)`` -> the :class:`ArcSegment` from point a to point b of ``points`` (the
        neighbouring points with a decidable spectrum; None where the curve cannot be corrected
        between them, e.g. the discretisation changed: such steps are only bracketed).
    max_splits : int
        Largest depth of step splitting (a step is cut into at most 2**max_splits pieces).
    s_tol : float
        Location tolerance on the arc, relative to the step's length.
    max_evaluations : int
        Largest number of corrected points per located crossing.
    turning_points : sequence of ndarray
        The curve's located folds. Each has a crossing of ``tests.fold_kind``, so a step whose count
        of that kind changes by an even number while it holds an odd number of folds (or the
        reverse) holds another crossing too (a branch point next to a fold) and is split.

    Returns
    -------
    (points, crossings)
        The points with those the examination added inserted in order, and the crossings with
        ``between`` indices into that list.
    """
    out: list[ArcPoint] = []
    found: list[tuple[int, int, Crossing]] = []  # (gap index in ``points``, order, crossing)
    valid = [k for k, p in enumerate(points) if p.spectrum is not None and p.spectrum.decidable]
    inserted: dict[int, list[ArcPoint]] = {}
    for a, b in zip(valid[:-1], valid[1:]):
        seg: ArcSegment | None = segment(a, b)
        if seg is not None and b > a + 1 and points[b].s - points[a].s > 1.5 * seg.length:
            seg = None  # the curve between two distant trusted points is not nearly straight: bracket only
        folds = [] if seg is None else [p for p in (_on_chord(seg, x) for x in turning_points) if p is not None]
        pieces = _examine(points, valid, a, b, tests, seg, max_splits, s_tol, max_evaluations, folds)
        inserted[a] = pieces[0]
        for order, cr in enumerate(pieces[1]):
            found.append((a, order, cr))
    # assemble the output list and remap the crossings' brackets; the points added in the step from a
    # to b (b > a + 1 when points without a trusted spectrum lie between) are ordered with those
    # points by their position along the chord
    position: dict[tuple[int, int], int] = {}
    nxt = {a: b for a, b in zip(valid[:-1], valid[1:])}
    k = 0
    while k < len(points):
        position[(k, -1)] = len(out)
        out.append(points[k])
        added = inserted.get(k, [])
        if not added:
            k += 1
            continue
        b = nxt[k]
        chord = points[b].x - points[k].x
        between = [(float(np.dot(chord, points[j].x - points[k].x)), 0, j) for j in range(k + 1, b)]
        between += [(float(np.dot(chord, q.x - points[k].x)), 1, j) for j, q in enumerate(added)]
        for _, is_added, j in sorted(between):
            if is_added:
                position[(k, j)] = len(out)
                out.append(added[j])
            else:
                position[(j, -1)] = len(out)
                out.append(points[j])
        k = b
    crossings = []
    for a, _, cr in found:
        i, j = cr.between  # local: -1 = point a itself, m >= 0: the m-th inserted point, None: the next valid point
        lo = position[(a, i)]
        hi = position[(a, j)] if j is not None else _next_original(position, a, points, valid)
        cr.between = (lo, hi)
        crossings.append(cr)
    crossings.sort(key=lambda c: c.between)
    return out, crossings


def _next_original(position, a, points, valid):
    b = next(k for k in valid if k > a)
    return position[(b, -1)]


def _on_chord(seg: ArcSegment, x: np.ndarray) -> float | None:
    """Arc position of the point x on the segment's chord, if it lies along the segment."""
    x = np.asarray(x, float)
    if x.shape != seg.xa.shape:
        return None
    s = float(np.dot(seg.d * seg.w, x - seg.xa))
    off = x - (seg.xa + s * seg.d)
    if not 0.0 <= s <= seg.length or math.sqrt(float(np.dot(off * seg.w, off))) > seg.length:
        return None
    return s


def _parity_mismatch(tests, lo, hi, folds) -> bool:
    """The count of ``tests.fold_kind`` changed by an even number over an odd number of folds, or by
    an odd number over an even one, between the arc positions of ``lo`` and ``hi``."""
    if tests.fold_kind is None:
        return False
    k = tests.kinds.index(tests.fold_kind)
    change = abs(hi[1].spectrum.counts[k] - lo[1].spectrum.counts[k])
    return (change + _folds_between(folds, lo, hi)) % 2 == 1


def _folds_between(folds, lo, hi) -> int:
    """The located folds (arc positions) between the local ends lo and hi (arc position, point)."""
    return sum(1 for f in folds if lo[0] <= f <= hi[0])


def _examine(points, valid, a, b, tests, seg, max_splits, s_tol, max_evals, folds=()):
    """(inserted points after a, crossings with local brackets) of the step from a to b."""
    pa, pb = points[a], points[b]
    kinds = tests.crossings(pa.spectrum.counts, pb.spectrum.counts)
    if seg is None:  # no arc between the two points: bracket only
        changed = kinds if kinds is not None else [k for j, k in enumerate(tests.kinds)
                                                   if pa.spectrum.counts[j] != pb.spectrum.counts[j]]
        return [], [Crossing(k, _direction(tests, k, pa, pb), pa.x, None, (-1, None), False,
                             message="bracketed only: the curve cannot be corrected between these points")
                    for k in changed]
    local = [(0.0, pa, -1), (seg.length, pb, None)]
    if kinds is None or _parity_mismatch(tests, local[0], local[1], folds):
        return _split_at(local, seg, 0.5 * seg.length, tests, max_splits, s_tol, max_evals, points, folds)
    if kinds == []:
        vertex = _hidden_pair(points, valid, a, b, tests)
        if vertex is not None:  # a pair of crossings may hide in this step: look at the parabola's vertex
            return _split_at(local, seg, vertex - pa.s, tests, max_splits - 1, s_tol, max_evals, points, folds)
        if tests.moved_too_far(pa.spectrum, pb.spectrum):
            return _split_at(local, seg, 0.5 * seg.length, tests, max_splits - 1, s_tol, max_evals, points, folds)
        return [], []
    return [], [_fold_crossing(tests, kinds[0], local[0], local[1], folds, (-1, None))
                or _locate(seg, 0.0, seg.length, pa, pb, kinds[0], tests, (-1, None), s_tol, max_evals)]


def _fold_crossing(tests, kind, lo, hi, folds, between) -> Crossing | None:
    """The crossing of ``tests.fold_kind`` between the local ends lo and hi (arc position, point) when
    it is that of the one located fold between them (an odd number of folds: the parity rule has
    been checked), else None."""
    if kind != tests.fold_kind or _folds_between(folds, lo, hi) % 2 == 0:
        return None
    return Crossing(kind, _direction(tests, kind, lo[1], hi[1]), lo[1].x, None, between, False,
                    message="the crossing of the fold located in this step", at_fold=True)


def _split_at(local, seg, s_mid, tests, depth, s_tol, max_evals, points, folds=()):
    """Add the point at arc position s_mid and examine both halves (recursively for ambiguous ones)."""
    inserted: list[ArcPoint] = []
    crossings: list[Crossing] = []
    stack = [(local[0], local[1], s_mid, depth)]
    pieces: list[tuple] = []
    while stack:
        left, right, s, d = stack.pop()
        s = min(max(s, left[0] + 0.05 * (right[0] - left[0])), right[0] - 0.05 * (right[0] - left[0]))
        x, st = seg.point(s)
        sp = tests.spectrum(x, seg.data) if x is not None else None
        if sp is None:
            pieces.append((left, right, None))
            continue
        mid = (s, ArcPoint(x, left[1].s + (s - left[0]), sp, seg.data, True,
                           dict(st, note="added to resolve the spectrum")), len(inserted))
        inserted.append(mid[1])
        for lo, hi in ((left, mid), (mid, right)):
            kinds = tests.crossings(lo[1].spectrum.counts, hi[1].spectrum.counts)
            unresolved = kinds is None or _parity_mismatch(tests, lo, hi, folds) or (
                kinds == [] and tests.moved_too_far(lo[1].spectrum, hi[1].spectrum))
            if d > 0 and unresolved:
                stack.append((lo, hi, 0.5 * (lo[0] + hi[0]), d - 1))
            else:
                pieces.append((lo, hi, kinds))
    # order inserted points by arc position, remap their local indices
    order = sorted(range(len(inserted)), key=lambda i: seg_pos(inserted[i], seg))
    rank = {old: new for new, old in enumerate(order)}
    inserted_sorted = [inserted[i] for i in order]

    def idx(end):
        return end[2] if end[2] is None or end[2] == -1 else rank[end[2]]

    for lo, hi, kinds in pieces:
        between = (idx(lo), idx(hi))
        if kinds is None:  # could not be separated (or a point failed): brackets
            counts_lo, counts_hi = lo[1].spectrum.counts, hi[1].spectrum.counts
            for k, kind in enumerate(tests.kinds):
                if counts_lo[k] != counts_hi[k]:
                    crossings.append(Crossing(kind, int(np.sign(counts_hi[k] - counts_lo[k])), lo[1].x, None, between,
                                              False, message="crossings too close to separate, or a point of the arc "
                                                             "failed: bracketed only"))
            continue
        for kind in kinds:
            crossings.append(_fold_crossing(tests, kind, lo, hi, folds, between)
                             or _locate(seg, lo[0], hi[0], lo[1], hi[1], kind, tests, between, s_tol, max_evals))
    return inserted_sorted, crossings


def seg_pos(p: ArcPoint, seg: ArcSegment) -> float:
    """Arc position of a point of a segment (its projection on the secant)."""
    return float(np.dot(seg.d * seg.w, p.x - seg.xa))


def _hidden_pair(points, valid, a, b, tests) -> float | None:
    """The vertex (arc position) of a test function's parabola through three neighbouring points
    when both its roots fall inside the step a -> b, else None."""
    i = valid.index(a)
    triples = []
    if i > 0:
        triples.append((valid[i - 1], a, b))
    if i + 2 < len(valid):
        triples.append((a, b, valid[i + 2]))
    pa, pb = points[a], points[b]
    for kind in tests.kinds:
        ga, gb = pa.spectrum.tests.get(kind, math.nan), pb.spectrum.tests.get(kind, math.nan)
        if not (math.isfinite(ga) and math.isfinite(gb)) or ga * gb <= 0:
            continue
        for tri in triples:
            g3 = [points[k].spectrum.tests.get(kind, math.nan) for k in tri]
            if not all(math.isfinite(g) for g in g3):
                continue
            v = _two_roots_inside([points[k].s for k in tri], g3, pa.s, pb.s)
            if v is not None:
                return v
    return None


def _direction(tests, kind, pa, pb) -> int:
    k = tests.kinds.index(kind)
    return int(np.sign(pb.spectrum.counts[k] - pa.spectrum.counts[k])) or 1


def _locate(seg, s_a, s_b, pa, pb, kind, tests, between, s_tol, max_evals) -> Crossing:
    """Safeguarded secant (Illinois) on the test function of ``kind`` between arc positions s_a and
    s_b, whose counts of that kind differ; the counts keep the bracket when the test function is
    not continuous (the critical eigenvalue changes identity). The located point is the end of the
    final bracket with the smaller |test function|."""
    k = tests.kinds.index(kind)
    ca, cb = pa.spectrum.counts[k], pb.spectrum.counts[k]
    direction = int(np.sign(cb - ca))
    lo: list[Any] = [s_a, pa.spectrum.tests.get(kind, np.nan), pa.x, pa.spectrum, float("nan")]
    hi: list[Any] = [s_b, pb.spectrum.tests.get(kind, np.nan), pb.x, pb.spectrum, float("nan")]
    g_lo, g_hi = lo[1], hi[1]  # the values the secant uses (Illinois-scaled)
    side, evals = 0, 0
    tol = s_tol * max(1.0, s_b - s_a)
    while hi[0] - lo[0] > tol and evals < max_evals:
        secant_ok = np.isfinite(g_lo) and np.isfinite(g_hi) and g_lo * g_hi < 0
        s = lo[0] - g_lo * (hi[0] - lo[0]) / (g_hi - g_lo) if secant_ok else 0.5 * (lo[0] + hi[0])
        if not lo[0] < s < hi[0]:
            s = 0.5 * (lo[0] + hi[0])
        x, st = seg.point(s)
        evals += 1
        sp = tests.spectrum(x, seg.data) if x is not None else None
        if sp is None:
            end = lo if abs(np.nan_to_num(lo[1], nan=np.inf)) <= abs(np.nan_to_num(hi[1], nan=np.inf)) else hi
            return Crossing(kind, direction, end[2], end[3], between, False, end[4],
                            message="a point of the arc failed while locating the crossing", evaluations=evals)
        g = sp.tests.get(kind, np.nan)
        c = sp.counts[k]
        if c == ca:
            on_lo = True
        elif c == cb:
            on_lo = False
        else:  # another count: decide by the test function's sign
            on_lo = bool(np.isfinite(g) and np.isfinite(lo[1]) and g * lo[1] > 0)
        new: list[Any] = [s, g, x, sp, float(st["residual"])]
        if on_lo:
            lo, g_lo = new, g
            if side == -1:
                g_hi = 0.5 * g_hi
            side = -1
        else:
            hi, g_hi = new, g
            if side == 1:
                g_lo = 0.5 * g_lo
            side = 1
        if g == 0.0:
            break
    end = lo if abs(np.nan_to_num(lo[1], nan=np.inf)) <= abs(np.nan_to_num(hi[1], nan=np.inf)) else hi
    return Crossing(kind, direction, end[2], end[3], between, True, end[4], evaluations=evals)


def index_after(points: list[ArcPoint], original: list[int], i: int, x: np.ndarray) -> int:
    """The position in ``points`` (stored points with inserted ones, ``original[i]`` the position of
    stored point i) of the last point before ``x``, a point that lay between stored points i and
    i + 1 (a fold the engine located): inserted points of that step are ordered along its secant."""
    if not 0 <= i < len(original):
        return i
    k0 = original[i]
    k1 = original[i + 1] if i + 1 < len(original) else len(points)
    if k1 - k0 <= 1:
        return k0
    d = points[k1].x - points[k0].x if k1 < len(points) else points[k1 - 1].x - points[k0].x
    sx = float(np.dot(d, np.asarray(x, float) - points[k0].x))
    k = k0
    for j in range(k0 + 1, k1):
        if float(np.dot(d, points[j].x - points[k0].x)) <= sx:
            k = j
    return k
