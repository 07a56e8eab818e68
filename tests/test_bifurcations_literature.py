"""Bifurcations of periodic orbits found by their test functions on standard problems, against
published continuation runs and closed forms (systems and sources: tests/literature_systems.py;
the values marked "ref." are Newton/shooting computations of /work/notes/reference_problems.md,
made independently of casquealer with scipy's DOP853 at rtol = atol = 1e-12)."""

import warnings

import numpy as np
import pytest
from literature_systems import (
    constructed_base_cycle,
    constructed_unstable,
    cstr_ab,
    freire_tor,
    lorenz,
    lorenz_c_plus,
    lure,
    rossler,
)

import casquealer as cq
from casquealer.analysis.bifurcation import switch_branch


def _located(branch, kind):
    return [s for s in branch.special_points if s.kind == kind and s.located]


def _period(point):
    return 2 * np.pi / point.info["omega"]


@pytest.fixture(scope="module")
def lure_branch():
    m = lure(0.9)
    hp = cq.hopf_points(m, "alpha", (0.5, 1.5))
    return cq.continuation(m, "alpha", hp[0], cq.Collocation(), (-0.3, 1.2))


def test_lure_period_doubling_and_no_false_torus(lure_branch):
    # MatCont manual, testadapt (and Kuznetsov, Elements, Ex. 5.4): PD at alpha = 6.303020e-01 with period
    # 6.364071e+00; ref. 0.630302006159, T = 6.3640713394. MatCont also prints a "Neimark-Sacker" point at
    # T = 6.433818 (alpha = 0): a neutral saddle (real multipliers -16.79 and -0.0596, product 1) -- no torus
    br = lure_branch
    pd = _located(br, "period_doubling")
    assert len(pd) == 1
    assert pd[0].value == pytest.approx(0.6303020, abs=1e-6)
    assert pd[0].value == pytest.approx(0.630302006159, abs=1e-8)
    assert _period(pd[0]) == pytest.approx(6.3640713394, abs=1e-7)
    assert not br.points_of_kind("neimark_sacker")
    assert br.param.min() == pytest.approx(-0.3)  # the branch went through alpha = 0


