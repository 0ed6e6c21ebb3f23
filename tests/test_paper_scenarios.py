"""The paper's Figs. 3-5 end to end through the fmpy master, checked against independent facts.

Oracles: the analytic triple-pole solution of eq. (12) (written out here, not imported), the
first-order reference model of eq. (8), and the monolithic reference (one ODE, no FMI,
scipy at rtol 1e-10).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.robot.monolithic import run_monolithic
from wmr_cosim.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def eq12_triple_pole(t, k, e0, e_dot0, e_ddot0=0.0):
    c0 = e0
    c1 = e_dot0 + k * c0
    c2 = (e_ddot0 + 2 * k * e_dot0 + k * k * c0) / 2
    return (c0 + c1 * t + c2 * t * t) * np.exp(-k * t)


def run(scenario):
    with scenario.cosimulation() as sim:
        return sim.run()


@pytest.fixture(scope="module")
def fig4():
    s = load_scenario(SCENARIOS / "paper_fig4.toml")
    return s, run(s)


@pytest.mark.parametrize("name", ["paper_fig4", "paper_fig5"])
def test_path_following_matches_eq12(name, fig4):
    s, r = fig4 if name == "paper_fig4" else (None, None)
    if s is None:
        s = load_scenario(SCENARIOS / f"{name}.toml")
        r = run(s)
    p = s.instances["plant"].parameters
    k = s.instances["path"].parameters["k"]
    t = r["time"]
    # start of eq. (12) from the scenario itself: e_y0 = y0, e_y'0 = v0 sin(theta0), alpha0 = 0
    ref = eq12_triple_pole(t, k, p["y0"], p["v0"] * math.sin(p.get("theta0", 0.0)))
    e_y = r["path.e_y"]
    assert np.max(np.abs(e_y - ref)) <= 5e-3  # issue acceptance: 5 mm
    assert abs(e_y[-1]) <= 1e-3  # and |e_y(20 s)| <= 1 mm
    assert t[-1] == pytest.approx(20.0, abs=1e-12)
    # the speed loop keeps v constant, as the paper assumes
    assert np.max(np.abs(r["plant.v"] - 0.167)) < 2e-3


def test_fig4_peak_and_steering(fig4):
    _, r = fig4
    # the triple-pole solution peaks at 78.1 mm near t = 1.2 s; the steering saturates nowhere
    assert 0.074 < np.max(r["path.e_y"]) < 0.082
    assert np.max(np.abs(r["plant.alpha"])) < 0.5


def test_fig3_velocity_loop_follows_eq8():
    s = load_scenario(SCENARIOS / "paper_fig3.toml")
    r = run(s)
    src = s.sources["motor.omega_steer_ref"]
    step_time, step = src.time, src.after
    kv = s.instances["motor"].parameters["kv"]
    t = r["time"]
    omega = r["plant.omega_steer"]
    # eq. (8) from rest, written out: Omega* = step (1 - exp(-kv (t - t_step)))
    ref = np.where(t >= step_time, step * (1 - np.exp(-kv * (t - step_time))), 0.0)
    # "initial transient": 10 time constants of the acceleration loop, whose pole is b ka with
    # b = kt / (R J_eff) = 0.03 / (6 * 0.0052) = 0.96 rad/(s^2 V), so 10 / 288 1/s ~ 35 ms
    after = t >= step_time + 0.035
    assert np.max(np.abs(omega - ref)[after]) <= 0.02 * step
    # before the step nothing moves
    assert np.max(np.abs(omega[t < step_time])) < 1e-9
    # the FMU's own monitoring output is eq. (8) as well
    assert np.max(np.abs(r["motor.omega_steer_model"] - ref)) < 0.011 * step


def test_cosimulation_converges_to_monolithic_reference():
    """Co-simulation error against the monolithic ODE shrinks with the communication step.

    Bound at 1 ms: the controllers see the plant through a zero-order hold, i.e. with an
    average delay of h/2 on a loop whose fastest outer pole is kp = 3 1/s; the path deviation
    that causes is of order v * kp * h * (peak time) ~ 0.167 * 3 * 1e-3 * 1 s ~ 0.5 mm.
    We require 1 mm.
    """
    s = load_scenario(SCENARIOS / "paper_fig4.toml")
    s = replace(s, stop_time=6.0)
    mono = run_monolithic(s)
    errors = {}
    for h in (1e-3, 5e-4):
        r = run(replace(s, base_step=h))
        np.testing.assert_allclose(r["time"], mono["time"], rtol=0, atol=1e-9)
        errors[h] = np.max(np.hypot(r["plant.x"] - mono["plant.x"], r["plant.y"] - mono["plant.y"]))
    assert errors[1e-3] < 1e-3
    assert errors[5e-4] < errors[1e-3]
    # first order in h (zero-order hold): halving the step roughly halves the error
    order = math.log2(errors[1e-3] / errors[5e-4])
    assert 0.7 < order < 1.5, order
