"""The CLI as users of ``fmpy simulate`` and ``cosim run`` expect it (issue 19).

One FMU run and described directly, the time and output options, ``--version`` and
``python -m wmr_cosim``, no progress bar into a file, quiet on a closed pipe, real-time pacing,
the exit statuses, a truthful message after a failure, deterministic ``summary.json``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from wmr_cosim import __version__
from wmr_cosim.engine.results import Result

ROOT = Path(__file__).resolve().parent.parent
FIG3 = ROOT / "scenarios" / "paper_fig3.toml"
FIG4 = ROOT / "scenarios" / "paper_fig4.toml"


def wmr(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``python -m wmr_cosim ARGS`` with stdout and stderr captured (so not terminals)."""
    return subprocess.run(
        [sys.executable, "-m", "wmr_cosim", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        timeout=600,
    )


def test_version_and_python_dash_m():
    proc = wmr("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"wmr-cosim {__version__}"


def test_run_one_fmu_with_its_default_experiment_ends_where_it_asks(stair_fmu, tmp_path):
    proc = wmr("run", str(stair_fmu), "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert lines[0] == "time,tst_stair.y,tst_stair.counter,tst_stair.odd,tst_stair.phase"
    assert lines[-1].split(",")[2:] == ["9", "1", "2"]  # integers, at the requested t = 0.9
    assert Result.from_csv(tmp_path / "results.csv")["time"][-1] == pytest.approx(0.9)
    assert "ended early: instance 'tst_stair' asked to end the simulation at t=0.9" in proc.stdout
    units = json.loads((tmp_path / "results.units.json").read_text())
    assert units["time"] == "s" and units["tst_stair.y"] == "s"
    # stderr is a pipe here: no progress bar
    assert "step/s" not in proc.stderr and "co-simulation:" not in proc.stderr


def test_run_time_and_output_options(stair_fmu, tmp_path):
    proc = wmr(
        "run", str(stair_fmu), "--out", str(tmp_path), "--start-time", "0.2",
        "--stop-time", "0.6", "--step-size", "0.05", "--output-interval", "0.1",
        "--output-variables", "counter", "y", "--set", "tst_stair.may_terminate=false",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = Result.from_csv(tmp_path / "results.csv")
    assert result.names == ["time", "tst_stair.counter", "tst_stair.y"]
    assert list(result["time"]) == pytest.approx([0.2, 0.3, 0.4, 0.5, 0.6])
    assert list(result["tst_stair.counter"]) == [0, 2, 4, 6, 8]  # steps of 0.05 s


def test_info_on_one_fmu_lists_variables_units_and_capabilities(stair_fmu):
    proc = wmr("info", str(stair_fmu))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "tst_stair (FMI 2.0)" in out and "interfaces: co-simulation" in out
    assert "capabilities: variable communication step size" in out
    counter = next(line.split() for line in out.splitlines() if line.split()[:1] == ["counter"])
    assert counter[:4] == ["counter", "output", "discrete", "Integer"]
    stop_at = next(line.split() for line in out.splitlines() if line.split()[:1] == ["stop_at"])
    assert stop_at[:6] == ["stop_at", "parameter", "fixed", "Real", "s", "0.9"]
    assert "Enumeration:Phase" in out


def test_info_into_a_closed_pipe_ends_quietly():
    proc = subprocess.run(
        f"{sys.executable} -m wmr_cosim info {FIG4} | head -n 1",
        shell=True,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert proc.returncode == 0
    assert proc.stdout.startswith("scenario paper_fig4")
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("build", "NoSuchComponent"),
        ("validate", "no_such_file.fmu"),
        ("host-env", "--system", "Darwin"),
        ("run", "no_such_scenario.toml"),
        ("info", "no_such.fmu"),
    ],
)
def test_user_errors_exit_2_without_traceback(args, tmp_path):
    proc = wmr(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr


def _failing_scenario(tmp_path: Path, fmu: Path, mode: int) -> Path:
    toml = tmp_path / "failing.toml"
    toml.write_text(
        '[scenario]\nname = "failing"\nstop_time = 1.0\nbase_step = 0.1\n'
        f'[instances.fail]\nfmu = "{fmu}"\n[instances.fail.parameters]\nmode = {mode}\n'
    )
    return toml


def test_message_after_a_failure_says_what_is_true(helper_fmus, tmp_path):
    toml = _failing_scenario(tmp_path, helper_fmus["tst_fail"], mode=2)  # fails in init
    out = tmp_path / "out"
    proc = wmr("run", str(toml), "--out", str(out), "--no-plot")
    assert proc.returncode == 2
    assert f"no rows were computed; {out / 'results.csv'} was not written" in proc.stderr
    assert "results up to the failure" not in proc.stderr
    (out / "results.csv").write_text("time,old\n0.0,1.0\n")
    proc = wmr("run", str(toml), "--out", str(out), "--no-plot")
    assert proc.returncode == 2
    # issue 18: the earlier run's file is set aside, never left to look like this run's
    assert f"the earlier run's results are in {out / 'previous' / 'results.csv'}" in proc.stderr
    assert not (out / "results.csv").exists()
    assert (out / "previous" / "results.csv").read_text() == "time,old\n0.0,1.0\n"
    toml = _failing_scenario(tmp_path, helper_fmus["tst_fail"], mode=0)  # fails at t = 0.5
    proc = wmr("run", str(toml), "--out", str(out), "--no-plot")
    assert proc.returncode == 2
    assert f"rows computed up to t=0.5 were saved to {out / 'results.csv'}" in proc.stderr
    assert len(Result.from_csv(out / "results.csv")) == 6


def test_summary_is_identical_for_identical_runs_and_timing_is_apart(tmp_path):
    summaries = []
    for k in range(2):
        proc = wmr("run", str(FIG3), "--out", str(tmp_path / str(k)), "--no-plot", "-q")
        assert proc.returncode == 0, proc.stderr
        summaries.append((tmp_path / str(k) / "summary.json").read_text())
        timing = json.loads((tmp_path / str(k) / "timing.json").read_text())
        assert set(timing) == {"wall_time_s", "real_time_factor"}
    assert summaries[0] == summaries[1]
    assert "final_e_x" not in summaries[0]


def test_no_progress_keeps_the_summary(stair_fmu, tmp_path):
    proc = wmr("run", str(stair_fmu), "--out", str(tmp_path), "--no-progress")
    assert proc.returncode == 0, proc.stderr
    assert "results:" in proc.stdout


def test_real_time_paces_the_run_against_the_wall_clock(stair_fmu, tmp_path):
    # 0.4 s simulated at 2 x real time takes at least 0.2 s of wall time
    proc = wmr(
        "run", str(stair_fmu), "--out", str(tmp_path), "--stop-time", "0.4",
        "--set", "tst_stair.may_terminate=false", "--real-time", "2",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["wall_time_s"] >= 0.2
    assert timing["real_time_factor"] <= 2.0 + 1e-9


def test_real_time_warns_once_when_the_run_falls_behind(bad_fmus, caplog):
    import logging

    from wmr_cosim.engine.master import CoSimulation, InstanceSpec

    # each step sleeps 0.05 s of wall time but covers 0.1 s at 10 x real time (0.01 s)
    slow = InstanceSpec(
        "slow", bad_fmus["bad_crash"], parameters={"crash_time": 99.0, "step_sleep": 0.05}
    )
    sim = CoSimulation([slow], [], stop_time=0.5, base_step=0.1, real_time=10.0)
    with caplog.at_level(logging.WARNING, logger="wmr_cosim"):
        sim.run()
    behind = [r.getMessage() for r in caplog.records if "fell behind" in r.getMessage()]
    assert len(behind) == 1 and "10 x real time" in behind[0]
    assert any("largest lag" in r.getMessage() for r in caplog.records)
