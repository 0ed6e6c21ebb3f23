"""Reliability: bad input, components outside the comfortable case, state, nothing lost.

What tests/test_master.py already covers is not repeated here (failing FMUs in-process,
discard, NaN refused by the master, partial CSV, temp folder after a do_step failure); this
module adds what the issue asks beyond it:

1. bad input through the command line: exit status 2, one message naming the place, no
   traceback; parameters outside the min/max of the model description;
2. the component FMUs themselves refuse NaN/inf inputs, non-physical parameters, a step their
   integrator cannot take and a state that overflowed: error status, message naming it;
3. the scenarios far from the paper's case: 1 m and 90 degrees off the line (steering on its
   stops, voltage saturated, no wind-up) and a start from standstill;
4. determinism and independence through the master;
5. temporary folders removed after failures in every phase;
6. a 1000-cycle soak (``slow``) for memory and file-handle growth (also ``bench/soak.py``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim import cli
from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Constant, Sine
from wmr_cosim.errors import FMUError, FMULoadError, NonFiniteValueError, ScenarioError
from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
FIG4_TEXT = (SCENARIOS / "paper_fig4.toml").read_text()


@pytest.fixture()
def private_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Point tempfile at an empty folder, so a test can see what the master leaves behind."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


# --- 1. bad input through the command line ----------------------------------------------------


def _fig4_with(old: str, new: str) -> str:
    assert old in FIG4_TEXT, old
    return FIG4_TEXT.replace(old, new, 1)


BAD_SCENARIOS = {
    # name: (scenario text, words the message must contain)
    "toml_syntax": (_fig4_with("stop_time = 20.0", "stop_time = = 20.0"), ["line 9"]),
    "unknown_field": (_fig4_with("[instances.motor]", "[instances.motor]\ncolor = 1"), ["color"]),
    "unknown_variable": (
        _fig4_with('"path.v" = "plant.v"', '"path.v" = "plant.speed"'),
        ["plant", "no variable 'speed'"],
    ),
    "output_to_output": (
        _fig4_with('"path.v" = "plant.v"', '"path.v" = "plant.v"\n"path.e_y" = "plant.y"'),
        ["path.e_y", "must be an input"],
    ),
    "input_to_input": (
        _fig4_with('"path.v" = "plant.v"', '"path.v" = "motor.alpha"'),
        ["motor.alpha", "must be an output"],
    ),
    "fed_twice": (
        _fig4_with(
            "[connections]",
            '[sources]\n"path.v" = { type = "constant", value = 1.0 }\n[connections]',
        ),
        ["path.v", "already fed"],
    ),  # fmt: skip
    "unit_mismatch": (
        _fig4_with('"path.v" = "plant.v"', '"path.v" = "plant.x"'),
        ["unit mismatch", "plant.x", "m/s"],
    ),
    "missing_fmu": (_fig4_with('fmu = "MotorControl"', 'fmu = "no/such.fmu"'), ["no/such.fmu"]),
    "not_an_fmu": (_fig4_with('fmu = "MotorControl"', 'fmu = "text.fmu"'), ["text.fmu"]),
    "base_step_zero": (_fig4_with("base_step = 0.001", "base_step = 0.0"), ["base_step"]),
    "inconsistent_steps": (
        _fig4_with("step_multiple = 10", "step_multiple = 7"),
        ["step_multiple", "does not divide"],
    ),
    "stop_before_start": (_fig4_with("start_time = 0.0", "start_time = 30.0"), ["stop_time"]),
    "nan": (_fig4_with("\ny0 = 0.05", "\ny0 = nan"), ["parameters.y0", "finite"]),
    "infinite": (_fig4_with("stop_time = 20.0", "stop_time = inf"), ["stop_time", "finite"]),
    "below_min": (
        _fig4_with("v0 = 0.167", "v0 = 0.167\nmass_platform = -22.0"),
        ["plant.mass_platform", "below its minimum 0.0", "TricyclePlant.fmu"],
    ),
    "above_max": (
        _fig4_with("v_cruise = 0.167", "v_cruise = 0.167\nalpha_max = 2.0"),
        ["path.alpha_max", "above its maximum 1.4"],
    ),
    "integer_above_max": (
        _fig4_with("kp = 3.0", "kp = 3.0\nsteer_mode = 2"),
        ["motor.steer_mode", "above its maximum 1"],
    ),
}


@pytest.mark.parametrize("case", list(BAD_SCENARIOS))
def test_bad_scenario_gives_exit_2_and_one_clear_message(case, tmp_path, capsys, built_fmus):
    text, words = BAD_SCENARIOS[case]
    (tmp_path / "text.fmu").write_text("not a zip archive")
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    code = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "-q", "--no-plot"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("wmr-cosim: error: ") and "Traceback" not in err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "out" / "results.csv").exists()


def test_set_outside_min_max_is_refused_on_the_command_line(tmp_path, built_fmus):
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", "run", str(SCENARIOS / "paper_fig3.toml")]
        + ["--set", "plant.wheel_radius=-0.06", "--out", str(tmp_path), "-q"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "parameter plant.wheel_radius: -0.06 is below its minimum 0.0" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_min_max_check_uses_the_declared_type_too(helper_fmus, tmp_path):
    """Bounds may sit on a SimpleType; a variable's own bounds take precedence."""
    src = helper_fmus["tst_gain"]
    dst = tmp_path / "bounded.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                xml = data.decode()
                xml = xml.replace(
                    "<ModelVariables>",
                    '<TypeDefinitions><SimpleType name="Gain"><Real min="-2" max="2"/>'
                    "</SimpleType></TypeDefinitions><ModelVariables>",
                )
                head, _, tail = xml.partition('name="k"')
                real_at = tail.index("<Real")
                tail = tail[:real_at] + '<Real declaredType="Gain"' + tail[real_at + 5 :]
                data = (head + 'name="k"' + tail).encode()
            zout.writestr(item, data)

    def check(k: float) -> None:
        CoSimulation(
            [InstanceSpec("g", dst, parameters={"k": k}, unconnected_inputs=("u",))],
            [],
            stop_time=0.2,
            base_step=0.1,
        ).check()

    check(2.0)
    with pytest.raises(ScenarioError, match=r"parameter g.k: 2.5 is above its maximum 2"):
        check(2.5)
    with pytest.raises(ScenarioError, match=r"parameter g.k: -3 is below its minimum -2"):
        check(-3)


