"""Path geometry (components/path_controller/paths.py) against closed forms, and the path
controller on curved paths.

The references are computed here independently: the lemniscate's length from the Gamma
function and by quadrature of its speed, the spline by scipy's CubicSpline and quadrature of
its speed, circles by hand.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import CubicSpline
from scipy.special import gamma

from wmr_components.path_controller import model, paths, tracking
from wmr_components.path_controller.slave import PathController
from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario import load_scenario

# --- circle --------------------------------------------------------------------------------


@pytest.mark.parametrize("direction", [1, -1])
def test_circle_points_curvature_and_start(direction):
    cx, cy, r = 0.3, -0.7, 1.7
    c = paths.Circle(cx, cy, r, direction)
    assert c.length == pytest.approx(2 * math.pi * r, rel=1e-15)
    start = c.point(0.0)
    # s = 0 where the path heads along +x: below the centre (ccw) or above it (cw)
    assert (start.x, start.y) == pytest.approx((cx, cy - direction * r), abs=1e-15)
    assert math.cos(start.theta) == pytest.approx(1.0)
    for s in np.linspace(-3.0, 13.0, 41):
        p = c.point(s)
        assert math.hypot(p.x - cx, p.y - cy) == pytest.approx(r, rel=1e-14)
        assert p.k == direction / r  # 1/R, signed by the turning sense
        # the direction of travel is the derivative of the position
        q = c.point(s + 1e-6)
        assert math.atan2(q.y - p.y, q.x - p.x) == pytest.approx(
            model.wrap_angle(p.theta), abs=1e-6
        )


def test_circle_projection_of_known_points():
    c = paths.Circle(0.0, 1.0, 1.0, 1)
    # a point at polar angle phi about the centre, at any distance, projects to the circle
    # point at that angle; s = R (phi + pi/2) counter-clockwise from the bottom
    for phi, dist in [(-math.pi / 2, 0.95), (0.0, 1.2), (2.0, 0.3), (3.0, 1.7)]:
        x, y = math.cos(phi) * dist, 1.0 + math.sin(phi) * dist
        p = c.project(x, y)
        assert (p.x, p.y) == pytest.approx((math.cos(phi), 1.0 + math.sin(phi)), abs=1e-12)
        assert p.s == pytest.approx((phi + math.pi / 2) % (2 * math.pi), abs=1e-12)
        # the lateral error is the signed distance, positive left (inside, for ccw)
        assert paths.lateral_error(p, x, y) == pytest.approx(1.0 - dist, abs=1e-12)
    # with a previous arc length, s counts on over laps
    p = c.project(1.0, 1.0, s_guess=2 * math.pi + 1.5)
    assert p.s == pytest.approx(2 * math.pi + math.pi / 2, abs=1e-12)


# --- lemniscate of Bernoulli ---------------------------------------------------------------


def test_lemniscate_length_closed_form_and_quadrature():
    a = 2.0
    lem = paths.Lemniscate(a)
    # 2 varpi a, varpi = Gamma(1/4)^2 / (2 sqrt(2 pi)) (the lemniscate constant)
    closed_form = 2.0 * a * gamma(0.25) ** 2 / (2.0 * math.sqrt(2.0 * math.pi))
    assert lem.length == pytest.approx(closed_form, rel=1e-12)
    # the elliptic integral: a quarter lap is a * integral_0^1 dr / sqrt(1 - r^4)
    quarter, _ = quad(lambda r: 1.0 / math.sqrt(1.0 - r**4), 0.0, 1.0, epsabs=1e-13)
    assert lem.length == pytest.approx(4.0 * a * quarter, rel=1e-10)

    # the textbook parameterization x = a cos t / (1 + sin^2 t), y = a sin t cos t / (...)
    # and the speed by central differences, integrated by quad
    def xy(t):
        d = 1.0 + math.sin(t) ** 2
        return a * math.cos(t) / d, a * math.sin(t) * math.cos(t) / d

    def speed(t, h=1e-6):
        (x1, y1), (x2, y2) = xy(t - h), xy(t + h)
        return math.hypot(x2 - x1, y2 - y1) / (2 * h)

    total, _ = quad(speed, 0.0, 2 * math.pi, limit=200, epsabs=1e-11)
    assert lem.length == pytest.approx(total, rel=1e-8)


@pytest.mark.parametrize("direction", [1, -1])
def test_lemniscate_points_and_curvature(direction):
    a, cx, cy = 1.5, 0.4, -0.2
    lem = paths.Lemniscate(a, cx, cy, direction)
    start = lem.point(0.0)
    assert (start.x, start.y) == pytest.approx((cx, cy), abs=1e-14)
    assert start.theta == pytest.approx(-direction * math.pi / 4, abs=1e-12)  # into the right lobe
    assert start.k == pytest.approx(0.0, abs=1e-12)  # the crossing is an inflection point
    for s in np.linspace(0.01, lem.length - 0.01, 97):
        p = lem.point(s)
        dx, dy = p.x - cx, p.y - cy
        r2 = dx * dx + dy * dy
        # on the curve r^2 = a^2 cos(2 phi), i.e. (x^2 + y^2)^2 = a^2 (x^2 - y^2)
        assert r2 * r2 == pytest.approx(a * a * (dx * dx - dy * dy), abs=1e-10)
        # |k| = 3 r / a^2, positive (left turns) on the right lobe for direction +1
        assert abs(p.k) == pytest.approx(3.0 * math.sqrt(r2) / a**2, rel=1e-8, abs=1e-9)
        if math.sqrt(r2) > 1e-3:
            assert math.copysign(1.0, p.k) == direction * math.copysign(1.0, dx)
    # the sharpest turn, 3 / a, at the end of the lobe, a quarter lap from the start
    tip = lem.point(lem.length / 4)
    assert (tip.x, tip.y, tip.k) == pytest.approx((cx + a, cy, direction * 3 / a), abs=1e-9)


def test_lemniscate_arc_length_has_unit_speed():
    lem = paths.Lemniscate(2.0)
    h = 1e-5
    for s in np.linspace(0.0, lem.length, 53):
        p, q = lem.point(s - h), lem.point(s + h)
        assert math.hypot(q.x - p.x, q.y - p.y) / (2 * h) == pytest.approx(1.0, abs=1e-8)


def test_lemniscate_projection_of_points_on_the_normal():
    lem = paths.Lemniscate(2.0)
    for s0 in np.linspace(0.2, lem.length - 0.2, 23):
        p0 = lem.point(s0)
        for offset in (-0.1, 0.05, 0.2):  # inside the smallest radius of curvature, a/3
            x = p0.x - math.sin(p0.theta) * offset
            y = p0.y + math.cos(p0.theta) * offset
            p = lem.project(x, y, s_guess=s0 + 0.3)
            assert p.s == pytest.approx(s0, abs=1e-9)
            assert paths.lateral_error(p, x, y) == pytest.approx(offset, abs=1e-9)


def test_projection_does_not_jump_branches_at_the_crossing():
    """A point walked along the figure-eight (5 cm to its left) through the crossing: the
    projection follows it continuously; the other branch passes the same place half a lap
    away in s."""
    lem = paths.Lemniscate(2.0)
    s_prev = None
    for s0 in np.arange(lem.length / 2 - 0.5, lem.length / 2 + 0.5, 0.002):
        p0 = lem.point(s0)
        x, y = p0.x - 0.05 * math.sin(p0.theta), p0.y + 0.05 * math.cos(p0.theta)
        p = lem.project(x, y, s_guess=s_prev, heading=p0.theta)
        assert p.s == pytest.approx(s0, abs=1e-6)
        s_prev = p.s
    # at the crossing itself, the first (global) projection picks the branch by heading
    for heading, expected in [(-math.pi / 4, 0.0), (-3 * math.pi / 4, lem.length / 2)]:
        assert lem.project(0.0, 0.0, heading=heading).s == pytest.approx(expected, abs=1e-9)


# --- spline through waypoints --------------------------------------------------------------

WAYPOINTS = [(0.0, 0.0), (1.5, 0.0), (2.6, 0.6), (3.0, 1.8), (2.3, 2.9), (1.0, 3.1)]


def test_spline_passes_through_waypoints_and_has_unit_speed():
    sp = paths.Spline(WAYPOINTS)
    for (wx, wy), s in zip(WAYPOINTS, sp.knot_s, strict=True):
        p = sp.point(s)
        assert (p.x, p.y) == pytest.approx((wx, wy), abs=1e-12)
    assert sp.knot_s[0] == 0.0 and sp.knot_s[-1] == pytest.approx(sp.length, rel=1e-14)
    h = 1e-5
    for s in np.linspace(h, sp.length - h, 71):
        p, q = sp.point(s - h), sp.point(s + h)
        assert math.hypot(q.x - p.x, q.y - p.y) / (2 * h) == pytest.approx(1.0, abs=1e-8)
    # natural end conditions: no curvature at the ends
    assert sp.point(0.0).k == pytest.approx(0.0, abs=1e-12)
    assert sp.point(sp.length).k == pytest.approx(0.0, abs=1e-12)


def test_spline_is_scipys_natural_spline_by_arc_length():
    sp = paths.Spline(WAYPOINTS)
    pts = np.array(WAYPOINTS)
    knots = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))))
    ref = CubicSpline(knots, pts, bc_type="natural")
    d1, d2 = ref.derivative(1), ref.derivative(2)
    s_ref = 0.0
    u_prev = 0.0
    for u in np.linspace(0.0, knots[-1], 40)[1:]:
        s_ref += quad(lambda t: float(np.hypot(*d1(t))), u_prev, u, epsabs=1e-13)[0]
        u_prev = u
        p = sp.point(s_ref)
        (x, y), (dx, dy), (ddx, ddy) = ref(u), d1(u), d2(u)
        assert (p.x, p.y) == pytest.approx((x, y), abs=1e-9)
        assert p.theta == pytest.approx(math.atan2(dy, dx), abs=1e-9)
        assert p.k == pytest.approx((dx * ddy - dy * ddx) / (dx * dx + dy * dy) ** 1.5, abs=1e-7)


def test_spline_continues_straight_beyond_its_ends():
    sp = paths.Spline(WAYPOINTS)
    end = sp.point(sp.length)
    beyond = sp.point(sp.length + 0.4)
    assert beyond.x == pytest.approx(end.x + 0.4 * math.cos(end.theta), abs=1e-12)
    assert beyond.y == pytest.approx(end.y + 0.4 * math.sin(end.theta), abs=1e-12)
    assert beyond.k == 0.0 and beyond.theta == pytest.approx(end.theta)
    # a point past the end projects onto the extension: s > length (the stop is defined)
    p = sp.project(beyond.x, beyond.y, s_guess=sp.length)
    assert p.s == pytest.approx(sp.length + 0.4, abs=1e-9)
    start = sp.point(0.0)
    before = sp.project(
        start.x - 0.3 * math.cos(start.theta), start.y - 0.3 * math.sin(start.theta)
    )
    assert before.s == pytest.approx(-0.3, abs=1e-9)


def test_waypoint_text_and_errors(tmp_path):
    assert paths.parse_waypoints("0 0; 1 2;3,4") == [(0, 0), (1, 2), (3, 4)]
    f = tmp_path / "w.csv"
    f.write_text("# a course\nx,y\n0,0\n1.5, 0.5  # second\n\n3,1\n")
    assert paths.read_waypoints(f) == [(0, 0), (1.5, 0.5), (3, 1)]
    with pytest.raises(ValueError, match="expected two numbers"):
        paths.parse_waypoints("0 0; 1 2 3")
    with pytest.raises(ValueError, match="expected two numbers"):
        paths.parse_waypoints("0 0; a b")
    with pytest.raises(ValueError, match="waypoints 2 and 3 coincide"):
        paths.Spline([(0, 0), (1, 1), (1, 1)])
    with pytest.raises(ValueError, match="at least two"):
        paths.Spline([(0, 0)])
    with pytest.raises(ValueError, match="cannot read"):
        paths.read_waypoints(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="needs waypoints"):
        paths.make_path(3)


# --- line and the speed command ------------------------------------------------------------


def test_line_projection_and_errors_are_eq4():
    line = paths.Line(0.5, -0.2, 0.3)
    rng = np.random.default_rng(4)
    for _ in range(50):
        x, y, theta, v = *rng.uniform(-3, 3, 2), rng.uniform(-3, 3), rng.uniform(0, 0.5)
        p = line.project(x, y)
        c, s = math.cos(0.3), math.sin(0.3)
        assert p.s == pytest.approx(c * (x - 0.5) + s * (y + 0.2), abs=1e-12)
        errors = tracking.path_errors(line, p, x, y, theta, v)
        # exactly the paper's line errors, bit for bit
        assert errors[:3] == model.line_errors(x, y, theta, 0.5, -0.2, 0.3)


def test_stop_speed():
    sp = paths.Spline(WAYPOINTS)
    length, v_c, dec = sp.length, 0.2, 0.05
    assert paths.stop_speed(sp, 1.0, v_c, dec) == v_c
    for left in (0.3, 0.1, 0.01):
        expected = min(v_c, math.sqrt(2 * dec * left))
        assert paths.stop_speed(sp, length - left, v_c, dec) == pytest.approx(expected)
    assert paths.stop_speed(sp, length, v_c, dec) == 0.0
    assert paths.stop_speed(sp, length + 0.1, v_c, dec) == 0.0
    assert paths.stop_speed(paths.Circle(0, 1, 1), 1e6, v_c, dec) == v_c
    assert paths.stop_speed(paths.Line(), 1e6, v_c, dec) == v_c


# --- the path controller on curved paths ---------------------------------------------------


def controller(**parameters) -> PathController:
    slave = PathController(instance_name="path")
    for name, value in parameters.items():
        setattr(slave, name, value)
    slave.exit_initialization_mode()
    return slave


def outputs(slave, x, y, theta, v):
    for name, value in (("x", x), ("y", y), ("theta", theta), ("v", v)):
        setattr(slave, name, value)
    slave._output_cache = None
    return {n: slave._output(n) for n in ("alpha_ref", "v_ref", "e_x", "e_y", "e_theta", "e_y_dot")}


def test_path_controller_on_a_circle_is_feed_forward_plus_eq13():
    r, wheelbase = 1.2, 0.16
    slave = controller(path_type=1, center_x=0.0, center_y=r, radius=r, direction=1)
    # on the path, tangent: only the feed-forward atan(l / R)
    out = outputs(slave, 0.0, 0.0, 0.0, 0.167)
    assert out["alpha_ref"] == pytest.approx(math.atan(wheelbase / r), abs=1e-12)
    assert (out["e_y"], out["e_theta"], out["e_y_dot"]) == pytest.approx((0, 0, 0), abs=1e-12)
    # 3 cm outside at polar angle -pi/2 + 0.4, heading 0.1 rad off the tangent
    phi = -math.pi / 2 + 0.4
    x, y = (r + 0.03) * math.cos(phi), r + (r + 0.03) * math.sin(phi)
    theta, v = phi + math.pi / 2 + 0.1, 0.2
    out = outputs(slave, x, y, theta, v)
    e_y, e_theta = -0.03, 0.1
    kp, k1, k0 = 3.0, 3.0, 1.0  # triple pole at k = 1
    eq13 = wheelbase / (kp * v * v) * (-k1 * v * math.sin(e_theta) - k0 * e_y)
    assert out["e_y"] == pytest.approx(e_y, abs=1e-12)
    assert out["e_theta"] == pytest.approx(e_theta, abs=1e-12)
    assert out["e_x"] == pytest.approx(0.4 * r, abs=1e-12)  # arc length of the projection
    assert out["alpha_ref"] == pytest.approx(math.atan(wheelbase / r) + eq13, abs=1e-12)
    assert out["v_ref"] == 0.167


def test_path_controller_projection_state_is_saved_and_restored():
    slave = controller(path_type=2, lemniscate_a=2.0, center_y=0.0)
    lem = paths.Lemniscate(2.0)
    pose = []
    for s0 in np.arange(5.0, 5.5, 0.01):  # through the crossing at L/2 = 5.244 m
        p = lem.point(s0)
        pose.append((p.x, p.y, p.theta, 0.167))
    states, seen = [], []
    for i, (x, y, theta, v) in enumerate(pose):
        seen.append(outputs(slave, x, y, theta, v)["e_x"])
        states.append(slave._get_fmu_state())
        slave.do_step(i * 0.01, 0.01)
    assert np.allclose(seen, np.arange(5.0, 5.5, 0.01), atol=1e-6)  # no jump to the branch
    slave._set_fmu_state(states[20])
    assert outputs(slave, *pose[20])["e_x"] == pytest.approx(seen[20], abs=1e-12)


def test_path_controller_stops_at_the_end_of_the_spline():
    slave = controller(path_type=3, waypoints="0 0; 1 0; 2 0.5", stop_deceleration=0.05)
    sp = paths.Spline([(0, 0), (1, 0), (2, 0.5)])
    p = sp.point(sp.length - 0.1)
    out = outputs(slave, p.x, p.y, p.theta, 0.1)
    assert out["v_ref"] == pytest.approx(math.sqrt(2 * 0.05 * 0.1), rel=1e-9)
    p = sp.point(sp.length + 0.02)
    assert outputs(slave, p.x, p.y, p.theta, 0.0)["v_ref"] == 0.0


@pytest.mark.parametrize(
    ("parameters", "message"),
    [
        ({"path_type": 1, "radius": 0.0}, "radius"),
        ({"path_type": 2, "lemniscate_a": -1.0}, "lemniscate_a"),
        ({"path_type": 1, "direction": 0}, "direction"),
        ({"path_type": 3}, "waypoints"),
        ({"path_type": 3, "waypoints_file": "/no/such/file.csv"}, "cannot read"),
        ({"path_type": 7}, "path_type"),
        ({"stop_deceleration": 0.0}, "stop_deceleration"),
    ],
)
def test_path_controller_rejects_bad_path_parameters(parameters, message):
    with pytest.raises(ValueError, match=message):
        controller(**parameters)


# --- scenarios and runs in the master ------------------------------------------------------

REPO = Path(__file__).resolve().parent.parent
NEW_SCENARIOS = (
    "circle",
    "figure_eight",
    "waypoints",
    "load_step",
    "mass_plus30",
    "mass_minus30",
    "steer_inertia_x3",
    "friction_x2",
)


@pytest.mark.parametrize("name", NEW_SCENARIOS)
def test_new_scenarios_load(name):
    scenario = load_scenario(REPO / "scenarios" / f"{name}.toml")
    assert scenario.name == name


def test_waypoint_file_parameter_is_resolved_next_to_the_scenario(tmp_path):
    scenario = load_scenario(REPO / "scenarios" / "waypoints.toml")
    value = scenario.instances["path"].parameters["waypoints_file"]
    assert Path(value).is_absolute() and Path(value).name == "waypoints_course.csv"
    text = (REPO / "scenarios" / "waypoints.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('"waypoints_course.csv"', '"nowhere.csv"'))
    with pytest.raises(ScenarioError, match="waypoints_file: file .*nowhere.csv' not found"):
        load_scenario(bad)
    bad.write_text(text.replace('{ file = "waypoints_course.csv" }', '{ name = "x" }'))
    with pytest.raises(ScenarioError, match="expected a number, boolean, string or"):
        load_scenario(bad)


def test_spline_course_stops_at_its_end_in_the_master(built_fmus):
    import wmr_cosim

    waypoints = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.2)]
    result = wmr_cosim.simulate(
        REPO / "scenarios" / "waypoints.toml",
        params={"path.waypoints": "0 0; 0.5 0; 1 0.2", "plant.y0": 0.0},
        stop_time=12.0,
    )
    length = paths.Spline(waypoints).length
    # braking at 0.05 m/s^2 from 0.167 m/s: stopped within a few mm of the end
    assert abs(result["path.e_x"][-1] - length) < 5e-3
    assert abs(result["plant.v"][-1]) < 1e-4 and result["path.v_ref"][-1] == 0.0
    assert np.max(np.abs(result["path.e_y"])) < 0.02


def test_figure_eight_through_the_crossing_in_the_master(built_fmus):
    import wmr_cosim

    result = wmr_cosim.simulate(REPO / "scenarios" / "figure_eight.toml", stop_time=36.0)
    s = result["path.e_x"]
    half = paths.Lemniscate(2.0).length / 2
    assert s[-1] > half + 0.5  # past the crossing (at 31 s)
    assert np.max(np.abs(np.diff(s))) < 0.01  # 10 ms records: no jump between branches
    after = result.time > 10.0
    assert np.max(np.abs(result["path.e_y"][after])) < 0.01
