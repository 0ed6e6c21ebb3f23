"""The adaptive master (wmr_cosim.engine.adaptive): tolerance, steps, rollback, refusals, discard.

"Within its tolerance of the monolithic reference" is checked as: for each plant output that
describes the motion (x, y, theta, alpha, v), the largest deviation from
``run_monolithic`` over the recorded rows is at most ``tol * (1 + max |reference|)``, the
same absolute-plus-relative scale the step control applies to each exchanged signal. With
error-per-step control the global error scales like sqrt(tol), so this holds for the
tolerances used here (1e-3); docs/performance.md has the measured ratios down to 1e-5.

min_step stays at 50 us here (40 us in the Fig. 3 test), so that the half steps of step
doubling stay well above 10 us: below that the plant's ETDRK4 substep takes its
small-step branch (components/tricycle_plant/model.py, ``_etd_coefficients``), which drops
the armature's -R/L i term, and the loop goes unstable (seen at a fixed 5 us step).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.engine.adaptive import (
    AdaptiveCoSimulation,
    AdaptiveSettings,
    plot_steps,
    step_statistics,
)
from wmr_cosim.engine.master import InstanceSpec
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Constant
from wmr_cosim.errors import FMUError, ScenarioError
from wmr_cosim.robot.monolithic import run_monolithic
from wmr_cosim.scenario import load_scenario, parse_adaptive, parse_scenario

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "scenarios"
MOTION = ("plant.x", "plant.y", "plant.theta", "plant.alpha", "plant.v")


def adaptive(scenario, **settings):
    settings.setdefault("min_step", 5e-5)
    settings.setdefault("max_step", 1e-2)
    return dataclasses.replace(
        scenario, algorithm="adaptive", adaptive=AdaptiveSettings(**settings)
    )


def scaled_deviation(result: Result, reference: Result) -> dict[str, float]:
    """max |result - reference| / (1 + max |reference|) per motion output."""
    return {
        name: float(
            np.max(np.abs(result[name] - reference[name])) / (1 + np.max(np.abs(reference[name])))
        )
        for name in MOTION
    }


# --- accuracy against the monolithic reference -------------------------------------------


@pytest.mark.parametrize(
    ("name", "stop_time", "base_algorithm"),
    [
        ("paper_fig4", 6.0, "gauss-seidel"),
        ("paper_fig4", 6.0, "jacobi"),
        ("large_offset", 8.0, "gauss-seidel"),
    ],
)
def test_adaptive_run_stays_within_its_tolerance_of_the_monolithic_reference(
    built_fmus, name, stop_time, base_algorithm
):
    tol = 1e-3
    scenario = dataclasses.replace(load_scenario(SCENARIOS / f"{name}.toml"), stop_time=stop_time)
    reference = run_monolithic(scenario)
    sim = adaptive(scenario, tolerance=tol, base_algorithm=base_algorithm).cosimulation()
    assert isinstance(sim, AdaptiveCoSimulation)
    result = sim.run()

    # the rows are on the scenario's regular record grid, like a fixed-step run's (the times
    # are t0 + k * quantum, which can differ from t0 + n * record_interval in the last bit)
    np.testing.assert_allclose(result.time, reference.time, rtol=0, atol=1e-12)
    deviation = scaled_deviation(result, reference)
    assert max(deviation.values()) <= tol, deviation
    stats = step_statistics(sim.steps)
    # it adapted: small steps in the start transient, large ones later, fewer steps in all
    # than the scenario's fixed 1 ms
    assert stats["min_step"] < 1e-3 < stats["max_step"]
    assert stats["mean_step"] > 1e-3
    # under Jacobi the feedthrough outputs are evaluated again before they are compared
    assert sim.reevaluated == ([] if base_algorithm == "gauss-seidel" else ["path", "motor"])


def test_rollback_restores_everything(built_fmus):
    """min_step = max_step: every step doubled and rolled back once, and the two halves kept.

    The result must equal a fixed-step run at half the step bit for bit: any state that
    fmi2SetFMUstate (or the master's value array) failed to restore would show.
    """
    scenario = dataclasses.replace(
        load_scenario(SCENARIOS / "paper_fig4.toml"), stop_time=0.5, record_interval=0.01
    )
    scenario.instances["path"] = dataclasses.replace(scenario.instances["path"], step_multiple=1)
    fixed = dataclasses.replace(scenario, base_step=1e-3).cosimulation().run()
    sim = adaptive(scenario, min_step=2e-3, max_step=2e-3, tolerance=1e-3).cosimulation()
    result = sim.run()
    assert result.names == fixed.names
    np.testing.assert_array_equal(result.data.view(np.float64), fixed.data.view(np.float64))
    assert step_statistics(sim.steps)["accepted"] == 250


# --- a step change of an input ---------------------------------------------------------------


@pytest.mark.parametrize(("estimator", "tol"), [("doubling", 1e-4), ("difference", 1e-2)])
def test_step_shrinks_at_a_step_of_the_input_and_grows_back(built_fmus, estimator, tol):
    # Fig. 3: the steering speed reference steps from 0 to 0.5 rad/s at t = 0.05 s.
    scenario = load_scenario(SCENARIOS / "paper_fig3.toml")
    sim = adaptive(
        scenario,
        tolerance=tol,
        min_step=4e-5,
        step_quantum=1e-5,
        max_step=1e-3,
        estimator=estimator,
    ).cosimulation()
    sim.run()
    steps = sim.steps
    acc = steps["accepted"] == 1
    t, h = steps["time"][acc], steps["step"][acc]
    before = h[t < 0.05]
    near = h[(t >= 0.05) & (t < 0.06)]
    late = h[t >= 0.25]
    assert before.min() == pytest.approx(1e-3)  # standing still: the largest step
    assert near.min() <= 2e-4  # shrinks at the step...
    assert late.min() >= 5e-4  # ...and grows back once the transient has died out
    rejected = steps["time"][(steps["accepted"] == 0)]
    assert len(rejected) and rejected.min() >= 0.05 - 1e-12  # first rejection at the step


# --- step log, CSV, plot, command line ------------------------------------------------------


def test_steps_csv_and_plot(built_fmus, tmp_path):
    scenario = dataclasses.replace(
        load_scenario(SCENARIOS / "paper_fig4.toml"), stop_time=1.0, record_interval=0.01
    )
    sim = adaptive(scenario, tolerance=1e-3).cosimulation(output_csv=tmp_path / "results.csv")
    result = sim.run()
    steps = Result.from_csv(tmp_path / "steps.csv")
    assert steps.names == ["time", "step", "error", "accepted", "discard", "signal"]
    np.testing.assert_array_equal(steps.data.view(np.float64), sim.steps.data.view(np.float64))
    acc = steps["accepted"] == 1
    # the accepted steps tile the run exactly
    assert steps["time"][acc][0] == 0.0
    assert steps["step"][acc].sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(
        steps["time"][acc][1:], np.cumsum(steps["step"][acc])[:-1], rtol=0, atol=1e-12
    )
    assert len(result) == 101
    signals = steps["signal"][acc].astype(int)
    assert set(signals) <= set(range(len(sim.exchanged_signals)))
    assert "motor.u_steer" in sim.exchanged_signals
    png = plot_steps(tmp_path / "steps.csv", tmp_path / "steps.png")
    assert png.stat().st_size > 10_000


def test_cli_run_with_algorithm_adaptive(built_fmus, tmp_path):
    from wmr_cosim.cli import main

    out = tmp_path / "out"
    code = main(
        [
            "run",
            str(SCENARIOS / "paper_fig3.toml"),
            "--algorithm",
            "adaptive",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    steps = Result.from_csv(out / "steps.csv")
    assert step_statistics(steps)["rejected"] > 0
    assert (out / "steps.png").is_file()
    assert json.loads((out / "timing.json").read_text())["wall_time_s"] > 0


# --- scenario files ---------------------------------------------------------------------------


def fig4_table(**adaptive_table):
    import tomllib

    data = tomllib.loads((SCENARIOS / "paper_fig4.toml").read_text())
    data["scenario"]["algorithm"] = "adaptive"
    data["scenario"]["adaptive"] = adaptive_table
    return data


def test_scenario_adaptive_table_is_parsed_and_used(built_fmus):
    scenario = parse_scenario(
        fig4_table(
            tolerance=1e-3,
            min_step=1e-4,
            max_step=5e-3,
            base_algorithm="jacobi",
            multirate="keep",
            nominal={"plant.x": 10.0},
        )
    )
    settings = scenario.adaptive
    assert (settings.tolerance, settings.min_step, settings.max_step) == (1e-3, 1e-4, 5e-3)
    sim = scenario.cosimulation()
    assert sim.algorithm == "adaptive" and sim.base_algorithm == "jacobi"
    sim.check()  # plans without running


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"tolerance": -1.0}, "scenario.adaptive.tolerance: expected a finite number > 0"),
        ({"tolerence": 1e-3}, "unknown field 'tolerence'"),
        ({"estimator": "magic"}, "scenario.adaptive.estimator: expected one of"),
        ({"safety": 1.5}, "safety: must be below 1"),
        ({"nominal": {"x": 1.0}}, "expected 'instance.variable' names"),
    ],
)
def test_bad_adaptive_fields_are_named(table, message):
    with pytest.raises(ScenarioError, match=message):
        parse_scenario(fig4_table(**table))


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"min_step": 3e-4, "max_step": 9e-3}, "adaptive.step_quantum (record_interval)"),
        ({"min_step": 1e-4, "max_step": 5e-5}, "adaptive.max_step"),
        ({"nominal": {"plant.i_drive": 1.0}}, "adaptive.nominal"),
    ],
)
def test_bad_adaptive_settings_are_refused_before_running(built_fmus, settings, field):
    scenario = dataclasses.replace(load_scenario(SCENARIOS / "paper_fig4.toml"), stop_time=6.0)
    sim = adaptive(scenario, **settings).cosimulation()
    with pytest.raises(ScenarioError) as info:
        sim.check()
    assert info.value.field == field


def test_multirate_keep_steps_the_path_controller_on_its_own_grid(built_fmus):
    scenario = dataclasses.replace(load_scenario(SCENARIOS / "paper_fig4.toml"), stop_time=1.0)
    sim = adaptive(scenario, tolerance=1e-3, multirate="keep").cosimulation()
    result = sim.run()
    steps = sim.steps
    acc = steps["accepted"] == 1
    start, end = steps["time"][acc], steps["time"][acc] + steps["step"][acc]
    # no accepted step crosses a 10 ms point of the path controller
    assert np.all(np.floor(start / 0.01 + 1e-9) == np.floor(end / 0.01 - 1e-9))
    # same system as the fixed-step run with the path at 10 ms, at a much finer base step
    fine = dataclasses.replace(scenario, base_step=2.5e-4)
    fine.instances["path"] = dataclasses.replace(fine.instances["path"], step_multiple=40)
    reference = fine.cosimulation().run()
    deviation = scaled_deviation(result, reference)
    assert max(deviation.values()) <= 1e-3, deviation


# --- FMUs that cannot roll back, and FMUs that discard -------------------------------------

# Each class in a script of its own, module names unique in the test process.
_DISCARD_SCRIPT = '''
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class AdpDiscard(Fmi2Slave):
    """x' = u; refuses (fmi2Discard) any step longer than max_step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.max_step = 0.05
        self.u = 0.0
        self.x = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("max_step", **par))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        if step_size > self.max_step * (1 + 1e-9):
            return False
        self.x = self.x + step_size * self.u
        return True