# --- 2. the component FMUs refuse what they cannot handle ---------------------------------------

# Each case runs on a fresh instance of a component FMU in a child interpreter, through fmpy's
# raw FMI calls (the master would refuse the NaN before the FMU saw it): the failing call, its
# status and the FMU's log messages come back as JSON. A failed instance is never called again.
_FMU_CHILD = r"""
import ctypes, json, sys, tempfile
from pathlib import Path
import fmpy
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy
from wmr_cosim.engine.archive import safe_extract
from wmr_cosim.engine.master import guard_pythonfmu_module

messages = []
LOGGER = fmi2CallbackLoggerTYPE(
    lambda env, name, status, cat, msg: messages.append(msg.decode("utf-8", "replace")))
results = []
tmp = Path(tempfile.mkdtemp())
for k, case in enumerate(json.loads(sys.argv[1])):
    md = fmpy.read_model_description(case["fmu"])
    vrs = {v.name: v for v in md.modelVariables}
    unzip = safe_extract(case["fmu"], tmp / str(k))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip), instanceName=f"case{k}",
                    modelIdentifier=md.coSimulation.modelIdentifier)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = LOGGER
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    addLoggerProxy(ctypes.byref(callbacks))
    guard_pythonfmu_module(md, unzip)
    fmu.instantiate(callbacks=callbacks, loggingOn=True)
    del messages[:]

    def setall(values):
        for name, value in values.items():
            v = vrs[name]
            (fmu.setInteger if v.type == "Integer" else fmu.setReal)([v.valueReference], [value])

    outcome = {"failed": None, "status": None, "log": []}
    calls = [("fmi2SetupExperiment", lambda: fmu.setupExperiment(startTime=0.0)),
             ("fmi2EnterInitializationMode", fmu.enterInitializationMode),
             ("fmi2SetReal", lambda: setall(case.get("parameters", {}))),
             ("fmi2ExitInitializationMode", fmu.exitInitializationMode),
             ("fmi2SetReal", lambda: setall(case.get("inputs", {}))),
             ("fmi2DoStep", lambda: fmu.doStep(0.0, case.get("step", 1e-3)))]
    for name, call in calls:
        try:
            call()
        except Exception as exc:
            outcome.update(failed=name, status=getattr(exc, "status", None), log=list(messages))
            break
    else:
        fmu.terminate()
        fmu.freeInstance()
    results.append(outcome)
print("RESULTS " + json.dumps(results), flush=True)
# pythonfmu 0.7 releases an instance's Python objects when a call fails and again when the
# process tears the failed instances down, which can abort the process at exit ("corrupted
# double-linked list"); what this test checks is already printed, so skip the teardown.
import os
os._exit(0)
"""

