"""PurePursuit: the law against its formulas written out here, its ports against
PathController's, its FMU through fmpy and in the master."""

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
    state_replay,
)
from test_fmus import isolated

from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_components.path_controller.tracking import PATH_PARAMETER_NAMES
from wmr_components.pure_pursuit.slave import PurePursuit

REPO = Path(__file__).resolve().parent.parent
L, ALPHA_MAX = 0.16, 0.5
IO = ("input", "output")


def test_same_inputs_and_outputs_as_path_controller():
    mine = [(p.name, p.causality, p.unit) for p in PurePursuit.PORTS if p.causality in IO]
    theirs = [(p.name, p.causality, p.unit) for p in PATH_PORTS if p.causality in IO]
    assert mine == theirs
    # and the path is described by the same parameters, so a swap keeps the path
    for ports in (PATH_PORTS, PurePursuit.PORTS):
        assert set(PATH_PARAMETER_NAMES) <= {p.name for p in ports if p.causality == "parameter"}


def pursuit(x, y, theta, v, lookahead_min=0.15, lookahead_time=1.5):
    """Pure pursuit on the X axis, by hand: goal L_d ahead of R's foot point on the line."""
    ld = max(lookahead_min, lookahead_time * abs(v))
    gx, gy = x + ld, 0.0
    dx, dy = gx - x, gy - y
    lateral = -math.sin(theta) * dx + math.cos(theta) * dy
    kappa = 2.0 * lateral / (dx * dx + dy * dy)
    return min(ALPHA_MAX, max(-ALPHA_MAX, math.atan(L * kappa)))


def test_law_on_a_line_is_the_formula():
    slave = make_slave(PurePursuit)
    rng = np.random.default_rng(7)
    clipped = 0
    for _ in range(200):
        x, y = rng.uniform(-2, 2), rng.uniform(-0.3, 0.3)
        theta, v = rng.uniform(-0.6, 0.6), rng.uniform(0.0, 0.4)
        set_inputs(slave, {"x": x, "y": y, "theta": theta, "v": v})
        out = outputs(slave)
        expected = pursuit(x, y, theta, v)
        assert out["alpha_ref"] == pytest.approx(expected, abs=1e-12)
        assert (out["e_x"], out["e_y"]) == pytest.approx((x, y), abs=1e-12)
        assert out["e_theta"] == pytest.approx(theta, abs=1e-12)
        assert out["e_y_dot"] == pytest.approx(v * math.sin(theta), abs=1e-12)
        assert out["v_ref"] == 0.167
        clipped += abs(expected) == ALPHA_MAX
    assert 10 < clipped < 150  # both branches exercised


def test_on_a_circle_the_pursuit_circle_is_the_path():
    """R on the circle, heading along it: the circle through R tangent to the heading and
    through the goal point (also on the path) is the path itself, so alpha = atan(l / R)."""
    r = 1.3
    slave = make_slave(PurePursuit, {"path_type": 1, "center_x": 0.0, "center_y": r, "radius": r})
    for phi in (-math.pi / 2, 0.3, 2.5):
        x, y = r * math.cos(phi), r + r * math.sin(phi)
        set_inputs(slave, {"x": x, "y": y, "theta": phi + math.pi / 2, "v": 0.167})
        assert outputs(slave)["alpha_ref"] == pytest.approx(math.atan(L / r), abs=1e-9)


def test_declared_dependencies_are_exact():
    declared = declared_dependencies(PurePursuit)
    cases = [
        ({}, {"x": 0.5, "y": 0.05, "theta": 0.1, "v": 0.2}),
        (
            {"path_type": 3, "waypoints": "0 0; 1 0.3; 2 0.2", "v_cruise": 0.3},
            {"x": 1.95, "y": 0.22, "theta": -0.05, "v": 0.2},
        ),
    ]
    seen = {o: set() for o in declared}
    for parameters, inputs in cases:
        for o, ins in observed_dependencies(PurePursuit, parameters, inputs).items():
            seen[o] |= ins
    assert seen == declared


def test_state_replay_on_the_figure_eight():
    def inputs(k):
        return {"x": 0.004 * k, "y": -0.0035 * k, "theta": -0.8, "v": 0.167}

    first, again = state_replay(PurePursuit, {"path_type": 2, "center_y": 0.0}, inputs)
    assert np.ptp(first, axis=0).max() > 0 and np.array_equal(first, again)


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="lookahead_min"):
        make_slave(PurePursuit, {"lookahead_min": 0.0})
    with pytest.raises(
        ValueError, match="PurePursuit: parameter lookahead_time = -0.5: must be >= 0"
    ):
        make_slave(PurePursuit, {"lookahead_time": -0.5})
    with pytest.raises(ValueError, match="PurePursuit: parameter radius"):
        make_slave(PurePursuit, {"path_type": 1, "radius": -1.0})


def test_fmu_validates_and_runs_alone(edition_fmus):
    from fmpy.validation import validate_fmu

    path = str(edition_fmus["PurePursuit"])
    assert validate_fmu(path) == []
    out = isolated(fmu_child, path, {}, {"x": 0.3, "y": 0.05, "theta": 0.0, "v": 0.167}, 5)
    assert out["alpha_ref"] == pytest.approx(pursuit(0.3, 0.05, 0.0, 0.167), abs=1e-12)


def test_follows_the_circle_in_the_master(built_fmus):
    import wmr_cosim

    result = wmr_cosim.simulate(
        REPO / "scenarios" / "circle.toml",
        swap={"path": "PurePursuit"},
        params={"path.k": None},  # PathController's gain: PurePursuit has none
        stop_time=15.0,
    )
    e_y = result["path.e_y"]
    assert abs(e_y[0] + 0.05) < 1e-9  # starts 5 cm outside
    assert np.max(np.abs(e_y[-300:])) < 1e-3  # on the circle after 12 s
