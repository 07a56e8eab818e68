"""The Gauss-Legendre monodromy along HB orbits against CVODES, its order, and Hill's method beside it."""

import numpy as np
import pytest
import scipy.linalg

import casquealer as cq
from casquealer.models.oscillators import VanDerPol
from casquealer.periodic.floquet import max_nontrivial_abs
from casquealer.periodic.hb import hill
from casquealer.periodic.hb.first_order import first_order_hb_floquet, monodromy_first_order
from casquealer.periodic.hb.monodromy import (
    gauss_floquet,
    gauss_nodes,
    gauss_transfer_matrices,
    monodromy_along_hb_orbit,
    orbit_jacobians,
)
from casquealer.periodic.hb.stability import hb_branch_stability, hb_floquet


def nearest_distance(mu, ref):
    """max over mu of the distance to the nearest reference multiplier, relative to max(1, |mu|)."""
    mu, ref = np.asarray(mu), np.asarray(ref)
    return float(np.max(np.min(np.abs(mu[:, None] - ref[None, :]), axis=1) / np.maximum(1.0, np.abs(mu))))


@pytest.fixture(scope="module")
def paper_branches(poly):
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    return {H: cq.continue_hb(poly, "kx", hp, harmonics=H, bounds=(3.0, 40.0), progress=False, stability=False)
            for H in ((1,), (1, 3, 5))}


def points(br, poly, every):
    hb = br.equations(0)
    for i in range(1, len(br) - 1, every):
        x = br.x[i]
        yield hb, x, poly.with_params(kx=float(x[-1]))


@pytest.mark.parametrize("H", [(1,), (1, 3, 5)])
def test_gauss_matches_cvodes_on_the_paper_branches(poly, paper_branches, H):
    # the same variational equation along the same HB orbits, integrated by CVODES at rtol 1e-13
    # (its own error about 1e-11): the order-12 scheme at its default step count is within 1e-8
    worst = 0.0
    for hb, x, m in points(paper_branches[H], poly, 12):
        c = x[:hb.layout.n_x]
        f = hb_floquet(hb, c, x[-2], m)
        ref = np.linalg.eigvals(monodromy_along_hb_orbit(hb, c, x[-2], m, rtol=1e-13))
        worst = max(worst, nearest_distance(f.monodromy, ref))
        assert f.info["error_estimate"] <= 1e-9
    assert worst < 1e-8


def test_gauss_matches_cvodes_on_van_der_pol():
    # a model that is not the brake: Van der Pol as a MechanicalModel (HB {1, 3, 5, 7}) and as a
    # first-order System (HB 0..15, the constant term kept: no half-period reduction of Hill's matrix)
    vdp = VanDerPol(mu=1.0)
    t = np.linspace(0, 4 * np.pi, 401)
    guess = (t, np.column_stack([2 * np.cos(t), -2 * np.sin(t)]))
    br = cq.continuation(vdp, "mu", start=guess, method=cq.HarmonicBalance([1, 3, 5, 7]), bounds=(0.5, 1.5),
                         options=cq.ContinuationOptions(max_steps=3, stability=False))
    hb, x = br.equations(0), br.x[0]
    m = vdp.with_params(mu=float(x[-1]))
    f = hb_floquet(hb, x[:hb.layout.n_x], x[-2], m)
    ref = np.linalg.eigvals(monodromy_along_hb_orbit(hb, x[:hb.layout.n_x], x[-2], m, rtol=1e-13))
    assert nearest_distance(f.monodromy, ref) < 1e-8
    assert f.agree
    fo = cq.FirstOrderSystem(lambda y, p: [y[1], p.mu * (1 - y[0] ** 2) * y[1] - y[0]], ["x", "v"], {"mu": 1.0})
    br1 = cq.continuation(fo, "mu", start=guess, method=cq.HarmonicBalance(range(0, 16)), bounds=(0.5, 1.5),
                          options=cq.ContinuationOptions(max_steps=3, stability=False))
    E, x1 = br1.equations(0), br1.x[0]
    g = first_order_hb_floquet(E, x1)
    ref1 = np.linalg.eigvals(monodromy_first_order(E, x1, rtol=1e-13))
    assert nearest_distance(g.monodromy, ref1) < 1e-8
    # Hill's method on the same HB orbit agrees with the monodromy
    assert g.agree and abs(max_nontrivial_abs(g.hill) - g.max_nontrivial_abs) < 1e-6