COMPONENT_CASES = {
    # name: (FMU, parameters, inputs, step, failing call, words in the FMU's message)
    "plant_wheelbase_zero": (
        "TricyclePlant", {"wheelbase": 0.0}, {}, 1e-3, "fmi2ExitInitializationMode",
        ["wheelbase = 0.0", "must be > 0"],
    ),
    "plant_negative_mass": (
        "TricyclePlant", {"mass_front": -2.5}, {}, 1e-3, "fmi2ExitInitializationMode",
        ["mass_front = -2.5"],
    ),
    "plant_nan_voltage": (
        "TricyclePlant", {}, {"u_drive": math.nan}, 1e-3, "fmi2DoStep",
        ["variable u_drive = nan is not finite"],
    ),
    "plant_step_too_large": (
        "TricyclePlant", {}, {}, 1.0e6, "fmi2DoStep",
        ["communication step size 1000000.0 s needs 7.69e+08 integrator substeps", "smaller step"],
    ),
    "plant_negative_step": (
        "TricyclePlant", {}, {}, -1e-3, "fmi2DoStep",
        ["communication step size -0.001: must be > 0"],
    ),
    "plant_state_overflow": (
        "TricyclePlant", {"v0": 1e160, "alpha0": 0.3}, {}, 1e-3, "fmi2DoStep",
        ["output", "is not finite after the step"],
    ),
    "motor_infinite_reference": (
        "MotorControl", {}, {"alpha_ref": math.inf}, 1e-3, "fmi2DoStep",
        ["variable alpha_ref = inf is not finite"],
    ),
    "motor_negative_gain": (
        "MotorControl", {"ka": -300.0}, {}, 1e-3, "fmi2ExitInitializationMode",
        ["parameter ka = -300.0: must be > 0"],
    ),
    "path_nan_speed": (
        "PathController", {}, {"v": math.nan}, 1e-2, "fmi2DoStep",
        ["variable v = nan is not finite"],
    ),
    "path_circling_approach_angle": (
        "PathController", {"approach_angle": math.pi / 2}, {}, 1e-2,
        "fmi2ExitInitializationMode", ["approach_angle", "circle"],
    ),
    "plant_fine": ("TricyclePlant", {"v0": 0.2}, {"u_drive": 3.0}, 1e-3, None, []),
}  # fmt: skip


