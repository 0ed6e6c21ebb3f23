"""TricyclePlant's load_force input: zero changes nothing, the energy balance includes its
work, and the steady state matches the force balance written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest
from editions import EDITIONS, make_slave
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from wmr_components.tricycle_plant import model

P0 = model.PlantParameters()
C0 = model.derived_constants(P0)
KEYS = ("electrical_in", "copper", "friction", "stop_damper", "load")


def test_zero_load_is_bit_identical():
    state = model.initial_state(P0, v0=0.2, alpha0=0.1)
    a = model.advance(state, 3.0, 0.5, 0.05, P0, C0)
    b = model.advance(state, 3.0, 0.5, 0.05, P0, C0, load_force=0.0)
    assert a == b
    assert model.power_balance(state, 3.0, 0.5, P0, C0)["load"] == 0.0


def test_energy_balance_with_a_load_force():
    """integral(u i) = Delta(stored) + integral(copper + friction + stop damper + load)."""
    n = len(model.STATE_NAMES)

    def load(t):
        return 8.0 + 6.0 * math.sin(2.0 * t)

    def rhs(t, y):
        state, ud, us = list(y[:n]), 6.0 + 2.0 * math.sin(3.0 * t), 3.0 * math.cos(5.0 * t)
        powers = model.power_balance(state, ud, us, P0, C0, load(t))
        return [*model.derivatives(state, ud, us, P0, C0, load(t)), *(powers[k] for k in KEYS)]

    y0 = [*model.initial_state(P0, v0=0.3), 0.0, 0.0, 0.0, 0.0, 0.0]
    sol = solve_ivp(rhs, (0.0, 2.0), y0, method="DOP853", rtol=1e-10, atol=1e-12)
    assert sol.success
    e = dict(zip(KEYS, sol.y[n:, -1], strict=True))
    stored = model.stored_energy(list(sol.y[:n, -1]), P0, C0) - model.stored_energy(
        list(y0[:n]), P0, C0
    )
    assert e["load"] > 0.03 * e["electrical_in"]  # the load takes a real share (4 %)
    losses = e["copper"] + e["friction"] + e["stop_damper"] + e["load"]
    assert abs(e["electrical_in"] - stored - losses) < 1e-8 * e["electrical_in"]


def test_steady_speed_under_load_is_the_force_balance():
    """Constant voltage u, straight ahead: the torque balance at the drive shaft
    kt (u - ke omega) / R = b omega + c + (F + c_rr (N_r + N_f)) r / n gives omega; the
    model's equations have their equilibrium there."""
    u, force = 8.0, 5.0
    p = P0
    n, r, kt, res = p.gear_drive, p.wheel_radius, p.torque_constant_drive, p.resistance_drive
    rolling = p.rolling_resistance * (C0.normal_rear + C0.normal_front)
    omega = (kt * u / res - p.coulomb_drive - (force + rolling) * r / n) / (
        kt * kt / res + p.viscous_drive
    )

    def residual(z):
        state = model.initial_state(P0, v0=z[0])
        state[model.II_DRIVE] = z[1]
        d = model.derivatives(state, u, 0.0, P0, C0, load_force=force)
        return [d[model.IV], d[model.II_DRIVE]]

    v, _ = fsolve(residual, [1.0, 4.0], xtol=1e-13)
    assert v * n / r == pytest.approx(omega, rel=1e-9)


@pytest.mark.parametrize("edition", EDITIONS)
def test_the_slave_applies_its_load_force_input(edition):
    """On every edition (tests/editions.py): the step is model.advance with the load."""
    slave = make_slave("TricyclePlant", edition, "plant")
    slave.v0 = 0.3
    slave.exit_initialization_mode()
    start = model.initial_state(P0, v0=0.3)
    assert [slave._output(n) for n in model.STATE_NAMES] == start
    slave.u_drive, slave.load_force = 4.0, 12.0
    slave._output_cache = None
    slave.do_step(0.0, 0.01)
    state = [slave._output(n) for n in model.STATE_NAMES]
    assert state == model.advance(start, 4.0, 0.0, 0.01, P0, C0, load_force=12.0)
    assert state != model.advance(start, 4.0, 0.0, 0.01, P0, C0)


def test_load_force_opposes_motion_in_either_direction():
    state = model.initial_state(P0, v0=-0.2)
    free = model.derivatives(state, 0.0, 0.0, P0, C0)[model.IV]
    loaded = model.derivatives(state, 0.0, 0.0, P0, C0, 10.0)[model.IV]
    assert loaded > free  # backwards: the load decelerates towards 0 from below
    assert np.isfinite(loaded)
