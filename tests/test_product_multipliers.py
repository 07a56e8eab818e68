"""Eigenvalues of products of matrices without forming the product (casquealer.core.matrix_products),
and Floquet multipliers of collocation orbits with huge multipliers that never end a branch.

Every reference is independent of the code under test:

* random products T_i = S_{i+1} D_i S_i^{-1} (S_N = S_0), whose product S_0 (D_{N-1} ... D_0) S_0^{-1}
  has the eigenvalues prod_i D_i (closed form) and the eigenvectors S_0 e_j;
* the Hopf normal form x' = x - y - x r^2, y' = x + y - y r^2 (limit cycle r = 1, period 2 pi,
  multipliers 1 and exp(-4 pi)) with a decoupled z' = lam z (multiplier exp(2 pi lam)), seen in
  rotated coordinates w = S (x, y, z) so that no matrix is block diagonal. Gauss collocation with m
  points integrates z' = lam z on an interval of length h T exactly as the diagonal (m, m) Pade
  approximant R_m(lam h T) of exp (Gauss-Legendre Runge-Kutta), so the z multiplier of the
  discretisation is prod_i R_m(lam T h_i), a closed form on the orbit's own mesh.
"""

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import casquealer as cq
from casquealer.core.matrix_products import (
    eig_left_right,
    formed_product_eigenvalues,
    partial_products,
    periodic_eigenvalues,
    product_eigenvalues,
)
from casquealer.periodic.collocation.method import collocation_stability_results
from casquealer.periodic.floquet import FloquetResult
from casquealer.periodic.monodromy import collocation_floquet
from casquealer.periodic.orbit import PeriodicOrbit


# ------------------------------------------------------------------------------------------
# (a) random products with known eigenvalues
# ------------------------------------------------------------------------------------------
def _orthogonal(rng, n):
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def known_product(rng, N, log10_moduli, pair=None, theta=1.0, cond=10.0, jitter=0.3):
    """(Ts, mu, S_0): factors T_i = S_{i+1} D_i S_i^{-1} whose product has the eigenvalues mu with
    log10|mu_j| = log10_moduli[j] (spread over the factors with random jitter that sums to zero);
    ``pair = j``: mu_j, mu_{j+1} = |mu_j| exp(+-i theta) (rotation blocks in D_i); the first real
    eigenvalue other than the pair gets a minus sign (one factor has -1 there)."""
    n = len(log10_moduli)
    S = [_orthogonal(rng, n) @ np.diag(np.geomspace(1.0, cond, n)) @ _orthogonal(rng, n) for _ in range(N)]
    S.append(S[0])
    jit = rng.standard_normal((N, n)) * jitter
    jit -= jit.mean(axis=0)
    logs = np.asarray(log10_moduli, float)[None, :] * math.log(10.0) / N + jit
    neg = next(j for j in range(n) if pair is None or j not in (pair, pair + 1))
    Ts = []
    for i in range(N):
        D = np.diag(np.exp(logs[i]))
        if i == N // 2:
            D[neg, neg] *= -1.0
        if pair is not None:
            c, s = math.cos(theta / N), math.sin(theta / N)
            D[pair:pair + 2, pair:pair + 2] = math.exp(logs[i, pair]) * np.array([[c, -s], [s, c]])
        Ts.append(S[i + 1] @ D @ np.linalg.inv(S[i]))
    log_mod = logs.sum(axis=0)
    with np.errstate(over="ignore", invalid="ignore"):
        mu = np.exp(log_mod).astype(complex)
        mu[neg] *= -1.0
    if pair is not None:
        mu[pair] = math.exp(log_mod[pair]) * complex(math.cos(theta), math.sin(theta))
        mu[pair + 1] = mu[pair].conjugate()
    return np.array(Ts), mu, log_mod, S[0]


def max_rel_error(computed, exact):
    """Largest |mu - mu_exact| / |mu_exact| after matching the two sets (minimal total distance in log)."""
    lc = np.log(computed.astype(complex))
    le = np.log(exact.astype(complex))
    cost = np.abs(lc[:, None] - le[None, :])
    i, j = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e300))
    return float(np.max(np.abs(computed[i] / exact[j] - 1.0)))


SPREADS = {  # log10 |mu| of six multipliers: well conditioned, and spreads forming the product cannot survive
    "moderate": [0.3, 0.1, 0.0, -0.2, -0.5, -1.0],
    "1e+-20": [20.0, 10.0, 0.0, -0.5, -10.0, -20.0],
    "1e+-150": [150.0, 90.0, 30.0, 0.0, -90.0, -150.0],
    "one-sided 1e150": [150.0, 100.0, 0.0, -0.01, -1.0, -3.0],
}


