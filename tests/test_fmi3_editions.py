"""The FMI 3.0 editions of the components (pythonfmu3), run with fmpy directly.

Oracles: the FMI 2.0 editions (the same model functions behind another binding: the
co-simulation results must be identical), fmpy's validator, the Port tables, and for the Model
Exchange plant a tight scipy reference that locates the end-stop contact itself
(``plant_reference.py``: DOP853 at rtol 1e-11 on ``model.derivatives``).
"""

from __future__ import annotations

import math
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from wmr_cosim import build
from wmr_cosim.build.model_description import UNITS

sys.path.insert(0, str(Path(__file__).parent))
from plant_reference import reference_run  # noqa: E402

NAMES = list(build.COMPONENTS)


def _ports(name: str):
    import importlib

    package, class_name = build.COMPONENTS[name]
    module = importlib.import_module(f"wmr_components.{package}.slave")
    cls = getattr(module, class_name)
    return cls.PORTS, cls


@pytest.fixture(scope="module")
def descriptions(built_fmus3):
    return {n: fmpy.read_model_description(str(built_fmus3[n])) for n in NAMES}


# --- model descriptions ----------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_valid_and_as_complete_as_the_fmi2_edition(
    built_fmus3, descriptions, name
):
    assert validate_fmu(str(built_fmus3[name])) == []
    md = descriptions[name]
    assert md.fmiVersion == "3.0"
    ports, cls = _ports(name)
    variables = {v.name: v for v in md.modelVariables}
    units = {u.name for u in md.unitDefinitions}
    for port in ports:
        var = variables[port.name]
        assert var.causality == port.causality, port.name
        assert var.description == port.description, port.name
        if var.type == "Float64" and port.unit:
            assert var.unit == port.unit and port.unit in units, port.name
        for bound in ("min", "max"):
            expected = getattr(port, bound)
            got = getattr(var, bound)
            assert (got is None) == (expected is None), (port.name, bound)
            if expected is not None:
                assert float(got) == expected, (port.name, bound)
        if port.causality == "parameter":
            # tunable where the slave re-reads the parameter at every step (Port.tunable)
            assert var.variability == ("tunable" if port.tunable else "fixed"), port.name
            assert var.initial == "exact", port.name
            expected_start = port.start if port.string else float(port.start)
            got_start = var.start if port.string else float(var.start)
            assert got_start == expected_start, port.name
    for unit in md.unitDefinitions:  # every unit has its SI base-unit exponents
        base = unit.baseUnit
        for si, exponent in UNITS[unit.name].items():
            assert getattr(base, si) == exponent, unit.name
    # outputs: direct feedthrough exactly as declared (inputs among the dependencies)
    inputs = {p.name for p in ports if p.causality == "input"}
    for output in md.outputs:
        declared = next(p for p in ports if p.name == output.variable.name).depends_on
        deps = {d.name for d in output.dependencies} & inputs
        assert deps == set(declared), output.variable.name
    with zipfile.ZipFile(built_fmus3[name]) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    flags = root.find("CoSimulation").attrib
    assert flags["canHandleVariableCommunicationStepSize"] == "true"
    assert flags["canGetAndSetFMUState"] == flags["canSerializeFMUState"] == "true"
    assert [v.name for v in md.modelVariables if v.causality == "independent"] == ["time"]
    if cls.CONTINUOUS_STATES:
        assert md.modelExchange is not None
        assert root.find("ModelExchange").get("canGetAndSetFMUState") == "true"
        assert md.numberOfContinuousStates == len(cls.CONTINUOUS_STATES)
        assert [d.variable.name for d in md.derivatives] == [
            f"der({s})" for s in cls.CONTINUOUS_STATES
        ]
        assert [d.variable.derivative.name for d in md.derivatives] == list(cls.CONTINUOUS_STATES)
        assert md.numberOfEventIndicators == len(cls.EVENT_INDICATORS)
    else:
        assert md.modelExchange is None


