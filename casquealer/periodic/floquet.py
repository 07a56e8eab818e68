"""Floquet multipliers of a monodromy matrix: the verdict, and crossings of the unit circle.

For an orbit y*(t) of y' = f(y, p) with period T, the monodromy matrix is M = Phi(T), where
Phi' = J(y*(t)) Phi, Phi(0) = I, J = df/dy. Its eigenvalues are the Floquet multipliers; one
of them is exactly 1 for an autonomous system (the direction f(y*(0)) along the orbit), and
the distance of the computed one from 1 is the accuracy diagnostic. The orbit is
asymptotically stable when all the others lie strictly inside the unit circle.
How M is computed: :mod:`casquealer.periodic.monodromy`.

Stability decision: the nontrivial multipliers come from the same computation as the trivial
one, so their error is of the order of the trivial multiplier's error eps = |mu_trivial - 1|. An
orbit is reported stable only if every nontrivial |mu| < 1 - tol, unstable if some |mu| >
1 + tol, with tol = 10 eps + 1e-9 (:func:`stability_tolerance`); in between it is *marginal*:
undecidable at this accuracy (refine the mesh, add harmonics).

Relative and absolute error. eps is measured at |mu| = 1, where absolute and relative error are
the same, and the verdict only ever compares multipliers with the unit circle, so the band
1 -+ tol is where the error matters. Away from it the kind of error depends on how the
multipliers were computed: eig of a formed monodromy matrix gives every multiplier an absolute
error of order eps_mach ||M|| (so with |mu_max| = 1e30 the trivial error is ~1e14, and that is
what it is: the verdict then rightly says "unstable" from mu_max and nothing about the rest);
the periodic route of :mod:`casquealer.core.matrix_products` gives each multiplier an error
relative to its own size, about eps |mu| for a huge one, which cannot carry it across the
circle. The band is therefore applied as it is, with absolute eps, to |mu| (and a multiplier
beyond the floating range, +inf, is not decided at all: the result is marked not trusted).

Trust. :attr:`FloquetResult.trusted` is False, with the reason in :attr:`FloquetResult.note`,
when a multiplier is not finite (the eigen-solver failed, or |mu| overflows), when the trivial
error exceeds ``TRUST_TRIVIAL_ERROR`` (1e-3: the orbit or its monodromy is too inaccurate for a
verdict one would rely on) or when the computation reported a problem (e.g. the orthogonal
iteration did not converge). Without finite multipliers the verdict is marginal (neither stable
nor unstable); otherwise the tolerance band above already widens with the trivial error and the
verdict is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from casquealer.core.errors import ParameterError

#: trivial-multiplier error |mu_1 - 1| above which a FloquetResult is marked not trusted
TRUST_TRIVIAL_ERROR = 1e-3


def stability_tolerance(trivial_error: float) -> float:
    """Margin around the unit circle inside which a multiplier is undecidable: 10 |mu_1 - 1| + 1e-9."""
    return 10.0 * float(trivial_error) + 1e-9


@dataclass
class FloquetResult:
    """Floquet multipliers of one orbit (smooth or non-smooth).

    Attributes
    ----------
    multipliers : ndarray, complex (n,)
        All eigenvalues of the monodromy matrix, sorted by modulus, descending (+inf where |mu|
        exceeds the floating range, nan where they could not be computed).
    trivial : complex
        The trivial multiplier (exactly 1 in exact arithmetic): the one whose eigenvector is
        aligned with the flow when that is known (:meth:`from_multipliers`), else the one
        closest to 1.
    trivial_error : float
        |trivial - 1|, the accuracy diagnostic.
    nontrivial : ndarray, complex
        The others (without the ``neutral`` ones), sorted by modulus, descending.
    max_nontrivial_abs : float
        Largest |mu| among the nontrivial multipliers (also readable as ``max_nontrivial``).
    tol : float
        Stability margin (:func:`stability_tolerance`, or a larger ``margin`` given to
        :meth:`from_monodromy`).
    stable, unstable, marginal : bool
        All nontrivial |mu| < 1 - tol; some |mu| > 1 + tol; neither.
    monodromy : ndarray (n, n)
        The monodromy matrix at the orbit's point tau = 0 (nan-filled where it was not formed
        or is not finite).
    method : str
        "condensation", "augmented", "sensitivity", "event-driven saltation monodromy", ...
    time : float
        Wall time of the computation (s).
    n_zero : int
        Multipliers with |mu| < 1e-10 (for a non-smooth orbit with Jenkins joints: one exact
        zero per slipping joint, the slider reset by the saltation matrix).
    saltation : list of ndarray
        The saltation matrices of the switching events, in time order (event-driven orbits).
    neutral : ndarray, complex
        Multipliers (~1) of known neutral directions, excluded from ``nontrivial`` and from the
        verdict: e.g. the slider of a Jenkins joint that sticks during the whole period (the orbit
        belongs to a family parametrised by the slider position).
    trusted : bool
        Whether the multipliers can be relied on (module docstring: finite, trivial error at most
        ``TRUST_TRIVIAL_ERROR``, no problem reported by the computation).
    note : str
        Why the result is not trusted, and what the computation reported ("" if nothing).
    log_abs : ndarray (n,)
        log|mu| of :attr:`multipliers` (finite for a multiplier that overflows to inf when the
        computation knows its size).
    details : dict
        What the method adds to the multipliers (HB: Hill's multipliers alongside and whether they
        agree; event-driven orbits: the shot orbit's period and amplitude).
    """

    multipliers: np.ndarray
    trivial: complex
    trivial_error: float
    nontrivial: np.ndarray
    max_nontrivial_abs: float
    tol: float
    stable: bool
    unstable: bool
    marginal: bool
    monodromy: np.ndarray = field(repr=False)
    method: str = ""
    time: float = 0.0
    n_zero: int = 0
    saltation: list = field(default_factory=list, repr=False)
    neutral: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=complex))
    trusted: bool = True
    note: str = ""
    log_abs: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    details: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_monodromy(cls, M: np.ndarray, method: str = "", elapsed: float = 0.0, *, n_neutral: int = 0,
                       saltation: Sequence[np.ndarray] = (), margin: float | None = None) -> "FloquetResult":
        """Multipliers mu = eig(M): the trivial one is the closest to 1; with ``n_neutral`` > 0 the
        next ``n_neutral`` closest to 1 are set aside as ``neutral``; the verdict uses
        tol = max(stability_tolerance(|mu_trivial - 1|), margin) (:meth:`from_multipliers`).
        A non-finite M, or an eigen-solver failure, gives nan multipliers and a result that is
        not trusted (never an exception)."""
        M = np.asarray(M, float)
        note = ""
        try:
            if not np.all(np.isfinite(M)):
                raise np.linalg.LinAlgError("the monodromy matrix is not finite")
            mu = np.linalg.eigvals(M).astype(complex)
        except np.linalg.LinAlgError as exc:
            mu = np.full(M.shape[0], np.nan + 0j)
            note = f"eigenvalues of the monodromy matrix failed: {exc}"
        return cls.from_multipliers(mu, method, elapsed, n_neutral=n_neutral, saltation=saltation, margin=margin,
                                    monodromy=M, note=note)

    @classmethod
    def from_multipliers(cls, mu: Sequence[complex], method: str = "", elapsed: float = 0.0, *,
                         trivial_index: int | None = None, log_abs: Sequence[float] | None = None,
                         n_neutral: int = 0, saltation: Sequence[np.ndarray] = (), margin: float | None = None,
                         monodromy: np.ndarray | None = None, trusted: bool = True, note: str = "",
                         trust_error: float = TRUST_TRIVIAL_ERROR) -> "FloquetResult":
        """A result from the multipliers themselves (e.g. from
        :func:`casquealer.core.matrix_products.product_eigenvalues`, without a monodromy matrix).

        Parameters
        ----------
        mu : sequence of complex (n,)
            The multipliers, in any order (sorted here by modulus, descending; +inf and nan allowed).
        trivial_index : int, optional
            Index into ``mu`` of the trivial multiplier when it is known (the eigenvector aligned
            with the flow); by default the multiplier closest to 1.
        log_abs : sequence of float, optional
            log|mu| (finite where mu overflows); default log|mu|.
        n_neutral, saltation, margin
            As for :meth:`from_monodromy`.
        monodromy : ndarray (n, n), optional
            Stored as :attr:`monodromy` (nan-filled if not given).
        trusted, note
            The computation's own verdict and remarks (e.g. "orthogonal iteration not converged");
            ``trusted`` is further cleared for non-finite multipliers and for a trivial error above
            ``trust_error`` (module docstring), with the reasons appended to ``note``.
        """
        mu = np.asarray(mu, complex).ravel()
        n = len(mu)
        if log_abs is None:
            with np.errstate(divide="ignore"):
                la = np.log(np.abs(mu))
        else:
            la = np.array(log_abs, float).ravel()
        if len(la) != n:
            raise ParameterError(f"log_abs has {len(la)} entries for {n} multipliers")
        finite = bool(n) and bool(np.isfinite(mu).all())
        if finite and not np.isnan(la).any():
            order = np.lexsort((-mu.imag, -la))
        else:  # nan sorts last
            order = np.lexsort((-np.nan_to_num(mu.imag), -np.where(np.isnan(la), -np.inf, la)))
        mu, la = mu[order], la[order]
        k = -1
        if trivial_index is not None and 0 <= int(trivial_index) < n:
            pos = int(np.flatnonzero(order == int(trivial_index))[0])
            k = pos if np.isfinite(mu[pos]) else k
        if k < 0 and n:
            k = split_trivial(mu)[0]
        notes = [note] if note else []
        if not finite:
            trusted = False
            notes.append("no multipliers" if not n else
                         f"{int(np.sum(~np.isfinite(mu)))} multiplier(s) not finite")
        trivial = complex(mu[k]) if n else complex(np.nan)
        err = float(abs(trivial - 1.0))
        if not err <= trust_error and np.isfinite(trivial):
            trusted = False
            notes.append(f"trivial multiplier error {err:.1e} > {trust_error:g}")
        rest = np.concatenate((mu[:k], mu[k + 1:])) if n else mu
        neutral = np.zeros(0, dtype=complex)
        if n_neutral:
            idx = np.sort(np.argsort(np.nan_to_num(np.abs(rest - 1.0), nan=np.inf), kind="stable")[:int(n_neutral)])
            neutral, rest = rest[idx], np.delete(rest, idx)
        with np.errstate(invalid="ignore"):
            mx = float(np.abs(rest).max()) if len(rest) else 0.0
        tol = stability_tolerance(err) if margin is None else max(float(margin), stability_tolerance(err))
        stable = bool(finite and np.isfinite(tol) and mx < 1.0 - tol)
        unstable = bool(finite and np.isfinite(tol) and mx > 1.0 + tol)
        M = np.full((n, n), np.nan) if monodromy is None else np.asarray(monodromy)
        return cls(mu, trivial, err, rest, mx, tol, stable, unstable, not (stable or unstable), M,
                   method, elapsed, int(np.count_nonzero(np.abs(mu) < 1e-10)), list(saltation), neutral,
                   bool(trusted), "; ".join(notes), la)

    @property
    def max_nontrivial(self) -> float:
        """Alias of :attr:`max_nontrivial_abs` (the name the event-driven code used)."""
        return self.max_nontrivial_abs

    def __str__(self) -> str:
        mus = ", ".join(f"{m.real:+.6f}{m.imag:+.6f}j |{abs(m):.6f}|" for m in self.multipliers)
        verdict = "stable" if self.stable else ("unstable" if self.unstable else "marginal")
        return (f"Floquet multipliers [{mus}]; trivial error {self.trivial_error:.2e}; "
                f"max |mu| nontrivial {self.max_nontrivial_abs:.6f} -> {verdict}"
                + ("" if self.trusted else f" (not trusted: {self.note})"))

    def exponents(self, period: float) -> np.ndarray:
        """Floquet exponents lambda = log(mu) / T (principal branch of the logarithm; the real
        part from :attr:`log_abs`, so finite for a multiplier that overflows)."""
        mu = self.multipliers.astype(complex)
        with np.errstate(divide="ignore"):
            la = self.log_abs if len(self.log_abs) == len(mu) else np.log(np.abs(mu))
        return (la + 1j * np.angle(mu)) / float(period)

    def to_dict(self) -> dict:
        return {"multipliers_re": self.multipliers.real.tolist(), "multipliers_im": self.multipliers.imag.tolist(),
                "trivial_error": self.trivial_error, "max_nontrivial_abs": self.max_nontrivial_abs,
                "tol": self.tol, "stable": self.stable, "unstable": self.unstable, "method": self.method,
                "n_zero": self.n_zero, "neutral_re": self.neutral.real.tolist(), "neutral_im": self.neutral.imag.tolist(),
                "trusted": self.trusted, "note": self.note}


# ------------------------------------------------------------------------------------------
# crossings of the unit circle between two orbits of a branch
# ------------------------------------------------------------------------------------------
@dataclass(eq=False)
class MultiplierCrossing:
    """A change of the number of nontrivial multipliers outside the unit circle.

    Attributes
    ----------
    kind : {"+1", "-1", "complex"}
        Where the unit circle was crossed: at +1 (fold or branch point of cycles), at -1
        (period doubling), or by a complex pair (Neimark-Sacker).
    direction : {"out", "in"}
        The multiplier(s) left the unit circle ("out": loss of stability) or entered it.
    before, after : ndarray, complex
        The crossing multiplier(s) before and after (one, or a conjugate pair).
    at : complex
        Estimate of the crossing point on the unit circle (linear interpolation of the
        multiplier in its modulus).
    n_outside_before, n_outside_after : int
        Nontrivial multipliers with |mu| > 1 on each side.
    """

    kind: str
    direction: str
    before: np.ndarray
    after: np.ndarray
    at: complex
    n_outside_before: int
    n_outside_after: int

    def __eq__(self, other) -> bool:
        """``crossing == "+1"`` compares the kind (so the result reads like the kind string)."""
        if isinstance(other, str):
            return self.kind == other
        return self is other

    __hash__ = object.__hash__

    def __str__(self) -> str:
        names = {"+1": "real multiplier through +1 (fold or branch point)", "-1": "multiplier through -1 (period doubling)",
                 "complex": "complex pair through the unit circle (Neimark-Sacker)"}
        return f"{names[self.kind]}, {'leaving' if self.direction == 'out' else 'entering'} at {self.at:.4g}"


def split_trivial(mults: Sequence[complex]) -> tuple[int, np.ndarray]:
    """(index of the trivial multiplier -- the one closest to 1, nan counting as farthest --, the
    other multipliers)."""
    mults = np.asarray(mults, complex).ravel()
    k = int(np.argmin(np.nan_to_num(np.abs(mults - 1.0), nan=np.inf)))
    return k, np.delete(mults, k)


def max_nontrivial_abs(mults: Sequence[complex]) -> float:
    """Largest |mu| of the multipliers other than the trivial one (0 if there are none)."""
    rest = split_trivial(mults)[1]
    return float(np.max(np.abs(rest))) if len(rest) else 0.0


def classify_multiplier_crossing(mults_before: Sequence[complex], mults_after: Sequence[complex],
                                 angle_tol: float = 0.1) -> MultiplierCrossing | None:
    """Which nontrivial multiplier crossed the unit circle between two neighbouring orbits.

    The trivial multiplier (closest to 1) is removed from each set; the remaining multipliers
    are matched before/after by minimal total distance (Hungarian assignment); a matched pair
    whose modulus passes 1 has crossed. The crossing point is
    ``at = a + s (b - a)`` with s = (1 - |a|) / (|b| - |a|), pushed onto the unit circle. It is
    classified by its argument: |arg(at)| < angle_tol -> "+1", |arg(at)| > pi - angle_tol -> "-1",
    else "complex" (a real multiplier near +1 can come out with a small imaginary part when it
    meets the trivial one, hence the angular tolerance).

    Returns None when no multiplier crossed (the count of multipliers outside is unchanged
    and no matched pair crossed). When several crossed, the one whose crossing changes the
    count most (a complex pair counts two) is returned.
    """
    from scipy.optimize import linear_sum_assignment

    a = split_trivial(mults_before)[1]
    b = split_trivial(mults_after)[1]
    if len(a) != len(b):
        raise ParameterError(f"multiplier sets differ in size: {len(a) + 1} and {len(b) + 1}")
    n_out_a = int(np.count_nonzero(np.abs(a) > 1.0))
    n_out_b = int(np.count_nonzero(np.abs(b) > 1.0))
    cost = np.abs(a[:, None] - b[None, :])
    ia, ib = linear_sum_assignment(cost)
    crossed = [(a[i], b[j]) for i, j in zip(ia, ib) if (abs(a[i]) - 1.0) * (abs(b[j]) - 1.0) < 0]
    if not crossed:
        return None
    groups: list[list[tuple[complex, complex]]] = []
    for pair in crossed:  # group conjugates
        for g in groups:
            if abs(g[0][0] - np.conj(pair[0])) < 1e-6 * max(1.0, abs(pair[0])) and abs(pair[0].imag) > 0:
                g.append(pair)
                break
        else:
            groups.append([pair])
    groups.sort(key=len, reverse=True)
    g = groups[0]
    ai, bi = g[0]
    s = (1.0 - abs(ai)) / (abs(bi) - abs(ai))
    at = ai + s * (bi - ai)
    at = at / abs(at) if at != 0 else complex(1.0)
    ang = abs(math.atan2(at.imag, at.real))
    if ang < angle_tol:
        kind = "+1"
    elif ang > math.pi - angle_tol:
        kind = "-1"
    else:
        kind = "complex"
    if kind != "complex":
        at = complex(np.sign(at.real))
    direction = "out" if abs(bi) > abs(ai) else "in"
    return MultiplierCrossing(kind, direction, np.array([p[0] for p in g]), np.array([p[1] for p in g]), at,
                              n_out_a, n_out_b)