@pytest.mark.parametrize("N", [80, 160])
@pytest.mark.parametrize("pair", [None, 1])
@pytest.mark.parametrize("name", list(SPREADS))
def test_random_products_with_known_eigenvalues(name, pair, N):
    rng = np.random.default_rng(sum(map(ord, name)) * 1000 + N + (pair or 0))
    lm = list(SPREADS[name])
    if pair is not None:
        lm[pair + 1] = lm[pair]  # the complex pair shares its modulus
    Ts, mu, _, _ = known_product(rng, N, lm, pair=pair, jitter=0.02 if name == "moderate" else 0.3)
    got, info = product_eigenvalues(Ts)
    assert max_rel_error(got, mu) < 1e-9
    assert np.all(np.diff(info.log_abs) <= 1e-12)  # sorted by modulus, descending
    per, pinfo = periodic_eigenvalues(Ts)
    assert pinfo.method == "periodic" and pinfo.safe and max_rel_error(per, mu) < 1e-9
    formed, finfo = product_eigenvalues(Ts, method="product")
    if name == "moderate":
        assert info.method == "product" and info.safe  # the cheap route where it is safe
        assert max_rel_error(formed, mu) < 1e-9
    else:
        # the formed product loses the multiplier 1 (and more) entirely
        assert info.method == "periodic" and not finfo.safe
        k = int(np.argmin(np.abs(mu - 1.0)))
        assert not np.min(np.abs(formed - mu[k])) < 1e-3


def test_beyond_the_floating_range():
    # multipliers exp(+-800) overflow / underflow; their logarithms are exact
    rng = np.random.default_rng(7)
    lm = np.array([800.0, 0.0, -0.3, -800.0]) / math.log(10.0)
    Ts, _, log_mod, _ = known_product(rng, 200, lm)
    mu, info = product_eigenvalues(Ts)
    assert info.method == "periodic"
    assert np.isinf(mu[0]) and mu[-1] == 0.0
    np.testing.assert_allclose(info.log_abs, np.sort(log_mod)[::-1], rtol=1e-10, atol=1e-10)
    P, growth = partial_products(Ts)
    assert growth == np.inf and not np.all(np.isfinite(P[-1]))


@pytest.mark.parametrize("name", ["moderate", "1e+-150"])
def test_the_eigenvector_along_the_flow_is_found(name):
    rng = np.random.default_rng(11)
    Ts, mu, _, S0 = known_product(rng, 80, SPREADS[name])
    for j in range(len(mu)):
        got, info = product_eigenvalues(Ts, flow=S0[:, j] * 3.0)
        k = info.trivial_index
        assert k is not None and abs(got[k] / mu[j] - 1.0) < 1e-9
        assert info.alignment[k] < 1e-8
        assert np.all(np.delete(info.alignment, k) > 1e-3)


def test_degenerate_inputs_do_not_raise():
    one, info = product_eigenvalues(np.full((1, 1, 1), 2.0))
    assert one == pytest.approx([2.0]) and info.method == "product"
    # a singular factor: the product has the eigenvalue 0
    rng = np.random.default_rng(3)
    Ts = rng.standard_normal((40, 3, 3)) * 2.0
    Ts[7] = np.diag([1.0, 1.0, 0.0]) @ Ts[7]
    mu, info = periodic_eigenvalues(Ts)
    ref = np.linalg.eigvals(np.linalg.multi_dot(Ts[::-1]))
    assert np.sum(mu == 0.0) >= 1
    np.testing.assert_allclose(np.sort(np.abs(mu)), np.sort(np.abs(ref)), rtol=1e-8, atol=1e-6 * np.abs(ref).max())
    # non-finite factors: nan multipliers and a reason, no exception
    Ts[3, 0, 0] = np.nan
    for method in ("auto", "product", "periodic"):
        mu, info = product_eigenvalues(Ts, flow=np.ones(3), method=method)
        assert np.all(np.isnan(mu)) and not info.safe and "not finite" in info.message
    mu, info = formed_product_eigenvalues(np.full((2, 2), np.inf), np.inf, 10)
    assert np.all(np.isnan(mu)) and not info.safe
    with pytest.raises(ValueError):
        product_eigenvalues(np.zeros((3, 2, 4)))


