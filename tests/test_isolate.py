"""Isolated runs (wmr_cosim.engine.isolate, ``wmr-cosim run --isolate --timeout S``).

The faulty FMUs of tests/fmu_sources (``bad_fmus`` fixture) take their process down: BadCrash
with ``os._exit(3)``, a segmentation fault or ``abort()``, BadHang with an endless loop in
``do_step``. They only ever run in the child process of an isolated run; the test process
must survive, get a clear error, the rows computed before on disk, and no temporary folder
left behind.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.engine.isolate import IsolatedRunError, run_isolated
from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Constant
from wmr_cosim.errors import FMUError, WmrCosimError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture()
def private_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Point tempfile at an empty folder, so a test can see what is left behind."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


@pytest.fixture()
def system(helper_fmus):
    """``system(bad_fmu, csv, **parameters)``: an integrator (x = t) next to the faulty FMU."""

    def make(bad_fmu: Path, csv: Path | None, **parameters: float) -> CoSimulation:
        return _system(bad_fmu, helper_fmus["tst_integrator"], csv, parameters)

    return make


def _system(bad_fmu: Path, integrator: Path, csv: Path | None, parameters) -> CoSimulation:
    return CoSimulation(
        [
            InstanceSpec("bad", bad_fmu, parameters=parameters),
            InstanceSpec("integ", integrator),
        ],
        [],
        sources={"integ.u": Constant(1.0)},
        stop_time=2.0,
        base_step=0.1,
        output_csv=csv,
    )


def assert_prefix_of_the_grid(result: Result, before: float) -> None:
    """Rows 0.0, 0.1, ... up to some time before ``before``; x = t as computed."""
    n = len(result)
    assert n >= 2
    np.testing.assert_allclose(result["time"], np.arange(n) * 0.1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["integ.x"], result["time"], rtol=0, atol=1e-12)
    assert result["time"][-1] < before


@pytest.mark.parametrize(
    ("mode", "returncode", "words"),
    [
        (0, 3, "exited with status 3 without reporting a result"),
        (1, -11, "killed by SIGSEGV"),
        (2, -6, "killed by SIGABRT"),
    ],
)
def test_a_crashing_fmu_does_not_take_the_caller_down(
    bad_fmus, system, tmp_path, private_tmp, mode, returncode, words
):
    csv = tmp_path / "out" / "results.csv"
    with pytest.raises(IsolatedRunError) as info:
        run_isolated(system(bad_fmus["bad_crash"], csv, mode=mode, crash_time=0.5))
    err = info.value
    assert err.returncode == returncode and not err.timed_out
    message = str(err)
    assert words in message and str(csv) in message
    if mode != 0:  # a signal: faulthandler shows where (os._exit leaves no trace)
        assert "do_step" in message and "bad_crash.py" in message
        assert "instance 'bad'" in message
    # the rows flushed before the crash are in FILE (the first flush is after step 1)
    assert_prefix_of_the_grid(Result.from_csv(csv), before=0.6)
    assert err.result is not None and len(err.result) == len(Result.from_csv(csv))
    assert not csv.with_name("results.csv.partial").exists()
    assert list(private_tmp.iterdir()) == []  # child's extraction folders removed too


def test_rows_are_flushed_while_running_so_a_late_crash_keeps_most_of_them(
    bad_fmus, system, tmp_path, private_tmp
):
    # 15 steps of 0.1 s of wall time each, then a segfault: the master flushes every second,
    # so about the first second of rows must have reached the disk.
    csv = tmp_path / "results.csv"
    sim = system(bad_fmus["bad_crash"], csv, mode=1, crash_time=1.5, step_sleep=0.1)
    with pytest.raises(IsolatedRunError, match="SIGSEGV"):
        run_isolated(sim)
    saved = Result.from_csv(csv)
    assert_prefix_of_the_grid(saved, before=1.55)
    assert len(saved) >= 6  # rows up to t >= 0.5: flushed after ~1 s of wall time
    assert list(private_tmp.iterdir()) == []


def test_a_hanging_fmu_is_killed_after_the_timeout(bad_fmus, system, tmp_path, private_tmp):
    csv = tmp_path / "results.csv"
    started = time.monotonic()
    with pytest.raises(IsolatedRunError) as info:
        run_isolated(system(bad_fmus["bad_hang"], csv, hang_time=0.5), timeout=2.0)
    elapsed = time.monotonic() - started
    err = info.value
    assert err.timed_out and err.returncode == -9
    assert 2.0 <= elapsed < 60.0  # bounded; the upper end is no speed test (a loaded CI)
    message = str(err)
    assert "did not finish within the timeout of 2 s" in message
    # the stack the child was in when stopped: the FMU's endless loop in do_step
    assert "do_step" in message and "bad_hang.py" in message and "instance 'bad'" in message
    assert_prefix_of_the_grid(Result.from_csv(csv), before=0.6)
    assert list(private_tmp.iterdir()) == []


def test_an_fmu_error_in_the_child_is_raised_unchanged_with_the_partial_result(
    helper_fmus, tmp_path, private_tmp
):
    csv = tmp_path / "results.csv"
    sim = CoSimulation(
        [InstanceSpec("fail", helper_fmus["tst_fail"], parameters={"mode": 0, "label": "L9"})],
        [],
        stop_time=1.0,
        base_step=0.1,
        output_csv=csv,
    )
    with pytest.raises(FMUError) as info:
        run_isolated(sim, timeout=60)
    err = info.value
    assert (err.instance, err.call, err.status) == ("fail", "fmi2DoStep", "fatal")
    assert err.time == pytest.approx(0.5)
    assert "L9: boom" in str(err) and str(csv) in str(err)
    np.testing.assert_array_equal(err.result["time"], Result.from_csv(csv)["time"])
    assert err.result["time"][-1] == pytest.approx(0.5)
    assert list(private_tmp.iterdir()) == []


def test_an_isolated_run_gives_bit_identical_results(helper_fmus, tmp_path, private_tmp):
    def sim(csv: Path) -> CoSimulation:
        return CoSimulation(
            [
                InstanceSpec("a", helper_fmus["tst_integrator"], parameters={"x0": 1.0}),
                InstanceSpec("b", helper_fmus["tst_integrator"], parameters={"k": -1.0}),
            ],
            [Connection("b.x", "a.u"), Connection("a.x", "b.u")],
            stop_time=3.0,
            base_step=0.1,
            output_csv=csv,
        )

    isolated = run_isolated(sim(tmp_path / "iso.csv"), timeout=60)
    direct = sim(tmp_path / "direct.csv").run()
    np.testing.assert_array_equal(isolated.data, direct.data)
    assert (tmp_path / "iso.csv").read_bytes() == (tmp_path / "direct.csv").read_bytes()
    assert list(private_tmp.iterdir()) == []


def test_bad_input_is_reported_before_any_child_starts(helper_fmus, tmp_path):
    sim = CoSimulation(
        [InstanceSpec("integ", helper_fmus["tst_integrator"], parameters={"kk": 1.0})],
        [],
        stop_time=1.0,
        base_step=0.1,
    )
    with pytest.raises(WmrCosimError, match="integ.kk"):
        run_isolated(sim)
    lam = CoSimulation(
        [InstanceSpec("integ", helper_fmus["tst_integrator"])],
        [],
        sources={"integ.u": lambda t: math.sin(t)},
        stop_time=1.0,
        base_step=0.1,
    )
    with pytest.raises(WmrCosimError, match="not picklable"):
        run_isolated(lam)
    with pytest.raises(WmrCosimError, match="positive number of seconds"):
        run_isolated(lam, timeout=0)


# --- the command line -------------------------------------------------------------------------


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


def scenario_file(tmp_path: Path, fmu: Path, parameters: str) -> Path:
    path = tmp_path / "faulty.toml"
    path.write_text(
        "[scenario]\nstop_time = 2.0\nbase_step = 0.1\n\n"
        f'[instances.bad]\nfmu = "{fmu}"\n[instances.bad.parameters]\n{parameters}\n'
    )
    return path


def test_cli_isolate_reports_a_segfault_and_keeps_the_rows(bad_fmus, tmp_path):
    toml = scenario_file(tmp_path, bad_fmus["bad_crash"], "mode = 1\ncrash_time = 0.5")
    out = tmp_path / "out"
    proc = cli("run", str(toml), "--isolate", "--out", str(out), "-q", "--no-plot")
    assert proc.returncode == 2, proc.stderr
    assert "killed by SIGSEGV" in proc.stderr and "instance 'bad'" in proc.stderr
    assert "Traceback" not in proc.stderr
    rows = Result.from_csv(out / "results.csv")
    assert rows["time"][0] == 0.0 and rows["time"][-1] < 0.55


def test_cli_timeout_stops_a_hanging_fmu(bad_fmus, tmp_path):
    toml = scenario_file(tmp_path, bad_fmus["bad_hang"], "hang_time = 0.3")
    out = tmp_path / "out"
    started = time.monotonic()
    proc = cli("run", str(toml), "--timeout", "2", "--out", str(out), "-q", "--no-plot")
    assert time.monotonic() - started < 30
    assert proc.returncode == 2, proc.stderr
    assert "did not finish within the timeout of 2 s" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert Result.from_csv(out / "results.csv")["time"][-1] < 0.35
