"""The reference results stated in the component readmes, recomputed from first principles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from wmr_components.path_controller.model import triple_pole_solution
from wmr_components.tricycle_plant import model


def test_plant_steady_speed_under_constant_voltage():
    """README: 5 V on the drive motor, straight ahead -> omega = 28.7 rad/s, v = 1.72 m/s."""
    p = model.PlantParameters()
    c = model.derived_constants(p)
    # hand balance at the shaft (gear 1): kt i = c_rr (N_r + N_f) r + c_d + b_d omega,
    # u = R i + ke omega (tanh(.) = 1 at this speed)
    load = p.rolling_resistance * (c.normal_rear + c.normal_front) * p.wheel_radius
    kt, res = p.torque_constant_drive, p.resistance_drive
    omega = (5.0 - res * (load + p.coulomb_drive) / kt) / (kt + res * p.viscous_drive / kt)
    assert omega == pytest.approx(28.7, abs=0.05)
    v_hand = omega * p.wheel_radius
    assert v_hand == pytest.approx(1.72, abs=0.005)

    # the model's own equilibrium (v' = 0 and i' = 0 with alpha = 0)
    def residual(z):
        v, i = z
        s = model.initial_state(p, v0=v)
        s[model.II_DRIVE] = i
        d = model.derivatives(s, 5.0, 0.0, p, c)
        return [d[model.IV], d[model.II_DRIVE]]

    v_eq, _ = fsolve(residual, [1.0, 1.0], xtol=1e-13)
    assert v_eq == pytest.approx(v_hand, rel=1e-6)

    # slow eigenvalue of the (v, i) subsystem: the mechanical time constant ~ J R / (kt ke)
    eps = 1e-6
    jac = np.zeros((2, 2))
    for j in range(2):
        dz = np.zeros(2)
        dz[j] = eps
        jac[:, j] = (
            np.array(residual(np.array([v_eq, _]) + dz))
            - np.array(residual(np.array([v_eq, _]) - dz))
        ) / (2 * eps)
    slow = max(np.linalg.eigvals(jac).real)
    j_eff = model.mass_matrix(0.0, p, c)[0] * p.wheel_radius**2
    # back-EMF damping kt ke / R plus viscous friction b_d (ke = kt in SI)
    tau_hand = j_eff / (kt * kt / res + p.viscous_drive)
    assert tau_hand == pytest.approx(9.8, abs=0.1)
    assert -1.0 / slow == pytest.approx(tau_hand, rel=0.01)


def test_path_controller_reference_peak():
    """README: eq. (12) from the Fig. 4 start peaks at 78.1 mm near t = 1.2 s."""
    t = np.linspace(0.0, 5.0, 50001)
    e = np.array([triple_pole_solution(ti, 1.0, 0.05, 0.043) for ti in t])
    assert e.max() == pytest.approx(0.0781, abs=1e-4)
    assert t[e.argmax()] == pytest.approx(1.2, abs=0.1)
    # c0, c1, c2 as printed in the readme
    assert triple_pole_solution(2.0, 1.0, 0.05, 0.043) == pytest.approx(
        (0.05 + 0.093 * 2 + 0.068 * 4) * math.exp(-2.0), rel=1e-12
    )