def test_left_and_right_eigenvectors_and_condition_numbers():
    """eig_left_right against the defining relations and numpy: M V = V diag(w), U^H M = diag(w) U^H
    with unit columns, the eigenvalues numpy's, and 1 / |u_j^H v_j| the row norms of V^-1 (the
    condition numbers the product route's error estimate uses), on random matrices with complex
    pairs and row scalings over 1e-3 .. 1e3; a Jordan block: a huge condition number, not safe."""
    rng = np.random.default_rng(11)
    for _ in range(300):
        n = int(rng.integers(1, 10))
        M = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 3, size=(n, 1))
        w, V, U = eig_left_right(M)
        scale = max(1.0, np.abs(M).max())
        assert np.abs(M @ V - V * w).max() <= 1e-12 * scale
        assert np.abs(U.conj().T @ M - w[:, None] * U.conj().T).max() <= 1e-12 * scale
        np.testing.assert_allclose(np.linalg.norm(V, axis=0), 1.0, rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(U, axis=0), 1.0, rtol=1e-12)
        ref = np.linalg.eigvals(M)
        assert np.abs(np.sort_complex(w) - np.sort_complex(ref)).max() <= 1e-10 * max(1.0, np.abs(ref).max())
        kappa = 1.0 / np.abs(np.sum(U.conj() * V, axis=0))
        np.testing.assert_allclose(kappa, np.linalg.norm(np.linalg.inv(V), axis=1), rtol=1e-6)
    _, info = formed_product_eigenvalues(np.array([[1.0, 1.0], [0.0, 1.0]]), 1.0, 10)
    assert not info.safe and info.error_estimate.max() > 1e-3


def test_product_route_details_agree_between_paths(monkeypatch):
    """The compiled details of the product route (casquealer.core.eigen_kernel) and the numpy code
    give the same eigenvalues (LAPACK's, bitwise), the same order, trivial index and verdict, and
    error estimates, log-moduli, eigenvectors and alignments to rounding; on random products with
    complex pairs, a defective matrix, a zero flow and no flow."""
    pytest.importorskip("numba")
    rng = np.random.default_rng(5)
    cases = []
    for _ in range(200):
        n = int(rng.integers(1, 9))
        M = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-2, 2, size=(n, 1))
        cases.append((M, float(10.0 ** rng.uniform(0, 5)), rng.standard_normal(n)))
    cases += [(np.array([[1.0, 1.0], [0.0, 1.0]]), 1.0, np.array([1.0, 0.0])),
              (rng.standard_normal((4, 4)), 2.0, np.zeros(4)), (rng.standard_normal((5, 5)), 2.0, None)]
    got = {}
    for path in ("python", "compiled"):
        monkeypatch.setenv("CASQUEALER_KERNELS", path)
        got[path] = [formed_product_eigenvalues(M, g, 20, f) for M, g, f in cases]
    for (mu_p, ip), (mu_c, ic) in zip(got["python"], got["compiled"]):
        assert np.array_equal(mu_p, mu_c)
        assert (ip.safe, ip.trivial_index, ip.message) == (ic.safe, ic.trivial_index, ic.message)
        np.testing.assert_allclose(ic.error_estimate, ip.error_estimate, rtol=1e-12)
        np.testing.assert_allclose(ic.log_abs, ip.log_abs, rtol=1e-14, atol=1e-15)
        if ip.vectors is not None:
            np.testing.assert_array_equal(ic.vectors, ip.vectors)
            np.testing.assert_allclose(ic.alignment, ip.alignment, rtol=1e-9, atol=1e-14)
        else:
            assert ic.vectors is None and ic.alignment is None


# ------------------------------------------------------------------------------------------
# FloquetResult from multipliers: trust and verdict
# ------------------------------------------------------------------------------------------
def test_floquet_result_from_multipliers():
    fr = FloquetResult.from_multipliers([0.5, 1e30, 1.0 + 1e-10], "x", log_abs=None)
    assert fr.trusted and fr.unstable and fr.trivial_error == pytest.approx(1e-10)
    np.testing.assert_allclose(np.abs(fr.multipliers), [1e30, 1.0, 0.5])
    # the trivial multiplier by its index (alignment) rather than by closeness to 1
    fr = FloquetResult.from_multipliers([0.999, 1.02, 0.2], trivial_index=1)
    assert fr.trivial == pytest.approx(1.02) and not fr.trusted and "trivial multiplier error" in fr.note
    assert fr.stable is False and fr.marginal  # tol = 0.2: 0.999 is inside the band
    # beyond the floating range: the size is kept in log_abs, the result is not trusted, no verdict
    fr = FloquetResult.from_multipliers([np.inf, 1.0, 0.1], log_abs=[900.0, 0.0, math.log(0.1)])
    assert not fr.trusted and "not finite" in fr.note and fr.marginal and not (fr.stable or fr.unstable)
    assert fr.log_abs[0] == 900.0 and fr.exponents(2.0)[0].real == pytest.approx(450.0)
    # an eigen-solver failure: nan multipliers
    fr = FloquetResult.from_monodromy(np.full((3, 3), np.inf), "test")
    assert not fr.trusted and np.all(np.isnan(fr.multipliers)) and fr.marginal and "failed" in fr.note
    # from_monodromy still gives what it gave
    M = np.diag([1.0 + 1e-12, 0.5, -0.2])
    fr = FloquetResult.from_monodromy(M, "diag")
    assert fr.trusted and fr.stable and fr.note == "" and fr.monodromy is not None
    np.testing.assert_allclose(fr.multipliers, [1.0, 0.5, -0.2])


