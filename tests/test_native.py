"""The native (C) editions of TricyclePlant, MotorControl and PathController.

Checked against the Python editions (the reference: the slave classes the pythonfmu FMUs
run), never against a previous run of themselves:

- model descriptions: the same variables, value references, units, bounds, start values,
  descriptions, dependencies and capability flags as the Python FMI 2.0 FMUs;
- every output at every communication point, for seeded random inputs and for the inputs
  recorded from the paper's closed loops, agrees to 1e-9 of the output's range (FMI 2.0 and
  3.0; measured: bit for bit);
- the closed loops of Figs. 3-5 in our master, native against Python;
- Fig. 4 within the paper's acceptance in the project's C host from an empty environment
  (``env -i``), in libcosim from an exported SSP, and in our master (the CLI);
- ``fmpy.simulate_fmu`` alone (co-simulation, and Model Exchange with CVode for the plant);
- ``fmpy validate``; fmpy's compilation of the shipped sources (CMake); FMU state
  save/restore/serialization; refused inputs and parameters; the C host with
  AddressSanitizer and UndefinedBehaviorSanitizer on Figs. 3-5.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import run_slave_loop
from editions import NATIVE_EDITIONS, make_slave, native_fmu

from wmr_components.path_controller.model import triple_pole_solution
from wmr_cosim import build
from wmr_cosim.build import native
from wmr_cosim.engine.results import Result
from wmr_cosim.scenario import Scenario, load_scenario

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "scenarios"
FIG4_NATIVE = SCENARIOS / "paper_fig4_native.toml"
C_HOST = Path(__file__).parent / "c_host" / "cosim_host.c"
NATIVE = ("TricyclePlant", "MotorControl", "PathController")
REL = 1e-9  # of each output's range

pytestmark = pytest.mark.skipif(
    native.find_compiler() is None, reason="no C compiler: the native editions are not built"
)


@pytest.fixture(scope="module")
def native_fmus() -> dict[tuple[str, str], Path]:
    """(model name, "2.0" | "3.0") -> the native FMU, built if stale."""
    keys = [("native", "2.0"), ("native", "3.0")]
    build.build(list(NATIVE), log=None, editions=keys)
    return {(n, v): build.fmu_path(n, None, "native", v) for n in NATIVE for _, v in keys}


# --- model descriptions --------------------------------------------------------------------------

_SAME_FIELDS = ("name", "valueReference", "causality", "initial", "unit", "min", "max",
                "description", "declaredType", "nominal")  # fmt: skip


def _same_variability(python, ours) -> bool:
    """Equal, except the parameters the Python slaves re-read at every step (tunable there):
    the C core refuses every parameter set after initialization, so they are fixed here."""
    if python.variability == "tunable":
        return ours.variability == "fixed"
    return python.variability == ours.variability


def _start(v) -> object:
    if v.start is None:
        return None
    return v.start if v.type == "String" else float(v.start)


def _same_start(python, ours) -> bool:
    """pythonfmu writes start values with 16 significant digits (approach_angle = pi/3 reads
    back 1 ulp off); the native edition writes them exactly (repr). Equal to that rounding."""
    a, b = _start(python), _start(ours)
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, rel=1e-15, abs=0.0)
    return a == b


@pytest.mark.parametrize("model_name", NATIVE)
def test_fmi2_model_description_is_the_python_editions(model_name, native_fmus, built_fmus):
    ours = fmpy.read_model_description(str(native_fmus[(model_name, "2.0")]))
    python = fmpy.read_model_description(str(built_fmus[model_name]))
    theirs = python.modelVariables
    mine = ours.modelVariables[: len(theirs)]
    for a, b in zip(theirs, mine, strict=True):
        for field in _SAME_FIELDS:
            assert getattr(a, field) == getattr(b, field), (a.name, field)
        assert _same_variability(a, b), a.name
        assert a.type == b.type and _same_start(a, b), a.name
    # beyond the Python FMI 2.0 edition's variables: time, and the Model Exchange additions
    # of the plant (as the Python FMI 3.0 edition numbers them, compared below)
    extra = ours.modelVariables[len(theirs) :]
    assert extra[0].name == "time" and extra[0].causality == "independent"
    assert all(v.causality == "local" for v in extra[1:])
    if model_name == "TricyclePlant":
        assert {v.name for v in extra} >= {"der(x)", "der(alpha)", "der(i_steer)", "stop_gap_upper"}
        assert ours.modelExchange is not None and len(ours.derivatives) == 11
    else:
        assert len(extra) == 1 and ours.modelExchange is None
    # the same output dependencies on inputs (the plant's also list the states it depends on,
    # for Model Exchange), units, default experiment and capability flags
    inputs = {v.name for v in theirs if v.causality == "input"}
    deps = {u.variable.name: sorted(d.name for d in u.dependencies if d.name in inputs)
            for u in ours.outputs}  # fmt: skip
    assert deps == {u.variable.name: sorted(d.name for d in u.dependencies) for u in python.outputs}
    assert {u.name for u in python.unitDefinitions} <= {u.name for u in ours.unitDefinitions}
    for attr in ("startTime", "stopTime", "stepSize"):
        assert float(getattr(ours.defaultExperiment, attr)) == float(
            getattr(python.defaultExperiment, attr)
        )
    for flag in ("canHandleVariableCommunicationStepSize", "canInterpolateInputs",
                 "canBeInstantiatedOnlyOncePerProcess", "canGetAndSetFMUstate",
                 "canSerializeFMUstate", "canNotUseMemoryManagementFunctions"):  # fmt: skip
        assert getattr(ours.coSimulation, flag) == getattr(python.coSimulation, flag), flag
    # the one intended difference: no execution tool (Python) is needed
    assert python.coSimulation.needsExecutionTool and not ours.coSimulation.needsExecutionTool
    assert ours.description == python.description and ours.modelName == python.modelName


def _structure(entries) -> dict[str, list[str]]:
    return {u.variable.name: sorted(d.name for d in (u.dependencies or [])) for u in entries}


@pytest.mark.parametrize("model_name", NATIVE)
def test_fmi3_model_description_is_the_python_fmi3_editions(model_name, native_fmus, built_fmus3):
    """Against the Python FMI 3.0 edition (pythonfmu3): every variable with its value
    reference, type, causality, variability, initial, unit, bounds, start, description and
    derivative; the output, derivative and event-indicator dependencies; the flags."""
    ours = fmpy.read_model_description(str(native_fmus[(model_name, "3.0")]))
    python = fmpy.read_model_description(str(built_fmus3[model_name]))
    assert [v.name for v in ours.modelVariables] == [v.name for v in python.modelVariables]
    for a, b in zip(python.modelVariables, ours.modelVariables, strict=True):
        for field in ("valueReference", "type", "causality", "initial", "unit", "min", "max",
                      "description", "nominal"):  # fmt: skip
            assert getattr(a, field) == getattr(b, field), (a.name, field)
        assert _same_variability(a, b), a.name
        assert _same_start(a, b), a.name
        assert (a.derivative and a.derivative.name) == (b.derivative and b.derivative.name)
    for part in ("outputs", "derivatives", "eventIndicators", "initialUnknowns"):
        assert _structure(getattr(ours, part)) == _structure(getattr(python, part)), part
    assert (ours.modelExchange is None) == (python.modelExchange is None)
    for flag in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                 "canSerializeFMUstate", "hasEventMode", "providesIntermediateUpdate"):  # fmt: skip
        assert getattr(ours.coSimulation, flag) == getattr(python.coSimulation, flag), flag
    assert python.coSimulation.needsExecutionTool and not ours.coSimulation.needsExecutionTool
    assert ours.description == python.description


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model_name", NATIVE)
def test_fmpy_validates_the_native_fmus(model_name, version, native_fmus):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(native_fmus[(model_name, version)])) == []


def test_c_variable_table_comes_from_the_port_table():
    from wmr_components.motor_control.slave import PORTS

    header = native.variables_header("MotorControl", "{token}")
    for vr, port in enumerate(PORTS):
        assert f"#define VR_{port.name} {vr}u" in header
    assert f"#define VR_time {len(PORTS)}u" in header  # then time, as the FMI 3.0 edition
    assert f"#define WMR_N_VARS {len(PORTS) + 1}" in header


# --- the same outputs as the Python editions -----------------------------------------------------


def _compare(model_name, edition, parameters, inputs, h) -> float:
    """Drive the Python and the native edition with the same inputs; the largest difference of
    any output at any communication point, relative to that output's range over the run."""
    slaves = [make_slave(model_name, e) for e in ("python", edition)]
    for s in slaves:
        for name, value in parameters.items():
            setattr(s, name, value)
        s.exit_initialization_mode()
    names = [p.name for p in slaves[0].PORTS if p.causality == "output"]
    rows: list[list[list[float]]] = [[], []]
    for k, values in enumerate(inputs):
        for i, s in enumerate(slaves):
            for name, value in values.items():
                setattr(s, name, value)
            s._output_cache = None  # what fmi2SetReal does on the Python slave
            rows[i].append([s._output(n) for n in names])  # get-after-set, before the step
            s.do_step(k * h, h)
            rows[i].append([s._output(n) for n in names])
    a, b = np.array(rows[0]), np.array(rows[1])
    assert np.all(np.isfinite(a)) and np.all(np.isfinite(b))
    span = np.ptp(a, axis=0)
    span = np.where(span > 0.0, span, np.maximum(np.abs(a).max(axis=0), 1e-300))
    return float(np.max(np.abs(a - b) / span))


