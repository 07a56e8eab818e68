"""Collocation branches through the same engine as HB: paper Fig. 4 and 6 checks, stability."""

import numpy as np
import pytest

import casquealer as cq
from casquealer.periodic.resolve import BranchCorrector
from casquealer.reports.comparison import branch_segment


@pytest.fixture(scope="module")
def kx_col(poly):
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    return cq.continue_collocation(poly, "kx", start=hp, ntst=30, ncol=4, bounds=(3.0, 40.0))


def test_kx_collocation_branch_folds_and_stability(kx_col, poly):
    br = kx_col
    folds = sorted(f.value for f in br.folds)
    assert len(folds) == 2 and abs(folds[0] - 7.0) < 0.5 and abs(folds[1] - 33.0) < 0.5
    hopf = [s for s in br.special_points if s.kind == "hopf"]
    assert len(hopf) == 2 and abs(hopf[1].value - 32.33398) < 1e-4
    # paper's reading of Fig. 6: unstable between the lower Hopf point and the fold near 7,
    # stable beyond the fold, unstable again close to the upper Hopf point
    i7 = br.folds[0].index if br.folds[0].value < 20 else br.folds[1].index
    assert not br.stable[1:i7 - 1].any()
    mid = (br.param > 10) & (br.param < 30) & (np.arange(len(br)) > i7)
    assert br.stable[mid].all()
    assert not br.stable[-3]
    assert np.nanmax(br.trivial_error) < 1e-6
    # the largest x amplitude at the lower fold, as HB finds
    assert br.amplitude("x").max() > 100


def test_collocation_and_hb135_agree_on_the_kx_branch(kx_col, poly):
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    hb = cq.continue_hb(poly, "kx", start=hp, harmonics=[1, 3, 5, 7, 9], bounds=(3.0, 40.0), stability=False)
    for f_hb, f_col in zip(sorted(f.value for f in hb.folds), sorted(f.value for f in kx_col.folds)):
        assert abs(f_hb - f_col) < 1e-5
    # at kx = 20 on the stable part (between the folds): each branch's own equations solved at
    # kx = 20, so that the comparison carries no interpolation error; amplitudes agree to the HB
    # truncation error
    def at(br, kx):
        seg = branch_segment(br, after_fold=0, before_fold=1)
        i = seg[np.searchsorted(br.param[seg], kx) - 1] if br.param[seg[0]] < br.param[seg[-1]] else \
            seg[np.searchsorted(-br.param[seg], -kx) - 1]
        corr = BranchCorrector(br, poly)
        x, _, res = corr.solve(kx, i, i + 1)
        assert res < 1e-9
        return corr.measures(x)[0][1], corr.omega(x)

    a_hb, w_hb = at(hb, 20.0)
    a_c, w_c = at(kx_col, 20.0)
    assert abs(a_hb - a_c) / a_c < 2e-3 and abs(w_hb - w_c) / w_c < 1e-4


def test_collocation_mu_branch_near_hopf_matches_hb135(poly):
    # paper Fig. 4 / issue 4: collocation and HB {1,3,5} within 1 % near the Hopf point in mu
    hp = cq.hopf_points(poly, "mu", (0.0, 1.2))[0]
    col = cq.continue_collocation(poly, "mu", start=hp, ntst=30, ncol=4, bounds=(0.4, 0.6), stability=False)
    hb3 = cq.continue_hb(poly, "mu", start=hp, harmonics=[1, 3, 5], bounds=(0.4, 0.6), stability=False)
    hb1 = cq.continue_hb(poly, "mu", start=hp, harmonics=[1], bounds=(0.4, 0.6), stability=False)
    def at(br, mu):
        sel = br.param > 0.4502
        o = np.argsort(br.param[sel])
        return np.interp(mu, br.param[sel][o], br.amplitude("x")[sel][o])
    for mu in (0.47, 0.5, 0.55):
        assert abs(at(hb3, mu) - at(col, mu)) / at(col, mu) < 0.01
    assert abs(at(hb1, 0.55) - at(col, 0.55)) > abs(at(hb3, 0.55) - at(col, 0.55))


def test_collocation_branch_round_trip(tmp_path, kx_col):
    back = cq.Branch.load(kx_col.save(tmp_path / "c.json"))
    np.testing.assert_array_equal(back.x, kx_col.x)
    np.testing.assert_array_equal(back.multipliers, kx_col.multipliers)
    assert back.meta["method"] == "collocation"