# ------------------------------------------------------------------------------------------
# (b) a collocation orbit with a huge multiplier, through the public API
# ------------------------------------------------------------------------------------------
def _rotation() -> np.ndarray:
    a, b = 0.7, 0.4
    R1 = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    R2 = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    return R2 @ R1


ROT = _rotation()


def hopf_with_expanding_direction(lam: float) -> cq.FirstOrderSystem:
    """The Hopf normal form plus z' = lam z, in the coordinates w = ROT (x, y, z)."""

    def rhs(w, p):
        x, y, z = (sum(ROT[k, j] * w[k] for k in range(3)) for j in range(3))
        r2 = x * x + y * y
        f = (x - y - x * r2, x + y - y * r2, p.lam * z)
        return [sum(ROT[j, k] * f[k] for k in range(3)) for j in range(3)]

    return cq.FirstOrderSystem(rhs, states=["a", "b", "c"], params={"lam": lam})


def unit_circle_orbit(system, lam_scale=1.05):
    tau = np.linspace(0.0, 1.0, 129)
    Y = np.c_[np.cos(2 * np.pi * tau), np.sin(2 * np.pi * tau), 0.0 * tau] @ ROT.T
    guess = PeriodicOrbit(system, tau, lam_scale * Y, 6.0, "guess")
    return guess


def pade_log_multiplier(lam: float, orbit) -> float:
    """log prod_i R_m(lam T h_i), R_m the (m, m) Pade approximant of exp (Gauss collocation of z' = lam z)."""
    m = int(orbit.info["ncol"])
    h = np.diff(np.asarray(orbit.info["mesh"], float))
    x = lam * orbit.period * h
    c = [math.factorial(2 * m - k) * math.factorial(m) / (math.factorial(2 * m) * math.factorial(k) * math.factorial(m - k))
         for k in range(m + 1)]
    P = sum(ck * x ** k for k, ck in enumerate(c))
    Q = sum(ck * (-x) ** k for k, ck in enumerate(c))
    return float(np.sum(np.log(P / Q)))


@pytest.fixture(scope="module")
def huge_orbit():
    lam = 60.0
    system = hopf_with_expanding_direction(lam)
    return lam, cq.periodic_orbit(system, unit_circle_orbit(system), ntst=200, ncol=6)


def test_collocation_orbit_with_a_huge_multiplier(huge_orbit):
    lam, orb = huge_orbit
    assert orb.period == pytest.approx(2 * math.pi, rel=1e-10)
    fl = cq.floquet_multipliers(orb)
    assert fl.trusted and fl.unstable and fl.method == "condensation"
    assert fl.trivial_error < 1e-8
    big, trivial, small = fl.multipliers
    assert trivial == fl.trivial
    assert big.real == pytest.approx(math.exp(2 * math.pi * lam), rel=1e-6)  # ~ 5.3e163, closed form
    assert abs(big.imag) < 1e-10 * abs(big)
    assert small.real == pytest.approx(math.exp(-4 * math.pi), rel=1e-6)
    # the discrete multiplier, closed form on the orbit's mesh: much tighter
    assert fl.log_abs[0] == pytest.approx(pade_log_multiplier(lam, orb), rel=1e-12, abs=1e-9)
    assert np.all(np.isfinite(fl.monodromy))  # the formed product is still finite (entries ~1e163)
    # forming the product and taking eig loses everything but the largest multiplier
    old = collocation_floquet(orb, route="product")
    assert old.trivial_error > 1.0 or abs(old.nontrivial[-1] - math.exp(-4 * math.pi)) > 1e-3