'''

_NOSTATE_SCRIPT = _DISCARD_SCRIPT.replace("AdpDiscard", "AdpNoState")


@pytest.fixture(scope="module")
def rollback_fmus(tmp_path_factory) -> dict[str, Path]:
    """AdpDiscard (with get/set state), AdpNoState and AdpFixedStep (without one capability).

    Built in a child process, as tests/conftest.py's helper_fmus, so that the build does not
    import the scripts into this process.
    """
    src = tmp_path_factory.mktemp("adaptive_fmu_sources")
    dest = tmp_path_factory.mktemp("adaptive_fmus")
    fixed_step = _DISCARD_SCRIPT.replace("AdpDiscard", "AdpFixedStep")
    jobs = []
    for stem, text, options in (
        ("adp_discard", _DISCARD_SCRIPT, {"canGetAndSetFMUstate": True}),
        ("adp_nostate", _NOSTATE_SCRIPT, {}),
        (
            "adp_fixedstep",
            fixed_step,
            {"canGetAndSetFMUstate": True, "canHandleVariableCommunicationStepSize": False},
        ),
    ):
        (src / f"{stem}.py").write_text(text)
        jobs.append([str(src / f"{stem}.py"), options])
    code = (
        "import json, sys\n"
        "from pythonfmu.builder import FmuBuilder\n"
        "for script, options in json.loads(sys.argv[2]):\n"
        "    print(FmuBuilder.build_FMU(script, dest=sys.argv[1], **options))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(dest), json.dumps(jobs)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    paths = [Path(line) for line in done.stdout.split()]
    return {Path(script).stem: path for (script, _), path in zip(jobs, paths, strict=True)}


def one_integrator(fmu: Path, **settings) -> AdaptiveCoSimulation:
    return AdaptiveCoSimulation(
        [InstanceSpec("integ", fmu)],
        [],
        sources={"integ.u": Constant(1.0)},
        stop_time=1.0,
        base_step=0.01,
        record_interval=0.5,
        adaptive=AdaptiveSettings(**settings),
    )


def test_fmu_without_get_set_state_is_refused_naming_it(rollback_fmus):
    sim = one_integrator(rollback_fmus["adp_nostate"], min_step=0.01, max_step=0.25)
    with pytest.raises(ScenarioError) as info:
        sim.check()
    message = str(info.value)
    assert info.value.field == "algorithm"
    assert "instance 'integ'" in message and "canGetAndSetFMUstate=false" in message
    with pytest.raises(ScenarioError, match="canGetAndSetFMUstate=false"):
        sim.run()  # refused before anything is loaded


def test_fmu_without_variable_steps_is_refused_naming_it(rollback_fmus):
    sim = one_integrator(rollback_fmus["adp_fixedstep"], min_step=0.01, max_step=0.25)
    with pytest.raises(ScenarioError, match="canHandleVariableCommunicationStepSize=false"):
        sim.check()


def test_cli_refuses_adaptive_for_an_fmu_without_state(rollback_fmus, tmp_path, capsys):
    from wmr_cosim.cli import main

    scenario = tmp_path / "nostate.toml"
    scenario.write_text(
        "[scenario]\nstop_time = 1.0\nbase_step = 0.01\nalgorithm = 'adaptive'\n"
        f"[instances.integ]\nfmu = '{rollback_fmus['adp_nostate'].as_posix()}'\n"
        "[sources]\n'integ.u' = { type = 'constant', value = 1.0 }\n"
    )
    code = main(["run", str(scenario), "--out", str(tmp_path / "out"), "--quiet", "--no-plot"])
    assert code == 2
    err = capsys.readouterr().err
    assert "instance 'integ'" in err and "canGetAndSetFMUstate=false" in err


def test_discard_is_rolled_back_and_retried_with_a_smaller_step(rollback_fmus):
    # The error estimate is 0 (x' = 1 is exact with any step), so the step keeps growing
    # into the FMU's limit of 0.05 s; every discard halves it.
    sim = one_integrator(
        rollback_fmus["adp_discard"], min_step=0.01, max_step=0.25, initial_step=0.25
    )
    result = sim.run()
    steps = sim.steps
    stats = step_statistics(steps)
    assert stats["discarded"] >= 2
    assert stats["max_step"] <= 0.05 + 1e-12
    # 0.25 s is refused, then half of it (0.1 s: 0.12 s split to reach the row at 0.5 s in
    # equal steps), then 0.05 s is taken
    np.testing.assert_allclose(steps["step"][:3], [0.25, 0.1, 0.05])
    np.testing.assert_array_equal(steps["discard"][:3], [1, 1, 0])
    # the discarded attempts left no trace: x = t exactly at every row
    np.testing.assert_allclose(result["integ.x"], result.time, rtol=0, atol=1e-12)


def test_discard_at_min_step_stops_the_run_with_fmu_error(rollback_fmus):
    sim = one_integrator(
        rollback_fmus["adp_discard"],
        min_step=0.1,
        max_step=0.2,
        step_quantum=0.05,
        initial_step=0.2,
    )
    with pytest.raises(FMUError) as info:
        sim.run()
    err = info.value
    assert (err.status, err.call, err.instance, err.time) == ("discard", "fmi2DoStep", "integ", 0.0)
    assert "min_step" in str(err)
    assert step_statistics(sim.steps)["discarded"] == 2  # 0.2 s, then 0.1 s
    assert len(err.result) == 1  # the row at t0


def test_parse_adaptive_defaults():
    settings = parse_adaptive({})
    assert settings == AdaptiveSettings()
    assert settings.estimator == "doubling" and settings.multirate == "synchronous"


# --- the start of a correct scenario runs without a warning (issue 19) ------------------------


@pytest.mark.parametrize(
    "settings",
    [
        None,
        {"tolerance": 1e-3, "min_step": 5e-5, "max_step": 0.01, "base_algorithm": "gauss-seidel"},
    ],  # fmt: skip
    ids=["defaults", "documented example"],
)
def test_fig4_adaptive_start_is_a_jump_not_a_tolerance_warning(settings, caplog, built_fmus):
    """At t = 0 the motor control latches its first measurement: the exchanged signals jump
    within the first step, and the doubling error falls only in proportion to the step (it
    would fall as H^2 for a coupling error). That step is accepted at min_step and reported
    as information, not as a tolerance the settings miss."""
    import logging
    from dataclasses import replace

    from wmr_cosim.scenario import load, parse_adaptive

    scenario = load(SCENARIOS / "paper_fig4.toml")
    scenario = replace(
        scenario,
        stop_time=0.5,
        algorithm="adaptive",
        adaptive=parse_adaptive(settings) if settings else None,
    )
    with caplog.at_level(logging.INFO, logger="wmr_cosim"), scenario.cosimulation() as sim:
        sim.run()
    messages = [r.getMessage() for r in caplog.records]
    assert not [m for m in messages if "exceeded the tolerance" in m]
    jumps = [m for m in messages if "contain a jump" in m]
    assert jumps and "at t=0 s" in jumps[0]
    steps = sim.steps
    first = steps["time"] == 0.0
    errors, h = steps["error"][first], steps["step"][first]
    # the measured order of the error at t = 0 is about 1 (a jump), not 2
    order = np.log(errors[-2] / errors[-1]) / np.log(h[-2] / h[-1])
    assert 0.5 < order < 1.5