def test_collocation_branch_from_simulated_orbit(poly):
    m = poly.with_params(kx=20.0)
    orbit = cq.steady_state_orbit(m, [0.5, -3.0, 0.0, 0.0, 0.0, 0.0])
    br = cq.continue_collocation(m, "kx", start=orbit, ntst=30, bounds=(19.0, 21.0), direction="both")
    assert br.param.min() == pytest.approx(19.0) and br.param.max() == pytest.approx(21.0)
    assert br.stable.all()
    j = int(np.argmin(np.abs(br.param - 20.0)))
    assert br.amplitude("x")[j] == pytest.approx(orbit.amplitude("x"), rel=1e-5)


def test_collocation_started_from_an_hb_solution(poly):
    # initial orbit for collocation from an HB {1,3,5} point: same orbit to the HB truncation error
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    hb = cq.continue_hb(poly, "kx", start=hp, harmonics=[1, 3, 5], bounds=(3.0, 40.0), stability=False)
    seg = branch_segment(hb, after_fold=0, before_fold=1)  # the stable part
    i = int(seg[np.argmin(np.abs(hb.param[seg] - 15.0))])
    p0 = float(hb.param[i])
    orbit = hb.orbit(i, poly)
    assert orbit.period == pytest.approx(2 * np.pi / hb.omega[i])
    col = cq.periodic_orbit(poly.with_params(kx=float(hb.param[i])), orbit, ntst=30)
    assert col.period == pytest.approx(orbit.period, rel=1e-4)
    assert col.amplitude("x") == pytest.approx(hb.amplitude("x")[i], rel=1e-3)
    br = cq.continue_collocation(poly, "kx", orbit, ntst=30, bounds=(p0 - 1.0, p0 + 1.0), direction="both",
                                 stability=False)
    assert br.param.min() == pytest.approx(p0 - 1.0) and br.param.max() == pytest.approx(p0 + 1.0)


def test_branch_amplitudes_are_those_of_each_orbit(kx_col, poly):
    """The branch's amplitude measures (computed for all points at once) against each point's
    orbit sampled on its own (the piecewise interpolation of :class:`PeriodicOrbit`) and measured
    from the samples directly: 2 |DFT_1| / n and half the sampled peak-to-peak range."""
    br = kx_col
    for i in range(1, len(br) - 1, max(1, len(br) // 12)):
        _, Y = br.orbit(i).sample(512)
        first = 2.0 * np.abs(np.exp(-2j * np.pi * np.arange(512) / 512) @ Y[:, :3]) / 512
        for j, d in enumerate(br.dofs):
            assert br.amplitudes["first"][d][i] == pytest.approx(first[j], rel=1e-12, abs=1e-15)
            half = 0.5 * (Y[:, j].max() - Y[:, j].min())  # the parabola refinement adds at most h^2 y''
            assert half <= br.amplitudes["peak"][d][i] <= half * (1 + 1e-3)


def test_returned_monitor_compares_points_on_one_mesh(kx_col, poly):
    """The same orbit on a uniform mesh and on a strongly re-adapted one (15 of 20 intervals in the
    first fifth of the period): their node-value deviations point against each other, which once
    stopped a smoothed-joint isola as 'returned to the equilibrium' after a re-adaptation. The
    monitor restarts its comparison on the new mesh, so the same orbit passes, and an orbit turned
    against it on that mesh (the half-period mirror image through the mean) is still caught."""
    from casquealer.periodic.branches import returned_monitor
    from casquealer.periodic.collocation.equations import CollocationEquations

    i = len(kx_col) // 2
    m = poly.with_params(kx=float(kx_col.param[i]))
    orbit = kx_col.orbit(i)
    uniform = CollocationEquations(m, 30, 4, param="kx")
    graded = CollocationEquations(m, 30, 4, param="kx", mesh=np.r_[np.linspace(0, 0.2, 23)[:-1], np.linspace(0.2, 1, 9)])
    xa, xb = (np.r_[E.nodes_of(orbit).ravel(), orbit.period, kx_col.param[i]] for E in (uniform, graded))
    assert np.dot(uniform.deviation_weights() * uniform.deviation(xb), uniform.deviation(xa)) < 0
    monitor = returned_monitor(uniform.deviation, uniform.deviation_weights(), None, uniform.max_abs)()
    assert monitor(xa, 1) is None
    monitor.new_segment(graded, xb)
    assert monitor(xb, 2) is None
    Y = xb[:graded.n_y].reshape(-1, m.n_states)
    mirror = np.r_[(2 * Y.mean(axis=0) - Y).ravel(), xb[graded.n_y:]]
    assert monitor(mirror, 3) == "returned to the equilibrium (Hopf point)"