def _random_inputs(rng, ranges: dict[str, tuple[float, float]], n: int) -> list[dict]:
    return [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()} for _ in range(n)]


RANDOM_CASES = {
    # voltages beyond the 24 V limit exercise the saturation, steering into the end stops
    "plant_1ms": ("TricyclePlant", {"v0": 0.1, "alpha0": 0.3}, 1e-3,
                  {"u_drive": (-30, 30), "u_steer": (-30, 30), "load_force": (0, 20)}),
    "plant_20ms_loaded": ("TricyclePlant", {"mass_platform": 30.0, "stop_stiffness": 80.0},
                          2e-2, {"u_drive": (-5, 24), "u_steer": (-8, 8), "load_force": (0, 5)}),
    "motor_angle_loop": ("MotorControl", {}, 1e-3,
                         {"alpha_ref": (-0.5, 0.5), "v_ref": (0, 0.3), "alpha": (-0.6, 0.6),
                          "omega_steer": (-5, 5), "omega_drive": (0, 10),
                          "omega_steer_ref": (-5, 5)}),
    "motor_velocity_loop": ("MotorControl", {"steer_mode": 1, "ka": 50.0}, 1e-2,
                            {"alpha_ref": (-0.5, 0.5), "v_ref": (0, 0.3), "alpha": (-0.6, 0.6),
                             "omega_steer": (-5, 5), "omega_drive": (0, 10),
                             "omega_steer_ref": (-5, 5)}),
    "path_line": ("PathController", {"line_x": 0.3, "line_y": -0.2, "line_heading": 2.5},
                  1e-2, {"x": (-3, 3), "y": (-3, 3), "theta": (-7, 7), "v": (-0.3, 0.3)}),
    "path_line_gains": ("PathController", {"gain_mode": 1, "kp": 4.0, "k1": 6.0, "k0": 2.0,
                                           "approach_angle": 0.7}, 1e-2,
                        {"x": (-1, 1), "y": (-0.5, 0.5), "theta": (-1, 1), "v": (0, 0.3)}),
    "path_circle": ("PathController", {"path_type": 1, "radius": 1.5, "direction": -1}, 1e-2,
                    {"x": (-2, 2), "y": (-1, 3), "theta": (-4, 4), "v": (0.05, 0.3)}),
    # the curved paths keep the projection as state: inputs near the path, so that the
    # projection tracks along it (far random jumps would only exercise the global search)
    "path_figure_eight": ("PathController", {"path_type": 2, "lemniscate_a": 1.5,
                                             "center_y": 0.5}, 1e-2,
                          {"x": (-0.05, 0.05), "y": (0.45, 0.55), "theta": (-1, 1),
                           "v": (0.1, 0.3)}),
    "path_spline": ("PathController", {"path_type": 3, "waypoints": "0 0; 1 0.2; 2 -0.1; 3 0.5",
                                       "stop_deceleration": 0.2}, 1e-2,
                    {"x": (2.4, 3.2), "y": (-0.2, 0.6), "theta": (-1, 1), "v": (0.1, 0.3)}),
}  # fmt: skip


