"""CLI smoke tests that check the numbers printed and the files written."""

import re

import pytest

from casquealer.cli import main


def test_stability_prints_hopf_points(tmp_path, capsys):
    rc = main(["stability", "--param", "kx", "--range", "3", "40", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    values = [float(v) for v in re.findall(r"Hopf point kx = ([0-9.]+)", out)]
    assert len(values) == 2 and abs(values[0] - 7.6088) < 1e-3 and abs(values[1] - 32.3340) < 1e-3
    assert (tmp_path / "stability.png").stat().st_size > 10_000
    assert "kx,re0,im0" in (tmp_path / "stability_eigenvalues.csv").read_text()


def test_stability_no_hopf_point(tmp_path, capsys):
    rc = main(["stability", "--model", "elasto-slip", "--set", "kt=60", "--param", "kx", "--range", "3", "50",
               "--out", str(tmp_path)])
    assert rc == 0
    assert "no Hopf point for kx" in capsys.readouterr().out


def test_hopf_curve_cli(tmp_path, capsys):
    rc = main(["hopf-curve", "--values", "0.65", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    m = re.search(r"kx in \[([0-9.]+), ([0-9.]+)\]", out)
    # at mu = 0.65 the k_lin range includes 10 where the curve crosses kx = 7.6 and 32.3
    assert float(m.group(1)) < 7.6 and float(m.group(2)) > 32.3
    assert (tmp_path / "hopf_curves.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv, msg", [
    (["stability", "--set", "foo=1"], "unknown parameter 'foo'"),
    (["stability", "--set", "M=-1"], "must be positive"),
    (["stability", "--set", "kx"], "NAME=VALUE"),
    (["stability", "--set", "kx=abc"], "not a number"),
    (["stability", "--range", "1", "1"], "no points"),
    (["stability", "--param", "bogus"], "unknown parameter"),
    (["reproduce", "--only", "fig99"], "unknown study"),
    (["run", "no_such_problem.py"], "no problem file"),
])
def test_bad_input_exit_2_one_line(tmp_path, capsys, argv, msg):
    rc = main(argv + (["--out", str(tmp_path)] if argv[0] != "reproduce" and argv[0] != "run" else []))
    err = capsys.readouterr().err
    assert rc == 2
    assert msg in err and err.count("\n") == 1 and "Traceback" not in err


def test_reproduce_quick_linear_studies(tmp_path, capsys):
    rc = main(["reproduce", "--quick", "--only", "fig02,fig03", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    assert "OFF" not in out
    for name in ("fig02/fig02.png", "fig02/fig02.pdf", "fig03/fig03.png", "fig02/fig02.json"):
        assert (tmp_path / name).stat().st_size > 1000
    report = (tmp_path / "report.md").read_text()
    row = [ln for ln in report.splitlines() if "mu_HP" in ln][0]
    assert "| 0.45 | 0.450193 |" in row and "| yes |" in row
    assert "fig02/fig02.png" in report
    assert "data:image/png;base64," in (tmp_path / "report.html").read_text()


def test_branch_cli_writes_branch_with_folds(tmp_path, capsys):
    rc = main(["branch", "--param", "kx", "--range", "3", "40", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    folds = sorted(float(v) for v in re.findall(r"fold at kx = ([0-9.]+)", out))
    assert len(folds) == 2 and abs(folds[0] - 7.0) < 0.5 and abs(folds[1] - 33.0) < 0.5
    assert "lies on a branch already computed" in out  # the branch from HP 0 ends at HP 1
    import casquealer as cq
    br = cq.Branch.load(tmp_path / "branch_0.json")
    assert len(br.folds) == 2
    assert (tmp_path / "branch.png").stat().st_size > 10_000