def test_component_fmus_refuse_what_they_cannot_handle_naming_it(built_fmus):
    cases = [
        {"fmu": str(built_fmus[fmu]), "parameters": params, "inputs": inputs, "step": step}
        for fmu, params, inputs, step, _call, _words in COMPONENT_CASES.values()
    ]
    proc = subprocess.run(
        [sys.executable, "-c", _FMU_CHILD, json.dumps(cases)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULTS "))
    results = json.loads(line.removeprefix("RESULTS "))
    for (name, case), outcome in zip(COMPONENT_CASES.items(), results, strict=True):
        _fmu, _params, _inputs, _step, call, words = case
        assert outcome["failed"] == call, (name, outcome)
        if call is None:
            continue
        assert outcome["status"] in (3, 4), (name, outcome)  # fmi2Error or fmi2Fatal
        text = " ".join(outcome["log"])
        for word in words:
            assert word in text, (name, word, text)


# --- 3. far from the paper's case -----------------------------------------------------------------


@pytest.fixture(scope="module")
def large_offset(built_fmus) -> Result:
    scenario = load_scenario(SCENARIOS / "large_offset.toml")
    with scenario.cosimulation(rebuild=False) as sim:
        return sim.run()


def test_large_offset_reaches_the_line_with_the_steering_on_its_stops(large_offset):
    r = large_offset
    t, e_y = r["time"], r["path.e_y"]
    assert np.isfinite(r.data.view(np.float64)).all()
    assert e_y[0] == 1.0 and r["path.e_theta"][0] == pytest.approx(math.pi / 2)
    # it turns away first (the line is behind it), then heads for the line and settles
    assert e_y.max() > 1.2
    assert abs(e_y[-1]) < 1e-4 and abs(r["path.e_theta"][-1]) < 1e-3
    settled = t >= 20.0
    assert np.abs(e_y[settled]).max() < 2e-3
    # no overshoot worth the name across the line (at most 2 mm on the other side)
    assert (np.sign(e_y[0]) * e_y).min() > -2e-3
    # the steering sat on its end stops (0.6 rad) with the steering voltage saturated
    on_stop = np.abs(r["plant.alpha"]) > 0.6
    saturated = np.abs(r["motor.u_steer"]) >= 24.0 - 1e-9
    assert on_stop.sum() * 0.01 > 1.5  # more than 1.5 s (rows every 10 ms)
    assert (on_stop & saturated).sum() * 0.01 > 1.5
    # and it heads for the line at the bounded approach angle (60 degrees), not in circles
    approach = (t > 6.0) & (t < 9.5)
    np.testing.assert_allclose(r["path.e_theta"][approach], -math.pi / 3, atol=0.05)
    assert r["path.e_theta"][t > 3.0].min() > -math.pi / 3 - 0.01


def _windup_run(monkeypatch: pytest.MonkeyPatch, slave_loop, clamped: bool) -> dict:
    from wmr_components.motor_control import model as mc

    if not clamped:

        class Unclamped(mc.VelocityLoop):
            """eq. (7) with the output clipped but the integral never corrected."""

            def update(self, omega_ref, omega, ka, kv, u_max, h):
                self.integral += h * (omega_ref - omega)

        monkeypatch.setattr(mc, "VelocityLoop", Unclamped)
    scenario = load_scenario(SCENARIOS / "large_offset.toml")
    plant = scenario.instances["plant"].parameters
    path = scenario.instances["path"].parameters
    return slave_loop(8.0, plant=dict(plant), path={"alpha_max": path["alpha_max"]})


def test_no_integrator_windup_on_the_steering_stops(monkeypatch, slave_loop):
    """Leaving the stops: with anti-windup at once, without it about a second late.

    The large-offset run pushes the steering into its end stops for ~2 s with the voltage
    saturated. When the command comes back inside the stops, eq. (7) with the integral kept on
    the limit leaves saturation within a step or two; the same loop with an unclamped
    integral (the wind-up it would have without the clamp) stays saturated until the surplus
    is unwound, and keeps the steering on the stop meanwhile.
    """
    runs = {c: _windup_run(monkeypatch, slave_loop, c) for c in (True, False)}
    delays = {}
    for clamped, r in runs.items():
        t, alpha_ref = r["t"], r["in_alpha_ref"]
        saturated = np.abs(r["u_steer"]) >= 24.0 - 1e-9
        inside = np.nonzero((t > 0.5) & (np.abs(alpha_ref) < 0.6))[0][0]  # command back
        last_saturated = np.nonzero(saturated)[0][-1]
        last_on_stop = np.nonzero(np.abs(r["alpha"]) > 0.6)[0][-1]
        assert saturated[:inside].sum() * 1e-3 > 1.5  # it was on the limit for > 1.5 s
        delays[clamped] = (t[last_saturated] - t[inside], t[last_on_stop] - t[inside])
    (sat_clamped, stop_clamped), (sat_wound, stop_wound) = delays[True], delays[False]
    assert sat_clamped <= 0.005  # leaves the limit within 5 ms of the command coming back
    assert stop_clamped < 0.2  # and the steering leaves the stop
    assert sat_wound > 0.5 and stop_wound > 0.5  # the wound-up integrator: > 0.5 s late


def test_standstill_start_reaches_the_line(built_fmus):
    scenario = load_scenario(SCENARIOS / "standstill_start.toml")
    with scenario.cosimulation(rebuild=False) as sim:
        r = sim.run()
    assert np.isfinite(r.data.view(np.float64)).all()
    assert r["plant.v"][0] == 0.0
    # eq. (13) with v -> max(|v|, v_min): a finite, clipped command at v = 0
    assert np.all(np.abs(r["path.alpha_ref"]) <= 0.5)
    # the drive accelerates (its voltage saturated at the start) to the cruise speed
    assert np.abs(r["motor.u_drive"][:20]).max() == pytest.approx(24.0)
    late = r["time"] > 5.0
    np.testing.assert_allclose(r["plant.v"][late], 0.167, atol=2e-3)
    assert abs(r["path.e_y"][-1]) < 1e-4
    assert np.abs(r["path.e_y"]).max() < 0.1


# --- 4. determinism and independence through the master -----------------------------------------


def test_same_scenario_twice_gives_identical_csv_bytes(built_fmus, tmp_path):
    scenario = load_scenario(SCENARIOS / "paper_fig4.toml")
    scenario = dataclasses.replace(scenario, stop_time=2.0)
    for name in ("first.csv", "second.csv"):
        with scenario.cosimulation(output_csv=tmp_path / name, rebuild=False) as sim:
            sim.run()
    first = (tmp_path / "first.csv").read_bytes()
    assert len(first.splitlines()) == 201 + 1
    assert first == (tmp_path / "second.csv").read_bytes()


def test_two_instances_of_the_same_fmu_in_one_run_are_independent(built_fmus):
    plant = built_fmus["TricyclePlant"]
    cases = {
        "a": ({"v0": 0.1}, {"u_drive": Constant(5.0), "u_steer": Sine(2.0, 1.0)}),
        "b": ({"alpha0": 0.2, "y0": 1.0}, {"u_drive": Constant(-3.0), "u_steer": Constant(0.5)}),
    }

    def run(names: list[str]) -> Result:
        return CoSimulation(
            [
                InstanceSpec(n, plant, parameters=cases[n][0], unconnected_inputs=("load_force",))
                for n in names
            ],
            [],
            sources={f"{n}.{k}": s for n in names for k, s in cases[n][1].items()},
            stop_time=0.5,
            base_step=1e-3,
        ).run()

    together = run(["a", "b"])
    for name in ("a", "b"):
        alone = run([name])
        for var in alone.variables:
            np.testing.assert_array_equal(together[var], alone[var], err_msg=var)
    assert not np.array_equal(together["a.x"], together["b.x"])


# --- 5. nothing left behind ---------------------------------------------------------------------


def _broken_binary(src: Path, dst: Path) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename.startswith("binaries/linux64/"):
                data = b"this is not a shared library"
            zout.writestr(item, data)
    return dst


def test_temp_folders_are_removed_after_failures_in_every_phase(helper_fmus, tmp_path, private_tmp):
    integ, fail = helper_fmus["tst_integrator"], helper_fmus["tst_fail"]
    broken = _broken_binary(helper_fmus["tst_gain"], tmp_path / "broken.fmu")
    failing = {
        # the second FMU cannot be loaded: the first one was extracted and instantiated already
        "load": (
            [
                InstanceSpec("i", integ, unconnected_inputs=("u",)),
                InstanceSpec("g", broken, unconnected_inputs=("u",)),
            ],
            FMULoadError,
        ),
        "initialization": ([InstanceSpec("f", fail, parameters={"mode": 2})], FMUError),
        "non-finite": ([InstanceSpec("f", fail, parameters={"mode": 4})], None),
    }
    for phase, (instances, error) in failing.items():
        connections = []
        if phase == "non-finite":
            instances = [*instances, InstanceSpec("i", integ)]
            connections = [Connection("f.y", "i.u")]
            error = NonFiniteValueError
        sim = CoSimulation(instances, connections, stop_time=1.0, base_step=0.1)
        with pytest.raises(error):
            sim.run()
        assert list(private_tmp.iterdir()) == [], phase


# --- 6. soak -------------------------------------------------------------------------------------


@pytest.mark.slow
def test_soak_1000_load_run_free_cycles_do_not_grow_memory_or_file_handles(built_fmus):
    """1000 x (check, extract, instantiate, 50 steps of the three-FMU robot, free)."""
    proc = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "soak.py"), "--cycles", "1000", "--json"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout.splitlines()[-1])
    assert report["cycles"] == 1000
    assert report["fd_growth"] <= 2, report
    # growth between cycle 100 (warm) and the end. Measured: +3.4 MB over 900 cycles, nearly
    # all pythonfmu 0.7's own leak (fmi2Instantiate keeps one list of the slave class's MRO,
    # ~1 kB per instantiation); a leaked instance or extraction buffer would be far more
    assert report["rss_growth_mb"] < 10, report
    assert report["maps_end"] - report["maps_warm"] <= 5, report  # libraries are unloaded
    assert report["temp_dirs_left"] == 0, report