def test_the_verdict_is_unchanged_where_the_product_is_safe():
    # a moderately unstable direction: both routes agree, "auto" takes the formed product
    system = hopf_with_expanding_direction(0.05)
    orb = cq.periodic_orbit(system, unit_circle_orbit(system), ntst=40, ncol=4)
    auto, per = cq.floquet_multipliers(orb), cq.floquet_multipliers(orb, route="periodic")
    assert auto.trusted and per.trusted and auto.unstable and per.unstable
    np.testing.assert_allclose(auto.multipliers, per.multipliers, rtol=1e-10, atol=1e-12)
    assert auto.multipliers[0].real == pytest.approx(math.exp(2 * math.pi * 0.05), rel=1e-6)
    assert "not safe" not in auto.note


# ------------------------------------------------------------------------------------------
# (c) what cannot be trusted is marked, never raised
# ------------------------------------------------------------------------------------------
def test_an_overflowing_multiplier_is_not_trusted():
    lam = 120.0  # exp(2 pi lam) = exp(754) > the largest double
    system = hopf_with_expanding_direction(lam)
    orb = cq.periodic_orbit(system, unit_circle_orbit(system), ntst=200, ncol=6)
    fl = cq.floquet_multipliers(orb)
    assert np.isinf(fl.multipliers[0]) and not fl.trusted and "not finite" in fl.note
    assert fl.marginal and not fl.stable and not fl.unstable
    assert fl.log_abs[0] == pytest.approx(pade_log_multiplier(lam, orb), rel=1e-12)
    assert fl.trivial_error < 1e-8  # the rest is still accurate


@pytest.fixture(scope="module")
def overflow_branch():
    """A branch from lam = 100 (|mu| ~ 1e272) to 125 (exp(785): beyond the floating range), its
    Floquet multipliers by :func:`collocation_stability_results` (what collocation branches use)."""
    system = hopf_with_expanding_direction(100.0)
    orb = cq.periodic_orbit(system, unit_circle_orbit(system), ntst=100, ncol=6)
    br = cq.continuation(system, "lam", start=orb, method=cq.Collocation(ntst=100, ncol=6), bounds=(100.0, 125.0),
                         options=cq.ContinuationOptions(ds_max=2.0, stability=False))
    return br, br.equations(0).problem()


def test_a_branch_through_overflowing_multipliers_is_never_ended(overflow_branch):
    br, problem = overflow_branch
    assert br.param[-1] == pytest.approx(125.0)
    results, meta = collocation_stability_results(br, problem, br.datas, "test")
    over = [i for i, p in enumerate(br.param) if 2 * math.pi * p > math.log(np.finfo(float).max)]
    assert over and meta["floquet_untrusted"] == over
    for i, r in enumerate(results):
        if i in over:
            assert np.isinf(r.multipliers[0]) and not r.trusted and r.marginal and "not finite" in r.note
            assert r.log_abs[0] == pytest.approx(pade_log_multiplier(br.param[i], br.orbit(i)), rel=1e-10)
        else:
            assert r.trusted and r.unstable and r.trivial_error < 1e-8 and r.max_nontrivial_abs > 1e270
        assert r.trivial == pytest.approx(1.0, abs=1e-8)
        assert abs(r.multipliers[-1] - math.exp(-4 * math.pi)) < 1e-8


def test_a_failing_point_gets_an_untrusted_result(overflow_branch):
    br, problem = overflow_branch

    class Flaky:
        n_states = problem.n_states

        def multipliers_at(self, x, data):
            if x[-1] > 104.0:
                raise np.linalg.LinAlgError("synthetic failure")
            return problem.multipliers_at(x, data)

    results, meta = collocation_stability_results(br, Flaky(), br.datas, "test")
    bad = [i for i, x in enumerate(br.x) if x[-1] > 104.0]
    assert bad and meta["floquet_untrusted"] == bad
    for i in bad:
        r = results[i]
        assert not r.trusted and "LinAlgError: synthetic failure" in r.note and r.marginal
        assert np.all(np.isnan(r.multipliers)) and len(r.multipliers) == 3
    assert all(results[i].trusted and results[i].unstable for i in range(len(br)) if i not in bad)


def test_the_branch_runner_keeps_going_through_overflow():
    system = hopf_with_expanding_direction(100.0)
    orb = cq.periodic_orbit(system, unit_circle_orbit(system), ntst=100, ncol=6)
    br = cq.continuation(system, "lam", start=orb, method=cq.Collocation(ntst=100, ncol=6), bounds=(100.0, 125.0),
                         options=cq.ContinuationOptions(ds_max=2.0))
    assert br.param[-1] == pytest.approx(125.0)
    over = [i for i, p in enumerate(br.param) if 2 * math.pi * p > math.log(np.finfo(float).max)]
    assert over and br.meta["floquet_untrusted"] == over and set(over) <= set(br.meta["marginal_points"])
    assert not np.any(br.stable)  # every orbit is unstable, none is called stable