@pytest.mark.parametrize("edition", NATIVE_EDITIONS)
@pytest.mark.parametrize("case", list(RANDOM_CASES))
def test_native_agrees_with_python_for_random_inputs(case, edition):
    model_name, parameters, h, ranges = RANDOM_CASES[case]
    rng = np.random.default_rng(sorted(RANDOM_CASES).index(case))
    worst = _compare(model_name, edition, parameters, _random_inputs(rng, ranges, 200), h)
    assert worst <= REL, worst


@pytest.fixture(scope="module")
def fig4_recorded() -> dict[str, np.ndarray]:
    """The Python closed loop of Fig. 4 (first 6 s, 1 ms): every component's inputs."""
    theta0 = math.asin(0.043 / 0.167)
    return run_slave_loop(6.0, plant={"y0": 0.05, "theta0": theta0, "v0": 0.167})


RECORDED_INPUTS = {
    "TricyclePlant": ({"y0": 0.05, "theta0": math.asin(0.043 / 0.167), "v0": 0.167},
                      {"u_drive": "u_drive", "u_steer": "u_steer"}),
    "MotorControl": ({}, {"alpha_ref": "alpha_ref", "v_ref": "v_ref", "alpha": "alpha",
                          "omega_steer": "omega_steer", "omega_drive": "omega_drive"}),
    "PathController": ({}, {"x": "x", "y": "y", "theta": "theta", "v": "v"}),
}  # fmt: skip


