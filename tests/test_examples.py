"""Every script in examples/ runs as a user runs it (a fresh interpreter, outputs to --out),
and what it prints or writes is checked against facts computed here independently."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.engine.results import Result

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
# pythonfmu scripts that an example builds into an FMU: sources, not examples to run
FMU_SCRIPTS = {"my_path_controller.py"}
TESTED = {
    "fig4.py",
    "compare_k.py",
    "path_controller_alone.py",
    "control_law_pure_python.py",
    "swap_path_controller.py",
    "sweep.py",
}
V, L = 0.167, 0.16  # the paper's speed and wheelbase


def run_example(name: str, out: Path, *args: str) -> str:
    """``python examples/NAME --out OUT ARGS`` from an unrelated folder; returns stdout."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), "--out", str(out), *args],
        capture_output=True,
        text=True,
        cwd=out.parent,
        timeout=600,
    )
    assert proc.returncode == 0, f"{name} failed ({proc.returncode}):\n{proc.stderr}"
    return proc.stdout


def printed(stdout: str, label: str) -> float:
    """The number after ``label =`` (or ``label:``) in the output."""
    match = re.search(re.escape(label) + r"\s*[=:]?\s*(-?[0-9.]+(?:e[-+]?\d+)?)", stdout)
    assert match, f"{label!r} not in:\n{stdout}"
    return float(match.group(1))


def eq12(t: np.ndarray, k: float, e0: float, e_dot0: float) -> np.ndarray:
    """Triple pole at -k with e_y''(0) = 0: (c0 + c1 t + c2 t^2) exp(-k t), written out."""
    c0, c1, c2 = e0, e_dot0 + k * e0, (2.0 * k * e_dot0 + k * k * e0) / 2.0
    return (c0 + c1 * t + c2 * t**2) * np.exp(-k * t)


FINE = np.linspace(0.0, 20.0, 200_001)


def test_every_example_is_tested():
    scripts = {p.name for p in EXAMPLES.glob("*.py")}
    assert scripts - FMU_SCRIPTS == TESTED