def test_plant_derivative_dependencies_follow_the_equations(descriptions):
    md = descriptions["TricyclePlant"]
    deps = {d.variable.name: {v.name for v in d.dependencies} for d in md.derivatives}
    # kinematics: x' = v cos(theta), theta' = v tan(alpha) / l; the voltages reach the
    # mechanics only through the currents (L di/dt = u - R i - ke omega)
    assert deps["der(x)"] == {"v", "theta"}
    assert deps["der(theta)"] == {"v", "alpha"}
    assert deps["der(alpha)"] == {"alpha_dot"}
    assert deps["der(i_drive)"] == {"u_drive", "i_drive", "v", "alpha"}
    assert deps["der(i_steer)"] == {"u_steer", "i_steer", "alpha_dot"}
    assert "u_drive" not in deps["der(v)"] and "load_force" in deps["der(v)"]
    indicators = [
        next(v for v in md.modelVariables if v.valueReference == e.variable.valueReference)
        for e in md.eventIndicators
    ]
    assert [v.name for v in indicators] == ["stop_gap_upper", "stop_gap_lower"]
    assert all({d.name for d in e.dependencies} == {"alpha"} for e in md.eventIndicators)


# --- co-simulation: FMI 3.0 edition == FMI 2.0 edition ---------------------------------------

# non-default parameters, so that setting them is compared too
PARAMETERS = {
    "TricyclePlant": {"mass_platform": 25.0, "alpha0": 0.1, "v0": 0.05},
    "MotorControl": {"ka": 250.0, "kv": 25.0, "steer_mode": 1},  # an Int32 parameter
    # an Int32 and a String parameter: a spline through inline waypoints
    "PathController": {"k": 1.2, "v_cruise": 0.2, "path_type": 3, "waypoints": "0 0; 1 0.3; 2 0.2"},
    "PurePursuit": {"v_cruise": 0.2},
    "Stanley": {"k_stanley": 1.5},
    "PIMotorControl": {"kp": 2.5},
    "TricyclePlantQuasiStatic": {"mass_platform": 25.0, "alpha0": 0.1, "v0": 0.05},
    "CurrentLimiter": {"current_limit_drive": 0.5, "limit_gain": 100.0},
}


def _input_signal(ports, duration: float) -> np.ndarray:
    """Smooth, different, nonzero signals for every input (SI units, moderate values)."""
    inputs = [p.name for p in ports if p.causality == "input"]
    t = np.linspace(0.0, duration, 201)
    signal = np.zeros(len(t), dtype=[("time", np.float64)] + [(n, np.float64) for n in inputs])
    signal["time"] = t
    for i, name in enumerate(inputs):
        signal[name] = 0.15 * (i + 1) + 0.1 * (i + 1) * np.sin((1.0 + 0.7 * i) * t)
    if "u_drive" in inputs:  # drive the plant visibly
        signal["u_drive"] = 6.0 + 3.0 * np.sin(2.0 * t)
        signal["u_steer"] = 2.0 * np.cos(3.0 * t)
    return signal


@pytest.mark.parametrize("name", NAMES)
def test_cosimulation_edition_gives_the_fmi2_editions_results(built_fmus, built_fmus3, name):
    ports, _ = _ports(name)
    duration = 1.0
    runs = [
        fmpy.simulate_fmu(
            str(fmus[name]),
            start_values=PARAMETERS[name],
            input=_input_signal(ports, duration),
            stop_time=duration,
            output_interval=1e-2,
            fmi_type="CoSimulation",
        )
        for fmus in (built_fmus, built_fmus3)
    ]
    outputs = [p.name for p in ports if p.causality == "output"]
    assert len(runs[0]) == len(runs[1]) == 101
    for out in outputs:
        # the same model functions behind both bindings: identical results (1e-12 allows for
        # nothing but a different order of the same floating-point operations)
        assert np.max(np.abs(runs[0][out] - runs[1][out])) <= 1e-12, out
    assert any(np.ptp(runs[1][out]) > 0 for out in outputs)  # the run did something


def _vrs(md, names):
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    return [by_name[n] for n in names]


