"""The compiled (numba) and the pure-Python (numpy) paths of the collocation kernels: the same
linear solves as scipy's sparse LU of the assembled matrix, the same determinant signs as an LU
factorisation, the same residuals and Jacobians, the same transfer matrices, and the same
branches, multipliers and special points (1e-12 relative) on the paper's kx family."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from literature_systems import lorenz

import casquealer as cq
from casquealer.core.errors import ParameterError
from casquealer.core.kernels import compiled_kernels, kernel_path
from casquealer.core.linear_solve import append_row, determinant_sign
from casquealer.periodic.collocation.equations import CollocationEquations

numba = pytest.importorskip("numba")


def collocation_problem(monkeypatch, path, model, ntst):
    """A collocation problem at the end of a short kx branch, its kernels on ``path``."""
    monkeypatch.setenv("CASQUEALER_KERNELS", path)
    hp = cq.hopf_points(model, "kx", (3, 40))[0]
    br = cq.continue_collocation(model, "kx", start=hp, ntst=ntst, ncol=4, bounds=(3, 40), progress=False,
                                 max_steps=15, stability=False)
    prob = CollocationEquations(model, ntst, 4, param="kx").problem()
    return prob, br.x[-1], br.datas[-1]


@pytest.mark.parametrize("ntst", [7, 40])
def test_condensed_solve_and_determinant_against_sparse_lu(monkeypatch, ntst):
    prob, x, d = collocation_problem(monkeypatch, "compiled", cq.BrakeModel.paper("polynomial"), ntst)
    cs = prob.condensed
    assert cs.compiled and kernel_path().startswith("compiled")
    check_against_sparse_lu(cs, prob.evaluate(x, d)[1], np.random.default_rng(1))


def test_intervals_the_lanes_cannot_take_are_reduced_with_pivoting(monkeypatch):
    """The kernel reduces the intervals side by side with an unpivoted LU; an interval whose K block
    is not the constant one (here interval 5's, scaled) goes through the pivoted reduction alone,
    and the solve still equals sparse LU."""
    prob, x, d = collocation_problem(monkeypatch, "compiled", cq.BrakeModel.paper("polynomial"), 40)
    cs = prob.condensed
    J = prob.evaluate(x, d)[1].copy()
    aug_src, aug_loc, aug_ptr = cs._kernel_indices[:3]
    mK, W = cs._kernel_kinematic[0].shape[0], cs.m * cs.n + cs.n + cs.k + 1
    i = 5
    loc, src = aug_loc[aug_ptr[i]:aug_ptr[i + 1]], aug_src[aug_ptr[i]:aug_ptr[i + 1]]
    in_block = (loc // W < mK) & (loc % W < mK) & (J.data[src] != 0)
    assert in_block.any()
    J.data[src[in_block]] *= 1.01
    check_against_sparse_lu(cs, J, np.random.default_rng(3))


def test_condensed_solve_of_blocks_too_large_for_the_lanes(monkeypatch):
    """A 16-DOF embedded brake (32 states): the kinematic elimination applies, but the blocks are
    too large for the lanes' work arrays, so the intervals are reduced one by one."""
    from casquealer.periodic.collocation import condensation_kernel as ck

    monkeypatch.setenv("CASQUEALER_KERNELS", "compiled")
    E = CollocationEquations(cq.BrakeModel.embedded(n=16), 6, 4, param="kx")
    prob = E.problem()
    cs = prob.condensed
    mn, n, k = cs.m * cs.n, cs.n, cs.k
    W = mn + n + k + 1
    assert cs._kernel_kinematic[0].shape[0] > 0 and 8 * ck.LANES * (mn * W + (n + k) * (W + n)) > ck.LANES_MAX_BYTES
    rng = np.random.default_rng(5)
    x = 1e-2 * rng.standard_normal(cs.ncol)
    x[E.n_y], x[-1] = 0.05, 8.0
    check_against_sparse_lu(cs, prob.evaluate(x, E.update_data(x))[1], rng)


def test_unpivoted_lanes_flag_a_small_pivot():
    """``lu_in_lanes`` solves each lane as numpy does and flags a lane whose pivot is below the
    threshold (it then needs the pivoted LU)."""
    from casquealer.periodic.collocation import condensation_kernel as ck

    ck.compiled_kernels()
    rng = np.random.default_rng(4)
    p, r, nl = 6, 3, 5
    M = rng.standard_normal((nl, p, p + r)) + 4 * np.eye(p, p + r)
    M[2, 0, 0] = 1e-3 * np.abs(M[2, 1:p, 0]).max()  # lane 2 needs a row exchange at the first step
    S = np.ascontiguousarray(np.moveaxis(M, 0, -1))
    ok = np.ones(ck.LANES, np.bool_)
    sg, f, mx = (np.empty(ck.LANES) for _ in range(3))
    ck.lu_in_lanes(S, p, nl, ok, sg, f, mx)
    assert list(ok[:nl]) == [True, True, False, True, True]
    for t in (0, 1, 3, 4):
        ref = np.linalg.solve(M[t, :, :p], M[t, :, p:])
        assert np.max(np.abs(S[:, p:, t] - ref)) <= 1e-12 * np.max(np.abs(ref))
        assert sg[t] == np.sign(np.linalg.det(M[t, :, :p]))


def check_against_sparse_lu(cs, J, rng):
    """Random bordered systems [J; row] dx = rhs: the compiled condensed solve equals scipy's sparse
    LU, and the determinant sign that of an LU factorisation."""
    for _ in range(3):
        row, rhs = rng.standard_normal(J.shape[1]), rng.standard_normal(J.shape[1])
        ref = spla.spsolve(sp.csc_matrix(append_row(J, row)), rhs)
        out = cs.solve(J.data, rhs, row)
        assert cs.last_monodromy is not None  # the compiled recursion ran, no fallback
        assert np.max(np.abs(out - ref)) <= 1e-10 * np.max(np.abs(ref))
        assert cs.determinant_sign(J.data, row) == determinant_sign(append_row(J, row))


def test_condensed_solve_without_kinematic_states(monkeypatch):
    """Lorenz: every state's right-hand side depends on the state itself, so there is no kinematic
    elimination and the compiled kernel factorises the whole inner block of each interval."""
    monkeypatch.setenv("CASQUEALER_KERNELS", "compiled")
    E = CollocationEquations(lorenz(), 9, 4, param="r")
    prob = E.problem()
    cs = prob.condensed
    assert cs.compiled and cs._kernel_kinematic[0].shape == (0, 0)
    rng = np.random.default_rng(2)
    x = rng.standard_normal(cs.ncol)
    x[E.n_y], x[-1] = 0.1, 28.0  # a short period (bounded transfer products) and r
    check_against_sparse_lu(cs, prob.evaluate(x, E.update_data(x))[1], rng)


def test_residual_jacobian_and_transfer_matrices_agree_between_paths(monkeypatch):
    m = cq.BrakeModel.paper("polynomial")
    fast, x, d = collocation_problem(monkeypatch, "compiled", m, 20)
    monkeypatch.setenv("CASQUEALER_KERNELS", "python")
    slow = CollocationEquations(cq.BrakeModel.paper("polynomial"), 20, 4, param="kx").problem()
    assert not slow.condensed.compiled and fast.condensed.compiled
    (r1, J1), (r2, J2) = fast.evaluate(x, d), slow.evaluate(x, d)
    assert np.array_equal(r1, r2) and np.array_equal(J1.data, J2.data)  # the same sums in the same order
    T1, T2 = fast.condensed.transfer_matrices(J1.data), slow.condensed.transfer_matrices(J2.data)
    assert np.max(np.abs(T1 - T2)) <= 1e-12 * np.max(np.abs(T2))


def test_branches_agree_between_paths(monkeypatch):
    """The whole Fig. 6 kx family at N = 20 on both paths: points, multipliers, special points."""
    runs = {}
    for path in ("python", "compiled"):
        monkeypatch.setenv("CASQUEALER_KERNELS", path)
        m = cq.BrakeModel.paper("polynomial")
        hp = cq.hopf_points(m, "kx", (3, 40))[0]
        runs[path] = cq.continue_collocation(m, "kx", start=hp, ntst=20, ncol=4, bounds=(3, 40), progress=False)
    a, b = runs["python"], runs["compiled"]
    assert len(a) == len(b)
    X, Y = np.array(a.x), np.array(b.x)
    assert np.max(np.abs(X - Y)) <= 1e-12 * np.max(np.abs(X))
    ma = np.array([np.sort(np.abs(q)) for q in a.multipliers])
    mb = np.array([np.sort(np.abs(q)) for q in b.multipliers])
    ok = np.isfinite(ma)
    assert np.array_equal(ok, np.isfinite(mb)) and np.max(np.abs(ma[ok] - mb[ok])) <= 1e-9
    assert [s.kind for s in a.special_points] == [s.kind for s in b.special_points]
    va, vb = (np.array([s.value for s in br.special_points]) for br in (a, b))
    assert np.max(np.abs(va - vb)) <= 1e-12 * np.max(np.abs(va))


def test_mesh_checks_agree_between_paths(monkeypatch):
    """The per-point mesh checks (error estimate, crowding of the equidistributed mesh, orbit size) as
    compiled loops and as numpy code, on graded meshes down to intervals of 1e-4 where the estimate's
    sum cancels to a few digits: the same values, bit for bit, and the same verdicts."""
    from casquealer.periodic.collocation import mesh as M
    from casquealer.periodic.collocation.scheme import collocation_table

    rng = np.random.default_rng(7)
    verdicts = set()
    for _ in range(300):
        N, m, n = int(rng.integers(3, 120)), int(rng.integers(2, 7)), int(rng.integers(1, 7))
        tab = collocation_table(m, "gauss")
        mesh = np.r_[0.0, np.sort(rng.random(N - 1) ** rng.uniform(0.3, 3.0)), 1.0]
        if np.any(np.diff(mesh) <= 1e-9):
            continue
        t = M.node_times(mesh, tab)
        Y = np.stack([rng.normal() * np.sin(2 * np.pi * (j + 1) * t + rng.random()) ** int(rng.integers(1, 9))
                      for j in range(n)], axis=-1)
        out = {}
        for path in ("python", "compiled"):
            monkeypatch.setenv("CASQUEALER_KERNELS", path)
            target = M.equidistributed_mesh(Y, mesh, tab)
            crowd = np.bincount(np.searchsorted(mesh, target[1:-1], side="right") - 1, minlength=N).max()
            out[path] = (M.derivative_estimate(Y, mesh, tab), M.mesh_too_coarse(Y, mesh, tab),
                         M.largest_node_range(Y.reshape(-1, n)), crowd)
        (d0, c0, r0, k0), (d1, c1, r1, _) = out["python"], out["compiled"]
        assert np.array_equal(d0, d1) and c0 == c1 == (k0 >= M.REMESH_CROWDING) and r0 == r1
        assert r0 == np.ptp(Y.reshape(-1, n), axis=0).max()
        verdicts.add(c0)
    assert verdicts == {True, False}


def test_point_functions_compiled_to_c_give_casadis_results(monkeypatch, tmp_path):
    """The collocation point function (f, df/dy, df/dkx of the brake model at K points) compiled with
    the C compiler (the default where one works) against CasADi's virtual machine: the same outputs
    bit for bit, the library built once into the cache folder and loaded from it the next time; with
    no compiler, or CASQUEALER_JIT=0, the virtual machine runs, and says so."""
    import casadi as ca

    from casquealer.core import evaluation

    if evaluation.c_compiler() is None:
        pytest.skip("no C compiler on this machine")
    monkeypatch.setenv("CASQUEALER_CACHE_DIR", str(tmp_path))
    m = cq.BrakeModel.paper("polynomial")
    f = m.rhs_expr
    outs = [f, ca.jacobian(f, m.y).nz[:], ca.densify(ca.jacobian(f, m.p[m.param_index("kx")]))]
    K = 24
    rng = np.random.default_rng(5)
    args = [rng.normal(size=(m.n_states, K)), m.param_vector()]
    vm = ca.Function("point", [m.y, m.p], outs).map(K)
    compiled = evaluation.jit_map(m.y, m.p, outs, K)
    assert compiled is not None and "compiled C" in evaluation.point_function_path()
    for a, b in zip(vm(*args), compiled(*args)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    libs = list((tmp_path / "point_functions").glob("cq_*.so"))
    assert len(libs) == 1
    stamp = libs[0].stat().st_mtime_ns
    assert evaluation.jit_map(m.y, m.p, outs, K) is not None and libs[0].stat().st_mtime_ns == stamp  # not rebuilt
    prob = CollocationEquations(cq.BrakeModel.paper("polynomial"), 11, 4, param="kx").problem()
    assert prob.condensed is not None and prob._asm.pe.jit  # the branches' evaluations use it
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    assert evaluation.jit_map(m.y, m.p, outs, K) is None and "no C compiler" in evaluation.point_function_path()
    monkeypatch.delenv("CC")
    monkeypatch.setenv("CASQUEALER_JIT", "0")
    assert not evaluation.jit_requested() and "CASQUEALER_JIT=0" in evaluation.point_function_path()


def test_kernel_choice_is_validated(monkeypatch):
    monkeypatch.setenv("CASQUEALER_KERNELS", "fastest")
    with pytest.raises(ParameterError, match="CASQUEALER_KERNELS"):
        compiled_kernels()
    monkeypatch.setenv("CASQUEALER_KERNELS", "python")
    assert kernel_path() == "pure-python (numpy)"
