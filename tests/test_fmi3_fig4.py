"""Fig. 4's closed loop with the FMI 3.0 editions, in a small hand loop over fmpy's FMU objects.

Independent of the master (which runs ``scenarios/paper_fig4_fmi3.toml`` and
``paper_fig4_me.toml`` in ``tests/test_fig4_fmi3_master.py``), this loop runs the scenario's
instances, parameters and connections (read from ``scenarios/paper_fig4.toml``) in the master's
Gauss-Seidel order: plant -> path (every 10th step, 10 ms) -> motor -> plant, all stepped at 1
ms. The same loop runs the FMI 2.0 editions, the FMI 3.0 co-simulation editions and the FMI 3.0
plant through its Model Exchange interface (fmpy's bundled CVode between the communication
points, events handled as fmpy's ``simulate_fmu`` does).

Oracles: the analytic triple-pole solution of eq. (12) (the issue's acceptance: max |e_y -
eq. (12)| <= 5 mm, |e_y(20 s)| <= 1 mm) and the three plant editions against each other.
"""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import fmi3
from fmpy.fmi2 import FMU2Slave

from wmr_cosim.scenario import load_scenario

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper_fig4.toml"
H = 1e-3
PATH_MULTIPLE = 10
DURATION = 20.0


def eq12_triple_pole(t, k, e0, e_dot0):
    """e_y(t) of eq. (12) with the triple pole at -k (e_y''(0) = 0: alpha0 = 0)."""
    c0, c1, c2 = e0, e_dot0 + k * e0, (2 * k * e_dot0 + k * k * e0) / 2
    return (c0 + c1 * t + c2 * t * t) * np.exp(-k * t)


class _NoInput:
    """fmpy's CVodeSolver calls ``input.apply(t)``; the loop sets the inputs itself."""

    def apply(self, t: float) -> None:
        pass


class Unit:
    """One FMU instance of the hand loop: co-simulation (FMI 2.0 or 3.0) or FMI 3.0 Model
    Exchange, integrated with fmpy's CVode between communication points."""

    def __init__(self, path: Path, name: str, parameters: dict, tmp: Path, me: bool = False):
        md = fmpy.read_model_description(str(path))
        self.md, self.me = md, me
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        unzip = fmpy.extract(str(path), unzipdir=str(tmp / name))
        fmi2 = md.fmiVersion == "2.0"
        if fmi2:
            self.fmu = FMU2Slave(
                guid=md.guid,
                unzipDirectory=unzip,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=name,
            )
            self.get, self.set = self.fmu.getReal, self.fmu.setReal
        else:
            interface = md.modelExchange if me else md.coSimulation
            cls = fmi3.FMU3Model if me else fmi3.FMU3Slave
            self.fmu = cls(
                guid=md.guid,
                unzipDirectory=unzip,
                modelIdentifier=interface.modelIdentifier,
                instanceName=name,
            )
            self.get, self.set = self.fmu.getFloat64, self.fmu.setFloat64
        self.fmu.instantiate()
        if fmi2:
            self.fmu.setupExperiment(startTime=0.0)
        self.set([self.vr[n] for n in parameters], list(parameters.values()))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.events: list[float] = []
        if me:
            done = False
            while not done:
                done = not self.fmu.updateDiscreteStates()[0]
            self.fmu.enterContinuousTimeMode()
            from fmpy.sundials import CVodeSolver

            self.solver = CVodeSolver(
                nx=md.numberOfContinuousStates,
                nz=md.numberOfEventIndicators,
                get_x=self.fmu.getContinuousStates,
                set_x=self.fmu.setContinuousStates,
                get_dx=self.fmu.getContinuousStateDerivatives,
                get_z=self.fmu.getEventIndicators,
                get_nominals=self.fmu.getNominalsOfContinuousStates,
                set_time=self.fmu.setTime,
                input=_NoInput(),
                startTime=0.0,
                maxStep=H,
                relativeTolerance=1e-8,
            )

    def vrs(self, names) -> list[int]:
        return [self.vr[n] for n in names]

    def step(self, t: float, h: float) -> None:
        if not self.me:
            self.fmu.doStep(t, h)
            return
        # the inputs were just set (held over the step): restart the solver from t
        self.solver.reset(t)
        t_end = t + h
        while t < t_end - 1e-15:
            state_event, _roots, t = self.solver.step(t, t_end)
            self.fmu.setTime(t)
            if state_event:
                self.events.append(t)
                self.fmu.enterEventMode()
                while self.fmu.updateDiscreteStates()[0]:
                    pass
                self.fmu.enterContinuousTimeMode()
                self.solver.reset(t)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


PLANT_OUT = ["x", "y", "theta", "v", "alpha", "omega_steer", "omega_drive"]


