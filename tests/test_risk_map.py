"""Squeal-risk maps (cq.risk_map, casquealer map): classes against closed forms and the paper, the
same table serially and on Dask (a local cluster, a real scheduler with two worker processes, one of
them killed mid-map), resume after an interrupt, failed tasks, files."""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import casquealer as cq
from casquealer.analysis import risk_map as rm
from casquealer.cli import main
from casquealer.core.errors import CasquealerError, ParameterError
from casquealer.models.catalog import named_model

ROOT = Path(__file__).resolve().parent.parent


def same_cells(a: list[dict], b: list[dict]) -> bool:
    """Cell tables equal entry by entry (NaN equal to NaN)."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if x.keys() != y.keys():
            return False
        for k in x:
            if isinstance(x[k], float) and math.isnan(x[k]):
                if not (isinstance(y[k], float) and math.isnan(y[k])):
                    return False
            elif x[k] != y[k]:
                return False
    return True


def bautin():
    return named_model("bautin")


# -- classes and amplitudes against independent values --------------------------------------------
def test_bautin_map_matches_the_closed_form():
    # x'' - (mu + a x^2 - x^4) x' + x = 0: eigenvalues mu/2 +- i..., so linearly unstable iff mu > 0;
    # HB {1} (averaging) mu/2 + a r^2/8 - r^4/16 = 0: the stable cycle r^2 = a + sqrt(a^2 + 8 mu), which
    # exists for mu > -a^2/8 when a > 0 (the fold) -- hidden squeal for -a^2/8 < mu < 0
    res = cq.risk_map(bautin(), ("mu", -0.2, 0.1, 7), ("a", -0.5, 1.0, 4), scheduler="serial", starts=0,
                      progress=False)
    assert res.complete and len(res.cells) == 28
    for c in res.cells:
        mu, a = c["mu"], c["a"]
        assert c["max_real"] == pytest.approx(mu / 2, abs=1e-9)
        if abs(mu) < 1e-9 or abs(mu + a * a / 8) < 0.01:
            continue  # on the Hopf line or near the fold: either verdict is within the method's accuracy
        if mu > 0:
            expected = "linearly_unstable"
        elif a > 0 and mu > -a * a / 8:
            expected = "hidden_squeal"
        else:
            expected = "quiet"
        assert c["class"] == expected, c
        if mu > 0 or expected == "hidden_squeal":
            r = math.sqrt(a + math.sqrt(a * a + 8 * mu))
            assert c["amplitude"] == pytest.approx(r, rel=2e-3), c  # interpolated between branch points
            assert c["found_by"].startswith("HB from the Hopf point")
        else:
            assert math.isnan(c["amplitude"]) and c["n_stable_cycles"] == 0
    assert res.counts()["hidden_squeal"] >= 2


def test_polynomial_joint_cells_between_the_hopf_points_are_linearly_unstable(poly):
    # paper Sec. 3.1 (Fig. 6): Hopf points near kx = 7.6 and 32.3, linearly unstable between them; knl
    # does not enter the linearisation. With knl = 5 the branch from kx = 7.6 is subcritical, its fold
    # near kx = 7 (paper): at kx = 7.3 a stable cycle coexists with the stable equilibrium
    # (both folds lie inside the grid's range: no continuation beyond it, extend=0, keeps the test short)
    res = cq.risk_map(poly, ("kx", 5.3, 35.3, 16), ("knl", -5.0, 5.0, 2), scheduler="serial", starts=0,
                      extend=0.0, progress=False)
    for c in res.cells:
        if 7.6 + 0.1 < c["kx"] < 32.3 - 0.1:
            assert c["class"] == "linearly_unstable" and c["max_real"] > 0, c
        elif c["kx"] < 7.6 - 0.1 or c["kx"] > 32.3 + 0.1:
            assert c["max_real"] < 0 and c["class"] != "linearly_unstable", c
    assert res.cell(kx=7.3, knl=5.0)["class"] == "hidden_squeal"
    assert res.cell(kx=7.3, knl=-5.0)["class"] == "quiet"  # supercritical (Fig. 5a): no cycle below the Hopf point


def test_elasto_slip_cells_between_the_hopf_points_of_fig8a_are_linearly_unstable(elasto):
    # paper Fig. 8a (kx = 11): the equilibrium loses stability at a Hopf point "around" kt = 4 and regains
    # it at one "around" kt = 32 (the joint is stuck at the equilibrium: linear stability with kt)
    res = cq.risk_map(elasto, ("kx", 10.0, 12.0, 3), ("kt", 2.0, 50.0, 7), scheduler="serial", starts=0,
                      extend=0.0, progress=False)
    column = [c for c in res.cells if c["kx"] == 11.0]
    assert [c["kt"] for c in column] == [2.0, 10.0, 18.0, 26.0, 34.0, 42.0, 50.0]
    for c in column:
        if 4.5 < c["kt"] < 31.5:
            assert c["class"] == "linearly_unstable" and c["max_real"] > 0, c
        elif c["kt"] < 3.5 or c["kt"] > 32.5:
            assert c["max_real"] < 0 and c["class"] != "linearly_unstable", c


@pytest.mark.slow
def test_isola_cells_at_kt_60_are_hidden_squeal(elasto):
    # paper Fig. 10: at kt = 60 the equilibrium is linearly stable for kx in [3, 50], and an isola with a
    # stable large-amplitude part lies between folds near kx = 7 and kx = 33: found from the simulated
    # periodic states (no Hopf point to start from), with the default settings
    res = cq.risk_map(elasto, ("kx", 9.0, 31.0, 5), ("kt", 60.0, 60.0, 1), scheduler="serial", progress=False)
    for c in res.cells:
        assert c["max_real"] < 0
        assert c["class"] == "hidden_squeal", c
        assert c["amplitude"] > 1.0  # the stable half is the large one (mm)
    assert any("simulation" in c["found_by"] for c in res.cells)


# -- Dask ------------------------------------------------------------------------------------------
def test_serial_and_local_cluster_give_identical_tables():
    pytest.importorskip("distributed")
    kw = dict(starts=1, probes=1, progress=False)
    serial = cq.risk_map(bautin(), ("mu", -0.2, 0.1, 6), ("a", -0.5, 1.0, 6), scheduler="serial", **kw)
    local = cq.risk_map(bautin(), ("mu", -0.2, 0.1, 6), ("a", -0.5, 1.0, 6), scheduler="local", workers=2, **kw)
    assert len(serial.cells) == 36 and same_cells(serial.cells, local.cells)
    assert "local Dask cluster of 2" in local.meta["scheduler"]
    assert any("simulation" in c["found_by"] for c in serial.cells)


def test_without_dask_serial_works_and_the_others_name_the_extra(monkeypatch):
    for name in ("dask", "dask.distributed", "distributed"):
        monkeypatch.setitem(sys.modules, name, None)  # import fails as if not installed
    res = cq.risk_map(bautin(), ("mu", -0.1, 0.1, 3), ("a", 1.0, 1.0, 1), scheduler="serial", starts=0, progress=False)
    assert res.complete
    for scheduler in (None, "tcp://127.0.0.1:1"):
        with pytest.raises(CasquealerError, match=r"casquealer\[map\]"):
            cq.risk_map(bautin(), ("mu", -0.1, 0.1, 3), ("a", 1.0, 1.0, 1), scheduler=scheduler, progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    for p in procs:
        p.wait(timeout=30)


@pytest.fixture
def dask_cluster(tmp_path):
    """A Dask scheduler and two workers, each started by Dask's own command-line programs as separate
    processes (own process groups, killed whatever happens)."""
    pytest.importorskip("distributed")
    from dask.distributed import Client

    dask_cli = Path(sys.executable).parent / "dask"
    if not dask_cli.exists():
        pytest.skip("the dask command-line program is not installed beside this Python")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    log = (tmp_path / "dask.log").open("w")
    procs = []
    try:
        procs.append(subprocess.Popen([str(dask_cli), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT, env=env,
                                      start_new_session=True))
        for k in range(2):
            procs.append(subprocess.Popen([str(dask_cli), "worker", addr, "--nworkers", "1", "--nthreads", "1",
                                           "--no-dashboard", "--local-directory", str(tmp_path / f"w{k}")],
                                          stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True))
        deadline = time.time() + 60
        while True:
            try:
                with Client(addr, timeout=5) as client:
                    client.wait_for_workers(2, timeout=60)
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.5)
        yield addr, procs
    finally:
        _stop(procs)
        log.close()


def test_real_cluster_through_the_cli_survives_a_killed_worker(dask_cluster, tmp_path):
    addr, procs = dask_cluster
    problem = tmp_path / "bautin_map.py"
    problem.write_text("from casquealer.analysis.risk_map import MapProblem\n"
                       "from casquealer.models.catalog import named_model\n"
                       "MAP = MapProblem(named_model('bautin'), ('mu', -0.2, 0.1, 6), ('a', -0.5, 1.0, 8),\n"
                       "                 {'starts': 2, 'probes': 2})\n")
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    cli = subprocess.Popen([sys.executable, "-m", "casquealer", "map", str(problem), "--scheduler", addr,
                            "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                           start_new_session=True)
    try:
        state = out / "bautin_map.json"
        deadline = time.time() + 120
        while not (state.exists() and len(json.loads(state.read_text())["rows"]) >= 1):
            assert cli.poll() is None, cli.stdout.read()
            assert time.time() < deadline, "no row finished in 120 s"
            time.sleep(0.05)
        os.killpg(procs[1].pid, signal.SIGKILL)  # the first worker, in the middle of the map
        text, _ = cli.communicate(timeout=300)
    finally:
        _stop([cli])
    assert cli.returncode == 0, text
    assert f"on the Dask scheduler at {addr}" in text
    res = cq.RiskMap.load(state)
    assert res.complete and not res.failures()
    serial = cq.risk_map(bautin(), ("mu", -0.2, 0.1, 6), ("a", -0.5, 1.0, 8), scheduler="serial", starts=2, probes=2,
                         progress=False)
    assert same_cells(res.cells, serial.cells)
    for ext in ("csv", "png"):
        assert (out / f"bautin_map.{ext}").stat().st_size > 0


# -- resume, failures, files, input ----------------------------------------------------------------
def test_an_interrupted_map_resumes_without_recomputing(tmp_path, monkeypatch):
    grids = (("mu", -0.2, 0.1, 4), ("a", 0.0, 1.0, 3))
    whole = cq.risk_map(bautin(), *grids, scheduler="serial", starts=0, progress=False)
    real, calls = rm.map_row, []

    def interrupted(spec, j):
        if len(calls) == 1:
            raise KeyboardInterrupt
        calls.append(j)
        return real(spec, j)

    monkeypatch.setattr(rm, "map_row", interrupted)
    path = tmp_path / "map.json"
    with pytest.raises(KeyboardInterrupt):
        cq.risk_map(bautin(), *grids, scheduler="serial", starts=0, progress=False, path=path)
    assert sorted(json.loads(path.read_text())["rows"]) == ["0"]  # what finished is on disk
    calls.clear()

    def counted(spec, j):
        calls.append(j)
        return real(spec, j)

    monkeypatch.setattr(rm, "map_row", counted)
    lines = []
    res = cq.risk_map(bautin(), *grids, scheduler="serial", starts=0, progress=lines.append, path=path)
    assert calls == [1, 2]  # only the rows not yet on disk
    assert "1 of 3 rows already computed" in lines[0]
    assert same_cells(res.cells, whole.cells)
    with pytest.raises(CasquealerError, match="different map"):
        cq.risk_map(bautin(), *grids, scheduler="serial", starts=1, progress=False, path=path)


def test_a_failed_task_is_reported_and_the_map_still_written(tmp_path, monkeypatch):
    real = rm.map_row

    def failing(spec, j):
        if j == 1:
            raise RuntimeError("solver exploded")
        return real(spec, j)

    monkeypatch.setattr(rm, "map_row", failing)
    path = tmp_path / "map.json"
    res = cq.risk_map(bautin(), ("mu", -0.1, 0.1, 3), ("a", 0.0, 1.0, 3), scheduler="serial", starts=0,
                      progress=False, path=path)
    assert res.complete and res.counts()["failed"] == 3
    assert all(c["error"] == "task: RuntimeError: solver exploded" for c in res.failures())
    assert {c["j"] for c in res.failures()} == {1}
    assert len(cq.RiskMap.load(path).cells) == 9
    monkeypatch.setattr(rm, "map_row", real)  # a failed task is computed again on resume
    again = cq.risk_map(bautin(), ("mu", -0.1, 0.1, 3), ("a", 0.0, 1.0, 3), scheduler="serial", starts=0,
                        progress=False, path=path)
    assert not again.failures()


def test_save_load_table_and_plot(tmp_path):
    res = cq.risk_map(bautin(), ("mu", -0.2, 0.1, 4), ("a", 0.0, 1.0, 3), scheduler="serial", starts=0,
                      progress=False)
    back = cq.RiskMap.load(res.save(tmp_path / "m.json"))
    assert same_cells(back.cells, res.cells) and back.grid1 == res.grid1 and back.settings == res.settings
    assert back.model().param("a") == 1.0
    text = res.save(tmp_path / "m.csv").read_text().splitlines()
    assert text[0] == "mu,a,i,j,max_real,amplitude,n_stable_cycles,class,found_by,error" and len(text) == 13
    assert res.grid("class").shape == (3, 4)
    try:
        import pyarrow.parquet as pq
    except ImportError:
        pq = None
    if pq is not None:
        t = pq.read_table(res.save(tmp_path / "m.parquet"))
        assert t.num_rows == 12 and t.column("class").to_pylist() == [c["class"] for c in res.cells]
    res.plot(tmp_path / "m.png")
    assert (tmp_path / "m.png").stat().st_size > 10_000
    with pytest.raises(CasquealerError, match=".json file"):
        cq.RiskMap.load(tmp_path / "m.csv")


@pytest.mark.parametrize("grid1, grid2, kw, match", [
    (("mu", 0.1, -0.1, 3), ("a", 0, 1, 2), {}, "lo < hi"),
    (("mu", 0, 1, 0), ("a", 0, 1, 2), {}, "n must be"),
    (("mu", 0, 1), ("a", 0, 1, 2), {}, r"\(name, lo, hi, n\)"),
    (("mu", 0, 1, 3), ("mu", 0, 1, 2), {}, "two different"),
    (("nope", 0, 1, 3), ("a", 0, 1, 2), {}, "nope"),
    (("mu", 0, 1, 3), ("a", 0, 1, 2), {"scheduler": "threads"}, "tcp://"),
    (("mu", 0, 1, 3), ("a", 0, 1, 2), {"kind": "rms"}, "peak"),
    (("mu", 0, 1, 3), ("a", 0, 1, 2), {"dof": "y"}, "not a DOF"),
    (("mu", 0, 1, 3), ("a", 0, 1, 2), {"path": "map.csv"}, ".json"),
])
def test_bad_input_is_a_clear_error(grid1, grid2, kw, match):
    with pytest.raises(ParameterError, match=match):
        cq.risk_map(bautin(), grid1, grid2, progress=False, **kw)


def test_cli_map_serial(tmp_path, capsys):
    rc = main(["map", "--model", "bautin", "--p1", "mu", "-0.2", "0.1", "4", "--p2", "a", "0.5", "1.0", "2",
               "--scheduler", "serial", "--starts", "0", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "risk map mu x a: 4 x 2 cells" in out
    for ext in ("json", "csv", "png"):
        assert (tmp_path / f"risk_map.{ext}").stat().st_size > 0
    assert main(["map", "--scheduler", "serial", "--out", str(tmp_path)]) == 2  # neither a problem nor grids
    assert main(["map", "map_polynomial_kx_knl", "--model", "bautin", "--out", str(tmp_path)]) == 2


def test_import_casquealer_does_not_import_dask():
    code = ("import sys, casquealer as cq; cq.risk_map; "
            "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert out.strip() == "False"


def test_paper_map_problems_load():
    from casquealer.studies.study import load_map_problem, load_study

    for name, p2 in (("map_elasto_slip_kx_kt", "kt"), ("map_polynomial_kx_knl", "knl")):
        mp = load_map_problem(name)
        assert mp.grid1[0] == "kx" and mp.grid2[0] == p2 and mp.grid1[3] == mp.grid2[3] == 40
        assert load_study(name).paper is False
    kt = rm.Grid.parse(load_map_problem("map_elasto_slip_kx_kt").grid2).values
    assert np.min(np.abs(kt - 60.0)) < 1e-12  # Fig. 10's line kt = 60 is a row of the map
    with pytest.raises(CasquealerError, match="defines no MAP"):
        load_map_problem("fig02_eigenvalues")