def test_gauss_legendre_order_against_closed_form():
    # Phi' = a(tau) A0 Phi with a(tau) = 1 + 0.7 cos(2 pi tau): the factors commute, so the exact
    # monodromy is expm(A0 int_0^1 a) = expm(A0); the s-stage scheme's error drops by 2^(2s)
    A0 = np.array([[0.0, 6.0], [-6.0, -0.3]])
    exact = scipy.linalg.expm(A0)
    for s in (2, 3):
        errors = []
        for N in (16, 32, 64):
            tau = gauss_nodes(N, s)
            B = ((1 + 0.7 * np.cos(2 * np.pi * tau))[:, None, None] * A0 / N).reshape(N, s, 2, 2)
            Ts = gauss_transfer_matrices(B, s)
            P = np.eye(2)
            for T in Ts:
                P = T @ P
            errors.append(np.abs(P - exact).max())
        orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
        assert np.all(np.abs(orders - 2 * s) < 0.3), (s, errors)


def test_gauss_order_on_the_brake_against_cvodes(poly, paper_branches):
    # the non-commuting case: the HB {1, 3, 5} orbit near kx = 20; reference CVODES at rtol 1e-13
    br = paper_branches[(1, 3, 5)]
    i = int(np.argmin(np.abs(br.param - 20.0)))
    hb, x = br.equations(0), br.x[i]
    m = poly.with_params(kx=float(x[-1]))
    c, w = x[:hb.layout.n_x], float(x[-2])
    ref = np.linalg.eigvals(monodromy_along_hb_orbit(hb, c, w, m, rtol=1e-13))
    s, errors = 3, []
    for N in (32, 64, 128):
        B = orbit_jacobians(hb, m, c, w, m.param_vector(), gauss_nodes(N, s)).reshape(N, s, 6, 6) * (2 * np.pi / w / N)
        P = np.linalg.multi_dot(gauss_transfer_matrices(B, s)[::-1])
        errors.append(nearest_distance(np.linalg.eigvals(P), ref))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2 * s) < 0.5), errors
    # the default (6 stages, steps by doubling) is far below the order-6 errors at 128 steps
    g, _ = gauss_floquet(hb, m, c, w, m.param_vector())
    assert nearest_distance(g.multipliers, ref) < 1e-9 < errors[-1]


@pytest.mark.parametrize("H", [(1,), (1, 3, 5)])
def test_hill_and_monodromy_verdicts_agree_away_from_bifurcations(poly, paper_branches, H):
    # Hill's method and the monodromy compute the exponents of the same linear periodic equation
    # (J along the HB orbit), differing by Hill's truncation (complete set 0..H + 4: a few 1e-4 on
    # HB {1}); a verdict can only differ where the largest nontrivial |mu| is within that of 1,
    # i.e. at a crossing of the unit circle (a bifurcation) -- away from it, by more than the
    # agreement tolerance 1e-3, they must agree
    checked = 0
    for hb, x, m in points(paper_branches[H], poly, 1):
        f = hb_floquet(hb, x[:hb.layout.n_x], x[-2], m)
        a_m, a_h = f.max_nontrivial_abs, max_nontrivial_abs(f.hill)
        if abs(a_m - 1.0) > 1e-3:
            assert (a_m < 1.0) == (a_h < 1.0), (x[-1], a_m, a_h)
            checked += 1
        assert f.agree
    assert checked > 100