@pytest.mark.parametrize("name", NAMES)
def test_state_save_restore_and_reset_replay_exactly(built_fmus3, descriptions, tmp_path, name):
    md = descriptions[name]
    ports, _ = _ports(name)
    unzip = fmpy.extract(str(built_fmus3[name]), unzipdir=str(tmp_path / name))
    fmu = fmpy.fmi3.FMU3Slave(
        guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier
    )
    fmu.instantiate()
    inputs = [p.name for p in ports if p.causality == "input"]
    u = _vrs(md, inputs)
    y = _vrs(md, [p.name for p in ports if p.causality == "output"])

    def start() -> None:
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()

    def run(k0: int, n: int) -> list[list[float]]:
        rows = []
        for k in range(k0, k0 + n):
            t = k * 1e-2
            # the plant gets volts, the controllers moderate poses, speeds and angles
            scale = 8.0 if name == "TricyclePlant" else 0.2
            fmu.setFloat64(u, [scale * (0.5 + math.sin((1 + i) * t)) for i in range(len(u))])
            fmu.doStep(t, 1e-2)
            rows.append(fmu.getFloat64(y))
        return rows

    start()
    run(0, 20)
    state = fmu.getFMUState()
    serialized = fmu.serializeFMUState(state)
    first = run(20, 30)
    assert len({tuple(r) for r in first}) > 1  # the outputs move
    fmu.setFMUState(state)
    assert run(20, 30) == first
    fmu.setFMUState(fmu.deserializeFMUState(serialized))
    assert run(20, 30) == first
    fmu.freeFMUState(state)
    # fmi3Reset: back to the instantiated state; the same run gives the same rows
    fmu.reset()
    start()
    run(0, 20)
    assert run(20, 30) == first
    fmu.terminate()
    fmu.freeInstance()


# --- the Model Exchange plant --------------------------------------------------------------


def _me_run(path, duration: float, h: float, start: dict, rtol: float):
    """fmpy's simulate_fmu on the ME interface (its bundled CVode); rows at t_k = k h and
    the times of the events it handled."""
    result = fmpy.simulate_fmu(
        str(path),
        stop_time=duration,
        output_interval=h,
        fmi_type="ModelExchange",
        relative_tolerance=rtol,
        start_values=start,
        record_events=True,
    )
    t = result["time"]
    k = np.round(t / h)
    regular = np.abs(t - k * h) < 1e-12
    _, first = np.unique(k[regular], return_index=True)
    return result[regular][first], np.unique(t[~regular])


STATE_COLUMNS = ("x", "y", "theta", "alpha", "v", "alpha_dot", "i_drive", "i_steer")


def _compare(rows, states: np.ndarray) -> dict[str, float]:
    from wmr_components.tricycle_plant import model

    return {
        n: float(np.max(np.abs(rows[n] - states[: len(rows), model.STATE_NAMES.index(n)])))
        for n in STATE_COLUMNS
    }


def test_model_exchange_plant_agrees_with_the_reference_and_cosimulation_in_free_motion(
    built_fmus3,
):
    from wmr_components.tricycle_plant import model

    p = model.PlantParameters()
    h, n, volts = 1e-3, 1000, (6.0, 0.5)
    start = {"u_drive": volts[0], "u_steer": volts[1], "v0": 0.1}
    ref, switches = reference_run(p, model.initial_state(p, v0=0.1), lambda t: volts, h, n)
    assert switches == []  # alpha stays well inside the stops (0.1 rad at 1 s)
    me, events = _me_run(built_fmus3["TricyclePlant"], n * h, h, start, 1e-8)
    cs = fmpy.simulate_fmu(
        str(built_fmus3["TricyclePlant"]),
        stop_time=n * h,
        output_interval=h,
        fmi_type="CoSimulation",
        start_values=start,
    )
    assert len(events) == 0 and len(me) == n + 1
    me_err, cs_err = _compare(me, ref), _compare(cs, ref)
    scale = {c: float(np.max(np.abs(ref[:, model.STATE_NAMES.index(c)]))) for c in STATE_COLUMNS}
    # CVode (BDF) at rtol 1e-8 with absolute tolerances rtol x nominal (1): its local error
    # control keeps the global error near 1e3 x rtol over these ~1000 steps (measured: 7e-8
    # rad/s on alpha_dot, 3.5e-7 A on i_drive, 2e-8 on the angles). Bound 1e-6 of each
    # state's range (or of 1 where the range is smaller).
    for c in STATE_COLUMNS:
        assert me_err[c] <= 1e-6 * max(scale[c], 1.0), (c, me_err[c])
    # the co-simulation edition (ETDRK4 substeps, docs/model.md: 4e-6 of the range)
    for c in STATE_COLUMNS:
        assert cs_err[c] <= 4e-6 * max(scale[c], 1.0), (c, cs_err[c])