def test_lure_period_doubling_cascade_by_switching_again(lure_branch):
    # ref. (shooting): PD2 at 0.579629840895 (T 12.7343655422), PD3 at 0.569222719606 on the doubled branches
    pd1 = _located(lure_branch, "period_doubling")[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the first point of each switched branch is near its PD
        two = switch_branch(lure_branch, pd1, bounds=(0.5, 1.2))
    assert two.period[0] == pytest.approx(2 * _period(pd1), rel=1e-2)
    assert abs(two.param[0] - pd1.value) < 1e-2
    pd2 = _located(two, "period_doubling")
    assert [p.value for p in pd2] == pytest.approx([0.579629840895], abs=1e-8)
    assert _period(pd2[0]) == pytest.approx(12.7343655422, rel=1e-8)
    four = switch_branch(two, pd2[0], bounds=(0.5, 1.2))  # a switched branch switches again
    assert [p.value for p in _located(four, "period_doubling")] == pytest.approx([0.569222719606], abs=1e-8)
    assert four.discretisation.ntst == 4 * lure_branch.discretisation.ntst


def test_rossler_period_doubling_cascade():
    # ref. (shooting, consistent with Strogatz sec. 12.3): c1 = 2.832445027852, c2 = 3.837358168402,
    # c3 = 4.124214732067; Feigenbaum ratio (c2 - c1) / (c3 - c2) = 3.50319
    m = rossler(2.5)
    br = cq.continuation(m, "c", cq.steady_state_orbit(m, [1.0, 1.0, 0.0]), cq.Collocation(), (2.5, 4.2))
    values = []
    for _ in range(3):
        pd = _located(br, "period_doubling")[0]
        values.append(pd.value)
        if len(values) < 3:
            br = switch_branch(br, pd, bounds=(2.5, 4.2))
    assert values == pytest.approx([2.832445027852, 3.837358168402, 4.124214732067], abs=1e-7)
    assert (values[1] - values[0]) / (values[2] - values[1]) == pytest.approx(3.50319, abs=1e-3)


def test_freire_oscillator_fold_and_branch_point_on_an_unstable_branch():
    # AUTO-07p demo tor (Freire et al. 1993), ref.: Hopf of the origin at -0.589336477992; fold of cycles
    # at -0.5843347719 and symmetry-breaking branch point at -0.5870289744, both with another multiplier
    # (2.686 and 1.175) already outside the unit circle
    m = freire_tor()
    hp = cq.hopf_points(m, "nu", (-0.7, -0.5))
    assert [h.value for h in hp] == pytest.approx([-0.589336477992], abs=1e-10)
    br = cq.continuation(m, "nu", hp[0], cq.Collocation(), (-0.7, -0.5))
    fold, bp = _located(br, "fold"), _located(br, "branch_point")
    assert [f.value for f in fold] == pytest.approx([-0.5843347719], abs=1e-8)
    assert [b.value for b in bp] == pytest.approx([-0.5870289744], abs=1e-8)
    for point, other in ((fold[0], 2.686333), (bp[0], 1.174819)):
        mu = np.asarray(point.multipliers)
        assert np.min(np.abs(np.abs(mu) - other)) < 1e-4  # the branch is unstable there
    # the asymmetric branch from the branch point: torus (NS) and period doubling (ref. -0.5916501950,
    # multipliers 0.820178 +- 0.572108i, and -0.6149552211)
    sec = switch_branch(br, bp[0], bounds=(-0.7, -0.5))
    ns, pd = _located(sec, "neimark_sacker"), _located(sec, "period_doubling")
    assert [p.value for p in ns] == pytest.approx([-0.5916501950], abs=1e-8)
    assert np.min(np.abs(np.asarray(ns[0].multipliers) - (0.820178 + 0.572108j))) < 1e-5
    assert [p.value for p in pd] == pytest.approx([-0.6149552211], abs=1e-8)


def test_freire_oscillator_perturbed_matcont_values():
    # MatCont manual, torBPC (eps = 0.001 in z' = y + eps): the equilibrium is off the origin and moves;
    # Hopf at nu = -0.589286, x = (0.005604, -0.001000, 0.002702); LPC -5.844928e-01 (T 8.411855),
    # NS -5.957506e-01 (T 8.861103), PD -6.146817e-01 (T 9.256846)
    m = freire_tor(eps=0.001, a3=0.32858, b3=0.93358)
    hp = cq.hopf_points(m, "nu", (-0.7, -0.5), y0=[0.0, -0.001, 0.0])
    assert hp[0].value == pytest.approx(-0.589286, abs=1e-6)
    assert hp[0].state == pytest.approx([0.005604, -0.001000, 0.002702], abs=1e-6)
    br = cq.continuation(m, "nu", hp[0], cq.Collocation(), (-0.7, -0.5))
    for kind, value, period in (("fold", -0.5844928, 8.411855), ("neimark_sacker", -0.5957506, 8.861103),
                                ("period_doubling", -0.6146817, 9.256846)):
        pts = _located(br, kind)
        assert len(pts) == 1, kind
        assert pts[0].value == pytest.approx(value, abs=1e-6)
        if kind != "fold":
            assert _period(pts[0]) == pytest.approx(period, abs=1e-5)


def test_period_doubling_and_torus_with_a_multiplier_already_outside():
    # constructed system with exact multipliers 1, e^{-4 pi}, -e^{2 pi a}, -e^{2 pi b}, e^{2 pi s} e^{+-2 pi i om}
    # (b = 0.1: -e^{0.2 pi} = -1.874456 stays outside): PD at a = 0, NS at s = 0 (closed form)
    pd_branch = cq.continuation(constructed_unstable(a=-0.05), "a", constructed_base_cycle(), cq.Collocation(),
                                (-0.05, 0.05))
    pd = _located(pd_branch, "period_doubling")
    assert [p.value for p in pd] == pytest.approx([0.0], abs=1e-8)
    assert np.min(np.abs(np.asarray(pd[0].multipliers) + np.exp(0.2 * np.pi))) < 1e-6
    assert not pd_branch.points_of_kind("neimark_sacker", "branch_point")
    ns_branch = cq.continuation(constructed_unstable(a=-0.1, s=-0.05), "s", constructed_base_cycle(),
                                cq.Collocation(), (-0.05, 0.05))
    ns = _located(ns_branch, "neimark_sacker")
    assert [p.value for p in ns] == pytest.approx([0.0], abs=1e-8)
    mu = np.asarray(ns[0].multipliers)
    assert np.min(np.abs(mu - np.exp(2j * np.pi * 0.3))) < 1e-6  # the pair on the circle at angle 2 pi om
    # the doubled cycle at a = 0.04: T = 4 pi, multipliers e^{4 pi (b - a)} and e^{-8 pi a} (closed form)
    two = switch_branch(pd_branch, pd[0], bounds=(-0.05, 0.05))
    k = int(np.argmin(np.abs(two.param - 0.04)))
    assert two.param[k] == pytest.approx(0.04, abs=0.01)
    a = two.param[k]
    assert two.period[k] == pytest.approx(4 * np.pi, rel=1e-8)
    mu2 = two.multipliers[k]
    for exact in (np.exp(4 * np.pi * (0.1 - a)), np.exp(-8 * np.pi * a)):
        assert np.min(np.abs(mu2 - exact)) < 1e-6 * exact


def test_lorenz_branch_stops_at_the_homoclinic_explosion():
    # Sparrow 1982 / Kaplan & Yorke 1979: homoclinic explosion at r ~ 13.926; ref. 13.92655740752 (fate of
    # W^u(0) by bisection); near it r - r_hom ~ exp(-b T) with the origin's leading stable eigenvalue -b = -8/3;
    # ref. periods T(16) = 1.3024974742, T(20) = 0.8765522535 on the unstable branch from the Hopf point of C+
    m = lorenz(28.0)
    hp = cq.hopf_points(m, "r", (20.0, 30.0), y0=lorenz_c_plus(20.0))
    br = cq.continuation(m, "r", hp[0], cq.Collocation(), (13.0, 30.0))
    assert "homoclinic" in br.stop_reason
    r_hom = float(br.stop_reason.split("near ")[1].split(" ")[0])
    assert r_hom == pytest.approx(13.926, abs=1e-3)
    assert r_hom == pytest.approx(13.92655740752, abs=1e-6)
    rate = float(br.stop_reason.split("exp(-")[1].split(" ")[0])
    assert rate == pytest.approx(8 / 3, rel=0.05)
    assert br.meta["remeshes"] >= 1 and len(br.meta["options"]["meshes"]) == br.meta["remeshes"] + 1
    for r, T in ((16.0, 1.3024974742), (20.0, 0.8765522535)):
        i = int(np.argmin(np.abs(br.param - r)))  # the branch's orbit nearest r, solved at r
        orbit = cq.periodic_orbit(m.with_params(r=r), br.orbit(i), ntst=80, adapt=1)
        assert orbit.period == pytest.approx(T, rel=1e-8)
    assert not br.stable[1:].any()  # every cycle of this branch is unstable


def test_cstr_homoclinic_rate_is_the_saddle_eigenvalue():
    # AUTO-07p demo ab, B = 18: the cycles from the subcritical Hopf point D = 0.111153484190 approach a
    # homoclinic orbit of the middle equilibrium (a saddle); the rate of p - p_hom ~ exp(-lambda T) is the
    # saddle's leading stable eigenvalue (computed here independently from its Jacobian)
    m = cstr_ab(18.0)
    eq = cq.continue_equilibrium(m, "D", cq.equilibrium(m, y0=[0, 0]), (0.0, 0.3))
    hp = min(eq.hopf_points, key=lambda h: h.value)
    assert hp.value == pytest.approx(0.111153484190, abs=1e-10)
    br = cq.continuation(m, "D", hp, cq.Collocation(), (0.05, 0.3))
    assert "homoclinic" in br.stop_reason
    d_hom = float(br.stop_reason.split("near ")[1].split(" ")[0])
    rate = float(br.stop_reason.split("exp(-")[1].split(" ")[0])
    # the middle equilibrium at d_hom: the saddle between the two folds (u2 between 3/2 and 3)
    saddle = cq.equilibrium(m.with_params(D=d_hom), y0=[0.45, 2.2])
    lam = saddle.eigenvalues
    assert lam.real.max() > 0 > lam.real.min()
    assert rate == pytest.approx(-lam.real.min(), rel=0.02)


def test_harmonic_balance_finds_the_same_period_doubling():
    # HB of a first-order system (harmonics 0..7): stability from the monodromy along the HB orbit, the PD
    # by the same test functions (MatCont: alpha = 6.303020e-01)
    m = lure(0.9)
    hp = cq.hopf_points(m, "alpha", (0.5, 1.5))
    br = cq.continuation(m, "alpha", hp[0], cq.HarmonicBalance(list(range(8))), (-0.3, 1.2))
    assert [p.value for p in _located(br, "period_doubling")] == pytest.approx([0.6303020], abs=1e-6)
    assert not br.points_of_kind("neimark_sacker")


@pytest.mark.slow
def test_harmonic_balance_finds_both_branch_points_of_the_kx_family(poly):
    # HB {1, 3, 5, 7, 9} against the collocation values at NTST 80 (32.656535, 32.920909): the HB
    # truncation error of the orbits is ~1e-6 here; the second branch point sits next to the fold, whose
    # own +1 crossing hides it in a step without the parity check
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    br = cq.continuation(poly, "kx", hp, cq.HarmonicBalance([1, 3, 5, 7, 9]), (3.0, 40.0))
    assert [b.value for b in _located(br, "branch_point")] == pytest.approx([32.656535, 32.920909], abs=1e-5)


@pytest.mark.parametrize("ds_max", [1.0, 3.0])
def test_lorenz_homoclinic_with_the_quadratic_predictor(ds_max):
    # the same homoclinic explosion (ref. 13.92655740752) with the second-order predictor, at step
    # limits on either side of the default
    m = lorenz(28.0)
    hp = cq.hopf_points(m, "r", (20.0, 30.0), y0=lorenz_c_plus(20.0))
    opts = cq.ContinuationOptions(predictor="quadratic", ds_max=ds_max, progress=False)
    br = cq.continuation(m, "r", hp[0], cq.Collocation(), (13.0, 30.0), options=opts)
    assert "homoclinic" in br.stop_reason
    r_hom = float(br.stop_reason.split("near ")[1].split(" ")[0])
    assert r_hom == pytest.approx(13.92655740752, abs=1e-6)


def test_lorenz_branch_ends_where_the_mesh_no_longer_resolves_the_orbits():
    # with steps of at most 1 the default mesh (20 intervals) is outgrown before the homoclinic monitor
    # has its points: the branch must end there, not go on past r_hom (cycles of this branch exist only
    # for r > r_hom = 13.92655740752) with artefacts of the mesh up to the bound
    m = lorenz(28.0)
    hp = cq.hopf_points(m, "r", (20.0, 30.0), y0=lorenz_c_plus(20.0))
    br = cq.continuation(m, "r", hp[0], cq.Collocation(), (13.0, 30.0),
                         options=cq.ContinuationOptions(ds_max=1.0, progress=False))
    assert "homoclinic" in br.stop_reason or br.stop_reason.startswith("unresolved:")
    assert br.param.min() > 13.92655740752 - 1e-6
    if br.stop_reason.startswith("unresolved:"):
        assert br.status == "unresolved" and "larger ntst" in br.message