@pytest.mark.parametrize("harmonics", [(1,), (1, 3, 5)])
def test_half_period_block_against_the_full_hill_matrix_and_the_monodromy(poly, paper_branches, monkeypatch,
                                                                          harmonics):
    """With the half-period symmetry Hill's method solves the even block alone, on 0..H + 2: its
    multipliers are those of the whole Hill matrix on 0..H + 2 (which decouples into the even and the
    odd block) to the truncation error, and at least as close to the Gauss monodromy, an independent
    method, as those of the whole matrix on the complete set 0..H."""
    br = paper_branches[harmonics]
    i = int(np.argmin(np.abs(br.param - 20.0)))
    hb, x = br.equations(0), br.x[i]
    m = poly.with_params(kx=float(x[-1]))
    w, H = float(x[-2]), hill.hill_order(hb.harmonics)

    def multipliers(order, reduce):
        n = hill.hill_sample_count(hb.n_time, order)
        J = orbit_jacobians(hb, m, x[:hb.layout.n_x], w, m.param_vector(), np.arange(n) / n)
        with monkeypatch.context() as mp:
            if not reduce:
                mp.setattr(hill, "HALF_PERIOD_TOL", -1.0)   # never reduce: the whole Hill matrix
            return np.exp(hill.hill_exponents_from_samples(J, w, order) * 2 * np.pi / w)

    reduced, whole_h, whole_h2 = multipliers(H, True), multipliers(H, False), multipliers(H + 2, False)
    gauss = hb_floquet(hb, x[:hb.layout.n_x], w, m).monodromy
    assert nearest_distance(reduced, whole_h2) < 1e-4 and nearest_distance(whole_h2, reduced) < 1e-4
    assert nearest_distance(reduced, gauss) <= nearest_distance(whole_h, gauss)


def test_cvodes_is_an_option_of_the_branch_stability(poly, paper_branches):
    br = paper_branches[(1,)]
    short = br.head(30)
    a = hb_branch_stability(short, poly, method="cvodes")
    assert "CVODES" in a.meta["stability_method"] and "monodromy_steps" not in a.meta
    mult_c = a.multipliers.copy()
    b = hb_branch_stability(short, poly)
    assert "Gauss-Legendre" in b.meta["stability_method"]
    assert len(b.meta["hill_agree"]) == len(b) and b.meta["hill_disagreements"] == []
    ok = np.all(np.isfinite(mult_c), axis=1)
    # CVODES at its default rtol 1e-10 (error a few 1e-8) against the Gauss scheme (about 1e-10)
    assert max(nearest_distance(u, v) for u, v in zip(b.multipliers[ok], mult_c[ok])) < 1e-6
    with pytest.raises(cq.ParameterError):
        hb_branch_stability(short, poly, method="rk4")


def test_located_crossings_are_checked_by_cvodes(poly):
    # the two symmetry-breaking branch points of the kx family (collocation at NTST 80: 32.656535 and
    # 32.920909; HB {1, 3, 5} is a few 1e-5 off), located on the Gauss multipliers and re-computed there
    # by CVODES (rtol 1e-10, its own error a few 1e-8)
    hp = cq.hopf_points(poly, "kx", (3.0, 40.0))[0]
    br = cq.continue_hb(poly, "kx", hp, harmonics=(1, 3, 5), bounds=(3.0, 40.0), progress=False)
    bps = [sp for sp in br.special_points if sp.kind == "branch_point" and sp.located]
    assert [sp.value for sp in bps] == pytest.approx([32.656535, 32.920909], abs=1e-3)
    for sp in bps:
        assert sp.info["reference_check"]["max_difference"] < 1e-7
    assert br.meta["hill_disagreements"] == [] and all(a is not False for a in br.meta["hill_agree"])


def test_hill_matrix_of_a_constant_jacobian_is_its_spectrum_shifted_by_the_harmonics():
    """For J(theta) = J0 (a linear system) the Hill matrix on 0..H decouples harmonic by harmonic:
    its eigenvalues are those of J0 shifted by i k omega, k = -H..H (closed form), and the physical
    exponents Hill's method keeps are J0's own eigenvalues."""
    rng = np.random.default_rng(7)
    J0 = rng.standard_normal((4, 4))
    w, H, N = 1.3, 3, 16
    J = np.broadcast_to(J0, (N, 4, 4)).copy()
    hs = hill.hill_basis(J, H)
    assert hs == [2, 4]    # J(t + T/2) = J(t): the even block, up to H + 2 = 5
    lam0 = np.linalg.eigvals(J0)
    expected = np.concatenate([lam0 + 1j * k * w for k in range(-4, 5, 2)])
    got = np.linalg.eigvals(hill.hill_matrix(J, w, hs))
    assert len(got) == len(expected) == 4 * 5
    assert nearest_distance(got, expected) < 1e-12 and nearest_distance(expected, got) < 1e-12
    kept = hill.hill_exponents_from_samples(J, w, H)
    assert nearest_distance(kept, lam0) < 1e-12 and nearest_distance(lam0, kept) < 1e-12
