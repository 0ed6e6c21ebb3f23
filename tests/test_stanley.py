"""Stanley: the law against its formulas written out here, the front-axle geometry, its FMU
through fmpy and in the master."""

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
from wmr_components.stanley.slave import Stanley

REPO = Path(__file__).resolve().parent.parent
L, ALPHA_MAX = 0.16, 0.5
IO = ("input", "output")


def stanley(x, y, theta, v, k=1.0, k_soft=0.05):
    """Stanley on the X axis, by hand: front axle F = R + l (cos, sin); e_F = y_F (left > 0),
    heading error theta; alpha = -theta - atan(k e_F / (k_soft + |v|)), clipped."""
    y_front = y + L * math.sin(theta)
    alpha = -theta - math.atan(k * y_front / (k_soft + abs(v)))
    return min(ALPHA_MAX, max(-ALPHA_MAX, alpha))


def test_same_inputs_and_outputs_as_path_controller():
    mine = [(p.name, p.causality, p.unit) for p in Stanley.PORTS if p.causality in IO]
    theirs = [(p.name, p.causality, p.unit) for p in PATH_PORTS if p.causality in IO]
    assert mine == theirs


@pytest.mark.parametrize(("k", "k_soft"), [(1.0, 0.05), (2.5, 0.2)])
def test_law_on_a_line_is_the_formula(k, k_soft):
    slave = make_slave(Stanley, {"k_stanley": k, "k_soft": k_soft})
    rng = np.random.default_rng(11)
    clipped = 0
    for _ in range(200):
        x, y = rng.uniform(-2, 2), rng.uniform(-0.2, 0.2)
        theta, v = rng.uniform(-0.5, 0.5), rng.uniform(0.0, 0.4)
        set_inputs(slave, {"x": x, "y": y, "theta": theta, "v": v})
        out = outputs(slave)
        expected = stanley(x, y, theta, v, k, k_soft)
        assert out["alpha_ref"] == pytest.approx(expected, abs=1e-12)
        # the outputs are R's errors, as PathController's
        assert (out["e_y"], out["e_theta"]) == pytest.approx((y, theta), abs=1e-12)
        clipped += abs(expected) == ALPHA_MAX
    assert 5 < clipped < 150


def test_on_a_circle_front_axle_on_the_path_steers_asin_l_over_r():
    """F on the circle of radius r, R inside on the circle of radius sqrt(r^2 - l^2), heading
    tangent to that circle at R: e_F = 0, psi_F = -asin(l / r), so alpha = asin(l / r), the
    steady-state steering of R on its own circle (tan(alpha) = l / sqrt(r^2 - l^2))."""
    r = 1.0
    rho = math.sqrt(r * r - L * L)
    slave = make_slave(Stanley, {"path_type": 1, "center_x": 0.0, "center_y": r, "radius": r})
    for phi in (-math.pi / 2, 0.4, 2.0):
        x, y = rho * math.cos(phi), r + rho * math.sin(phi)
        set_inputs(slave, {"x": x, "y": y, "theta": phi + math.pi / 2, "v": 0.167})
        out = outputs(slave)
        assert out["alpha_ref"] == pytest.approx(math.asin(L / r), abs=1e-9)
        assert math.atan(L / rho) == pytest.approx(math.asin(L / r), abs=1e-12)
        assert out["e_y"] == pytest.approx(r - rho, abs=1e-12)  # R inside (left), l^2 / 2r


def test_declared_dependencies_are_exact():
    declared = declared_dependencies(Stanley)
    cases = [
        ({}, {"x": 0.5, "y": 0.05, "theta": 0.1, "v": 0.2}),
        (
            {"path_type": 3, "waypoints": "0 0; 1 0.3; 2 0.2", "v_cruise": 0.3},
            {"x": 1.95, "y": 0.22, "theta": -0.05, "v": 0.2},
        ),
    ]
    seen = {o: set() for o in declared}
    for parameters, inputs in cases:
        for o, ins in observed_dependencies(Stanley, parameters, inputs).items():
            seen[o] |= ins
    assert seen == declared


def test_state_replay_on_the_figure_eight():
    def inputs(k):
        return {"x": 0.004 * k, "y": -0.0035 * k, "theta": -0.8, "v": 0.167}

    first, again = state_replay(Stanley, {"path_type": 2, "center_y": 0.0}, inputs)
    assert np.ptp(first, axis=0).max() > 0 and np.array_equal(first, again)


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="k_stanley"):
        make_slave(Stanley, {"k_stanley": 0.0})
    with pytest.raises(ValueError, match="k_soft"):
        make_slave(Stanley, {"k_soft": 0.0})


def test_fmu_validates_and_runs_alone(edition_fmus):
    from fmpy.validation import validate_fmu

    path = str(edition_fmus["Stanley"])
    assert validate_fmu(path) == []
    out = isolated(fmu_child, path, {}, {"x": 0.3, "y": 0.05, "theta": 0.1, "v": 0.167}, 5)
    assert out["alpha_ref"] == pytest.approx(stanley(0.3, 0.05, 0.1, 0.167), abs=1e-12)


def test_on_the_circle_in_the_master_rear_axle_runs_inside(built_fmus):
    import wmr_cosim

    result = wmr_cosim.simulate(
        REPO / "scenarios" / "circle.toml",
        swap={"path": "Stanley"},
        params={"path.k": None},
        stop_time=15.0,
    )
    # the front axle converges onto the circle; R runs inside by r - sqrt(r^2 - l^2)
    offset = 1.0 - math.sqrt(1.0 - L * L)
    assert np.max(np.abs(result["path.e_y"][-300:] - offset)) < 1e-3
