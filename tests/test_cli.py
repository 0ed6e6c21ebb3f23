"""The wmr-cosim command as a user runs it: exit status, files written, clear errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from wmr_cosim.engine.results import Result

ROOT = Path(__file__).resolve().parent.parent
FIG3 = ROOT / "scenarios" / "paper_fig3.toml"


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        timeout=600,
    )


def test_run_writes_results_plots_and_summary(tmp_path):
    proc = cli("run", str(FIG3), "--out", str(tmp_path), "-q")
    assert proc.returncode == 0, proc.stderr
    result = Result.from_csv(tmp_path / "results.csv")
    assert result.names[0] == "time"
    assert "plant.omega_steer" in result.names and "motor.omega_steer_model" in result.names
    assert result["time"][-1] == 0.3
    assert (tmp_path / "paper_fig3_velocity_loop.png").stat().st_size > 10_000
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "peak_abs_alpha" in summary and "wall_time_s" not in summary  # results only
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["real_time_factor"] > 0 and timing["wall_time_s"] > 0


def test_default_run_is_fig4_and_set_overrides_apply(tmp_path):
    proc = cli("run", "--out", str(tmp_path), "--set", "plant.y0=0.1", "--no-plot")
    assert proc.returncode == 0, proc.stderr
    result = Result.from_csv(tmp_path / "results.csv")
    assert result["plant.y"][0] == 0.1
    assert result["time"][-1] == 20.0
    assert "max_abs_e_y_minus_eq12" in proc.stdout and "real_time_factor" in proc.stdout
    assert not list(tmp_path.glob("*.png"))


def test_unknown_override_is_rejected_clearly(tmp_path):
    proc = cli("run", str(FIG3), "--out", str(tmp_path), "--set", "plant.no_such_thing=1", "-q")
    assert proc.returncode == 2
    assert "no_such_thing" in proc.stderr and "plant" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = cli("run", str(FIG3), "--out", str(tmp_path), "--set", "robot.k=1", "-q")
    assert proc.returncode == 2 and "robot.k" in proc.stderr and "Traceback" not in proc.stderr


def test_bad_scenario_file_is_named(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nstop_time = 1.0\nbase_step = 0.001\nspeed = 3\n")
    proc = cli("run", str(bad), "--out", str(tmp_path / "out"), "-q")
    assert proc.returncode == 2
    assert "bad.toml" in proc.stderr and "speed" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_info_shows_execution_order():
    proc = cli("info", str(ROOT / "scenarios" / "paper_fig4.toml"))
    assert proc.returncode == 0, proc.stderr
    order_line = next(line for line in proc.stdout.splitlines() if "execution order" in line)
    order = order_line.split(":", 1)[1].strip().split(" -> ")
    # the plant has no direct feedthrough, so Gauss-Seidel steps it first; the path
    # controller feeds the motor loop, which feeds the plant
    assert order == ["plant", "path", "motor"]
    assert "step 0.01 s" in proc.stdout  # the path loop runs at 10 ms


def test_validate_is_clean():
    from wmr_cosim.build import COMPONENTS
    from wmr_cosim.build.native import NATIVE_SPECS, find_compiler

    proc = cli("validate")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # every component in both Python editions (FMI 2.0 and FMI 3.0), and the native FMI 2.0
    # and 3.0 editions of the three paper components where a C compiler is found
    native = len(NATIVE_SPECS) if find_compiler() else 0
    assert proc.stdout.count("no problems found") == 2 * len(COMPONENTS) + 2 * native >= 6
    assert proc.stdout.count("/fmi3/") == len(COMPONENTS) + native


def test_monolithic_run(tmp_path):
    proc = cli("run", str(FIG3), "--out", str(tmp_path), "--monolithic", "--no-plot", "-q")
    assert proc.returncode == 0, proc.stderr
    result = Result.from_csv(tmp_path / "results.csv")
    step = 0.5
    after = result["time"] > 0.2
    # 150 ms after the step the loop has settled on its reference (eq. (8) ~ e^-4.5 away)
    assert np.all(np.abs(result["plant.omega_steer"][after] - step) < 0.02 * step)
