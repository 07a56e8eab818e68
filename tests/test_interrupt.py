"""Ctrl-C stops a run within a second wherever it lands (in Python, in CasADi's CVODES), exit code
130, and leaves nothing that looks complete: no half-written study folder, a report that says it was
interrupted, no report of an earlier run beside the new results."""

import signal
import subprocess
import sys
import time

import pytest


@pytest.mark.parametrize("delay", [0.5, 2.0, 4.0, 7.0])
def test_sigint_at_several_moments(tmp_path, delay):
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.md").write_text("# an earlier, complete run\n")  # stale: must not survive
    proc = subprocess.Popen([sys.executable, "-m", "casquealer", "reproduce", "--quick", "--only", "fig02,fig04,fig06",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    if proc.poll() is not None:
        pytest.skip("the run finished before the interrupt")
    sent = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    out_text, err = proc.communicate(timeout=30)
    stopped = time.perf_counter() - sent
    if proc.returncode == 0 and "studies succeeded" in out_text:
        pytest.skip("the run had finished its work when the interrupt came (the interpreter was shutting down)")
    assert proc.returncode == 130, err
    assert stopped < 1.5, f"took {stopped:.2f} s to stop"
    assert "Traceback" not in err and "casquealer: interrupted" in err
    assert not list(out.glob(".*.partial")), "a half-written study folder was left"
    report = out / "report.md"
    studies = [f for f in out.iterdir() if f.is_dir()]
    for folder in studies:  # every study folder left is complete: its result file is there
        assert (folder / f"{folder.name}.json").is_file()
    if studies or (out / "summary.json").exists():  # this run wrote results: no earlier report beside them
        assert not report.exists() or "Interrupted" in report.read_text()
    else:  # interrupted before it started (importing): the folder is as it was
        assert report.read_text() == "# an earlier, complete run\n"


def test_an_interrupt_another_library_turned_into_an_error_still_ends_the_run_as_interrupted(monkeypatch, capsys,
                                                                                                tmp_path):
    """Ctrl-C that lands in code catching BaseException (matplotlib's rc validation at its floor version
    turns it into "ValueError: ... is not a valid cycler construction") ends the command as interrupted,
    exit code 130, not as a failure of the computation."""
    import os

    from casquealer import cli
    from casquealer.core import interrupt

    def converted(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C during the run
            time.sleep(1.0)
        except KeyboardInterrupt as exc:
            raise ValueError("not a valid cycler construction") from exc
        return 0

    monkeypatch.setattr(cli, "cmd_reproduce", converted)
    assert cli.main(["reproduce", "--quick", "--only", "fig02", "--out", str(tmp_path)]) == 130
    assert "casquealer: interrupted" in capsys.readouterr().err
    assert not interrupt.requested()  # answered: the library goes on in this process
