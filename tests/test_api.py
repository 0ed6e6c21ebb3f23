"""The Python API (wmr_cosim.api, re-exported by wmr_cosim): the same runs and the same
errors as the command line, keyword by keyword."""

from __future__ import annotations

import math
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import wmr_cosim
from wmr_cosim import api
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Step, Table
from wmr_cosim.errors import (
    ConnectionSpecError,
    FMULoadError,
    NonFiniteValueError,
    ScenarioError,
    WmrCosimError,
)

ROOT = Path(__file__).resolve().parent.parent
FIG3 = ROOT / "scenarios" / "paper_fig3.toml"
FIG4 = ROOT / "scenarios" / "paper_fig4.toml"


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )


@pytest.fixture(scope="module")
def fig4_short():
    """Fig. 4 for 2 s with k = 0.5 (and the steering kp = 3k that eq. (12) needs)."""
    return wmr_cosim.simulate(FIG4, params={"path.k": 0.5, "motor.kp": 1.5}, stop_time=2.0)


# --- the package namespace ---------------------------------------------------------------


def test_package_exports_resolve_lazily():
    code = (
        "import sys, wmr_cosim\n"
        "assert 'fmpy' not in sys.modules and 'wmr_cosim.engine.master' not in sys.modules\n"
        "wmr_cosim.ScenarioError\n"
        "assert 'fmpy' not in sys.modules\n"
        "wmr_cosim.simulate\n"
        "print('ok')\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "ok", proc.stderr
    for name in wmr_cosim.__all__:
        assert getattr(wmr_cosim, name) is not None
        assert name in dir(wmr_cosim)
    assert wmr_cosim.simulate is api.simulate and wmr_cosim.Result is Result
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        wmr_cosim.nonexistent  # noqa: B018


# --- simulate: runs -------------------------------------------------------------------------


def test_simulate_gives_a_structured_array_and_remembers_the_scenario(fig4_short):
    r = fig4_short
    assert isinstance(r, wmr_cosim.SimulationResult) and isinstance(r, Result)
    assert r.data.dtype.names[0] == "time" and r.data.dtype["plant.x"] == np.float64
    assert len(r) == 201 and r.time[-1] == 2.0  # record_interval 0.01 s of the scenario
    assert r.scenario.instances["path"].parameters["k"] == 0.5
    assert r.scenario.stop_time == 2.0 and r.wall_time > 0 and not r.monolithic
    assert "scenario 'paper_fig4'" in repr(r) and "t=0.0..2.0" in repr(r)
    # the file's scenario itself is untouched
    assert wmr_cosim.load(FIG4).instances["path"].parameters["k"] == 1.0


def test_same_rows_as_the_command_line(tmp_path):
    proc = cli("run", str(FIG3), "--out", str(tmp_path), "-q", "--no-plot", "--set", "motor.kv=20")
    assert proc.returncode == 0, proc.stderr
    from_cli = Result.from_csv(tmp_path / "results.csv")
    r = wmr_cosim.simulate(FIG3, params={"motor.kv": 20}, output_csv=tmp_path / "api" / "r.csv")
    assert r.names == from_cli.names
    for name in r.names:
        assert np.array_equal(r[name], from_cli[name]), name
    assert np.array_equal(Result.from_csv(tmp_path / "api" / "r.csv").data, r.data)


def test_time_keywords_and_output(tmp_path):
    r = wmr_cosim.simulate(
        FIG3,
        start_time=0.1,
        stop_time=0.2,
        step_size=5e-4,
        output_interval=2e-3,
        output=["plant.omega_steer", "motor.u_steer"],
        algorithm="jacobi",
    )
    assert r.names == ["time", "plant.omega_steer", "motor.u_steer"]
    np.testing.assert_allclose(r.time, 0.1 + 2e-3 * np.arange(51), rtol=0, atol=1e-12)
    assert r.scenario.algorithm == "jacobi" and r.scenario.base_step == 5e-4


def test_params_accept_numpy_scalars_and_none_removes_a_value():
    s = api.configure(FIG4, params={"path.k": np.float64(2.0), "motor.steer_mode": np.int64(0)})
    assert s.instances["path"].parameters["k"] == 2.0
    assert type(s.instances["motor"].parameters["steer_mode"]) is int
    s = api.configure(FIG4, params={"path.k": None, "path.not_set_anyway": None})
    assert "k" not in s.instances["path"].parameters
    r = wmr_cosim.simulate(s, stop_time=0.5)  # k falls back to the FMU's start value, 1
    assert wmr_cosim.summary(r)["max_abs_e_y_minus_eq12"] < 1e-3


def test_result_knows_its_parameters_for_summary_and_plots(fig4_short, tmp_path):
    # eq. (12) with the k that was run (0.5) fits; with the file's k = 1 it does not
    assert wmr_cosim.summary(fig4_short)["max_abs_e_y_minus_eq12"] < 1e-3
    as_in_file = wmr_cosim.summary(fig4_short, scenario=FIG4)["max_abs_e_y_minus_eq12"]
    assert as_in_file > 5e-3
    paths = wmr_cosim.plot(fig4_short, tmp_path, kinds=["cross_track", "speed"])
    assert [p.name for p in paths] == ["paper_fig4_cross_track.png", "paper_fig4_speed.png"]
    assert all(p.stat().st_size > 10_000 for p in paths)
    assert len(wmr_cosim.plot(fig4_short, tmp_path / "all")) == 3  # the scenario's kinds
    with pytest.raises(ScenarioError, match="unknown plot 'xy'"):
        wmr_cosim.plot(fig4_short, tmp_path, kinds=["xy"])
    plain = Result(fig4_short.data)
    with pytest.raises(ScenarioError, match="pass scenario="):
        wmr_cosim.summary(plain)
    assert wmr_cosim.summary(plain, scenario=fig4_short.scenario) == wmr_cosim.summary(fig4_short)


def test_input_signals_in_every_form():
    times = np.array([0.0, 0.1, 0.1, 0.3])
    table = np.zeros(4, dtype=[("time", float), ("motor.omega_steer_ref", float)])
    table["time"], table["motor.omega_steer_ref"] = times, [0.0, 0.0, 0.4, 0.4]
    forms = {
        "table": {"type": "step", "time": 0.1, "after": 0.4},
        "source": Step(time=0.1, after=0.4),
        "callable": lambda t: 0.4 if t >= 0.1 else 0.0,
        "array": table,
    }
    runs = {}
    for name, form in forms.items():
        signal = form if name == "array" else {"motor.omega_steer_ref": form}
        runs[name] = wmr_cosim.simulate(FIG3, input=signal, output=["motor.omega_steer_target"])
    target = runs["table"]["motor.omega_steer_target"]
    assert target[0] == 0.0 and target[-1] == 0.4
    for name, r in runs.items():
        assert np.array_equal(r["motor.omega_steer_target"], target), name
    assert isinstance(api.configure(FIG3, input=table).sources["motor.omega_steer_ref"], Table)
    constant = wmr_cosim.simulate(FIG3, input={"motor.omega_steer_ref": 0.25}, stop_time=0.01)
    assert np.all(constant["motor.omega_steer_target"][1:] == 0.25)


def test_input_errors():
    with pytest.raises(ConnectionSpecError, match="already fed"):
        wmr_cosim.simulate(FIG3, input={"motor.alpha": 0.1})
    with pytest.raises(ScenarioError, match=r"input\['robot.u'\].*instance of"):
        api.configure(FIG3, input={"robot.u": 1.0})
    with pytest.raises(ScenarioError, match="finite"):
        api.configure(FIG3, input={"motor.omega_steer_ref": math.inf})
    with pytest.raises(ScenarioError, match="unknown source type"):
        api.configure(FIG3, input={"motor.omega_steer_ref": {"type": "square"}})
    with pytest.raises(ScenarioError, match="first field 'time'"):
        api.configure(FIG3, input=np.zeros(3, dtype=[("t", float), ("motor.v_ref", float)]))


def test_a_failed_run_keeps_its_rows_with_the_scenario(tmp_path):
    def nan_later(t: float) -> float:
        return math.nan if t >= 0.1 else 0.0

    with pytest.raises(NonFiniteValueError) as info:
        wmr_cosim.simulate(
            FIG3, input={"motor.omega_steer_ref": nan_later}, output_csv=tmp_path / "r.csv"
        )
    err = info.value
    assert "motor.omega_steer_ref" in str(err) and "t=0.1" in str(err)
    assert isinstance(err.result, wmr_cosim.SimulationResult)
    assert err.result.scenario.name == "paper_fig3" and err.result.time[-1] == pytest.approx(0.1)
    assert len(Result.from_csv(tmp_path / "r.csv")) == len(err.result)


def test_monolithic_reference():
    co = wmr_cosim.simulate(FIG4, stop_time=2.0, output=["plant.x", "plant.y"])
    mono = wmr_cosim.simulate(FIG4, stop_time=2.0, output=["plant.x", "plant.y"], monolithic=True)
    assert mono.monolithic and mono.names == co.names
    assert np.max(np.hypot(co["plant.x"] - mono["plant.x"], co["plant.y"] - mono["plant.y"])) < 1e-3
    # the monolithic run rejects what it does not know, as the master does
    with pytest.raises(ScenarioError, match="has no variable 'k0x'; did you mean 'k0'"):
        wmr_cosim.simulate(FIG4, params={"path.k0x": 1.0}, monolithic=True)
    with pytest.raises(ConnectionSpecError, match="no variable 'plant.nope'"):
        wmr_cosim.simulate(FIG4, output=["plant.nope"], stop_time=0.1, monolithic=True)
    with pytest.raises(ScenarioError, match="co-simulations only"):
        wmr_cosim.simulate(FIG4, monolithic=True, isolate=True)


def test_isolated_run_gives_the_same_rows():
    here = wmr_cosim.simulate(FIG3, stop_time=0.1)
    child = wmr_cosim.simulate(FIG3, stop_time=0.1, isolate=True)
    assert isinstance(child, wmr_cosim.SimulationResult)
    assert np.array_equal(here.data, child.data)


# --- swap ------------------------------------------------------------------------------------


def test_swap_by_path_by_name_and_errors(tmp_path):
    fmu = wmr_cosim.build_fmus(["MotorControl"])["MotorControl"]
    by_name = wmr_cosim.simulate(FIG3, stop_time=0.05)
    by_path = wmr_cosim.simulate(FIG3, stop_time=0.05, swap={"motor": fmu})
    assert by_path.scenario.instances["motor"].fmu == str(fmu.resolve())
    assert by_path.scenario.instances["motor"].parameters["ka"] == 300.0  # kept
    assert np.array_equal(by_name.data, by_path.data)
    s = api.configure(FIG3, swap={"motor": "MotorControl"})
    assert s.instances["motor"].fmu == "MotorControl"
    with pytest.raises(FMULoadError, match="not found"):
        api.configure(FIG3, swap={"motor": tmp_path / "missing.fmu"})
    with pytest.raises(ScenarioError, match=r"swap\['motor'\].*path to a .fmu"):
        api.configure(FIG3, swap={"motor": "motor.zip"})
    with pytest.raises(ScenarioError, match=r"swap\['robot'\].*unknown instance"):
        api.configure(FIG3, swap={"robot": fmu})
    with pytest.raises(ScenarioError, match="unknown keys"):
        api.configure(FIG3, swap={"motor": {"fmu": fmu, "step": 2}})


def test_swapped_fmu_without_the_scenarios_parameter_is_named(tmp_path):
    # the scenario's motor parameters do not fit the plant FMU: named, with a close match
    plant = wmr_cosim.build_fmus(["TricyclePlant"])["TricyclePlant"]
    with pytest.raises(ScenarioError) as info:
        wmr_cosim.simulate(FIG3, swap={"motor": plant}, stop_time=0.01)
    assert "instance 'motor' (TricyclePlant.fmu) has no variable" in str(info.value)


# --- errors are the package's own, with the command line's messages -------------------------


def test_error_messages_match_the_command_line(tmp_path):
    proc = cli("run", str(FIG3), "--out", str(tmp_path), "-q", "--set", "plant.no_such_thing=1")
    assert proc.returncode == 2
    with pytest.raises(ScenarioError) as info:
        wmr_cosim.simulate(FIG3, params={"plant.no_such_thing": 1})
    assert f"wmr-cosim: error: {info.value}" in proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nstop_time = 1.0\nbase_step = 0.001\nspeed = 3\n")
    proc = cli("run", str(bad), "--out", str(tmp_path / "o"), "-q")
    with pytest.raises(ScenarioError) as info:
        wmr_cosim.load(bad)
    assert f"wmr-cosim: error: {info.value}" in proc.stderr and "speed" in str(info.value)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"params": {"robot.k": 1}}, r"params\['robot.k'\]: expected 'instance.variable'"),
        ({"params": {"k": 1}}, r"params\['k'\]"),
        ({"params": {"path.k": [1]}}, "expected a number, boolean or string"),
        ({"params": {"path.k": math.nan}}, "finite"),
        ({"stop_time": 1.0005}, "stop_time: .* not an integer multiple"),
        ({"stop_time": -1.0}, "stop_time: must be after start_time"),
        ({"step_size": 0.0}, "step_size: must be positive"),
        ({"step_size": "fast"}, "step_size: expected a finite number"),
        ({"output_interval": 0.0015}, "output_interval: .* not an integer multiple"),
        ({"algorithm": "newton"}, "algorithm: expected one of gauss-seidel, jacobi"),
        ({"output": "plant.x"}, "output: expected a list"),
        ({"output": ["robot.x"]}, r"output\[0\]"),
    ],
)
def test_bad_keywords_raise_scenario_error_naming_them(kwargs, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        api.configure(FIG4, **kwargs)


def test_unknown_recorded_variable_is_a_connection_error():
    with pytest.raises(ConnectionSpecError, match="has no variable 'nope'"):
        wmr_cosim.simulate(FIG3, output=["plant.nope"])


def test_every_error_is_a_wmr_cosim_error():
    for name in ("ScenarioError", "ConnectionSpecError", "FMUError", "FMULoadError"):
        assert issubclass(getattr(wmr_cosim, name), wmr_cosim.WmrCosimError)


# --- load, build, results ----------------------------------------------------------------------


def test_load_dispatches_on_the_suffix(tmp_path, monkeypatch):
    assert wmr_cosim.load(FIG4).name == "paper_fig4"
    seen = []
    fake = types.ModuleType("wmr_cosim.scenario.ssp")
    fake.load_ssp = lambda path: seen.append(path) or wmr_cosim.load(FIG3)
    monkeypatch.setitem(sys.modules, "wmr_cosim.scenario.ssp", fake)
    assert wmr_cosim.load(tmp_path / "system.ssp").name == "paper_fig3"
    assert wmr_cosim.load(tmp_path / "system.SSD").name == "paper_fig3"
    assert seen == [tmp_path / "system.ssp", tmp_path / "system.SSD"]
    with pytest.raises(ScenarioError, match=r"scenario.json: unknown scenario file type '.json'"):
        wmr_cosim.load(tmp_path / "scenario.json")
    with pytest.raises(ScenarioError, match="cannot read"):
        wmr_cosim.load(tmp_path / "missing.toml")


def test_build_fmus():
    paths = wmr_cosim.build_fmus("PathController")
    assert list(paths) == ["PathController"] and paths["PathController"].is_file()
    assert paths["PathController"].parent.name != "fmi3"  # the FMI 2.0 edition
    with pytest.raises(WmrCosimError, match="unknown component 'Robot'"):
        wmr_cosim.build_fmus(["Robot"])


def test_to_pandas_or_a_clear_error(fig4_short, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if pandas were not installed
    with pytest.raises(WmrCosimError, match="pip install pandas"):
        fig4_short.to_pandas()
    monkeypatch.undo()
    pytest.importorskip("pandas")
    frame = fig4_short.to_pandas()
    assert frame.index.name == "time" and frame["plant.x"].iloc[-1] == fig4_short["plant.x"][-1]


def test_csv_round_trip_is_exact(fig4_short, tmp_path):
    back = Result.from_csv(fig4_short.to_csv(tmp_path / "r.csv"))
    assert np.array_equal(back.data, fig4_short.data)


def test_documented_module_paths_that_moved_still_import_the_same_objects():
    """docs/api.md named wmr_cosim.master, .results and .sources before the engine layer."""
    from wmr_cosim.engine import master, results, sources
    from wmr_cosim.master import Connection, CoSimulation, InstanceSpec
    from wmr_cosim.results import Result
    from wmr_cosim.sources import Constant, Ramp, Sine, Source, Step, Table, source_from_dict

    assert (CoSimulation, Connection, InstanceSpec) == (
        master.CoSimulation,
        master.Connection,
        master.InstanceSpec,
    )
    assert Result is results.Result
    assert (Constant, Ramp, Sine, Source, Step, Table, source_from_dict) == (
        sources.Constant,
        sources.Ramp,
        sources.Sine,
        sources.Source,
        sources.Step,
        sources.Table,
        sources.source_from_dict,
    )