@pytest.fixture(scope="module")
def stop_run(built_fmus3):
    """A 6 V steering step that drives the wheel into the upper end stop: it hits at 0.513 s,
    bounces off at 0.565 s and comes back to rest against it at 0.605 s."""
    from wmr_components.tricycle_plant import model

    p = model.PlantParameters()
    h, n, volts = 1e-3, 800, (6.0, 6.0)
    start = {"u_drive": volts[0], "u_steer": volts[1], "v0": 0.1}
    ref, switches = reference_run(p, model.initial_state(p, v0=0.1), lambda t: volts, h, n)
    me, events = _me_run(built_fmus3["TricyclePlant"], n * h, h, start, 1e-8)
    cs = fmpy.simulate_fmu(
        str(built_fmus3["TricyclePlant"]),
        stop_time=n * h,
        output_interval=h,
        fmi_type="CoSimulation",
        start_values=start,
    )
    return {"ref": ref, "switches": switches, "me": me, "events": events, "cs": cs, "p": p}


def test_model_exchange_plant_locates_the_end_stop_contact(stop_run):
    p, ref = stop_run["p"], stop_run["ref"]
    switches, events = stop_run["switches"], stop_run["events"]
    assert len(switches) == 3 and ref[:, 3].max() > p.steer_limit  # contact, bounce, contact
    # every contact change of the reference is an event of the FMU, located by CVode's root
    # finding on the indicators stop_gap_upper/lower (measured 2e-8 to 2e-7 s at rtol 1e-8)
    assert len(events) == len(switches)
    for t_ref, t_me in zip(switches, events, strict=True):
        assert abs(t_me - t_ref) <= 2e-6, (t_ref, t_me)
    # at each event the steering angle is at the stop (the indicator's zero)
    for t_me in events:
        k = int(round(t_me / 1e-3))
        assert abs(ref[k, 3] - p.steer_limit) < 2e-3  # within one step's travel (2 rad/s)


def test_model_exchange_is_accurate_through_the_contact_where_cosimulation_is_not(stop_run):
    me_err = _compare(stop_run["me"], stop_run["ref"])
    cs_err = _compare(stop_run["cs"], stop_run["ref"])
    # ME: the right-hand side is smooth between the located events, so CVode keeps its
    # accuracy (measured 3e-6 to 5e-6 rad/s on alpha_dot, whose range is 2 rad/s; 3e-8 rad
    # on alpha)
    assert me_err["alpha_dot"] <= 2e-5
    assert me_err["alpha"] <= 2e-7
    # CS: the fixed 1.3 ms substep straddles the contact, where the damper torque jumps by
    # c_stop alpha_dot = 2 N m: a first-order error (measured 5.4e-2 rad/s on alpha_dot,
    # 3.5e-4 rad on alpha; docs/model.md states these numbers)
    assert 1e-2 <= cs_err["alpha_dot"] <= 0.1
    assert 1e-4 <= cs_err["alpha"] <= 1e-3
    assert me_err["alpha_dot"] < 1e-3 * cs_err["alpha_dot"]


@pytest.mark.parametrize("interface", ["CoSimulation", "ModelExchange"])
def test_a_bad_parameter_is_refused_naming_it(built_fmus3, interface):
    messages = []
    with pytest.raises(fmpy.fmi1.FMICallException):
        fmpy.simulate_fmu(
            str(built_fmus3["TricyclePlant"]),
            stop_time=0.01,
            output_interval=1e-3,
            fmi_type=interface,
            start_values={"wheelbase": -1.0},
            logger=lambda *args: messages.append(args[-1].decode()),
        )
    assert any("TricyclePlant: parameter wheelbase = -1.0: must be > 0" in m for m in messages)