def test_fig4(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("fig4.py", out)
    result = Result.from_csv(out / "results.csv")
    assert len(result) == 2001 and result.time[-1] == 20.0
    for kind in ("trajectory", "cross_track", "steering"):
        assert (out / f"paper_fig4_{kind}.png").stat().st_size > 10_000
    # Fig. 4: e_y0 = 0.05 m, e_y'0 = 0.043 m/s, k = 1 1/s: peak 78.18 mm at t = 1.17 s
    ref = eq12(FINE, 1.0, 0.05, 0.043)
    peak = printed(stdout, "peak e_y")
    assert peak == pytest.approx(1e3 * np.max(np.abs(result["path.e_y"])), abs=0.01)
    assert abs(peak - 1e3 * ref.max()) < 1.0
    assert printed(stdout, "max |e_y - eq. (12)|") < 1.0  # mm
    assert abs(printed(stdout, "final e_y")) < 0.01  # mm


def test_compare_k(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("compare_k.py", out)
    assert (out / "compare_k.png").stat().st_size > 10_000
    rows = {}
    for line in stdout.splitlines():
        numbers = re.findall(r"-?\d+\.\d+", line)
        if len(numbers) == 6:
            rows[float(numbers[0])] = [float(n) for n in numbers[1:]]
    assert sorted(rows) == [0.5, 1.0, 2.0]
    for k, (_peak, peak_ref, _t_peak, deviation, alpha_ref) in rows.items():
        assert peak_ref == pytest.approx(1e3 * eq12(FINE, k, 0.05, 0.043).max(), abs=0.01)
        if k <= 1.0:
            assert deviation < 1.0 and alpha_ref < 0.5  # mm; eq. (12) holds
        else:
            assert alpha_ref == 0.5 and deviation > 5.0  # the command hits alpha_max
    # a slower pole gives a larger, later peak
    assert rows[0.5][0] > rows[1.0][0] > rows[2.0][0]
    assert rows[0.5][2] > rows[1.0][2] > rows[2.0][2]


def test_path_controller_alone(tmp_path):
    out = tmp_path / "out"
    k = 1.3
    stdout = run_example("path_controller_alone.py", out, "--k", str(k))
    res = Result.from_csv(out / "path_controller_alone.csv")
    assert len(res) == 201
    kp, k1, k0 = 3 * k, 3 * k * k, k**3
    for y, theta, v, alpha_ref in zip(
        res["y"], res["theta"], res["v"], res["alpha_ref"], strict=True
    ):
        v_eff = max(abs(v), 0.05)
        expected = 0.16 / (kp * v_eff**2) * (-k1 * v * math.sin(theta) - k0 * y)
        assert alpha_ref == pytest.approx(min(0.5, max(-0.5, expected)), abs=1e-12)
    assert np.any(np.abs(res["alpha_ref"]) == 0.5)  # the clip was exercised
    assert printed(stdout, "rows with v < v_min") == np.sum(res["v"] < 0.05) > 0
    assert printed(stdout, "max |alpha_ref - eq. (13)|") < 1e-12
    assert printed(stdout, "max |alpha_ref - model.steering_command|") < 1e-12


def test_control_law_pure_python(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("control_law_pure_python.py", out)
    data = np.genfromtxt(out / "control_law.csv", delimiter=",", names=True)
    np.testing.assert_allclose(data["e_y_eq12"], eq12(data["time"], 1.0, 0.05, 0.043), atol=1e-15)
    assert printed(stdout, "max |e_y - eq. (12)|") < 1.0  # mm: the loop is eq. (12) linearised
    assert printed(stdout, "eq. (12):") == pytest.approx(78.18, abs=0.01)
    # kp k1 = 0.6 < k0 = 1: Routh-Hurwitz says unstable, and the error does not decay
    assert "stable: True" in stdout and "stable: False" in stdout
    assert printed(stdout, "max |e_y| after 20 s") > 50.0


def test_swap_path_controller(tmp_path):
    out = tmp_path / "out"
    stdout = run_example("swap_path_controller.py", out)
    assert (out / "MyPathController.fmu").is_file()
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(out / "MyPathController.fmu")) == []  # finish-fmu made it valid
    assert "rejected as expected" in stdout and "has no variable 'k'" in stdout
    assert (out / "swap.png").stat().st_size > 10_000
    res = Result.from_csv(out / "my_controller.csv")
    # the line-of-sight law of the user's FMU, written out, of the inputs it held
    lookahead, k_heading = 0.3, 1.0

    def wrap(a):
        return (a + np.pi) % (2 * np.pi) - np.pi

    law = k_heading * wrap(np.arctan2(-res["path.y"], lookahead) - wrap(res["path.theta"]))
    np.testing.assert_allclose(res["path.alpha_ref"], np.clip(law, -0.5, 0.5), atol=1e-12)
    assert np.array_equal(res["path.e_y"], res["path.y"])  # the line is the X axis
    assert res["plant.y"][0] == 0.05 and abs(res["plant.y"][-1]) < 1e-3  # back on the line
    assert np.ptp(res["path.alpha_ref"]) > 0.1  # and it did steer


def test_sweep(tmp_path):
    out = tmp_path / "out"
    run_example("sweep.py", out)
    data = np.genfromtxt(out / "sweep.csv", delimiter=",", names=True)
    assert list(data["y0"]) == [0.02, 0.05, 0.1, 0.2, 0.4]
    # eq. (12) from rest on the line's parallel: e_y / y0 = (1 + t + t^2 / 2) exp(-t)
    assert 5 * math.exp(-2) == pytest.approx(0.676676, abs=1e-6)
    lo, hi = 4.0, 7.0  # where (1 + t + t^2/2) exp(-t) falls to 10 %
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if (1 + mid + mid * mid / 2) * math.exp(-mid) > 0.1 else (lo, mid)
    for row in data:
        if row["y0"] <= 0.2:  # linear range: the same curve for every offset
            assert row["e_y_at_2s_over_y0"] == pytest.approx(5 * math.exp(-2), abs=2e-3)
            assert row["time_to_10pct"] == pytest.approx(lo, abs=0.1)
            assert row["peak_abs_alpha_ref"] < 0.5
        else:  # 0.4 m: the steering command saturates and the curve is another
            assert row["peak_abs_alpha_ref"] == 0.5
            assert abs(row["e_y_at_2s_over_y0"] - 5 * math.exp(-2)) > 0.02
        assert abs(row["final_e_y"]) < 0.05 * row["y0"]
