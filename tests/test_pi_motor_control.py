"""PIMotorControl: the PI law and its tuning against formulas written out here, the closed loop
around an ideal motor and around the plant, its ports against MotorControl's, its FMU through
fmpy and in the master."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from component_checks import (
    declared_dependencies,
    fmu_child,
    make_slave,
    observed_dependencies,
    outputs,
    set_inputs,
)
from test_fmus import isolated

from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
from wmr_components.pi_motor_control import model
from wmr_components.pi_motor_control.slave import PIMotorControl
from wmr_components.tricycle_plant import model as plant_model
from wmr_components.tricycle_plant.slave import TricyclePlant

REPO = Path(__file__).resolve().parent.parent
KV, KP = 30.0, 3.0
IO = ("input", "output")


def nominal_motors() -> dict[str, float]:
    """b = kt / (R J), a = (kt ke / R + b_visc) / J at each motor shaft, from the plant."""
    p = plant_model.PlantParameters()
    c = plant_model.derived_constants(p)
    m11, _, m22 = plant_model.mass_matrix(0.0, p, c)
    j_drive = m11 * p.wheel_radius**2 / p.gear_drive**2
    j_steer = m22 / p.gear_steer**2
    kt_d, kt_s = p.torque_constant_drive, p.torque_constant_steer
    return {
        "b_drive": kt_d / (p.resistance_drive * j_drive),
        "a_drive": (kt_d * kt_d / p.resistance_drive + p.viscous_drive) / j_drive,
        "b_steer": kt_s / (p.resistance_steer * j_steer),
        "a_steer": (kt_s * kt_s / p.resistance_steer + p.viscous_steer) / j_steer,
    }


def test_same_ports_as_motor_control():
    mine = [(p.name, p.causality, p.unit) for p in PIMotorControl.PORTS if p.causality in IO]
    theirs = [(p.name, p.causality, p.unit) for p in MOTOR_PORTS if p.causality in IO]
    assert mine == theirs


def test_nominal_motor_constants_are_the_plants():
    defaults = {p.name: p.start for p in PIMotorControl.PORTS}
    for name, value in nominal_motors().items():
        assert defaults[name] == pytest.approx(value, rel=1e-5), name


def test_cancellation_tuning():
    gains = model.PIGains.cancellation(KV, 0.9, 0.1)
    assert gains.kp == pytest.approx(KV / 0.9) and gains.ki == pytest.approx(KV * 0.1 / 0.9)
    # closed loop around Omega' = b u - a Omega: b (Kp s + Ki) / (s (s + a) + b (Kp s + Ki))
    # = b Kp (s + a) / ((s + a)(s + b Kp)) = kv / (s + kv)
    b, a = 0.9, 0.1
    num = np.polymul([b * gains.kp, b * gains.ki], [1.0])
    den = np.polyadd(np.polymul([1.0, 0.0], [1.0, a]), num)
    assert np.allclose(np.sort(np.roots(den)), np.sort([-KV, -a]), rtol=1e-9)  # -a cancels
    assert np.allclose(np.roots(num), [-a])


def test_voltage_law_is_the_formula():
    slave = make_slave(PIMotorControl)
    g = {n: p.start for n, p in ((p.name, p) for p in PIMotorControl.PORTS)}
    kp_d, ki_d = KV / g["b_drive"], KV * g["a_drive"] / g["b_drive"]
    kp_s, ki_s = KV / g["b_steer"], KV * g["a_steer"] / g["b_steer"]
    integral_d = integral_s = 0.0
    h = 1e-3
    rng = np.random.default_rng(5)
    for k in range(300):
        inputs = {
            "alpha_ref": 0.1 * math.sin(0.02 * k),
            "v_ref": 0.167,
            "alpha": 0.05 * math.sin(0.013 * k),
            "omega_steer": 0.2 * math.cos(0.02 * k),
            "omega_drive": 2.7 + 0.05 * rng.standard_normal(),
        }
        set_inputs(slave, inputs)
        out = outputs(slave)
        target_d = 0.167 / (0.06 * math.cos(inputs["alpha"]))
        target_s = KP * (inputs["alpha_ref"] - inputs["alpha"])
        e_d, e_s = target_d - inputs["omega_drive"], target_s - inputs["omega_steer"]
        assert out["u_drive"] == pytest.approx(kp_d * e_d + ki_d * integral_d, abs=1e-10)
        assert out["u_steer"] == pytest.approx(kp_s * e_s + ki_s * integral_s, abs=1e-10)
        assert out["omega_drive_target"] == pytest.approx(target_d, rel=1e-14)
        slave.do_step(k * h, h)
        integral_d += h * e_d  # nothing saturates here
        integral_s += h * e_s


def test_anti_windup_holds_the_integral_while_saturated():
    gains = model.PIGains(10.0, 50.0)
    loop, free = model.PIVelocityLoop(), model.PIVelocityLoop()
    for _ in range(1000):  # 1 s with an error of 5 rad/s: P alone asks for 50 V > 24 V
        loop.update(5.0, 0.0, gains, 24.0, 1e-3)
        free.integral += 1e-3 * 5.0
    assert loop.integral == 0.0 and free.integral == pytest.approx(5.0)
    # the error turns: integration resumes at once, within +-u_max / Ki
    loop.update(-1.0, 0.0, gains, 24.0, 1e-3)
    assert loop.integral == pytest.approx(-1e-3)
    for _ in range(100_000):
        loop.update(-1.0, 0.0, gains, 1e9, 1e-3)  # unsaturated output, but Ki I is bounded
    assert abs(gains.ki * loop.integral) <= 1e9
    small = model.PIVelocityLoop()
    for _ in range(10_000):
        small.update(-0.1, 0.0, model.PIGains(0.0, 50.0), 24.0, 1e-3)
    assert small.integral == pytest.approx(-24.0 / 50.0)


def test_closed_loop_around_an_ideal_motor_is_the_reference_model():
    """Omega' = b u - a Omega at h = 1 ms: the step response is 1 - exp(-kv t) (eq. (8))."""
    b, a, h = 0.92, 0.1, 1e-4
    gains = model.PIGains.cancellation(KV, b, a)
    loop, omega = model.PIVelocityLoop(), 0.0
    t = np.arange(0, 0.3, h)
    response = []
    for _ in t:
        response.append(omega)
        u = loop.voltage(1.0, omega, gains)
        loop.update(1.0, omega, gains, 1e9, h)
        omega += h * (b * u - a * omega)  # explicit Euler at 0.1 ms: ~kv h / 2 = 0.15 % off
    assert np.max(np.abs(np.array(response) - (1 - np.exp(-KV * t)))) < 5e-3