def fig4_loop(plant_fmu: Path, motor_fmu: Path, path_fmu: Path, tmp: Path, me: bool = False):
    """The Fig. 4 loop for 20 s; e_y and the plant's outputs at every path step (10 ms)."""
    scenario = load_scenario(SCENARIO)
    params = {n: dict(i.parameters) for n, i in scenario.instances.items()}
    plant = Unit(plant_fmu, "plant", params["plant"], tmp, me=me)
    motor = Unit(motor_fmu, "motor", params["motor"], tmp)
    path = Unit(path_fmu, "path", params["path"], tmp)
    p_out = plant.vrs(PLANT_OUT)
    path_in, path_out = path.vrs(["x", "y", "theta", "v"]), path.vrs(["alpha_ref", "v_ref", "e_y"])
    m_in = motor.vrs(["alpha_ref", "v_ref", "alpha", "omega_steer", "omega_drive"])
    m_out, p_in = motor.vrs(["u_drive", "u_steer"]), plant.vrs(["u_drive", "u_steer"])
    n = int(round(DURATION / H))
    rows = []
    alpha_ref = v_ref = 0.0
    for k in range(n + 1):
        t = k * H
        x, y, theta, v, alpha, w_steer, w_drive = plant.get(p_out)
        if k % PATH_MULTIPLE == 0:
            path.set(path_in, [x, y, theta, v])
            alpha_ref, v_ref, e_y = path.get(path_out)
            rows.append((t, e_y, y, theta, alpha, v))
        if k == n:
            break
        motor.set(m_in, [alpha_ref, v_ref, alpha, w_steer, w_drive])
        plant.set(p_in, motor.get(m_out))
        plant.step(t, H)
        motor.step(t, H)
        if k % PATH_MULTIPLE == 0:
            path.step(t, PATH_MULTIPLE * H)
    events = plant.events
    for unit in (plant, motor, path):
        unit.close()
    columns = np.array(rows)
    return {
        "time": columns[:, 0],
        "e_y": columns[:, 1],
        "y": columns[:, 2],
        "theta": columns[:, 3],
        "alpha": columns[:, 4],
        "v": columns[:, 5],
        "events": events,
        "params": params,
    }


@pytest.fixture(scope="module")
def loops(built_fmus, built_fmus3, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fig4_loops")
    names = ("TricyclePlant", "MotorControl", "PathController")
    return {
        "fmi2": fig4_loop(*(built_fmus[n] for n in names), tmp / "fmi2"),
        "fmi3": fig4_loop(*(built_fmus3[n] for n in names), tmp / "fmi3"),
        "me": fig4_loop(*(built_fmus3[n] for n in names), tmp / "me", me=True),
    }


@pytest.mark.parametrize("edition", ["fmi2", "fmi3", "me"])
def test_fig4_acceptance(loops, edition):
    r = loops[edition]
    p = r["params"]["plant"]
    k = r["params"]["path"]["k"]
    ref = eq12_triple_pole(r["time"], k, p["y0"], p["v0"] * math.sin(p["theta0"]))
    assert r["time"][-1] == pytest.approx(DURATION, abs=1e-12)
    assert np.max(np.abs(r["e_y"] - ref)) <= 5e-3  # the acceptance: 5 mm
    assert abs(r["e_y"][-1]) <= 1e-3  # and |e_y(20 s)| <= 1 mm
    assert np.max(np.abs(r["v"] - 0.167)) < 2e-3  # the speed loop holds v, as the paper assumes


def test_fmi3_cosimulation_loop_is_the_fmi2_loop(loops):
    # the same model functions behind both bindings, the same calls: identical to the bit
    for column in ("e_y", "y", "theta", "alpha", "v"):
        assert np.array_equal(loops["fmi2"][column], loops["fmi3"][column]), column


def test_the_three_plant_editions_agree(loops):
    """ME plant (CVode, rtol 1e-8) vs the co-simulation plant (ETDRK4 substeps), same loop.

    Bound: the co-simulation plant's own error at 1 ms is within 4e-6 of each state's range
    in free motion (docs/model.md, tests/test_plant.py) and the ME plant's within 1e-6
    (test_fmi3_editions.py); Fig. 4 never reaches the end stops (|alpha| <= 0.27 rad < 0.6
    rad), and the loop is stable (triple pole at -1 1/s), so the difference of the closed
    loops stays of that order: 4e-6 of the 78 mm peak of e_y is 3e-7 m, bound 1e-6 m on e_y
    and y, 1e-5 rad on theta and alpha (measured: 1.2e-8 m, 6e-8 rad, 1.9e-7 rad).
    """
    me, cs = loops["me"], loops["fmi3"]
    assert me["events"] == []  # no end-stop contact in Fig. 4
    assert np.max(np.abs(cs["alpha"])) < 0.3
    for column, bound in (("e_y", 1e-6), ("y", 1e-6), ("theta", 1e-5), ("alpha", 1e-5)):
        diff = np.max(np.abs(me[column] - cs[column]))
        assert diff <= bound, (column, diff)
