"""Path-following metrics on signals whose values are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_cosim.engine.results import Result
from wmr_cosim.robot.metrics import METRICS, path_metrics, settling_time


def synthetic(T=10.0, n=20001, A=0.05):
    t = np.linspace(0.0, T, n)
    return Result.from_columns(
        {
            "time": t,
            "path.e_y": A * np.exp(-t),
            "path.e_theta": 0.3 * np.cos(t),
            "path.alpha_ref": -0.2 * np.sin(2 * np.pi * t),
            "plant.alpha": 0.1 * np.sin(t),
            "plant.i_drive": np.full(n, 1.5),
            "plant.i_steer": np.zeros(n),
            "motor.u_drive": np.full(n, 2.0),
            "motor.u_steer": np.full(n, 7.0),
        }
    )


def test_metrics_match_closed_forms():
    T, A = 10.0, 0.05
    m = path_metrics(synthetic(T, A=A))
    assert list(m) == [k for k in METRICS if k in m]  # table order
    # RMS of A e^-t over [0, T]: A sqrt((1 - e^-2T) / (2T))
    assert m["rms_cross_track"] == pytest.approx(
        A * math.sqrt((1 - math.exp(-2 * T)) / (2 * T)), rel=1e-6
    )
    assert m["max_cross_track"] == pytest.approx(A)
    assert m["final_cross_track"] == pytest.approx(A * math.exp(-T))
    # settling: A e^-t <= max(0.02 A, 1 mm) = 1 mm -> t = ln(A / 1e-3)
    assert m["settling_time"] == pytest.approx(math.log(A / 1e-3), abs=1e-3)
    assert m["max_heading_error"] == pytest.approx(0.3)
    assert m["peak_steering_command"] == pytest.approx(0.2, rel=1e-6)
    # RMS of a sine over whole periods: amplitude / sqrt(2)
    assert m["rms_steering_command"] == pytest.approx(0.2 / math.sqrt(2), rel=1e-6)
    assert m["peak_steering_angle"] == pytest.approx(0.1)
    # 2 V x 1.5 A for 10 s; the steering current is zero
    assert m["electrical_energy"] == pytest.approx(30.0, rel=1e-12)


def test_settling_time_edge_cases():
    t = np.linspace(0, 1, 11)
    assert settling_time(t, np.zeros(11)) == 0.0
    assert math.isnan(settling_time(t, np.ones(11)))  # never settles
    # a late excursion resets the settling time
    e = np.where(t == 0.5, 1.0, 0.0)
    assert settling_time(t, e) == pytest.approx(0.6)


def test_missing_columns_are_skipped():
    t = np.linspace(0, 1, 5)
    m = path_metrics(Result.from_columns({"time": t, "path.e_y": np.zeros(5)}))
    assert set(m) == {"rms_cross_track", "max_cross_track", "final_cross_track", "settling_time"}
