"""Issue 18, item 6: SIGINT and SIGTERM handled the same way everywhere (130/143, rows kept,
temporary folders removed, children ended).

Deterministic: the run blocks in TstGate's do_step on a FIFO this test controls, the signal is
sent while it is blocked, and only then is the gate opened (or never, for a run that must be
killed). No sleeps, no "wait and hope".
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from wmr_cosim.engine.results import Result


def _scenario(folder: Path, fmu: Path, gate: Path, stop_time: float = 1.0) -> Path:
    path = folder / "gated.toml"
    path.write_text(
        f"[scenario]\nname = 'gated'\nstop_time = {stop_time}\nbase_step = 0.01\n"
        f"[instances.g]\nfmu = '{fmu}'\n"
        f"[instances.g.parameters]\ngate = '{gate}'\ngate_time = 0.5\n"
    )
    return path


def _fifos(folder: Path) -> Path:
    gate = folder / "gate"
    os.mkfifo(gate)
    os.mkfifo(f"{gate}.ready")
    return gate


def _blocking(action, proc: subprocess.Popen) -> None:
    """Run a FIFO open that blocks until the FMU takes part; give up if ``proc`` has ended.

    The open runs in a helper thread (left blocked if the process died: the code under test
    failed, and the test must fail rather than hang).
    """
    worker = threading.Thread(target=action, daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(0.5)
        if proc.poll() is not None:
            return


def _wait_ready(gate: Path, proc: subprocess.Popen) -> int:
    """Block until the gated step has begun; returns the pid of the process running the FMU."""
    got: list[str] = []

    def read() -> None:
        with open(f"{gate}.ready") as fh:
            got.append(fh.read())

    _blocking(read, proc)
    assert got, proc.communicate()
    return int(got[0])


def _open_gate(gate: Path, proc: subprocess.Popen) -> None:
    def open_and_close() -> None:
        with open(gate, "w"):
            pass

    _blocking(open_and_close, proc)


def _start(args: list[str], cwd: Path, tmp: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "wmr_cosim.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env={**os.environ, "TMPDIR": str(tmp)},
    )


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_an_in_process_run_cleanly(tmp_path, helper_fmus, signum, status):
    gate = _fifos(tmp_path)
    scenario = _scenario(tmp_path, helper_fmus["tst_gate"], gate)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = tmp_path / "out"
    proc = _start(["run", str(scenario), "--out", str(out), "-q", "--no-plot"], tmp_path, tmp)
    _wait_ready(gate, proc)  # blocked in do_step at t = 0.5
    proc.send_signal(signum)
    _open_gate(gate, proc)  # the FMU returns; the master stops after this step
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert "Traceback" not in err and "fatal" not in err
    assert signal.Signals(signum).name in err
    kept = Result.from_csv(out / "results.csv")  # the rows up to the signal
    assert 0.5 <= kept.time[-1] < 1.0
    assert list(tmp.iterdir()) == []  # the extraction folder is gone


def test_sigterm_to_an_isolating_parent_ends_the_child_too(tmp_path, helper_fmus):
    gate = _fifos(tmp_path)
    scenario = _scenario(tmp_path, helper_fmus["tst_gate"], gate)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    args = ["run", str(scenario), "--isolate", "--out", str(tmp_path / "out"), "-q", "--no-plot"]
    proc = _start(args, tmp_path, tmp)
    child = _wait_ready(gate, proc)
    assert child != proc.pid
    child_ended = False
    try:
        proc.send_signal(signal.SIGTERM)  # the gate stays shut: the child cannot finish itself
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # before the fix: the parent died, and the child,
            os.kill(child, signal.SIGKILL)  # blocked on the gate, held its pipes
            child_ended = True
            _, err = proc.communicate()
        assert proc.returncode == 143, err
        with pytest.raises(ProcessLookupError):  # before the fix it stayed, blocked for ever
            os.kill(child, 0)
        child_ended = True
        assert list(tmp.iterdir()) == []
    finally:
        if not child_ended:  # the test failed: do not leave our grandchild blocked for ever
            os.kill(child, signal.SIGKILL)