@pytest.mark.parametrize("edition", NATIVE_EDITIONS)
@pytest.mark.parametrize("model_name", NATIVE)
def test_native_agrees_with_python_for_the_inputs_of_fig4(model_name, edition, fig4_recorded):
    parameters, sources = RECORDED_INPUTS[model_name]
    n = len(fig4_recorded["t"]) - 1
    inputs = [{k: float(fig4_recorded[s][i]) for k, s in sources.items()} for i in range(n)]
    assert _compare(model_name, edition, parameters, inputs, 1e-3) <= REL


def _native(scenario: Scenario) -> Scenario:
    """The same system with every instance of our components on its native FMI 2.0 edition."""
    instances = {
        k: replace(v, edition="native") if v.fmu in NATIVE else v
        for k, v in scenario.instances.items()
    }
    return replace(scenario, instances=instances)


def _run(scenario: Scenario) -> Result:
    with scenario.cosimulation() as sim:
        return sim.run()


# the paper's figures in full; the curved paths of the other scenarios for their first 12 s
CLOSED_LOOPS = {"paper_fig3": None, "paper_fig4": None, "paper_fig5": None, "circle": 12.0,
                "figure_eight": 12.0, "waypoints": 12.0}  # fmt: skip


@pytest.mark.parametrize("name", list(CLOSED_LOOPS))
def test_closed_loops_agree_in_our_master(name, native_fmus, built_fmus):
    python = load_scenario(SCENARIOS / f"{name}.toml")
    if CLOSED_LOOPS[name] is not None:
        python = replace(python, stop_time=CLOSED_LOOPS[name])
    reference = _run(python)
    ours = _run(_native(python))
    assert ours.names == reference.names and len(ours) == len(reference)
    for column in reference.names:
        span = np.ptp(reference[column]) or 1.0
        assert np.max(np.abs(ours[column] - reference[column])) <= REL * span, column


def _fig4_acceptance(t: np.ndarray, e_y: np.ndarray) -> None:
    """The paper acceptance of Fig. 4: within 5 mm of eq. (12), below 1 mm at 20 s."""
    reference = np.array([triple_pole_solution(ti, 1.0, 0.05, 0.043) for ti in t])
    assert t[-1] == pytest.approx(20.0)
    assert np.max(np.abs(e_y - reference)) <= 5e-3
    assert abs(e_y[-1]) <= 1e-3


