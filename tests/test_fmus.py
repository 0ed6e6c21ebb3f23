"""The built FMUs through fmpy: model descriptions, standalone runs, the three together in one
process, FMU state, reset, and the declared output dependencies.

Only the FMI plumbing is under test here (the physics is tested on the plain-Python slaves):
the FMUs run the same code, so through FMI they must reproduce it bit for bit.

Every test that loads an FMU binary does so in a fresh interpreter (``isolated``): after a
failing FMI call a pythonfmu instance can segfault the host, and pythonfmu 0.7.0 has a
reference-count bug at instantiation (``test_same_fmu_twice_in_one_process``); a crash or
a hang in a child process fails one test instead of killing the session, and each test
starts from a clean interpreter.
The child functions are module-level (spawn pickles them by name); they return plain data and
the assertions run in the parent.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import shutil
import traceback
from collections.abc import Iterator
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import MOTOR_OUTPUTS, PATH_OUTPUTS, PLANT_OUTPUTS
from fmpy.validation import validate_fmu

NAMES = ("TricyclePlant", "MotorControl", "PathController")
OUTPUTS = {
    "TricyclePlant": PLANT_OUTPUTS,
    "MotorControl": MOTOR_OUTPUTS,
    "PathController": PATH_OUTPUTS,
}
H = 1e-3
FIG4_PLANT = {"y0": 0.05, "theta0": math.asin(0.043 / 0.167), "v0": 0.167}


def _child(conn, func, args) -> None:
    try:
        result = ("ok", func(*args))
    except BaseException:  # report anything, the parent turns it into a test failure
        result = ("error", traceback.format_exc())
    conn.send(result)
    conn.close()


def isolated(func, *args, timeout: float = 120.0):
    """Run func(*args) in a fresh interpreter (spawn) and return its result.

    A crash (segfault), a hang (killed after ``timeout`` s) or an exception in the child
    fails the calling test with what is known about it.
    """
    context = multiprocessing.get_context("spawn")
    receiver, sender = context.Pipe(duplex=False)
    proc = context.Process(target=_child, args=(sender, func, args), daemon=True)
    proc.start()
    sender.close()
    what = f"{func.__name__}{args!r}"
    try:
        if not receiver.poll(timeout):
            proc.kill()
            pytest.fail(f"{what} did not finish within {timeout} s (killed)")
        try:
            status, payload = receiver.recv()
        except EOFError:
            proc.join(10.0)
            pytest.fail(f"the process running {what} crashed (exit code {proc.exitcode})")
    finally:
        proc.join(10.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
        receiver.close()
    if status == "error":
        pytest.fail(f"{what} raised in the child process:\n{payload}")
    return payload


@pytest.fixture
def unzip_root(tmp_path) -> Iterator[Path]:
    """Parent folder for fmpy.extract in the children; removed after the test."""
    root = tmp_path / "unzipped"
    root.mkdir()
    yield root
    shutil.rmtree(root, ignore_errors=True)


@pytest.fixture(scope="module", params=["python", "native-fmi2"])
def fmus(request, built_fmus) -> dict[str, Path]:
    """The three FMUs of one edition (every test of this module runs on each FMI 2.0
    edition: the pythonfmu FMUs and the native C FMUs; tests/editions.py)."""
    if request.param == "python":
        return built_fmus
    from editions import native_fmu

    return {name: native_fmu(name, request.param) for name in NAMES}


@pytest.fixture(scope="module")
def descriptions(fmus):
    return {name: fmpy.read_model_description(str(fmus[name])) for name in NAMES}


# --- FMI helpers used in the child processes -----------------------------------------------


class Instance:
    """An fmpy FMU2Slave with name-based get/set (one FMI call per batch of names)."""

    def __init__(self, fmu_path: str, unzip_root: str, instance_name: str):
        from fmpy.fmi2 import FMU2Slave

        self.md = fmpy.read_model_description(fmu_path)
        unzipdir = Path(unzip_root) / instance_name
        self.unzipdir = fmpy.extract(fmu_path, unzipdir=unzipdir)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.fmu.instantiate()

    def set(self, values: dict[str, float]) -> None:
        reals = {n: v for n, v in values.items() if self.types[n] == "Real"}
        ints = {n: v for n, v in values.items() if self.types[n] == "Integer"}
        strings = {n: v for n, v in values.items() if self.types[n] == "String"}
        if strings:
            self.fmu.setString([self.vr[n] for n in strings], list(strings.values()))
        if reals:
            self.fmu.setReal([self.vr[n] for n in reals], list(reals.values()))
        if ints:
            self.fmu.setInteger([self.vr[n] for n in ints], [int(v) for v in ints.values()])

    def get(self, names) -> dict[str, float]:
        return dict(zip(names, self.fmu.getReal([self.vr[n] for n in names]), strict=True))

    def initialize(self, parameters: dict[str, float] | None = None) -> None:
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(parameters or {})
        self.fmu.exitInitializationMode()

    def step(self, k: int) -> None:
        self.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)


@contextlib.contextmanager
def instances(paths: dict[str, str], unzip_root: str, *names: str) -> Iterator[list[Instance]]:
    """Instantiate the named FMUs; terminate and free them afterwards if every call went well
    (after a failed FMI call a pythonfmu instance must not be called again)."""
    made: list[Instance] = []
    ok = False
    try:
        for i, name in enumerate(names):
            made.append(Instance(paths[name], unzip_root, f"{name.lower()}{i}"))
        yield made
        ok = True
    finally:
        if ok:
            for inst in made:
                inst.fmu.terminate()
                inst.fmu.freeInstance()


def _paths(fmus) -> dict[str, str]:
    return {name: str(path) for name, path in fmus.items() if name in NAMES}


# --- 1. model descriptions (no binary loaded) ----------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_valid_and_complete(fmus, descriptions, name):
    assert validate_fmu(str(fmus[name])) == []
    md = descriptions[name]
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    de = md.defaultExperiment
    assert de is not None and float(de.stopTime) > 0.0 and float(de.stepSize) > 0.0
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description and v.description.strip(), v.name
        if v.type == "Real":
            # every Real of these components has a unit ("1" when dimensionless), declared
            assert v.unit, v.name
            assert v.unit in units, (v.name, v.unit)


def test_units_of_some_variables(descriptions):
    def unit(name, var):
        return next(v.unit for v in descriptions[name].modelVariables if v.name == var)

    assert unit("TricyclePlant", "x") == "m"
    assert unit("TricyclePlant", "u_drive") == "V"
    assert unit("TricyclePlant", "omega_drive") == "rad/s"
    assert unit("TricyclePlant", "inertia_platform") == "kg.m2"
    assert unit("MotorControl", "u_steer") == "V"
    assert unit("MotorControl", "kv") == "1/s"
    assert unit("PathController", "alpha_ref") == "rad"
    assert unit("PathController", "k0") == "1/s3"
    volt = next(u for u in descriptions["TricyclePlant"].unitDefinitions if u.name == "V")
    b = volt.baseUnit
    assert (b.kg, b.m, b.s, b.A) == (1, 2, -3, -1)


# --- 2. each FMU alone through fmpy.simulate_fmu ------------------------------------------


def _simulate(path: str, kwargs: dict):
    return fmpy.simulate_fmu(path, **kwargs)


def test_plant_alone_speeds_up_under_constant_voltage(edition_fmus):
    res = isolated(
        _simulate,
        str(edition_fmus["TricyclePlant"]),
        {
            "start_values": {"u_drive": 5.0},
            "stop_time": 1.0,
            "output_interval": H,
            "output": ["v", "x", "y", "theta", "omega_drive"],
        },
    )
    v = res["v"]
    assert v[0] == 0.0 and v[-1] > 0.1
    assert np.all(np.diff(v) >= 0.0)  # from rest at 5 V the speed only rises
    assert np.all(res["y"] == 0.0) and np.all(res["theta"] == 0.0)  # alpha = 0: straight
    # the same slave in plain Python gives the same numbers (the start value reached the FMU)
    from wmr_components.tricycle_plant.slave import TricyclePlant

    slave = TricyclePlant(instance_name="p")
    slave.u_drive = 5.0
    slave.exit_initialization_mode()
    expected = [slave._output("v")]
    for k in range(len(v) - 1):
        slave.do_step(k * H, H)
        expected.append(slave._output("v"))
    assert np.max(np.abs(v - np.array(expected))) <= 1e-12


def test_path_controller_alone_with_input_signals(edition_fmus):
    t = np.arange(201) * 0.01
    names = ("x", "y", "theta", "v")
    signals = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
    signals["time"] = t
    signals["x"] = 0.3 * t
    signals["y"] = 0.05 * np.cos(2.0 * t)
    signals["theta"] = 0.2 * np.sin(3.0 * t)
    signals["v"] = 0.03 + 0.2 * t  # passes through the v_min guard at the start
    k = 1.5
    res = isolated(
        _simulate,
        str(edition_fmus["PathController"]),
        {
            "start_values": {"k": k},
            "input": signals,
            "stop_time": 2.0,
            "output_interval": 0.01,
            "output": ["alpha_ref", "e_y", "x", "y", "theta", "v"],
        },
    )
    kp, k1, k0 = 3.0 * k, 3.0 * k * k, k**3
    expected = []
    for y, theta, v in zip(res["y"], res["theta"], res["v"], strict=True):
        # eq. (13) for the inputs the FMU held at that row (line along +X: e_y = y)
        v_eff = max(abs(v), 0.05)
        alpha = 0.16 / (kp * v_eff**2) * (-k1 * v * math.sin(theta) - k0 * y)
        expected.append(min(0.5, max(-0.5, alpha)))
    assert np.max(np.abs(res["alpha_ref"] - np.array(expected))) < 1e-12
    assert np.array_equal(res["e_y"], res["y"])
    assert np.ptp(res["alpha_ref"]) > 0.1  # the signals really moved the output
    assert np.any(res["v"] < 0.05)  # ... and the guard was active for a while


def test_motor_control_alone_with_constant_inputs(edition_fmus):
    """Constant measurements, no plant: eq. (7) integrates a constant error into a ramp."""
    v_ref, alpha, alpha_ref = 1e-4, 0.2, 0.2005
    res = isolated(
        _simulate,
        str(edition_fmus["MotorControl"]),
        {
            "start_values": {"v_ref": v_ref, "alpha": alpha, "alpha_ref": alpha_ref},
            "stop_time": 1.0,
            "output_interval": H,
            "output": [
                "u_drive",
                "u_steer",
                "omega_drive_model",
                "alpha_model",
                "omega_drive_target",
            ],
        },
    )
    t = res["time"]
    ka, kv, kp, r = 300.0, 30.0, 3.0, 0.06
    omega_ref = v_ref / (r * math.cos(alpha))
    assert res["omega_drive_target"] == pytest.approx(omega_ref, rel=1e-14)
    # u = ka kv integral(Omega_ref - 0) dt = ka kv Omega_ref t (below the 24 V limit here)
    assert res["u_drive"] == pytest.approx(ka * kv * omega_ref * t, rel=1e-9, abs=1e-12)
    steer_ref = kp * (alpha_ref - alpha)  # eq. (10), n_s = 1
    assert res["u_steer"] == pytest.approx(ka * kv * steer_ref * t, rel=1e-9, abs=1e-12)
    assert res["u_drive"][-1] < 24.0 and res["u_steer"][-1] < 24.0
    # reference models (8), (9) from their start values
    assert res["omega_drive_model"] == pytest.approx(omega_ref * (1 - np.exp(-kv * t)), abs=1e-14)
    alpha_star = alpha_ref + (alpha - alpha_ref) * np.exp(-kp * t)
    assert res["alpha_model"] == pytest.approx(alpha_star, abs=1e-14)


# --- 3. the three FMUs in one process ------------------------------------------------------


def _fmi_loop(paths: dict[str, str], unzip_root: str, n_steps: int):
    """conftest.run_slave_loop's loop through FMI calls, then the plain-Python loop in the
    same process (the bundled packages and wmr_components side by side)."""
    from conftest import run_slave_loop

    rec = {n: np.empty(n_steps + 1) for n in (*PLANT_OUTPUTS, *MOTOR_OUTPUTS, *PATH_OUTPUTS)}
    with instances(paths, unzip_root, *NAMES) as (plant, motor, path):
        plant.initialize(FIG4_PLANT)
        motor.initialize()
        path.initialize()
        for k in range(n_steps + 1):
            p_out = plant.get(PLANT_OUTPUTS)
            path.set({n: p_out[n] for n in ("x", "y", "theta", "v")})
            c_out = path.get(PATH_OUTPUTS)
            motor.set(
                {
                    "alpha": p_out["alpha"],
                    "omega_steer": p_out["omega_steer"],
                    "omega_drive": p_out["omega_drive"],
                    "alpha_ref": c_out["alpha_ref"],
                    "v_ref": c_out["v_ref"],
                }
            )
            m_out = motor.get(MOTOR_OUTPUTS)
            plant.set({"u_drive": m_out["u_drive"], "u_steer": m_out["u_steer"]})
            for n, value in (*p_out.items(), *c_out.items(), *m_out.items()):
                rec[n][k] = value
            if k == n_steps:
                break
            for inst in (plant, path, motor):
                inst.step(k)
    return rec, run_slave_loop(n_steps * H, plant=FIG4_PLANT)


def test_three_fmus_in_one_process_match_the_plain_python_loop(fmus, unzip_root):
    rec, ref = isolated(_fmi_loop, _paths(fmus), str(unzip_root), 500)
    for name in rec:
        # same code and the same doubles through ctypes: identical (1e-12 allowed)
        assert np.max(np.abs(rec[name] - ref[name])) <= 1e-12, name
    assert np.ptp(rec["alpha"]) > 0.1 and np.ptp(rec["e_y"]) > 0.01  # the loop did move


def _twice(path: str, unzip_root: str) -> bool:
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(path)
    unzipdir = fmpy.extract(path, unzipdir=Path(unzip_root) / "twice")
    made = []
    for name in ("first", "second"):
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, H)
        made.append(fmu)
    for fmu in made:
        fmu.terminate()
        fmu.freeInstance()
    return True


@pytest.mark.parametrize("name", NAMES)
def test_same_fmu_twice_in_one_process(fmus, unzip_root, name):
    """Two instances of one FMU alive in one process (FMI 2.0 allows it; the FMUs do not
    declare canBeInstantiatedOnlyOncePerProcess).

    Regression test: pythonfmu 0.7.0's findClass re-executes the entry script with the
    module dict as globals and then Py_DECREFs that borrowed dict; an entry script that
    holds no reference to its globals lost its module dict at the first instantiation and
    the second one crashed (or spun forever).
    """
    assert isolated(_twice, str(fmus[name]), str(unzip_root)) is True


# --- 4. FMU state, serialization, reset ----------------------------------------------------


def plant_inputs(k: int) -> dict[str, float]:
    return {"u_drive": 5.0 + 3.0 * math.sin(0.05 * k), "u_steer": 4.0 * math.cos(0.07 * k)}


def motor_inputs(k: int) -> dict[str, float]:
    return {
        "alpha_ref": 0.1 * math.sin(0.01 * k),
        "v_ref": 0.167,
        "alpha": 0.05 * math.sin(0.013 * k),
        "omega_steer": 0.3 * math.cos(0.02 * k),
        "omega_drive": 2.8 + 0.1 * math.sin(0.03 * k),
        "omega_steer_ref": 0.2,
    }


def path_inputs(k: int) -> dict[str, float]:
    return {"x": 1e-3 * k, "y": 0.05 - 1e-4 * k, "theta": 0.2 * math.cos(0.01 * k), "v": 0.167}


STATE_CASES = {
    "TricyclePlant": (plant_inputs, {"v0": 0.1, "alpha0": 0.05}),
    "MotorControl": (motor_inputs, {"ka": 250.0}),
    "PathController": (path_inputs, {"line_heading": 0.3}),
}


def _run_steps(inst: Instance, inputs, k0: int, n: int) -> np.ndarray:
    """Steps k0 .. k0+n-1 with inputs(k); the outputs after each step, as an array."""
    names = OUTPUTS[inst.md.modelName]
    rows = []
    for k in range(k0, k0 + n):
        inst.set(inputs(k))
        inst.step(k)
        rows.append(list(inst.get(names).values()))
    return np.array(rows)


def _state_replay(path: str, unzip_root: str, name: str):
    inputs, parameters = STATE_CASES[name]
    with instances({name: path}, unzip_root, name) as (inst,):
        inst.initialize(parameters)
        _run_steps(inst, inputs, 0, 50)
        state = inst.fmu.getFMUstate()
        first = _run_steps(inst, inputs, 50, 100)
        inst.fmu.setFMUstate(state)
        again = _run_steps(inst, inputs, 50, 100)
        blob = inst.fmu.serializeFMUstate(state)
        inst.fmu.freeFMUstate(state)
        restored = inst.fmu.deSerializeFMUstate(blob)
        inst.fmu.setFMUstate(restored)
        from_blob = _run_steps(inst, inputs, 50, 100)
        inst.fmu.freeFMUstate(restored)
    return first, again, from_blob, len(blob)


@pytest.mark.parametrize("name", NAMES)
def test_get_set_and_serialized_fmu_state_replay_bit_identically(fmus, unzip_root, name):
    first, again, from_blob, size = isolated(_state_replay, str(fmus[name]), str(unzip_root), name)
    assert np.ptp(first, axis=0).max() > 0.0  # outputs change over those steps
    assert np.array_equal(first, again)
    assert size > 0 and np.array_equal(first, from_blob)


def _reset_rerun(path: str, unzip_root: str, name: str):
    inputs, parameters = STATE_CASES[name]
    with instances({name: path}, unzip_root, name) as (inst,):
        inst.initialize(parameters)
        first = _run_steps(inst, inputs, 0, 150)
        inst.fmu.reset()
        inst.initialize(parameters)
        second = _run_steps(inst, inputs, 0, 150)
    return first, second


@pytest.mark.parametrize("name", NAMES)
def test_reset_and_rerun_is_bit_identical(fmus, unzip_root, name):
    first, second = isolated(_reset_rerun, str(fmus[name]), str(unzip_root), name)
    assert np.ptp(first, axis=0).max() > 0.0
    assert np.array_equal(first, second)


# --- 5. declared output dependencies vs behaviour ------------------------------------------

DEPENDENCY_CASES = {
    # name: operating points (parameters, inputs) at which no output is saturated or clipped,
    # so that a generic perturbation shows every real dependency
    "TricyclePlant": [
        ({"v0": 0.2, "alpha0": 0.1}, {"u_drive": 3.0, "u_steer": 0.5, "load_force": 2.0})
    ],
    "MotorControl": [
        ({"steer_mode": 0}, {**motor_inputs(0), "alpha_ref": 0.01, "omega_steer": 0.02}),
        ({"steer_mode": 1}, {**motor_inputs(0), "omega_steer": 0.19, "omega_steer_ref": 0.2}),
    ],
    "PathController": [
        ({"line_heading": 0.3, "line_x": 0.1}, {"x": 0.5, "y": 0.2, "theta": 0.25, "v": 0.2}),
        # an open curved path near its end: the pose moves the reference point (e_theta) and
        # the distance left (v_ref braking to the stop)
        (
            {"path_type": 3, "waypoints": "0 0; 1 0.3; 2 0.2", "v_cruise": 0.3},
            {"x": 1.95, "y": 0.22, "theta": -0.05, "v": 0.2},
        ),
    ],
}


def _observe(path: str, unzip_root: str, name: str, case: int):
    """Perturb each input at a communication point (get-after-set): which outputs change?"""
    parameters, values = DEPENDENCY_CASES[name][case]
    with instances({name: path}, unzip_root, name) as (inst,):
        inputs = [v.name for v in inst.md.modelVariables if v.causality == "input"]
        outputs = [v.name for v in inst.md.modelVariables if v.causality == "output"]
        inst.initialize(parameters)
        base_inputs = {n: values[n] for n in inputs}
        for k in range(3):  # a few steps: integrators started, outputs non-trivial
            inst.set(base_inputs)
            inst.step(k)
        inst.set(base_inputs)
        base = inst.get(outputs)
        observed = {o: [] for o in outputs}
        restored = True
        for i in inputs:
            inst.set({i: base_inputs[i] + 0.0137 * (1.0 + abs(base_inputs[i]))})
            changed = inst.get(outputs)
            for o in outputs:
                if changed[o] != base[o]:
                    observed[o].append(i)
            inst.set({i: base_inputs[i]})
            restored &= inst.get(outputs) == base  # setting back restores: no side effect
    return base, observed, restored


@pytest.fixture(scope="module")
def dependencies(fmus, descriptions, tmp_path_factory):
    """name -> (declared, observed): output -> set of inputs; observed is the union over the
    operating points (steer_mode 0 and 1 for the motor control)."""
    root = tmp_path_factory.mktemp("deps")
    result = {}
    for name in NAMES:
        md = descriptions[name]
        inputs = {v.name for v in md.modelVariables if v.causality == "input"}
        declared = {
            # direct feedthrough from inputs (a Model Exchange FMU also lists the states)
            o.variable.name: inputs
            if o.dependencies is None
            else {d.name for d in o.dependencies} & inputs
            for o in md.outputs
        }
        observed = {o: set() for o in declared}
        for case in range(len(DEPENDENCY_CASES[name])):
            base, seen, restored = isolated(
                _observe, str(fmus[name]), str(root / f"{name}{case}"), name, case
            )
            assert restored, name
            if name == "MotorControl":
                assert max(abs(base["u_drive"]), abs(base["u_steer"])) < 24.0  # not clipped
            if name == "PathController":
                assert abs(base["alpha_ref"]) < 0.5  # not clipped
            for o, ins in seen.items():
                observed[o] |= set(ins)
        result[name] = (declared, observed)
    shutil.rmtree(root, ignore_errors=True)
    return result


@pytest.mark.parametrize("name", NAMES)
def test_no_undeclared_direct_feedthrough(dependencies, name):
    """An output that reacts to an input within a communication point must declare it (a
    master relies on this to order get/set and to detect algebraic loops)."""
    declared, observed = dependencies[name]
    for o in declared:
        assert observed[o] <= declared[o], (o, observed[o] - declared[o])
    if name != "TricyclePlant":
        assert any(observed.values())  # some feedthrough exists and was detected


@pytest.mark.parametrize("name", ["TricyclePlant", "MotorControl", "PathController"])
def test_declared_dependencies_are_real(dependencies, name):
    """An output declared dependent on an input changes when that input is perturbed."""
    declared, observed = dependencies[name]
    extra = {o: declared[o] - observed[o] for o in declared if declared[o] - observed[o]}
    assert not extra, f"declared but not observed: {extra}"
