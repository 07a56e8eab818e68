"""The solver-agnostic continuation engine on curves with known geometry."""

import casadi as ca
import numpy as np
import pytest

from casquealer.continuation.engine import continue_curve
from casquealer.continuation.options import ContinuationOptions
from casquealer.continuation.problem import CasadiResidual
from casquealer.core.errors import ConvergenceError


def circle(radius=2.0, centre=1.0):
    x = ca.SX.sym("x", 2)  # (y, p): the circle (p - c)^2 + y^2 = r^2, folds at p = c -+ r
    return CasadiResidual(x, (x[1] - centre) ** 2 + x[0] ** 2 - radius**2)


def test_closed_curve_and_folds_located():
    prob = circle()
    res = continue_curve(prob, np.array([2.0, 1.0]), 1, options=ContinuationOptions(ds=0.1, ds_max=0.3))
    assert res.closed and res.stop_reason == "closed"
    folds = sorted(f.value for f in res.folds)
    assert len(folds) == 2
    assert folds[0] == pytest.approx(-1.0, abs=1e-9) and folds[1] == pytest.approx(3.0, abs=1e-9)
    r = np.hypot(res.x[:, 0], res.x[:, 1] - 1.0)
    np.testing.assert_allclose(r, 2.0, atol=1e-10)


def test_bounds_stop_on_the_edge():
    res = continue_curve(circle(), np.array([2.0, 1.0]), 1, options=ContinuationOptions(ds=0.1, bounds=(0.0, 2.5)))
    assert res.stop_reason == "bounds"
    assert res.param[-1] == pytest.approx(2.5, abs=1e-12) or res.param[-1] == pytest.approx(0.0, abs=1e-12)


def test_natural_continuation_stops_at_fold():
    opt = ContinuationOptions(ds=0.05, method="natural")
    res = continue_curve(circle(), np.array([2.0, 1.0]), 1, options=opt)
    assert res.stop_reason == "fold"
    assert 2.9 < res.param.max() <= 3.0


def test_ipopt_corrector_matches_newton():
    base = dict(ds=0.2, ds_max=0.2, max_steps=8)
    rn = continue_curve(circle(), np.array([2.0, 1.0]), 1, options=ContinuationOptions(**base))
    ri = continue_curve(circle(), np.array([2.0, 1.0]), 1, options=ContinuationOptions(**base, solver="ipopt"))
    np.testing.assert_allclose(ri.x, rn.x, atol=1e-8)


def test_monitor_stops_and_start_failure_is_reported():
    res = continue_curve(circle(), np.array([2.0, 1.0]), 1,
                         monitor=lambda x, k: "far enough" if x[1] > 2 else None)
    assert res.stop_reason == "monitor: far enough"
    x = ca.SX.sym("x", 2)
    no_solution = CasadiResidual(x, x[0] ** 2 + x[1] ** 2 + 1.0)
    with pytest.raises(ConvergenceError, match="start point did not converge"):
        continue_curve(no_solution, np.array([0.5, 0.5]), 1)


def test_corner_of_a_non_smooth_curve_is_passed_and_recorded():
    x = ca.SX.sym("x", 2)  # (y, p) on y = 0.4 |p|: a kink of 44 degrees at p = 0
    prob = CasadiResidual(x, x[0] - 0.4 * ca.fabs(x[1]))
    res = continue_curve(prob, np.array([0.4, -1.0]), 1, options=ContinuationOptions(ds=0.1, ds_max=0.2,
                                                                                     bounds=(-1.0, 1.0)))
    assert res.stop_reason == "bounds" and res.param[-1] == pytest.approx(1.0)
    corners = [s for s in res.special if s.kind == "corner"]
    assert len(corners) == 1 and abs(corners[0].value) < 1e-3
    assert not res.folds


def _first_residuals(res):
    """|F| at each step's prediction (the corrector's first residual), steps 2.. (after a tangent and a point)."""
    return np.array([s["residual_history"][0] for s in res.stats[2:-1] if "residual_history" in s])


def test_quadratic_predictor_is_third_order_on_the_circle():
    """On the circle of radius R = 2 (unit weights) the tangent prediction x + ds t lies at
    |F| = ds^2 exactly (t is orthogonal to the radius); the second-order Taylor prediction is
    accurate to O(ds^3) (|F| ~ 2 R |error| <= ds^3 / (3 R), Allgower & Georg ch. 6), so halving
    ds divides |F| by at least 8 instead of 4. The curve closes in one lap with both, through the
    same folds."""
    r0 = {}
    for pred in ("tangent", "quadratic"):
        for ds in (0.3, 0.15):
            res = continue_curve(circle(), np.array([2.0, 1.0]), 1,
                                 options=ContinuationOptions(ds=ds, ds_max=ds, predictor=pred))
            assert res.closed and len(res.folds) == 2
            folds = sorted(f.value for f in res.folds)
            assert folds[0] == pytest.approx(-1.0, abs=1e-9) and folds[1] == pytest.approx(3.0, abs=1e-9)
            np.testing.assert_allclose(np.hypot(res.x[:, 0], res.x[:, 1] - 1.0), 2.0, atol=1e-10)
            r0[pred, ds] = _first_residuals(res)
    np.testing.assert_allclose(r0["tangent", 0.3], 0.09, rtol=1e-9)
    np.testing.assert_allclose(r0["tangent", 0.15], 0.0225, rtol=1e-7)
    assert np.max(r0["quadratic", 0.3]) <= 0.3**3 / 6 and np.max(r0["quadratic", 0.15]) <= 0.15**3 / 6
    assert np.median(r0["quadratic", 0.15]) / np.median(r0["quadratic", 0.3]) < 1 / 6


def test_closing_when_the_start_lies_between_two_points():
    """A closed curve whose points straddle the start, each more than half a step from it, still
    closes in its first lap (the last step passed the start): with the quadratic predictor at
    ds = 0.3 the two points next to the start are 0.151 and 0.152 from it (half a step is 0.15)."""
    res = continue_curve(circle(), np.array([2.0, 1.0]), 1,
                         options=ContinuationOptions(ds=0.3, ds_max=0.3, predictor="quadratic"))
    d = np.hypot(res.x[:, 0] - 2.0, res.x[:, 1] - 1.0)
    assert res.closed and len(res.x) < 50 and d[-1] > 0.15