def test_paper_fig4_native_scenario_runs_through_the_cli(tmp_path, native_fmus):
    from wmr_cosim.cli import main

    assert main(["run", str(FIG4_NATIVE), "--out", str(tmp_path), "--no-plot", "-q"]) == 0
    result = Result.from_csv(tmp_path / "results.csv")
    _fig4_acceptance(result.time, result["path.e_y"])
    assert all(i.edition == "native" for i in load_scenario(FIG4_NATIVE).instances.values())


# --- other importers -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    compiler = native.find_compiler()
    exe = tmp_path_factory.mktemp("native_host") / "cosim_host"
    subprocess.run(
        [compiler, "-std=c99", "-O2", "-Wall", "-Werror", f"-I{native.fmi_header_dir()}",
         str(C_HOST), "-o", str(exe), "-ldl"],
        check=True,
    )  # fmt: skip
    return exe


def _host_config(scenario: Scenario | Path, folder: Path, stop: float | None = None) -> Path:
    from test_importers import write_host_config

    if isinstance(scenario, Path):
        scenario = load_scenario(scenario)
    if stop is not None:
        scenario = replace(scenario, stop_time=stop)
    config, _ = write_host_config(scenario, folder)
    return config


def test_c_host_runs_fig4_on_the_native_fmus_without_python(tmp_path, c_host, native_fmus):
    config = _host_config(FIG4_NATIVE, tmp_path / "fmus")
    done = subprocess.run(
        [
            shutil.which("env") or "/usr/bin/env",
            "-i",
            str(c_host),
            str(config),
            str(tmp_path / "out.csv"),
        ],  # fmt: skip
        env={},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = Result.from_csv(tmp_path / "out.csv")
    _fig4_acceptance(result.time, result["path.e_y"])
    # and it is our master's run
    reference = _run(load_scenario(FIG4_NATIVE))
    assert np.max(np.abs(np.interp(reference.time, result.time, result["path.e_y"])
                         - reference["path.e_y"])) < 1e-12  # fmt: skip


def test_libcosim_runs_fig4_from_the_exported_ssp(tmp_path, native_fmus):
    pytest.importorskip("libcosimpy", reason="libcosimpy (test extra) is not installed")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    from wmr_cosim.cli import main

    ssp = tmp_path / "fig4_native.ssp"
    assert main(["export-ssp", str(FIG4_NATIVE), "-o", str(ssp)]) == 0
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssp))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    path = execution.slave_index_from_instance_name("path")
    md = fmpy.read_model_description(str(native_fmus[("PathController", "2.0")]))
    vr = next(v.valueReference for v in md.modelVariables if v.name == "e_y")
    t, e_y = [], []
    for k in range(1, 20001):
        assert execution.step()
        if k % 10 == 0:
            t.append(k * 1e-3)
            e_y.append(observer.last_real_values(path, [vr])[0])
    _fig4_acceptance(np.array(t), np.array(e_y))


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model_name", NATIVE)
def test_fmpy_simulate_fmu_alone_matches_python(model_name, version, native_fmus):
    """fmpy's own loop on one native FMU (constant inputs) against the Python slave."""
    parameters, inputs = {
        "TricyclePlant": ({"v0": 0.1}, {"u_drive": 6.0, "u_steer": 0.4}),
        "MotorControl": ({}, {"alpha_ref": 0.2, "v_ref": 0.167, "omega_drive": 1.0}),
        "PathController": ({"path_type": 1}, {"x": 0.3, "y": 0.1, "theta": 0.2, "v": 0.15}),
    }[model_name]
    n, h = 100, 1e-2
    signal = np.zeros(2, dtype=[("time", float)] + [(k, float) for k in inputs])
    signal["time"] = [0.0, n * h]
    for k, v in inputs.items():
        signal[k] = v
    result = fmpy.simulate_fmu(
        str(native_fmus[(model_name, version)]), start_values=parameters, input=signal,
        stop_time=n * h, output_interval=h, fmi_type="CoSimulation",
    )  # fmt: skip
    slave = make_slave(model_name, "python")
    for k, v in {**parameters, **inputs}.items():
        setattr(slave, k, v)
    slave.exit_initialization_mode()
    for k in range(n):
        slave.do_step(k * h, h)
    for p in slave.PORTS:
        if p.causality == "output":
            assert result[p.name][-1] == pytest.approx(slave._output(p.name), rel=1e-12, abs=1e-15)


