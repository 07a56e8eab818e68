"""Floquet multipliers of HB solutions: monodromy along the HB orbit vs Hill's method."""

import numpy as np
import pytest

import casquealer as cq
from casquealer.periodic.collocation.equations import CollocationEquations
from casquealer.periodic.hb.equations import HBEquations
from casquealer.periodic.hb.stability import hb_floquet


@pytest.fixture(scope="module")
def branch9(poly):
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    return cq.continue_hb(poly, "kx", start=hp, harmonics=[1, 3, 5, 7, 9], bounds=(3.0, 40.0), stability=False)


def point(poly, br, kx, stable_part):
    idx = np.arange(len(br))
    mask = (idx > 120) if stable_part else (idx < 117)
    i = int(np.argmin(np.abs(br.param - kx) + 100 * ~mask))
    x = br.x[i]
    m = poly.with_params(kx=x[-1])
    hb = HBEquations(m, br.meta["options"]["harmonics"], phase_dof=br.meta["options"]["phase_dof"])
    return i, x, m, hb


@pytest.mark.parametrize("kx, stable_part, expect_stable", [(27.0, True, True), (12.0, True, True),
                                                             (7.3, False, False)])
def test_stability_on_the_fig6_branch(poly, branch9, kx, stable_part, expect_stable):
    # the paper's reading of Fig. 6: the large-amplitude branch between the folds is stable, the
    # small-amplitude branch between the Hopf point near 7.6 and the fold near 7 unstable
    i, x, m, hb = point(poly, branch9, kx, stable_part)
    f = hb_floquet(hb, x[:-2], x[-2], m)
    assert f.trivial_error < 1e-3  # nine harmonics: the HB orbit is close to a true orbit
    assert f.stable == expect_stable and not f.info["uncertain"]
    assert f.agree  # Hill's method gives the same largest nontrivial multiplier
    assert abs(f.info["max_nontrivial_hill"] - f.info["max_nontrivial_monodromy"]) < 1e-5


def test_truncation_error_shows_in_trivial_multiplier(poly, branch9):
    # HB {1} orbits are far from true orbits on this strongly nonlinear branch: the trivial
    # multiplier says so (the HB truncation indicator), and the HB orbit's own multipliers cannot
    # decide (marginal); the verdict is then that of the true orbit next to it (collocation from the HB
    # point), which an independent collocation branch confirms
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    b1 = cq.continue_hb(poly, "kx", start=hp, harmonics=[1], bounds=(3.0, 40.0))
    i = int(np.argmin(np.abs(b1.param - 27.0) + 100 * (np.arange(len(b1)) < 150)))
    assert b1.trivial_error[i] > 1e-2
    assert i not in b1.meta["marginal_points"]
    judge = b1.meta["decided_by"][str(i)]
    assert "collocation orbit from the HB point" in judge["method"]
    col = cq.continuation(poly, "kx", hp, cq.Collocation(), (3.0, 40.0))
    a = b1.amplitude("x")
    j = int(np.argmin(((col.param - b1.param[i]) / 37.0) ** 2 + ((col.amplitude("x") - a[i]) / a[i]) ** 2))
    assert abs(col.param[j] - b1.param[i]) < 0.5
    assert b1.stability[i] == col.stability[j] == "stable"
    assert judge["max_nontrivial_abs"] == pytest.approx(col.meta["max_nontrivial_abs"][j], abs=2e-3)
    assert b1.multipliers.shape == (len(b1), 6)
    # Hill's method on the complete harmonic set and the monodromy along the same HB orbit agree
    assert b1.meta["hill_disagreements"] == []




def test_refinement_gives_up_where_no_orbit_is_near(poly, monkeypatch):
    """Near the HB {1} fold (kx about 7.002, where HB {1} strays from the true family) Newton from
    the HB orbit wanders; the refinement stops after REFINE_MAX_RISES rises of the residual instead
    of running to REFINE_MAX_ITER, and where it converges it finds the orbit an unlimited Newton
    finds (to 1e-9), so that no verdict changes."""
    from casquealer.periodic.collocation import solve as collocation_solve
    from casquealer.periodic.hb import stability as S

    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    b1 = cq.continue_hb(poly, "kx", start=hp, harmonics=[1], bounds=(3.0, 40.0), stability=False)
    runs = []
    real = collocation_solve.newton

    def counting(*a, **k):
        out = real(*a, **k)
        runs.append(out[1])
        return out
    gave_up = converged = 0
    for i in range(60, 120, 4):
        x = b1.x[i]
        m = poly.with_params(kx=float(x[-1]))
        hb = b1.equations(None, m)
        monkeypatch.setattr(collocation_solve, "newton", counting)
        try:
            orbit = S._refinement_solve(m, hb.orbit(x), 20, None)
        except cq.ConvergenceError:
            orbit = None
        monkeypatch.setattr(collocation_solve, "newton", real)
        if orbit is None:
            st = runs[-1]
            rises = sum(b > a for a, b in zip(st["residual_history"], st["residual_history"][1:]))
            gave_up += 1
            assert rises == S.REFINE_MAX_RISES and st["iterations"] < S.REFINE_MAX_ITER
            continue
        converged += 1
        ref = CollocationEquations(m, 20, 4).solve(hb.orbit(x), max_iter=40)
        assert abs(orbit.period - ref.period) <= 1e-9 * ref.period
        assert np.max(np.abs(orbit.y - ref.y)) <= 1e-9 * np.max(np.abs(ref.y))
    assert gave_up and converged
