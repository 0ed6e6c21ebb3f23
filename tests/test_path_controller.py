"""Path-error controller: eq. (4) errors, eq. (13) steering law, and the whole loop of Fig. 4.

Formulas are written out here by hand (not taken from ``path_controller.model``), so that a
slip in the component shows up as a disagreement.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from conftest import run_slave_loop
from editions import EDITIONS, make_slave

from wmr_components.path_controller import model as pc
from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_components.path_controller.slave import PathController

DEFAULTS = {p.name: p.start for p in PATH_PORTS if p.causality == "parameter"}
L = DEFAULTS["l"]
V_MIN, ALPHA_MAX = DEFAULTS["v_min"], DEFAULTS["alpha_max"]


@pytest.fixture(params=EDITIONS)
def edition(request) -> str:
    """Every test of the controller runs on each edition (tests/editions.py)."""
    return request.param


@pytest.fixture
def slave_loop(edition):
    """conftest.run_slave_loop on the edition under test."""
    return functools.partial(run_slave_loop, edition=edition)


def controller(edition: str = "python", **parameters: float) -> PathController:
    slave = make_slave("PathController", edition, "path")
    for name, value in parameters.items():
        setattr(slave, name, value)
    slave.exit_initialization_mode()
    return slave


def evaluate(slave: PathController, x: float, y: float, theta: float, v: float) -> dict:
    """Set the inputs as fmi2SetReal does and read all outputs (get-after-set)."""
    for name, value in (("x", x), ("y", y), ("theta", theta), ("v", v)):
        setattr(slave, name, value)
    slave._output_cache = None
    return {n: slave._output(n) for n in ("alpha_ref", "v_ref", "e_x", "e_y", "e_theta", "e_y_dot")}


def eq13(e_y: float, e_theta: float, v: float, kp: float, k1: float, k0: float) -> float:
    """alpha_ref = l / (kp v^2) (-k1 e_y' - k0 e_y), e_y' = v sin(e_theta); |v| >= v_min in
    the divisor only; clipped at +-alpha_max."""
    e_y_dot = v * math.sin(e_theta)
    v_eff = max(abs(v), V_MIN)
    alpha = L / (kp * v_eff**2) * (-k1 * e_y_dot - k0 * e_y)
    return min(ALPHA_MAX, max(-ALPHA_MAX, alpha))


# --- 1. steering law, eq. (13) -------------------------------------------------------------

GAIN_CASES = {
    "triple_pole_k1": ({"gain_mode": 0, "k": 1.0}, (3.0, 3.0, 1.0)),
    "triple_pole_k1.3": ({"gain_mode": 0, "k": 1.3}, (3.9, 3.0 * 1.3**2, 1.3**3)),
    "explicit": ({"gain_mode": 1, "kp": 4.0, "k1": 6.0, "k0": 2.0}, (4.0, 6.0, 2.0)),
}


@pytest.mark.parametrize("case", list(GAIN_CASES))
def test_alpha_ref_is_eq13(case, edition):
    parameters, (kp, k1, k0) = GAIN_CASES[case]
    slave = controller(edition, **parameters)
    rng = np.random.default_rng(13)
    clipped = unclipped = guarded = 0
    for _ in range(200):
        # line along +X through the origin: e_y = y, e_theta = theta
        x, y = rng.uniform(-2.0, 2.0), rng.uniform(-0.1, 0.1)
        theta, v = rng.uniform(-0.4, 0.4), rng.uniform(0.02, 0.4)  # some below v_min
        out = evaluate(slave, x, y, theta, v)
        expected = eq13(y, theta, v, kp, k1, k0)
        assert out["alpha_ref"] == pytest.approx(expected, rel=1e-12, abs=1e-15)
        assert out["e_y_dot"] == pytest.approx(v * math.sin(theta), rel=1e-12, abs=1e-15)
        assert out["v_ref"] == DEFAULTS["v_cruise"]
        guarded += v < V_MIN
        if abs(expected) == ALPHA_MAX:
            clipped += 1
        else:
            unclipped += 1
    assert clipped > 20 and unclipped > 100 and guarded > 10  # every branch was exercised


def test_alpha_ref_guard_near_standstill_and_clipping(edition):
    slave = controller(edition)  # k = 1: kp, k1, k0 = 3, 3, 1
    e_y, e_theta = 0.002, -0.01
    for v in (0.0, 0.01, -0.03, V_MIN / 2):
        out = evaluate(slave, 0.0, e_y, e_theta, v)
        # |v| < v_min: the divisor uses v_min, e_y' still uses the measured v
        by_hand = L / (3.0 * V_MIN**2) * (-3.0 * v * math.sin(e_theta) - 1.0 * e_y)
        assert out["alpha_ref"] == pytest.approx(by_hand, rel=1e-12)
        assert math.isfinite(out["alpha_ref"])
    # reversing faster than v_min: |v| in the divisor
    out = evaluate(slave, 0.0, e_y, e_theta, -0.2)
    assert out["alpha_ref"] == pytest.approx(eq13(e_y, e_theta, -0.2, 3.0, 3.0, 1.0), rel=1e-12)
    # clipping on both sides
    assert evaluate(slave, 0.0, 0.5, 0.0, 0.167)["alpha_ref"] == -ALPHA_MAX
    assert evaluate(slave, 0.0, -0.5, 0.0, 0.167)["alpha_ref"] == ALPHA_MAX
    # a smaller alpha_max is honoured
    small = controller(edition, alpha_max=0.1)
    assert evaluate(small, 0.0, 0.5, 0.0, 0.167)["alpha_ref"] == -0.1


# --- 2. errors of eq. (4) ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("line_x", "line_y", "heading_deg"),
    [(1.0, 2.0, 30.0), (-0.5, 0.3, 135.0), (0.0, 0.0, -90.0), (3.0, -1.0, 200.0)],
)
def test_errors_for_shifted_and_rotated_lines(line_x, line_y, heading_deg, edition):
    heading = math.radians(heading_deg)
    slave = controller(edition, line_x=line_x, line_y=line_y, line_heading=heading)
    tangent = np.array([math.cos(heading), math.sin(heading)])
    normal = np.array([-math.sin(heading), math.cos(heading)])  # left of the direction
    for e_x, e_y, e_theta in [
        (0.0, 0.0, 0.0),
        (2.5, 0.1, 0.2),
        (-1.0, -0.3, -1.0),
        (0.4, 0.7, 3.0),
    ]:
        point = np.array([line_x, line_y]) + e_x * tangent + e_y * normal
        theta = heading + e_theta
        out = evaluate(slave, point[0], point[1], theta, 0.2)
        assert out["e_x"] == pytest.approx(e_x, abs=1e-12)
        assert out["e_y"] == pytest.approx(e_y, abs=1e-12)
        assert out["e_theta"] == pytest.approx(e_theta, abs=1e-12)
        assert out["e_y_dot"] == pytest.approx(0.2 * math.sin(e_theta), abs=1e-12)
        assert (out["e_x"], out["e_y"], out["e_theta"]) == pc.line_errors(
            point[0], point[1], theta, line_x, line_y, heading
        )


def test_heading_error_wraps_into_minus_pi_pi(edition):
    heading = math.radians(30.0)
    slave = controller(edition, line_x=1.0, line_y=2.0, line_heading=heading)
    for theta in np.linspace(-20.0, 20.0, 401):
        e_theta = evaluate(slave, 1.0, 2.0, theta, 0.2)["e_theta"]
        assert -math.pi <= e_theta < math.pi
        # same direction as theta - heading
        assert math.cos(e_theta) == pytest.approx(math.cos(theta - heading), abs=1e-12)
        assert math.sin(e_theta) == pytest.approx(math.sin(theta - heading), abs=1e-12)
    assert pc.wrap_angle(math.pi) == -math.pi  # the half-open interval
    assert pc.wrap_angle(-math.pi) == -math.pi
    assert pc.wrap_angle(7.0 * math.pi / 2.0) == pytest.approx(-math.pi / 2.0)


# --- 3. the whole loop, Fig. 4 -------------------------------------------------------------

V0, E_Y0, E_Y_DOT0 = 0.167, 0.05, 0.043


def test_closed_loop_follows_the_triple_pole_solution(slave_loop):
    """Plant + motor control + path controller, 1 ms, the start of Fig. 4 (20 s)."""
    theta0 = math.asin(E_Y_DOT0 / V0)  # e_y'(0) = v sin(e_theta(0)) = 0.043 m/s
    r = slave_loop(20.0, plant={"y0": E_Y0, "theta0": theta0, "v0": V0})
    t, e_y = r["t"], r["e_y"]
    k = DEFAULTS["k"]
    # eq. (12) with a triple pole at -k, e_y''(0) = 0 (alpha(0) = 0); the analytic solution
    # is written here by hand: (c0 + c1 t + c2 t^2) exp(-k t)
    c0, c1 = E_Y0, E_Y_DOT0 + k * E_Y0
    c2 = (2.0 * k * E_Y_DOT0 + k * k * E_Y0) / 2.0
    reference = (c0 + c1 * t + c2 * t * t) * np.exp(-k * t)
    assert np.allclose(reference, [pc.triple_pole_solution(ti, k, E_Y0, E_Y_DOT0) for ti in t])
    # The inner loops are not instantaneous (steering follows eq. (11) with a 0.3 s time
    # constant, the velocity loop eq. (8)), and eq. (13) uses e_y' = v sin(e_theta) with
    # e_y'' ~ v^2 alpha / l only linearised: the notes' idealized check gives ~1 mm
    # (measured here 0.55 mm); required 5 mm, a sixteenth of the 78 mm peak.
    assert np.max(np.abs(e_y - reference)) < 5e-3
    assert abs(e_y[-1]) < 1e-3
    # the path is the one of Fig. 4: peak ~78 mm near 1.2 s, speed held at v_cruise
    assert 0.07 < e_y.max() < 0.085 and 0.8 < t[np.argmax(e_y)] < 1.6
    assert np.abs(r["v"] - V0).max() < 0.01 * V0
    assert np.abs(r["alpha"]).max() < ALPHA_MAX  # steering command never clipped
