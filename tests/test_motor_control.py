"""Motor-control loops closed around the plant (slave classes in plain Python, 1 ms step).

The oracles are the paper's reference models: eq. (8) for the velocity loop, eq. (11) and
eq. (9) for the steering-angle loop, plus the two-pole closed form of eq. (7) around an ideal
motor (``velocity_loop_closed_form``). The loop is run by the ``slave_loop`` fixture
(conftest.py) in the order of the declared direct feedthrough: at each communication point
the motor control reads the plant's outputs at t_k (get-after-set) before all slaves step.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from conftest import run_slave_loop
from editions import EDITIONS

from wmr_components.motor_control import model as mc
from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
from wmr_components.tricycle_plant import model as pm

MOTOR = {p.name: p.start for p in MOTOR_PORTS if p.causality == "parameter"}
KA, KV, KP = MOTOR["ka"], MOTOR["kv"], MOTOR["kp"]
U_MAX = MOTOR["voltage_limit"]
H = 1e-3  # communication step [s]
PLANT = pm.PlantParameters()


def steer_accel_per_volt(p: pm.PlantParameters = PLANT) -> float:
    """b [rad/s^2/V]: shaft acceleration per volt of the steering motor at rest, alpha = 0.

    Omega' = n_s alpha'' = n_s^2 kt i / J_axis with i = u / R (inductance and back-EMF
    neglected) and J_axis = I_f + n_s^2 J_s = M22 (M12 = 0 at alpha = 0).
    """
    c = pm.derived_constants(p)
    return p.gear_steer**2 * p.torque_constant_steer / (p.resistance_steer * c.steer_inertia)


@pytest.fixture(params=EDITIONS)
def slave_loop(request):
    """The closed loop of conftest.run_slave_loop on every edition of the components (a test
    of the motor control is a test of its Python and native editions)."""
    return functools.partial(run_slave_loop, edition=request.param)


B_STEER = steer_accel_per_volt()
P_ACCEL = B_STEER * KA  # pole of the acceleration loop [1/s], ~288 here
T_FAST = 5.0 / P_ACCEL  # "initial transient": five time constants of that pole, ~17 ms


def velocity_step(slave_loop, step=0.5, duration=0.3, h=H, plant=None):
    """steer_mode 1: omega_steer_ref = step from t = 0, vehicle at rest (v_ref = 0)."""
    return slave_loop(
        duration,
        h=h,
        plant=plant,
        motor={"steer_mode": 1},
        commands=lambda t: {"omega_steer_ref": step, "v_ref": 0.0},
        with_path=False,
    )


def closed_form(t: np.ndarray, step: float) -> np.ndarray:
    return np.array([mc.velocity_loop_closed_form(ti, step, KV, P_ACCEL) for ti in t])


# --- 1. velocity loop ----------------------------------------------------------------------


def test_velocity_loop_follows_reference_models(slave_loop):
    step = 0.5
    r = velocity_step(slave_loop, step)
    t, omega = r["t"], r["omega_steer"]
    assert r["alpha"][-1] < PLANT.steer_limit  # 0.3 s at 0.5 rad/s: the stop is not reached
    star = step * (1.0 - np.exp(-KV * t))  # eq. (8)
    ideal = closed_form(t, step)  # eq. (7) around Omega' = b u: two poles, -34 and -254 1/s
    late = t > T_FAST

    # The real loop against the ideal two-pole loop. They differ by the armature
    # inductance (L/R = 1 ms, an extra pole at -1000 1/s), the sampling (zero-order hold over
    # h = 1 ms, and an integral holding the errors up to t_(k-1) only: about one step of
    # delay in a loop whose pole is at 288 1/s) and Coulomb friction (0.19 rad/s^2, removed
    # by the integral). Measured: 2.0 % of the step at most (first steps), 1.0 % after T_FAST.
    dev_ideal = np.abs(omega - ideal) / step
    assert dev_ideal.max() < 0.025
    assert dev_ideal[late].max() < 0.015

    # Eq. (8) holds only as far as the acceleration loop is much faster than kv: here
    # P_ACCEL / kv = 9.6, and the ideal loop itself deviates from eq. (8) by up to 4.2 % of
    # the step after T_FAST (its slow pole is at -34, not -30 1/s). So 2 % cannot hold
    # right after T_FAST: the bound there is that deviation plus the 1.5 % above (measured
    # 3.2 %), and 2 % holds once the slow mode has decayed, from t = 3/kv = 0.1 s (1.3 %).
    dev_star = np.abs(omega - star) / step
    ideal_vs_star = np.abs(ideal - star)[late].max() / step
    assert 0.03 < ideal_vs_star < 0.05  # the statement above, computed
    assert dev_star[late].max() < ideal_vs_star + 0.015
    assert dev_star[t >= 3.0 / KV].max() < 0.02
    assert abs(omega[-1] - step) < 1e-3 * step  # integral action: no steady-state error

    # the FMU's own reference-model output is eq. (8) solved exactly for a held reference
    assert np.max(np.abs(r["omega_steer_model"] - star)) < 1e-12


def test_velocity_loop_tends_to_the_two_pole_closed_form(slave_loop):
    """With a 0.1 ms step, a 10x smaller inductance and no friction, the differences above
    shrink accordingly: the closed form is the limit of the real loop (measured 0.16 %)."""
    step = 0.5
    ideal_motor = {"inductance_steer": 6e-4, "coulomb_steer": 0.0, "viscous_steer": 0.0}
    r = velocity_step(slave_loop, step, duration=0.2, h=1e-4, plant=ideal_motor)
    dev = np.abs(r["omega_steer"] - closed_form(r["t"], step)) / step
    assert dev.max() < 0.003


# --- 2. steering-angle loop ----------------------------------------------------------------


def test_steering_angle_loop_follows_eq11_and_eq9(slave_loop):
    alpha_ref = 0.2
    r = slave_loop(
        3.0,
        motor={"steer_mode": 0},
        commands=lambda t: {"alpha_ref": alpha_ref, "v_ref": 0.0},
        with_path=False,
    )
    t, alpha = r["t"], r["alpha"]
    # eq. (11): alpha'' + kv alpha' + kv kp alpha = kv kp alpha_ref, from rest
    disc = math.sqrt(KV * KV - 4.0 * KV * KP)
    s1, s2 = (-KV + disc) / 2.0, (-KV - disc) / 2.0  # -3.38 and -26.6 1/s
    eq11 = alpha_ref * (1.0 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2))
    eq9 = alpha_ref * (1.0 - np.exp(-KP * t))
    # eq. (11) assumes the velocity loop is exactly eq. (8); test 1 shows it deviates by a
    # few % of its own step for ~0.1 s, which the integration alpha' = Omega / n smooths:
    # measured 0.37 % of the step, bound 1 %.
    dev11 = np.abs(alpha - eq11).max() / alpha_ref
    assert dev11 < 0.01
    # eq. (9) further assumes kv >> kp; with kv / kp = 10, eq. (11) itself differs from it by
    # 7.1 % of the step, so the bound is that plus the 1 % (measured 7.2 %)
    eq11_vs_eq9 = np.abs(eq11 - eq9).max() / alpha_ref
    assert np.abs(alpha - eq9).max() / alpha_ref < eq11_vs_eq9 + 0.01
    assert abs(alpha[-1] - alpha_ref) < 1e-3 * alpha_ref  # settled (slow pole -3.4 1/s)
    # the reference-model output alpha_model is eq. (9), solved exactly
    assert np.max(np.abs(r["alpha_model"] - eq9)) < 1e-12


# --- 3. drive loop -------------------------------------------------------------------------


@pytest.mark.parametrize("v_ref", [0.167, 0.3])
def test_drive_loop_holds_speed_at_r_while_steered(slave_loop, v_ref):
    """alpha held at 0.3 rad: the front wheel must roll at v / cos(alpha) for v at R = v_ref.

    A loop that held the front wheel at v_ref / r instead would give v = v_ref cos(0.3),
    4.5 % low, so the 0.5 % bound tells the two apart.
    """
    alpha0 = 0.3
    r = slave_loop(
        1.0,
        plant={"alpha0": alpha0},
        motor={"steer_mode": 0},
        commands=lambda t: {"alpha_ref": alpha0, "v_ref": v_ref},
        with_path=False,
    )
    t, v = r["t"], r["v"]
    settled = t >= 0.5  # the start saturates the drive voltage (24 V) for ~0.1 s, then ~5/kv
    assert np.abs(v[settled] - v_ref).max() < 0.005 * v_ref  # measured 7e-5 relative
    assert np.abs(r["alpha"] - alpha0).max() < 1e-3  # the steering loop holds alpha
    front = r["omega_drive"][settled]
    expected = PLANT.gear_drive * v_ref / (PLANT.wheel_radius * np.cos(r["alpha"][settled]))
    assert np.abs(front - expected).max() < 0.005 * expected.max()
    assert np.abs(r["u_drive"]).max() <= U_MAX


# --- 4. anti-windup ------------------------------------------------------------------------

K_DROP = 100  # the huge reference lasts 0.1 s, then drops to 0
HUGE = 1000.0  # rad/s, ~1000 x what 24 V can reach in 0.1 s


def windup_command(t: float) -> dict[str, float]:
    return {"omega_steer_ref": HUGE if t < (K_DROP - 0.5) * H else 0.0, "v_ref": 0.0}


class _NoClampLoop(mc.VelocityLoop):
    """eq. (7) with the voltage clipped but the integral never clamped (wind-up)."""

    def update(self, omega_ref, omega, ka, kv, u_max, h):
        self.integral += h * (omega_ref - omega)


def manual_loop(loop_cls, n: int) -> np.ndarray:
    """Plant + both velocity loops from the model functions, same order as the slaves.

    Returns rows (u_steer, omega_steer, alpha) at t_0..t_n.
    """
    p, c = PLANT, pm.derived_constants(PLANT)
    state = pm.initial_state(p)
    drive, steer = loop_cls(), loop_cls()
    rows = []
    for k in range(n + 1):
        out = pm.outputs(state, p)
        if k == 0:  # eq. (7) at t = 0 gives 0 V; Omega(0) is taken at the first step
            u_d = u_s = 0.0
            drive.omega_initial, steer.omega_initial = out["omega_drive"], out["omega_steer"]
        else:
            u_d = mc.clip(drive.voltage(out["omega_drive"], KA, KV), U_MAX)
            u_s = mc.clip(steer.voltage(out["omega_steer"], KA, KV), U_MAX)
        rows.append((u_s, out["omega_steer"], out["alpha"]))
        if k == n:
            break
        cmd = windup_command(k * H)
        drive_ref = mc.drive_velocity_reference(0.0, out["alpha"], p.wheel_radius, p.gear_drive)
        drive.update(drive_ref, out["omega_drive"], KA, KV, U_MAX, H)
        steer.update(cmd["omega_steer_ref"], out["omega_steer"], KA, KV, U_MAX, H)
        state = pm.advance(state, u_d, u_s, H, p, c)
    return np.array(rows)


def test_antiwindup_recovers_at_once_when_the_reference_drops(slave_loop):
    n = 400
    r = slave_loop(0.4, motor={"steer_mode": 1}, commands=windup_command, with_path=False)
    u, omega = r["u_steer"], r["omega_steer"]
    assert np.abs(u).max() <= U_MAX
    assert u[1] == U_MAX  # the huge error saturates the amplifier at once
    # the output at the drop still integrates the huge error of the step before it; from the
    # next step on the voltage has left the limit, and it brakes within 2 steps
    assert u[K_DROP + 1] < U_MAX and u[K_DROP + 2] < 0.0
    # no wind-up: the speed returns to 0 without overshoot (eq. (8) from Omega(drop) would
    # take 5/kv = 0.17 s to 0.7 %; the loop starts braking with the motor accelerating)
    omega_drop = omega[K_DROP]
    assert omega_drop > 1.0
    after = omega[K_DROP:]
    assert after.min() > -0.01 * omega_drop
    assert abs(omega[K_DROP + 200]) < 0.02 * omega_drop

    # the same loop written from the model functions reproduces the slaves exactly ...
    clamped = manual_loop(mc.VelocityLoop, n)
    assert np.array_equal(clamped[:, 0], u) and np.array_equal(clamped[:, 1], omega)
    # ... and without integrator clamping it winds up: after the drop it stays at the limit
    # for the remaining 0.3 s and drives the steering into its end stop
    wound = manual_loop(_NoClampLoop, n)
    assert np.all(wound[K_DROP:, 0] == U_MAX)
    assert wound[:, 2].max() > PLANT.steer_limit


def test_sustained_saturation_uses_the_full_voltage(slave_loop):
    """While the error stays huge (>= 998 rad/s) the amplifier should stay at +U_max."""
    r = slave_loop(0.1, motor={"steer_mode": 1}, commands=windup_command, with_path=False)
    u = r["u_steer"][1:K_DROP]
    assert np.all(u == U_MAX), f"u_steer between {u.min():.2f} and {u.max():.2f} V"
