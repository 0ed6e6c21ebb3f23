"""``wmr-cosim compare`` and :mod:`wmr_cosim.studies.compare`: variants, table, plots, errors."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from wmr_cosim.cli import main as cli_main
from wmr_cosim.errors import ScenarioError
from wmr_cosim.robot.metrics import METRICS
from wmr_cosim.studies.compare import COLUMNS, Variant, compare, parse_swap

REPO = Path(__file__).resolve().parent.parent
FIG4 = REPO / "scenarios" / "paper_fig4.toml"
CIRCLE = REPO / "scenarios" / "circle.toml"


def read_table(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_cli_compare_writes_table_plots_and_results(tmp_path, built_fmus, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", str(FIG4), "--swap", "motor=PIMotorControl"]
    argv += ["--swap", "loopgain:motor=PIMotorControl,motor.gain_mode=1"]
    argv += ["--stop-time", "2", "--out", str(out)]
    assert cli_main(argv) == 0
    rows = read_table(out / "comparison.csv")
    assert [r["label"] for r in rows] == ["base", "PIMotorControl", "loopgain"]
    assert [r["status"] for r in rows] == ["ok"] * 3
    # every metric of wmr_cosim.robot.metrics is a column, plus the inner-loop ones
    for name in (*METRICS, "max_speed_error", "max_drive_model_error", "max_dev_eq12"):
        assert name in rows[0], name
        if name != "settling_time":  # not settled within 2 s: NaN
            assert math.isfinite(float(rows[0][name])), name
    assert math.isnan(float(rows[0]["settling_time"]))
    assert rows[2]["variant"] == "motor=PIMotorControl, motor.gain_mode=1"
    md = (out / "comparison.md").read_text()
    assert "| variant | rms_cross_track [m] |" in md
    assert "motor (PIMotorControl) has no ka: the scenario's values dropped" in md
    for kind in ("cross_track", "trajectory", "steering", "speed"):
        assert (out / f"compare_{kind}.png").stat().st_size > 10_000
    for label in ("base", "PIMotorControl", "loopgain"):
        assert (out / label / "results.csv").is_file()
    printed = capsys.readouterr().out
    assert "max_cross_track [m]" in printed and "PIMotorControl" in printed


def test_set_applies_to_every_run_and_is_dropped_where_unknown(tmp_path, built_fmus):
    table = compare(
        CIRCLE,
        {"pp": Variant(swap={"path": "PurePursuit"}, params={"path.lookahead_time": 1.0})},
        params={"path.k": 1.5, "path.v_cruise": 0.2},
        stop_time=2.0,
        plot=False,
    )
    base, pp = table.runs
    assert base.scenario.instances["path"].parameters["k"] == 1.5
    assert "k" not in pp.scenario.instances["path"].parameters
    assert pp.scenario.instances["path"].parameters["v_cruise"] == 0.2  # PurePursuit has it
    assert pp.scenario.instances["path"].parameters["path_type"] == 1  # the same circle
    assert pp.notes == ["path (PurePursuit) has no k: the scenario's values dropped"]
    assert base.result["path.v_ref"][-1] == pp.result["path.v_ref"][-1] == 0.2
    rows = table.rows()
    assert set(table.columns) <= set(COLUMNS) and "max_dev_eq12" not in table.columns
    assert rows[1]["label"] == "pp" and rows[1]["rms_cross_track"] > 0


def test_a_variants_own_unknown_parameter_fails_before_anything_runs(tmp_path, built_fmus):
    with pytest.raises(ScenarioError, match="variant 'bad': path.no_such: instance 'path' "):
        compare(FIG4, {"bad": Variant(params={"path.no_such": 1.0})}, stop_time=1.0)


@pytest.mark.parametrize(
    ("swap", "message"),
    [
        ("pilot=PurePursuit", "unknown instance 'pilot'"),
        ("path=PurePursuitt", "neither one of the components"),
        ("path=/no/such/thing.fmu", "not found"),
        ("path", "expected INSTANCE=FMU"),
        ("lbl:", "expected INSTANCE=FMU"),
    ],
)
def test_bad_swap_is_a_clear_error(swap, message, capsys):
    code = cli_main(["compare", str(FIG4), "--swap", swap, "--stop-time", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert message in err and "Traceback" not in err


def test_parse_swap():
    label, v = parse_swap("motor=PIMotorControl")
    assert label == "PIMotorControl" and v == Variant({"motor": "PIMotorControl"}, {})
    label, v = parse_swap("fast: path=Stanley, path.k_stanley=2.5, path.path_type=1")
    assert label == "fast"
    assert v.swap == {"path": "Stanley"}
    assert v.params == {"path.k_stanley": 2.5, "path.path_type": 1}
    label, v = parse_swap("k2:path.k=2")
    assert label == "k2" and v.swap == {} and v.params == {"path.k": 2}
    with pytest.raises(ScenarioError, match="expected INSTANCE=FMU"):
        parse_swap("lbl: ")
    with pytest.raises(ScenarioError, match="unknown instance"):
        parse_swap("x=Stanley", instances=["path", "plant"])


def test_labels_must_be_unique(capsys):
    code = cli_main(
        ["compare", str(FIG4), "--swap", "a:path.k=2", "--swap", "a:path.k=3", "--stop-time", "1"]
    )
    assert code == 2 and "used twice" in capsys.readouterr().err


def test_compare_without_a_path_controller_draws_what_applies(tmp_path, built_fmus):
    """Fig. 3 (no path controller, the vehicle at rest): no cross-track or trajectory plot,
    the velocity-loop overlay, no matplotlib warning, and no folders of an earlier compare."""
    import subprocess
    import sys

    fig3 = Path(__file__).resolve().parent.parent / "scenarios" / "paper_fig3.toml"
    out = tmp_path / "cmp"

    def run(*swaps: str) -> subprocess.CompletedProcess:
        argv = [sys.executable, "-m", "wmr_cosim", "compare", str(fig3), "--out", str(out), "-q"]
        for swap in swaps:
            argv += ["--swap", swap]
        return subprocess.run(argv, capture_output=True, text=True, timeout=600)

    first = run("pi:motor=PIMotorControl")
    assert first.returncode == 0, first.stderr
    assert not first.stderr.strip(), first.stderr  # -q: nothing, matplotlib included
    pngs = {p.name for p in out.glob("compare_*.png")}
    assert "compare_velocity_loop.png" in pngs
    assert "compare_cross_track.png" not in pngs and "compare_trajectory.png" not in pngs
    assert (out / "pi" / "results.csv").is_file()
    second = run("again:motor=PIMotorControl")
    assert second.returncode == 0, second.stderr
    assert not (out / "pi").exists()  # the earlier compare's variant is gone
    assert (out / "again" / "results.csv").is_file() and (out / "base" / "results.csv").is_file()
