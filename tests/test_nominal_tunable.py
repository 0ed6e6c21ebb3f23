"""Nominal values and tunable parameters in the components' model descriptions (issue 19).

Every input and output states its nominal magnitude (``NOMINAL_SIGNALS`` in
``components/component_core.py``, magnitudes of the paper's scenarios), in both FMI editions.
A parameter is ``variability="tunable"`` only where the slave reads it again at every step;
the tests set such a parameter between two steps through fmpy and see it act, and set a fixed
one, which the FMU ignores with a warning (pythonfmu turns an exception into fmi2Fatal, which
would end the instance), leaving the run as if it had not been set.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Iterator
from pathlib import Path

import fmpy
import pytest
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from wmr_components.component_core import NOMINAL_SIGNALS
from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_components.pure_pursuit.slave import PORTS as PURSUIT_PORTS

H = 1e-3  # s


def signals(md) -> list:
    return [v for v in md.modelVariables if v.causality in ("input", "output")]


@pytest.mark.parametrize("edition", ["fmi2", "fmi3"])
def test_every_signal_has_its_nominal_and_tunable_is_declared(edition, built_fmus, built_fmus3):
    fmus = built_fmus if edition == "fmi2" else built_fmus3
    for name, path in fmus.items():
        md = fmpy.read_model_description(str(path), validate=True)
        for v in signals(md):
            if v.type not in ("Real", "Float64"):
                continue
            assert v.nominal is not None, f"{name}.{v.name}"
            assert float(v.nominal) == NOMINAL_SIGNALS[v.name], f"{name}.{v.name}"
    for name, ports in (("MotorControl", MOTOR_PORTS), ("PathController", PATH_PORTS),
                        ("PurePursuit", PURSUIT_PORTS)):  # fmt: skip
        md = fmpy.read_model_description(str(fmus[name]))
        declared = {v.name for v in md.modelVariables if v.variability == "tunable"}
        assert declared == {p.name for p in ports if p.tunable}, name
        assert declared  # each has some


def test_nominals_are_the_scenarios_magnitudes(fig4_result):
    """The table's values are the order of magnitude of the signals in Fig. 4 (within a
    factor of 15 of the run's largest magnitude: y stays within 78 mm of the line here, while
    its nominal 1 m is the size of the paths, e.g. the circle's), so that a tolerance scaled
    by them means about the same for every signal."""
    checked = 0
    for name in fig4_result.names:
        if name == "time":
            continue
        variable = name.split(".", 1)[1]
        if variable not in NOMINAL_SIGNALS:
            continue
        peak = max(abs(float(x)) for x in fig4_result[name])
        if variable in ("u_steer", "i_steer", "omega_steer_ref") or peak == 0.0:
            continue  # the steering motor's transients: Fig. 3 sets their scale (see the table)
        assert 1 / 15 <= NOMINAL_SIGNALS[variable] / peak <= 15.0, (name, peak)
        checked += 1
    assert checked > 20


@pytest.fixture(scope="module")
def fig4_result():
    from wmr_cosim.scenario import default_scenario, load

    with load(default_scenario()).cosimulation() as sim:
        return sim.run()


class Slave:
    """One FMU instance through fmpy's FMU2Slave (or FMU3Slave), initialized at t = 0."""

    def __init__(self, path: Path, name: str, fmi3: bool = False):
        self.md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dir = fmpy.extract(str(path))
        cls = FMU3Slave if fmi3 else FMU2Slave
        self.fmu = cls(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmi3 = fmi3
        if fmi3:
            self.fmu.instantiate(loggingOn=True)
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.instantiate(loggingOn=True)
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0

    def set(self, **values: float) -> None:
        names = list(values)
        refs = [self.vr[n] for n in names]
        if self.fmi3:
            self.fmu.setFloat64(refs, [values[n] for n in names])
        else:
            self.fmu.setReal(refs, [values[n] for n in names])

    def get(self, *names: str) -> list[float]:
        refs = [self.vr[n] for n in names]
        return list(self.fmu.getFloat64(refs) if self.fmi3 else self.fmu.getReal(refs))

    def step(self, n: int = 1, **inputs: float) -> None:
        for _ in range(n):
            if inputs:
                self.set(**inputs)
            self.fmu.doStep(self.t * H, H)  # t_k = k h, counted
            self.t += 1

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def slaves(built_fmus) -> Iterator:
    opened: list[Slave] = []

    def make(component: str, name: str) -> Slave:
        slave = Slave(built_fmus[component], name)
        opened.append(slave)
        return slave

    yield make
    for slave in opened:
        slave.close()


# a moving robot, heading error and steering demand: both motor loops work
MOTOR_INPUTS = {"alpha_ref": 0.2, "v_ref": 0.167, "alpha": 0.0, "omega_steer": 0.0,
                "omega_drive": 2.0}  # fmt: skip


def test_a_tunable_gain_set_between_steps_acts_at_the_next_step(slaves):
    tuned, twin = slaves("MotorControl", "tuned"), slaves("MotorControl", "twin")
    for slave in (tuned, twin):
        slave.step(5, **MOTOR_INPUTS)
    assert tuned.get("u_drive", "u_steer") == twin.get("u_drive", "u_steer")
    before = tuned.get("u_drive", "u_steer")
    assert min(abs(u) for u in before) > 1.0  # both loops drive above the limit set below
    tuned.set(voltage_limit=1.0)  # V: eq. (7)'s output is clipped at +-voltage_limit
    assert tuned.get("voltage_limit") == [1.0]
    # the clip acts at once on the outputs (read again) and at every later step
    assert [abs(u) for u in tuned.get("u_drive", "u_steer")] == [1.0, 1.0]
    tuned.step(3, **MOTOR_INPUTS)
    twin.step(3, **MOTOR_INPUTS)
    assert [abs(u) for u in tuned.get("u_drive", "u_steer")] == [1.0, 1.0]
    assert min(abs(u) for u in twin.get("u_drive", "u_steer")) > 1.0
    # a gain: ka of eq. (7) changes the next voltages
    tuned.set(voltage_limit=24.0, ka=150.0)
    twin.set(voltage_limit=24.0)
    tuned.step(1, **MOTOR_INPUTS)
    twin.step(1, **MOTOR_INPUTS)
    assert tuned.get("u_drive") != twin.get("u_drive")


def test_the_commanded_speed_is_tunable(slaves):
    path = slaves("PathController", "path")
    pose = {"x": 0.0, "y": 0.05, "theta": 0.0, "v": 0.167}
    path.step(2, **pose)
    assert path.get("v_ref") == [0.167]
    path.set(v_cruise=0.1)
    assert path.get("v_ref") == [0.1]  # the straight line: v_ref = v_cruise
    path.step(1, **pose)
    assert path.get("v_ref") == [0.1]


def test_a_fixed_parameter_set_after_initialization_is_ignored_with_a_warning(
    slaves, capfd, caplog
):
    caplog.set_level(logging.INFO)
    path, twin = slaves("PathController", "path"), slaves("PathController", "twin")
    pose = {"x": 0.0, "y": 0.05, "theta": 0.1, "v": 0.167}
    for slave in (path, twin):
        slave.step(2, **pose)
    capfd.readouterr()
    path.set(k=2.0)  # the gains of eq. (12) are computed from k when initialization ends
    said = capfd.readouterr()
    # the FMU's log message reaches fmpy's default logger (printed), or, once our master has
    # run in this process, its dispatching logger (fmpy keeps one logger per process)
    logged = said.out + said.err + caplog.text
    assert "warning" in logged.lower() and "parameter k is fixed after initialization" in logged
    assert path.get("k") == [1.0]
    for slave in (path, twin):
        slave.step(3, **pose)
    assert path.get("alpha_ref", "v_ref") == twin.get("alpha_ref", "v_ref")


def test_a_bad_value_of_a_tunable_parameter_is_refused():
    """On the slave class itself (what the FMU runs): through an FMU the ValueError becomes
    fmi2Fatal (measured with fmpy), after which pythonfmu instances are not safe to call
    again, so the test does not make the FMU fail."""
    from wmr_components.motor_control.slave import MotorControl

    motor = MotorControl(instance_name="motor")
    for name, value in MOTOR_INPUTS.items():
        setattr(motor, name, value)
    motor.exit_initialization_mode()
    motor.do_step(0.0, H)
    with pytest.raises(ValueError, match="kv = -1.0: must be > 0"):
        motor._set_port("kv", -1.0)  # eq. (7) needs kv > 0
    assert motor.kv == 30.0  # the old value stays
    motor._set_port("kv", 20.0)
    assert motor.kv == 20.0
    motor._set_port("steer_mode", 1)  # fixed: ignored (logged as a warning)
    assert motor.steer_mode == 0


def test_fmi3_edition_tunes_the_same_parameters(built_fmus3):
    path = Slave(built_fmus3["PathController"], "path3", fmi3=True)
    try:
        pose = {"x": 0.0, "y": 0.05, "theta": 0.0, "v": 0.167}
        path.step(2, **pose)
        path.set(v_cruise=0.12)
        path.step(1, **pose)
        assert path.get("v_ref") == [0.12]
    finally:
        path.close()
