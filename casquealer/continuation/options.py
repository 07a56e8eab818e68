"""Step control, tolerances, detection and stop criteria of a continuation, as one object.

:class:`ContinuationOptions` is what a user builds and passes (``cq.continuation(...,
options=cq.ContinuationOptions(ds_max=2.0))``). A field left at None takes the default of the
context it is used in: the engine's for plain curves (:data:`CURVE_DEFAULTS`), the periodic
front door's for branches of periodic orbits (:data:`BRANCH_DEFAULTS`), so that setting one
field never silently changes another.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable

import numpy as np

from casquealer.core.errors import ParameterError

__all__ = ["ContinuationOptions", "CURVE_DEFAULTS", "BRANCH_DEFAULTS", "EQUILIBRIUM_DEFAULTS", "param_weight"]

#: defaults of :func:`casquealer.continuation.engine.continue_curve` (Hopf curves, fold curves, plain curves)
CURVE_DEFAULTS: dict[str, Any] = {"ds": 0.05, "ds_min": 1e-6, "ds_max": 0.5, "max_steps": 500, "close_tol": 1e-3}
#: defaults of branches of periodic orbits (:func:`casquealer.continuation`)
BRANCH_DEFAULTS: dict[str, Any] = {"ds": 0.02, "ds_min": 1e-7, "ds_max": 2.0, "max_steps": 2000, "close_tol": 1e-4}
#: defaults of branches of equilibria (:func:`casquealer.equilibria.branch.continue_equilibrium`): 200
#: steps across the parameter range where the equilibrium moves little
EQUILIBRIUM_DEFAULTS: dict[str, Any] = {"ds": 0.01, "ds_min": 1e-8, "ds_max": 0.05, "max_steps": 5000, "close_tol": 1e-6}


def param_weight(bounds: tuple[float, float] | None, value: float) -> float:
    """Arclength weight of the continuation parameter: its whole range (``bounds``; without bounds
    max(1, |value|)) counts as an arclength of 10, so that step lengths mean the same for a
    parameter of order 1 and one of order 100."""
    width = (bounds[1] - bounds[0]) if bounds else max(1.0, abs(value))
    return (10.0 / width) ** 2


@dataclass
class ContinuationOptions:
    """Step control and stop criteria of a continuation.

    Attributes
    ----------
    ds, ds_min, ds_max : float
        Initial, smallest and largest (weighted) arclength step.
    max_steps : int
        Largest number of accepted points (including the start point).
    bounds : (float, float) or None
        Stop when the parameter leaves this interval (the last point is placed on the bound);
        the front door's ``bounds=`` argument sets it.
    newton_tol, newton_max_iter : float, int
        Corrector tolerance and iteration limit: |F|_inf <= newton_tol * s(x) with the scale
        s = ``problem.tolerance_scale(x)`` (1 by default, i.e. absolute; HB and collocation:
        max(1, size of the orbit's unknowns), as their residuals are in those units).
    max_angle : float
        Largest angle (radians) between successive tangents before the step is refused.
    corner_ds : float
        Below ``corner_ds * ds_max`` a step that turns more than ``max_angle`` is accepted and
        recorded as a "corner" (the curve is not smooth there).
    detect_folds : bool
        Detect and locate turning points in the parameter.
    close_tol : float
        A point that comes within this (weighted) distance of the start, after the curve has
        gone at least 10 * close_tol away, closes the curve (an isola or a closed Hopf curve).
    method : {"arclength", "natural"}
        Pseudo-arclength (default) or natural-parameter continuation (paper Fig. C.11).
    predictor : {"tangent", "quadratic"}
        Pseudo-arclength predictor: ``"tangent"`` (default), Keller's x_k + ds t_k; ``"quadratic"``,
        x_k + ds t_k + ds^2 / 2 kappa_k, the second-order Taylor predictor with the curve's second
        derivative estimated from the change of the unit tangent over the last step,
        kappa_k = (t_k - t_{k-1}) / h_k (h_k that step's weighted length; where the two tangents
        are within ``max_angle``, else the tangent predictor), with the step adaptation's
        thresholds one iteration lower (:func:`~casquealer.continuation.engine.continue_curve`):
        fewer corrector iterations per point, and the points end nearer the tolerance.
    solver : {"newton", "ipopt"}
        Corrector: Newton's method on the exact Jacobian (default, chosen by measurement:
        see ``benchmarks/``) or IPOPT on the same equations as a feasibility problem.
    progress : bool or None
        Show a progress line on stderr (default: when stderr is a terminal).
    label : str or None
        Name of the run in progress lines and messages.
    direction : +1, -1 or "both"
        Periodic branches from an orbit: the direction of the parameter; "both" continues each
        way and joins the two halves. Branches from a Hopf point grow away from it.
    amplitude_bound : float or None
        Stop a periodic branch when its largest orbit unknown exceeds this.
    start_amplitude : float or None
        Amplitude of the first orbit of a branch from a Hopf point (default: the
        discretisation's, 1e-3 for HB and 1e-2 for collocation).
    stability : bool
        Floquet multipliers at every point of a periodic branch.
    stability_workers : int or None
        Processes that share the points' Floquet multipliers (:mod:`casquealer.periodic.point_floquet`):
        None (default) the available cores, used only when the serial estimate exceeds 2 s (large
        models; the paper's model stays serial), beside the continuation when one point costs more
        than 50 ms; 1 serial. Results are identical either way.
    relative_step : float
        Periodic branches: an orbit larger than ``ds_max / relative_step`` (in the model's units)
        is measured relative to its size in the arclength norm, so that a step of ``ds_max``
        changes it by about this fraction (branches whose amplitude grows by orders of magnitude
        are followed with the defaults); smaller orbits keep the absolute norm.
    record : dict
        Extra quantities recorded at every point of a periodic branch, name -> function of the
        :class:`~casquealer.periodic.orbit.PeriodicOrbit` (COCO's monitor functions, AUTO's
        user outputs), e.g. ``{"xmax": lambda orbit: orbit.y[:, 0].max()}``; stored in
        ``branch.recorded[name]``.
    """

    ds: float | None = None
    ds_min: float | None = None
    ds_max: float | None = None
    max_steps: int | None = None
    bounds: tuple[float, float] | None = None
    newton_tol: float = 1e-10
    newton_max_iter: int = 12
    max_angle: float = 0.3
    corner_ds: float = 1e-4
    detect_folds: bool = True
    close_tol: float | None = None
    method: str = "arclength"
    predictor: str = "tangent"
    solver: str = "newton"
    progress: bool | None = None
    label: str | None = None
    direction: int | str = +1
    amplitude_bound: float | None = None
    start_amplitude: float | None = None
    stability: bool = True
    stability_workers: int | None = None
    relative_step: float = 0.05
    record: dict[str, Callable] = field(default_factory=dict)

    def resolved(self, defaults: dict[str, Any] | None = None, **overrides: Any) -> "ContinuationOptions":
        """A copy with the fields left at None set from ``defaults`` (default
        :data:`CURVE_DEFAULTS`) and ``overrides`` applied."""
        defaults = CURVE_DEFAULTS if defaults is None else defaults
        fill = {f.name: defaults[f.name] for f in fields(self) if getattr(self, f.name) is None and f.name in defaults}
        out = replace(self, **fill, **overrides)
        if out.label is None:
            out.label = "continuation"
        out.check()
        return out

    def check(self) -> None:
        """Raise :class:`~casquealer.core.errors.ParameterError` for values no continuation can use
        (each message names the option and the rule)."""
        def positive(name, value, allow_none=False):
            if value is None and allow_none:
                return
            try:
                ok = math.isfinite(float(value)) and float(value) > 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ParameterError(f"options.{name} must be a positive number, got {value!r}")

        for name in ("ds", "ds_min", "ds_max", "newton_tol", "max_angle", "corner_ds", "close_tol", "relative_step"):
            positive(name, getattr(self, name), allow_none=True)
        for name in ("amplitude_bound", "start_amplitude"):
            positive(name, getattr(self, name), allow_none=True)
        for name in ("max_steps", "newton_max_iter", "stability_workers"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1):
                raise ParameterError(f"options.{name} must be a whole number >= 1, got {value!r}")
        if self.ds_min is not None and self.ds_max is not None and self.ds_min > self.ds_max:
            raise ParameterError(f"options.ds_min ({self.ds_min:g}) must not exceed options.ds_max ({self.ds_max:g})")
        if self.method not in ("arclength", "natural"):
            raise ParameterError(f"options.method must be 'arclength' or 'natural', got {self.method!r}")
        if self.predictor not in ("quadratic", "tangent"):
            raise ParameterError(f"options.predictor must be 'quadratic' or 'tangent', got {self.predictor!r}")
        if self.solver not in ("newton", "ipopt"):
            raise ParameterError(f"options.solver must be 'newton' or 'ipopt', got {self.solver!r}")
        if self.direction not in (+1, -1, "both"):
            raise ParameterError(f"options.direction must be +1, -1 or 'both', got {self.direction!r}")
        if self.bounds is not None:
            try:
                lo, hi = (float(b) for b in self.bounds)
            except (TypeError, ValueError):
                raise ParameterError(f"bounds must be (lo, hi), got {self.bounds!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ParameterError(f"bounds must be finite with lo < hi, got ({lo}, {hi})")