def test_steering_velocity_loop_around_the_plant_follows_eq8():
    """steer_mode 1 on the real plant: a 0.5 rad/s step of omega_steer_ref."""
    plant = make_slave(TricyclePlant, {"v0": 0.0})
    pi = make_slave(PIMotorControl, {"steer_mode": 1})
    h, dev, peak = 1e-3, 0.0, 0.0
    for k in range(400):
        po = {n: plant._output(n) for n in ("alpha", "omega_steer", "omega_drive")}
        set_inputs(pi, {**po, "omega_steer_ref": 0.5, "v_ref": 0.0, "alpha_ref": 0.0})
        out = outputs(pi)
        set_inputs(plant, {"u_drive": out["u_drive"], "u_steer": out["u_steer"]})
        if k > 0:
            dev = max(dev, abs(po["omega_steer"] - out["omega_steer_model"]))
            peak = max(peak, po["omega_steer"])
        pi.do_step(k * h, h)
        plant.do_step(k * h, h)
    # the cancellation leaves inductance (1 ms) and Coulomb friction: within 6 % of the step
    assert dev < 0.03 and peak == pytest.approx(0.5, abs=0.02)


def test_declared_dependencies_are_exact():
    declared = declared_dependencies(PIMotorControl)
    base = {
        "alpha_ref": 0.01,
        "v_ref": 0.167,
        "alpha": 0.02,
        "omega_steer": 0.02,
        "omega_drive": 2.75,
        "omega_steer_ref": 0.2,
    }
    seen = {o: set() for o in declared}
    for parameters in ({"steer_mode": 0}, {"steer_mode": 1}):
        for o, ins in observed_dependencies(PIMotorControl, parameters, base).items():
            seen[o] |= ins
    assert seen == declared


@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ({"kv": 0.0}, "kv"),
        ({"b_drive": 0.0}, "b_drive"),
        ({"a_steer": -1.0}, "a_steer = -1.0: must be >= 0"),
        ({"gain_mode": 1, "ki_steer": -1.0}, "ki_steer"),
        ({"gain_mode": 2}, "gain_mode"),
    ],
)
def test_bad_parameters_are_named(parameters, message):
    with pytest.raises(ValueError, match=f"PIMotorControl: parameter {message}"):
        make_slave(PIMotorControl, parameters)


def test_fmu_validates_and_runs_alone(edition_fmus):
    from fmpy.validation import validate_fmu

    path = str(edition_fmus["PIMotorControl"])
    assert validate_fmu(path) == []
    inputs = {"v_ref": 0.167, "omega_drive": 2.75}
    out = isolated(fmu_child, path, {"gain_mode": 1, "ki_drive": 0.0}, inputs, 3)
    target = 0.167 / 0.06
    assert out["u_drive"] == pytest.approx(300.0 * (target - 2.75), rel=1e-12)


def test_runs_fig4_in_the_master(built_fmus):
    import wmr_cosim

    result = wmr_cosim.simulate(
        REPO / "scenarios" / "paper_fig4.toml",
        swap={"motor": "PIMotorControl"},
        params={"motor.ka": None},  # eq. (7)'s gain: the PI loops have none
        stop_time=6.0,
    )
    e_y = result["path.e_y"]
    assert 0.075 < np.max(np.abs(e_y)) < 0.082  # the Fig. 4 peak of 78 mm
    assert np.max(np.abs(result["plant.v"] - 0.167)) < 0.01
