"""The robot with a real algebraic loop: quasi-static plant + CurrentLimiter (issue 16).

Checked against independent facts: the closed-form loop solution, the inductive plant as its
inductance goes to 0, and the monolithic reference (scipy DOP853, the loop solved exactly in
its right-hand side).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

import wmr_cosim
from wmr_components.current_limiter import model as amp
from wmr_components.tricycle_plant import model as plant
from wmr_cosim.errors import LoopConvergenceError
from wmr_cosim.robot.monolithic import amplifier_loop
from wmr_cosim.scenario import load

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "current_limit.toml"


def test_limited_voltage_pulls_back_beyond_the_limit_only():
    assert amp.excess(4.0, 5.0) == 0.0 and amp.excess(-5.0, 5.0) == 0.0
    assert amp.excess(7.0, 5.0) == 2.0 and amp.excess(-6.5, 5.0) == -1.5
    assert amp.limited_voltage(12.0, 3.0, 5.0, 100.0) == 12.0
    assert amp.limited_voltage(12.0, 5.5, 5.0, 100.0) == pytest.approx(12.0 - 50.0)


@pytest.mark.parametrize("command, emf", [(24.0, 0.0), (-24.0, 1.0), (3.0, 0.5), (24.0, 30.0)])
def test_amplifier_loop_solution_satisfies_both_equations(command, emf):
    r, limit, gain, v_max = 1.2, 5.0, 1e6, 24.0
    u, i = amplifier_loop(command, emf, r, limit, gain, v_max)
    assert i == pytest.approx((max(-v_max, min(v_max, u)) - emf) / r, abs=1e-12)
    assert u == pytest.approx(amp.limited_voltage(command, i, limit, gain), abs=1e-6)
    # the overshoot of a finite gain: (i_free - limit) R / (R + gain)
    free = (command - emf) / r
    bound = max(abs(free) - limit, 0.0) * r / (r + gain)
    assert abs(i) <= max(limit, abs(free) if abs(free) <= limit else 0.0) + bound + 1e-12


def test_quasi_static_plant_is_the_limit_of_a_vanishing_inductance():
    # inductive plant with L = 1e-6 H (time constant ~1 us) vs the quasi-static one, 0.3 s at
    # 20 V drive and 5 V steering from rest
    p_qs = plant.PlantParameters()
    p_l = p_qs.replace(inductance_drive=1e-6, inductance_steer=1e-6)
    c = plant.derived_constants(p_qs)
    state_qs = plant.initial_state(p_qs)
    state_l = plant.initial_state(p_l)
    for _ in range(300):
        state_qs = plant.advance_quasi_static(state_qs, 20.0, 5.0, 1e-3, p_qs, c)
        state_l = plant.advance(state_l, 20.0, 5.0, 1e-3, p_l, plant.derived_constants(p_l))
    for k in (plant.IV, plant.IALPHA, plant.II_DRIVE, plant.II_STEER):
        assert state_qs[k] == pytest.approx(state_l[k], rel=1e-3, abs=1e-6)
    i_d, i_s = plant.quasi_static_currents(state_qs, 20.0, 5.0, p_qs)
    omega_d, omega_s = plant.shaft_speeds(state_qs[3], state_qs[4], state_qs[5], p_qs)
    assert i_d == pytest.approx((20.0 - p_qs.torque_constant_drive * omega_d) / 1.2)
    assert i_s == pytest.approx((5.0 - p_qs.torque_constant_steer * omega_s) / 6.0)
    d = plant.derivatives_quasi_static(state_qs, 20.0, 5.0, p_qs, c)
    assert d[plant.II_DRIVE] == d[plant.II_STEER] == 0.0


def test_only_the_quasi_static_plant_declares_voltage_to_current_feedthrough(built_fmus):
    def deps(name: str) -> dict[str, list[str]]:
        md = read_model_description(str(built_fmus[name]))
        return {u.variable.name: sorted(v.name for v in (u.dependencies or [])) for u in md.outputs}

    qs, inductive = deps("TricyclePlantQuasiStatic"), deps("TricyclePlant")
    assert qs["i_drive"] == ["u_drive"] and qs["i_steer"] == ["u_steer"]
    assert inductive["i_drive"] == [] and inductive["i_steer"] == []
    assert all(not v for k, v in qs.items() if k not in ("i_drive", "i_steer"))
    limiter = deps("CurrentLimiter")
    assert limiter == {"u_drive": ["i_drive", "u_drive_cmd"], "u_steer": ["i_steer", "u_steer_cmd"]}


@pytest.fixture(scope="module")
def current_limit_runs(built_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("current_limit")
    cosim = wmr_cosim.simulate(SCENARIO, output_csv=out / "results.csv")
    mono = wmr_cosim.simulate(SCENARIO, monolithic=True)
    return cosim, mono, out


def test_current_limit_matches_the_monolithic_reference(current_limit_runs):
    cosim, mono, _out = current_limit_runs
    assert len(cosim) == len(mono) == 301
    # measured 2026-12-18: 2.9e-4 m, 3.7e-4 rad, 2.8e-4 m/s, 4.4e-4 rad, 0.12 A / 0.016 A
    # (the currents differ most where the drive leaves the limit, a sharp corner that the
    # 1 ms sample-and-hold of the motor control rounds)
    for name, bound in (
        ("plant.x", 1e-3),
        ("plant.y", 1e-3),
        ("plant.theta", 1e-3),
        ("plant.v", 1e-3),
        ("plant.alpha", 1e-3),
        ("plant.i_drive", 0.25),
        ("plant.i_steer", 0.05),
    ):
        assert np.max(np.abs(cosim[name] - mono[name])) < bound, name


def test_current_never_exceeds_the_limit_beyond_the_gain_overshoot_and_tolerance(
    current_limit_runs,
):
    cosim, mono, out = current_limit_runs
    s = load(SCENARIO)
    gain = s.instances["amp"].parameters["limit_gain"]
    tol = s.loops.tolerance
    for motor, resistance, limit in (("drive", 1.2, 5.0), ("steer", 6.0, 1.0)):
        i = cosim[f"plant.i_{motor}"]
        # the largest current without limiting is 24 V / R; a finite gain leaves
        # (i_free - limit) R / (R + gain) above the limit, the solver tolerance |i| * tol
        overshoot = (24.0 / resistance - limit) * resistance / (resistance + gain)
        assert np.max(np.abs(i)) <= limit + overshoot + tol * limit
        assert np.max(np.abs(i)) > limit  # the limit was reached (the test tests something)
        # the monolithic reference has the same overshoot, solved exactly
        assert math.isclose(
            np.max(np.abs(i)), np.max(np.abs(mono[f"plant.i_{motor}"])), abs_tol=1e-8
        )
    log = wmr_cosim.Result.from_csv(out / "loops.csv")
    assert len(log) == 3001 and set(log["converged"]) == {1.0}
    assert np.max(log["residual"]) <= tol


def test_fixed_point_cannot_solve_the_current_limit_loop(built_fmus):
    s = load(SCENARIO)
    s = replace(s, stop_time=0.01, loops=replace(s.loops, solver="fixed-point"))
    with pytest.raises(LoopConvergenceError) as info:
        wmr_cosim.simulate(s)
    assert "loop 1 (plant, amp)" in str(info.value)


def test_info_lists_the_loop_and_its_solver(built_fmus, capsys):
    from wmr_cosim.cli.main import main

    assert main(["info", str(SCENARIO)]) == 0
    text = capsys.readouterr().out
    assert "loops ([scenario.loops] solver newton" in text
    assert "loop 1 (plant, amp): algebraic loop" in text
    assert "solved at each communication point by newton" in text


def test_ssp_export_carries_the_loop_settings(built_fmus, tmp_path):
    from wmr_cosim.scenario.ssp import export_ssp

    s = load(SCENARIO)
    back = load(export_ssp(s, tmp_path / "current_limit.ssp"))
    assert back.loops == s.loops and back.loops.solver == "newton"