def test_plant_model_exchange_is_the_python_fmi3_editions(native_fmus, built_fmus3):
    """Model Exchange under fmpy's CVode, steered into the end stop (events, contact mode):
    the native FMI 2.0 and 3.0 plants against the Python FMI 3.0 plant."""
    signal = np.array([(0.0, 6.0, 3.0), (1.5, 6.0, 3.0)],
                      dtype=[("time", float), ("u_drive", float), ("u_steer", float)])  # fmt: skip
    common = {"start_values": {"v0": 0.1}, "stop_time": 1.5, "output_interval": 1e-2,
              "fmi_type": "ModelExchange", "relative_tolerance": 1e-8, "input": signal}  # fmt: skip
    python = fmpy.simulate_fmu(str(built_fmus3["TricyclePlant"]), **common)
    assert python["alpha"][-1] > 0.6  # in contact with the upper stop (steer_limit 0.6 rad)
    for version in ("2.0", "3.0"):
        ours = fmpy.simulate_fmu(str(native_fmus[("TricyclePlant", version)]), **common)
        assert len(ours) == len(python)
        for name in ("x", "y", "theta", "alpha", "v", "alpha_dot", "i_drive", "i_steer"):
            span = np.ptp(python[name]) or 1.0
            assert np.max(np.abs(ours[name] - python[name])) <= REL * span, (version, name)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_plant_model_exchange_with_cvode_matches_the_cosimulation(version, native_fmus):
    """The plant's Model Exchange interface under fmpy's CVode, steered into the end stop."""
    fmu = str(native_fmus[("TricyclePlant", version)])
    common = {"start_values": {"v0": 0.1}, "stop_time": 2.0, "output_interval": 1e-2}
    signal = np.array([(0.0, 6.0, 3.0), (2.0, 6.0, 3.0)],
                      dtype=[("time", float), ("u_drive", float), ("u_steer", float)])  # fmt: skip
    me = fmpy.simulate_fmu(fmu, fmi_type="ModelExchange", relative_tolerance=1e-9,
                           input=signal, **common)  # fmt: skip
    cs = fmpy.simulate_fmu(fmu, fmi_type="CoSimulation", input=signal, **common)
    assert cs["alpha"][-1] > 0.6  # against the left stop (steer_limit 0.6 rad)
    for name in ("x", "y", "theta", "alpha", "v", "i_drive"):
        span = np.ptp(cs[name]) or 1.0
        assert np.max(np.abs(me[name][-50:] - cs[name][-50:])) < 1e-4 * span, name


