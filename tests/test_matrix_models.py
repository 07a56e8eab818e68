"""Matrix models (issue 14): loading and checks, the embedded brake module, complex eigenvalue
analysis against dense eigenvalues, the condensed HB against the uncondensed HB."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
import scipy.sparse as sp

import casquealer as cq
from casquealer.core.errors import CasquealerError, ParameterError

#: the standalone model's Hopf points in kx (dense eigenvalues of the 3-DOF model, cq.hopf_points)
STANDALONE_HOPF = (7.608789606674699, 32.33398024182758)


def chain(n, k=100.0, m=1.0, d=0.05):
    main = np.full(n, 2 * k)
    main[-1] = k
    K = sp.diags([np.full(n - 1, -k), main, np.full(n - 1, -k)], [-1, 0, 1], format="csc")
    return sp.diags(np.full(n, m), format="csc"), K, sp.diags(np.full(n, d), format="csc")


# -- loading and bad input ------------------------------------------------------------------------------
def test_model_from_matrix_market_files_matches_the_matrices(tmp_path):
    M, K, D = chain(6)
    for name, X in (("M", M), ("K", K), ("D", D)):
        scipy.io.mmwrite(str(tmp_path / f"{name}.mtx"), X)
    sp.save_npz(tmp_path / "K.npz", K)
    a = np.zeros(6)
    a[2], a[3] = 1.0, -1.0
    scipy.io.mmwrite(str(tmp_path / "a.mtx"), sp.csc_matrix(a).T)
    (tmp_path / "model.json").write_text(json.dumps({
        "M": "M.mtx", "K": "K.npz", "D": "D.mtx",
        "joints": [{"law": "PolynomialJoint", "dofs": [0, None]}, {"law": "PolynomialJoint", "vector": "a.mtx"}],
        "params": {"knl": 2.0}}))
    model = cq.MatrixModel.load(str(tmp_path / "model.json"))
    direct = cq.MatrixModel(M, K, D, joints=[cq.MatrixJoint(cq.PolynomialJoint(), (0, None), "joint0"),
                                             cq.MatrixJoint(cq.PolynomialJoint(), (2, 3), "joint1")], knl=2.0)
    assert model.n == 6 and model.param("knl") == 2.0
    np.testing.assert_array_equal(model.connections.toarray(), direct.connections.toarray())
    for name in ("M", "K", "D"):
        assert abs(model.sparse_matrices()[name] - direct.sparse_matrices()[name]).max() == 0
    # the dense eigenvalues of the loaded model are those of the first-order matrix built by hand
    L = direct.linear_pieces()
    Minv = np.linalg.inv(L["M"].toarray())
    A = np.block([[np.zeros((6, 6)), np.eye(6)], [-Minv @ L["K"].toarray(), -Minv @ L["C"].toarray()]])
    np.testing.assert_allclose(np.sort_complex(cq.eigenvalues(model)), np.sort_complex(np.linalg.eigvals(A)),
                               rtol=1e-10, atol=1e-12)
    # the record of a file model names its manifest, from which it is rebuilt
    again = type(model).from_record(model.record())
    assert again.n == 6 and again.param("knl") == 2.0


@pytest.mark.parametrize("change, message", [
    (lambda m: dict(m, K=sp.eye(5)), "same size"),
    (lambda m: dict(m, M=sp.csc_matrix(np.ones((4, 5)))), "square"),
    (lambda m: dict(m, M=sp.csc_matrix(np.triu(np.ones((4, 4))))), "symmetric"),
    (lambda m: dict(m, D=sp.csc_matrix(np.diag([1.0, np.nan, 0.0, 0.0]))), "NaN"),
    (lambda m: dict(m, M=-sp.eye(4)), "positive diagonal"),
    (lambda m: dict(m, K=None), "at least M and K"),
])
def test_bad_matrices_are_refused_with_the_matrix_named(change, message):
    M, K, D = chain(4)
    with pytest.raises(ParameterError, match=message):
        cq.MatrixModel(**change({"M": M, "K": K, "D": D}))


def test_bad_files_and_joints_are_refused(tmp_path):
    M, K, _ = chain(4)
    (tmp_path / "bad.mtx").write_text("this is not a matrix market file\n")
    with pytest.raises(CasquealerError, match="cannot read"):
        cq.MatrixModel.load(_manifest(tmp_path, M="bad.mtx"))
    with pytest.raises(CasquealerError, match="no such file"):
        cq.MatrixModel.load(_manifest(tmp_path, M="missing.mtx"))
    scipy.io.mmwrite(str(tmp_path / "Mns.mtx"), sp.csc_matrix(np.array([[1.0, 0.5], [0.0, 1.0]])))
    scipy.io.mmwrite(str(tmp_path / "K2.mtx"), sp.eye(2))
    with pytest.raises(ParameterError, match="M must be symmetric"):
        cq.MatrixModel.load(_manifest(tmp_path, M="Mns.mtx", K="K2.mtx"))
    with pytest.raises(ParameterError, match="not an index"):
        cq.MatrixModel(M, K, joints=[cq.MatrixJoint(cq.PolynomialJoint(), (0, 9))])
    with pytest.raises(ParameterError, match="shape"):
        cq.MatrixModel(M, K, joints=[cq.MatrixJoint(cq.PolynomialJoint(), np.ones(3))])


def _manifest(folder, **entries):
    M, K, _ = chain(4)
    for name, X in (("M", M), ("K", K)):
        if not (folder / f"{name}.mtx").exists():
            scipy.io.mmwrite(str(folder / f"{name}.mtx"), X)
    spec = {"M": "M.mtx", "K": "K.mtx", "joints": [{"law": "PolynomialJoint", "dofs": [0]}], **entries}
    (folder / "m.json").write_text(json.dumps(spec))
    return str(folder / "m.json")


def test_large_models_refuse_the_symbolic_route_clearly():
    big = cq.BrakeModel.embedded(n=500, coupling=1e4)
    with pytest.raises(CasquealerError, match="only up to"):
        cq.eigenvalues(big)


# -- the embedded brake module ------------------------------------------------------------------------------
def test_embedded_model_of_three_dofs_is_the_standalone_model():
    A_standalone = cq.BrakeModel.paper("polynomial").jacobian_at_equilibrium(kx=20.0, mu=0.5)
    A_embedded = cq.BrakeModel.embedded(n=3).jacobian_at_equilibrium(kx=20.0, mu=0.5)
    np.testing.assert_allclose(A_embedded, A_standalone, rtol=0, atol=1e-14)


def test_embedded_hopf_points_converge_to_the_standalone_ones_as_the_coupling_stiffens():
    # the flexible substructure's compliance 1/coupling perturbs the Hopf points by O(1/coupling):
    # the error must fall about tenfold per decade and be below 1e-3 at coupling 1e5
    errors = []
    for c in (1e3, 1e4, 1e5):
        hps = cq.hopf_points(cq.BrakeModel.embedded(n=10, coupling=c), "kx", (3, 40), n=101)
        assert len(hps) == 2
        errors.append(max(abs(hp.value - ref) for hp, ref in zip(hps, STANDALONE_HOPF)))
    assert errors[0] > errors[1] > errors[2]
    assert 5 < errors[0] / errors[1] < 20 and 5 < errors[1] / errors[2] < 20
    assert errors[2] < 1e-3


def test_sparse_and_dense_linear_stability_agree_on_the_critical_eigenvalues():
    model = cq.BrakeModel.embedded(n=40, coupling=1e4)
    dense = cq.eigenvalues(model, kx=20.0)
    cea = cq.complex_eigenvalues(model, band=(3.0, 7.0), kx=20.0)
    critical = dense[(dense.imag > 3.0) & (dense.imag < 7.0)]
    assert len(cea.modes) == len(critical) == 2
    np.testing.assert_allclose(np.sort_complex(cea.eigenvalues), np.sort_complex(critical), rtol=1e-10)
    assert [m.unstable for m in cea.modes] == [True, False]
    assert all(m.residual < 1e-10 for m in cea.modes)
    # Hopf points from the CEA equal those of the dense eigenvalues
    sparse_hps = cq.cea_hopf_points(model, "kx", (3, 40), band=(3.0, 7.0), n=12)
    dense_hps = cq.hopf_points(model, "kx", (3, 40))
    np.testing.assert_allclose([h.value for h in sparse_hps], [h.value for h in dense_hps], rtol=1e-9)
    np.testing.assert_allclose([h.omega for h in sparse_hps], [h.omega for h in dense_hps], rtol=1e-9)


# -- condensed HB -------------------------------------------------------------------------------------------------
def test_condensed_and_uncondensed_hb_give_the_same_branch():
    model = cq.BrakeModel.embedded(n=8, coupling=1e4)
    hp = cq.hopf_points(model, "kx", (3, 40))[0]
    opts = cq.ContinuationOptions(max_steps=400, progress=False, stability=False)
    branches = {c: cq.continuation(model, "kx", start=hp, method=cq.HarmonicBalance([1, 3], condense=c),
                                   bounds=(3, 40), options=opts) for c in (False, True)}
    full, cond = branches[False], branches[True]
    assert cond.meta["x_layout"].startswith("condensed")
    # the located folds (a turning point of each branch, found on its own points) agree to 1e-8
    np.testing.assert_allclose([f.value for f in cond.folds], [f.value for f in full.folds], rtol=1e-8)
    # every condensed point, with the structure recovered, solves the uncondensed balance to 1e-8
    E_full = cq.HarmonicBalance([1, 3], condense=False).bind(model, "kx")
    E_cond = cond.discretisation.bind(model, "kx")
    for x in cond.x[1:-1:5]:
        Q = E_cond.structure_coefficients(x)  # complex amplitudes of every DOF per harmonic
        coef = np.vstack([np.vstack([z.real, -z.imag]) for z in Q])
        m = model.with_params(kx=float(x[-1]))
        r, _ = E_full.balance_function()(coef.ravel(), x[-2], m.param_vector())
        assert np.max(np.abs(np.asarray(r))) < 1e-8 * np.max(np.abs(coef))
        # Newton on the uncondensed HB from the recovered orbit stays on it
        c, om, _ = cq.HarmonicBalance([1, 3], condense=False).bind(m, "kx").solve(coef.ravel(), float(x[-2]))
        np.testing.assert_allclose(c, coef.ravel(), rtol=0, atol=1e-8 * np.max(np.abs(coef)))
        assert abs(om - x[-2]) < 1e-8 * x[-2]


def test_condensed_hill_exponents_match_the_monodromy_of_the_full_model():
    # a point of the subcritical branch (unstable: one real multiplier > 1) and one past the fold
    model = cq.BrakeModel.embedded(n=6, coupling=1e4)
    hp = cq.hopf_points(model, "kx", (3, 40))[0]
    opts = cq.ContinuationOptions(max_steps=25, progress=False, stability=False)
    cond = cq.continuation(model, "kx", start=hp, method=cq.HarmonicBalance([1, 3, 5], condense=True),
                           bounds=(3, 40), options=opts)
    E = cond.discretisation.bind(model, "kx")
    from casquealer.periodic.hb.condensed_hill import condensed_hill_exponents
    from casquealer.periodic.hb.hill import hill_exponents_from_samples, hill_sample_count
    from casquealer.periodic.hb.monodromy import orbit_jacobians
    from casquealer.periodic.monodromy import floquet_multipliers

    for i in (5, len(cond.x) - 1):
        x = cond.x[i]
        m = model.with_params(kx=float(x[-1]))
        lam = condensed_hill_exponents(E, x, n_harmonics=11, k=6)
        # the dense Hill method of the full model (periodic/hb/hill.py) on the same orbit and the same
        # harmonics 0..11: the same truncated problem. Its physical exponents are chosen by the
        # eigenvector criterion, the condensed ones in the central strip; they may be different copies
        # (lambda + i k omega) of an exponent, which in a truncated problem agree to its truncation error
        # only (on the last point 7.6e-4 at H = 7, 2.7e-5 at H = 9, 6e-7 at H = 11): compare multipliers
        Q = E.structure_coefficients(x)
        coef = np.vstack([np.vstack([z.real, -z.imag]) for z in Q]).ravel()
        hb = cq.HarmonicBalance([1, 3, 5], condense=False).bind(m, "kx")
        n_hill = hill_sample_count(hb.n_time, 11)
        J = orbit_jacobians(hb, m, coef, float(x[-2]), m.param_vector(), np.arange(n_hill) / n_hill)
        mu_full = np.exp(hill_exponents_from_samples(J, float(x[-2]), 11) * 2 * np.pi / x[-2])
        for mu in np.exp(lam * 2 * np.pi / x[-2]):
            assert np.min(np.abs(mu_full - mu)) < 2e-6
    # near the Hopf point (small orbit, HB {1,3,5} exact to ~1e-9) they are the monodromy's exponents
    x = cond.x[5]
    T = 2 * np.pi / x[-2]
    ref = floquet_multipliers(E.orbit(x))  # the monodromy of the orbit, integrated (CVODES)
    mu_hill = np.exp(condensed_hill_exponents(E, x) * T)
    for mu in mu_hill:
        assert np.min(np.abs(ref.multipliers - mu)) < 1e-6
    dominant = ref.nontrivial[0]  # unstable: the subcritical branch before its fold
    assert abs(dominant) > 1 and np.min(np.abs(mu_hill[1:] - dominant)) < 1e-6


def test_whole_branch_of_a_model_above_the_symbolic_limit():
    # n = 300 > MatrixModel.symbolic_limit: the step guard that asks for a Hopf point where the orbit
    # passes through zero amplitude uses the CEA (the dense Hopf search needs the symbolic model and
    # stopped this branch before session 6); the branch runs over both folds back to the equilibrium
    model = cq.BrakeModel.embedded(n=300, coupling=1e4)
    hp = cq.cea_hopf_points(model, "kx", (7.5, 7.7), band=(3.0, 7.0), n=2)[0]
    br = cq.continuation(model, "kx", start=hp, method=cq.HarmonicBalance([1]), bounds=(3, 40),
                         options=cq.ContinuationOptions(max_steps=400, progress=False, stability=False))
    assert br.meta["stop_reason"].startswith("monitor: returned to the equilibrium")
    # the standalone module's folds (AUTO-07p: 7.0021587107, 32.996565024) to O(1 / coupling)
    assert [round(f.value, 4) for f in br.folds] == [7.0021, 32.9966]
    assert abs(br.folds[0].value - 7.0021587107) < 1e-4 and abs(br.folds[1].value - 32.996565024) < 1e-4
    standalone = cq.hopf_points(cq.BrakeModel.paper("polynomial"), "kx", (3.0, 40.0))
    assert br.special_points[-1].kind == "hopf" and abs(br.special_points[-1].value - standalone[1].value) < 1e-2


def test_cea_command_line(tmp_path, capsys):
    from casquealer.cli import main

    path = cq.BrakeModel.embedded(n=300, coupling=1e4).save(tmp_path / "m")
    assert main(["cea", path, "--band", "3", "7", "--set", "kx=20", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "2 modes, 1 unstable" in out and (tmp_path / "o" / "cea_modes.csv").is_file()
    assert main(["cea", str(tmp_path / "none.json")]) == 2
    assert main(["cea", path, "--set", "nope=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("casquealer: error:") for e in err)