def test_model_exchange_state_save_restore_keeps_the_contact_mode(
    built_fmus3, descriptions, tmp_path
):
    from ctypes import c_double

    md = descriptions["TricyclePlant"]
    unzip = fmpy.extract(str(built_fmus3["TricyclePlant"]), unzipdir=str(tmp_path / "me"))
    fmu = fmpy.fmi3.FMU3Model(
        guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.modelExchange.modelIdentifier
    )
    fmu.instantiate()
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    nx = md.numberOfContinuousStates

    def derivatives(x: list[float]) -> list[float]:
        fmu.setContinuousStates((c_double * nx)(*x), nx)
        dx = (c_double * nx)()
        fmu.getContinuousStateDerivatives(dx, nx)
        return list(dx)

    from wmr_components.tricycle_plant import model

    p = model.PlantParameters()
    c = model.derived_constants(p)

    def expected(x: list[float], contact: int) -> list[float]:
        return model.derivatives(x, 0.0, 0.0, p, c, 0.0, contact)

    free = [0.0, 0.0, 0.0, 0.5, 0.1, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    pressed = list(free)
    pressed[3] = 0.61  # 10 mrad into the upper stop (steer_limit 0.6 rad), moving into it
    assert expected(pressed, 1) != expected(pressed, 0)
    # the mode is free until an event: the stop does not act yet
    assert derivatives(pressed) == expected(pressed, 0)
    fmu.enterEventMode()
    derivatives(pressed)
    fmu.updateDiscreteStates()  # the event: contact with the upper stop
    fmu.enterContinuousTimeMode()
    assert derivatives(pressed) == expected(pressed, 1)
    saved = fmu.getFMUState()
    fmu.enterEventMode()
    derivatives(free)
    fmu.updateDiscreteStates()  # back to free
    fmu.enterContinuousTimeMode()
    assert derivatives(pressed) == expected(pressed, 0)
    fmu.setFMUState(saved)  # the saved state's mode is contact
    assert derivatives(pressed) == expected(pressed, 1)
    fmu.freeFMUState(saved)
    fmu.terminate()
    fmu.freeInstance()


def test_both_editions_run_side_by_side_in_one_process(built_fmus, built_fmus3, tmp_path):
    """Their bundles have distinct module names (wmr_fmu_* and wmr_fmu3_*), so instances of
    both editions live in one process at once and do not share state."""
    from fmpy.fmi2 import FMU2Slave

    units = []
    for edition, path in (
        ("fmi2", built_fmus["TricyclePlant"]),
        ("fmi3", built_fmus3["TricyclePlant"]),
    ):
        md = fmpy.read_model_description(str(path))
        unzip = fmpy.extract(str(path), unzipdir=str(tmp_path / edition))
        cls = FMU2Slave if edition == "fmi2" else fmpy.fmi3.FMU3Slave
        fmu = cls(
            guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier
        )
        fmu.instantiate()
        if edition == "fmi2":
            fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        get, set_ = (
            (fmu.getReal, fmu.setReal) if edition == "fmi2" else (fmu.getFloat64, fmu.setFloat64)
        )
        units.append((fmu, md, get, set_))
    rows = {0: [], 1: []}
    for k in range(100):
        for i, (fmu, md, get, set_) in enumerate(units):
            # different voltages per edition first, then the same: no state is shared
            volts = [6.0, 3.0] if (k >= 50 or i == 0) else [1.0, -4.0]
            set_(_vrs(md, ["u_drive", "u_steer"]), volts)
            fmu.doStep(k * 1e-2, 1e-2)
            rows[i].append(get(_vrs(md, ["v", "alpha"])))
    # each instance gives what the plain-Python slave gives with its own inputs
    from wmr_components.tricycle_plant.slave import TricyclePlant

    for i in (0, 1):
        slave = TricyclePlant(instance_name=f"plain{i}")
        slave.exit_initialization_mode()
        expected = []
        for k in range(100):
            volts = [6.0, 3.0] if (k >= 50 or i == 0) else [1.0, -4.0]
            slave.u_drive, slave.u_steer = volts
            slave.do_step(k * 1e-2, 1e-2)
            expected.append([slave._output("v"), slave._output("alpha")])
        assert rows[i] == expected, i
    assert rows[0][49] != rows[1][49]  # the two runs differ
    for fmu, *_ in units:
        fmu.terminate()
        fmu.freeInstance()