@pytest.mark.parametrize("edition", NATIVE_EDITIONS)
def test_plant_derivatives_and_event_indicators_are_the_models(edition):
    """der(...) are model.derivatives at the current state, inputs and contact mode; the event
    indicators cross zero at the steering end stops."""
    from wmr_components.tricycle_plant import model

    slave = make_slave("TricyclePlant", edition)
    slave.alpha0, slave.v0 = 0.45, 0.2
    slave.exit_initialization_mode()
    slave.u_drive, slave.u_steer, slave.load_force = 5.0, 20.0, 1.0
    for k in range(300):  # steered into the left stop (steer_limit 0.6 rad)
        slave.do_step(k * 1e-3, 1e-3)
    state = [slave._output(n) for n in model.STATE_NAMES]
    p = model.PlantParameters()
    # the contact mode is Model Exchange's discrete state, set at initialization (free at
    # alpha0 = 0.45) and changed only at events, as in the Python FMI 3.0 edition
    contact = model.stop_contact(0.45, 0.0, p)
    expected = model.derivatives(state, 5.0, 20.0, p, model.derived_constants(p), 1.0, contact)
    assert [slave._output(f"der({n})") for n in model.STATE_NAMES] == expected
    assert state[model.IALPHA] > p.steer_limit  # in contact
    upper, lower = model.stop_event_indicators(state[model.IALPHA], p)
    assert slave._output("stop_gap_upper") == upper < 0.0
    assert slave._output("stop_gap_lower") == lower > 0.0


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmpy_compiles_the_shipped_sources(version, native_fmus, tmp_path):
    """An importer's build: fmpy.build.build_platform_binary (CMake) from sources/ only."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    from fmpy.build import build_platform_binary

    fmu = native_fmus[("TricyclePlant", version)]
    unzipdir = Path(fmpy.extract(str(fmu), unzipdir=str(tmp_path / "fmu")))
    shutil.rmtree(unzipdir / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipdir, build_dir=tmp_path / "build")
    common = {"start_values": {"v0": 0.1}, "stop_time": 0.5, "output_interval": 1e-2}
    theirs = fmpy.simulate_fmu(str(unzipdir), **common)
    reference = fmpy.simulate_fmu(str(fmu), **common)
    assert theirs["x"][-1] > 0.03  # it moved (coasting from 0.1 m/s)
    for name in ("x", "y", "theta", "v", "beta_3"):
        assert np.array_equal(theirs[name], reference[name]), name


# --- FMU state, refusals -------------------------------------------------------------------------


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("model_name", NATIVE)
def test_fmu_state_save_restore_and_serialize(model_name, version, tmp_path):
    fmu = native_fmu(model_name, f"native-fmi{version[0]}")
    unzipdir = fmpy.extract(str(fmu), unzipdir=str(tmp_path / "fmu"))
    md = fmpy.read_model_description(unzipdir)
    cls = fmpy.fmi2.FMU2Slave if version == "2.0" else fmpy.fmi3.FMU3Slave
    slave = cls(guid=md.guid, unzipDirectory=unzipdir,
                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="s")  # fmt: skip
    inputs = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    get = slave.getReal if version == "2.0" else slave.getFloat64
    put = slave.setReal if version == "2.0" else slave.setFloat64
    slave.instantiate()
    if version == "2.0":
        slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()

    def run(k0: int, n: int) -> np.ndarray:
        rows = []
        for k in range(k0, k0 + n):
            put(inputs, [0.1 * math.sin(0.3 * k + i) for i in range(len(inputs))])
            slave.doStep(k * 1e-2, 1e-2)
            rows.append(get(outputs))
        return np.array(rows)

    run(0, 20)
    state = slave.getFMUState() if version == "3.0" else slave.getFMUstate()
    serialize = slave.serializeFMUState if version == "3.0" else slave.serializeFMUstate
    deserialize = slave.deserializeFMUState if version == "3.0" else slave.deSerializeFMUstate
    blob = serialize(state)
    first = run(20, 40)
    restored = deserialize(blob)
    (slave.setFMUState if version == "3.0" else slave.setFMUstate)(restored)
    assert np.array_equal(run(20, 40), first)
    (slave.setFMUState if version == "3.0" else slave.setFMUstate)(state)
    assert np.array_equal(run(20, 40), first)
    # a damaged or foreign serialized state is refused (an error status), not read past its end
    from fmpy.fmi1 import FMICallException

    for damaged in (blob[:-3], b"not a state" + blob[11:]):
        with pytest.raises(FMICallException):
            deserialize(damaged)
    slave.terminate()
    slave.freeInstance()


REFUSALS = {
    "nan_input": ("TricyclePlant", {}, {"u_steer": math.nan}, "u_steer"),
    "wheelbase": ("TricyclePlant", {"wheelbase": 0.0}, {}, "wheelbase"),
    "com_offset": ("TricyclePlant", {"com_offset": 0.2}, {}, "com_offset"),
    "alpha0": ("TricyclePlant", {"alpha0": 1.5}, {}, "alpha0"),
    "ka": ("MotorControl", {"ka": -1.0}, {}, "ka"),
    "steer_mode": ("MotorControl", {"steer_mode": 2}, {}, "steer_mode"),
    "nan_alpha": ("MotorControl", {}, {"alpha": math.inf}, "alpha"),
    "k": ("PathController", {"k": 0.0}, {}, "k"),
    "unstable_gains": ("PathController", {"gain_mode": 1, "kp": 1.0, "k1": 1.0, "k0": 2.0}, {},
                       "k0"),
    "approach_angle": ("PathController", {"approach_angle": 2.0}, {}, "approach_angle"),
    "radius": ("PathController", {"path_type": 1, "radius": -1.0}, {}, "radius"),
}  # fmt: skip


@pytest.mark.parametrize("edition", ["python", *NATIVE_EDITIONS])
@pytest.mark.parametrize("case", list(REFUSALS))
def test_bad_values_are_refused_naming_the_variable(case, edition):
    model_name, parameters, inputs, named = REFUSALS[case]
    slave = make_slave(model_name, edition)
    for k, v in parameters.items():
        setattr(slave, k, v)
    with pytest.raises(ValueError, match=rf"\b{named}\b"):
        slave.exit_initialization_mode()
        for k, v in inputs.items():
            setattr(slave, k, v)
        slave._output_cache = None
        slave.do_step(0.0, 1e-3)


WAYPOINTS = "0 0; 1 0.2; 2 -0.1; 3 0.5; 3.5 1.5"


@pytest.mark.parametrize("edition", NATIVE_EDITIONS)
def test_bad_waypoints_are_refused_naming_the_waypoint(edition):
    slave = make_slave("PathController", edition)
    slave.path_type = 3
    slave.waypoints = "x,y; 0 0; 1 zero"
    with pytest.raises(ValueError, match="waypoint '1 zero': expected two numbers"):
        slave.exit_initialization_mode()
    slave = make_slave("PathController", edition)
    slave.path_type = 3
    slave.waypoints = "0 0; 0 0; 1 1"
    with pytest.raises(ValueError, match="waypoints 1 and 2 coincide"):
        slave.exit_initialization_mode()


# --- sanitizers ----------------------------------------------------------------------------------

SANITIZE = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g"]


@pytest.fixture(scope="module")
def sanitized_host(tmp_path_factory) -> Path:
    compiler = native.find_compiler()
    folder = tmp_path_factory.mktemp("asan")
    probe = folder / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    done = subprocess.run([compiler, *SANITIZE, str(probe), "-o", str(folder / "probe")],
                          capture_output=True)  # fmt: skip
    if done.returncode != 0 or subprocess.run([str(folder / "probe")]).returncode != 0:
        pytest.skip("the C compiler here cannot build with -fsanitize=address,undefined")
    exe = folder / "cosim_host"
    subprocess.run(
        [compiler, "-std=c99", "-O1", *SANITIZE, f"-I{native.fmi_header_dir()}", str(C_HOST),
         "-o", str(exe), "-ldl"],
        check=True,
    )  # fmt: skip
    return exe


@pytest.mark.parametrize("figure", ["paper_fig3", "paper_fig4", "paper_fig5"])
def test_sanitized_c_host_runs_the_paper_figures_clean(figure, tmp_path, sanitized_host,
                                                       native_fmus):  # fmt: skip
    """The host and the FMUs' own binaries (rebuilt from their sources/) with ASan + UBSan."""
    scenario = _native(load_scenario(SCENARIOS / f"{figure}.toml"))
    config = _host_config(scenario, tmp_path / "fmus")
    for unzipdir in (tmp_path / "fmus").iterdir():
        if not unzipdir.is_dir():
            continue
        md = fmpy.read_model_description(str(unzipdir))
        sources = unzipdir / "sources"
        files = [f.get("name") for f in _source_files(unzipdir)]
        binary = unzipdir / "binaries" / fmpy.platform / f"{md.coSimulation.modelIdentifier}.so"
        native.compile_binary(native.find_compiler(), sources, files, binary, SANITIZE)
        assert md.guid
    env = {
        "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
        "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
    }
    done = subprocess.run([str(sanitized_host), str(config), str(tmp_path / "out.csv")],
                          env=env, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "runtime error" not in done.stderr and "Sanitizer" not in done.stderr, done.stderr
    # and the run is our master's (the instrumented binaries compute the same numbers)
    theirs, reference = Result.from_csv(tmp_path / "out.csv"), _run(scenario)
    assert len(theirs) == len(reference) > 100
    for name in ("plant.alpha", "plant.omega_steer", "motor.u_steer"):
        span = np.ptp(reference[name]) or 1.0
        assert np.max(np.abs(theirs[name] - reference[name])) <= REL * span, name


def _source_files(unzipdir: Path) -> list:
    from xml.etree import ElementTree as ET

    root = ET.parse(unzipdir / "modelDescription.xml").getroot()
    return root.findall("CoSimulation/SourceFiles/File")
