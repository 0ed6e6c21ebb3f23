"""The design tool (wmr_cosim.robot.design): gains, linearization, sampled-data loop, step limit.

The linearization is checked against a closed-form motor polynomial and against the
monolithic reference; the sampled-data model against co-simulation runs through the master,
trajectory by trajectory, and its predicted step limit by runs just below and just above it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from wmr_components.tricycle_plant import model as plant_model
from wmr_cosim.errors import FMUError
from wmr_cosim.robot import design
from wmr_cosim.robot.monolithic import run_monolithic
from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
FIG3 = ROOT / "scenarios" / "paper_fig3.toml"
FIG4 = ROOT / "scenarios" / "paper_fig4.toml"
FIG5 = ROOT / "scenarios" / "paper_fig5.toml"
Y0 = 1e-4  # m: a start this close to the line keeps the steering linear (see small_start)


def small_start(**overrides):
    """Fig. 5 started Y0 off the line, amplifier limits out of the way.

    At Y0 the steering shaft stays within ~5e-4 rad/s, well inside the regularised Coulomb
    friction's ramp (1e-2 rad/s), so the linearization holds; the drive starts with zero
    current, a ~2 V kick that excites the fast modes. Raised voltage limits keep a growing
    mode growing instead of ending in a +-24 V limit cycle.
    """
    values = {
        "plant.y0": Y0,
        "plant.voltage_limit": 1e6,
        "motor.voltage_limit": 1e6,
        **overrides,
    }
    return load_scenario(FIG5).with_overrides(values)


@pytest.fixture(scope="module")
def fig5_setup():
    return design.loop_setup(small_start())


# --- part 1: gains from poles -------------------------------------------------------------


def test_motor_constants_and_gains_of_the_paper_vehicle():
    p = plant_model.PlantParameters()
    drive, steer = design.motor_models(p)
    assert drive.inertia == pytest.approx(0.091, rel=1e-9)  # M11(0) r^2 / n_d^2
    assert drive.accel_per_volt == pytest.approx(0.1 / (1.2 * 0.091), rel=1e-12)  # 0.916
    assert steer.inertia == pytest.approx(0.0052, rel=1e-12)
    assert steer.accel_per_volt == pytest.approx(0.03 / (6.0 * 0.0052), rel=1e-12)  # 0.96
    assert drive.electrical_pole == steer.electrical_pole == pytest.approx(1000.0)

    g = design.design_gains(p, k=1.0, separation=10.0)
    assert (g.kp, g.k1, g.k0, g.kv) == pytest.approx((3.0, 3.0, 1.0, 30.0))
    # the drive is the slower motor, so it sets ka: b ka + a = N kv = 300 1/s
    assert drive.accel_pole(g.ka) == pytest.approx(300.0, rel=1e-12)
    assert g.ka == pytest.approx(327.49, abs=0.01)
    assert steer.accel_pole(g.ka) > 300.0

    g2 = design.design_gains(p, k=0.5, separation=6.0)
    assert (g2.kp, g2.k1, g2.k0, g2.kv) == pytest.approx((1.5, 0.75, 0.125, 9.0))
    assert drive.accel_pole(g2.ka) == pytest.approx(54.0, rel=1e-12)


@pytest.mark.parametrize(("k", "n"), [(0.0, 10.0), (-1.0, 10.0), (math.nan, 10.0), (1.0, 1.0)])
def test_impossible_design_requests_are_user_errors(k, n):
    with pytest.raises(design.DesignError):
        design.design_gains(plant_model.PlantParameters(), k, n)


def test_reference_poles_are_the_roots_of_the_reference_models():
    p = plant_model.PlantParameters()
    g = design.design_gains(p, 1.0, 10.0)
    ref = design.reference_poles(g, design.motor_models(p))
    assert [q.value for q in ref["eq. (12)"]] == [-1.0, -1.0, -1.0]
    assert [q.value for q in ref["eq. (9)"]] == [-3.0]
    assert [q.value for q in ref["eq. (8)"]] == [-30.0]
    for q in ref["eq. (11)"]:
        s = q.value
        assert abs(s * s + 30 * s + 90) < 1e-9
    for q in ref["eq. (12)+(11)"]:
        s = q.value
        assert abs(s**4 + 30 * s**3 + 90 * s**2 + 90 * s + 30) < 1e-7 * max(1, abs(s) ** 4)
    assert [q.value for q in ref["eq. (7)"]][0] == pytest.approx(-300.0)


# --- part 2: the linearized closed loop ---------------------------------------------------


def test_matrix_exponential_agrees_with_scipy(fig5_setup):
    lin = design.linearize_components(fig5_setup)
    for h in (1e-6, 1e-3, 1e-2, 1.0):
        phi, gamma = design.sampled._zoh(lin.plant_a, lin.plant_b, h)
        n, m = lin.plant_b.shape
        big = np.zeros((n + m, n + m))
        big[:n, :n], big[:n, n:] = lin.plant_a * h, lin.plant_b * h
        want = expm(big)
        assert np.max(np.abs(phi - want[:n, :n])) < 1e-12 * np.max(np.abs(want))
        assert np.max(np.abs(gamma - want[:n, n:])) < 1e-12 * np.max(np.abs(want))


def test_operating_point_is_straight_line_motion_at_cruise_speed(fig5_setup):
    op = design.equilibrium(fig5_setup)
    rhs = design.closed_loop_rhs(fig5_setup, op.omega0)
    assert np.max(np.abs(rhs(op.state))) < 1e-10
    y, theta, alpha, v, alpha_dot, i_d, i_s, _, integral_s = op.state
    assert (y, theta, alpha, alpha_dot, i_s, integral_s) == pytest.approx((0,) * 6, abs=1e-12)
    assert v == pytest.approx(0.167, rel=1e-12)
    # the drive current holds rolling resistance and friction: about 1.5 A at 2.1 V
    assert 1.4 < i_d < 1.6 and 2.0 < op.voltages[0] < 2.2


def test_drive_block_has_the_eigenvalues_of_the_motor_polynomial(fig5_setup):
    """(J s + b_v)(L s + R) s + kt (ka (s + kv) + ke s) = 0: eq. (7) around the drive motor.

    Rolling resistance and Coulomb friction have no slope at cruise speed, so the drive
    block is exactly this third-order loop.
    """
    p = fig5_setup.plant
    a = design.closed_loop_matrix(fig5_setup)
    share = design.drive_share(a, list(design.STATE_NAMES), design.DRIVE_STATES)
    eig = np.linalg.eigvals(a)
    drive_eig = sorted(eig[share > 0.5], key=lambda z: (abs(z), z.imag))
    assert len(drive_eig) == 3
    j = design.motor_models(p)[0].inertia
    kt, r, ell, bv = (
        p.torque_constant_drive,
        p.resistance_drive,
        p.inductance_drive,
        p.viscous_drive,
    )
    ka, kv = fig5_setup.motor["ka"], fig5_setup.motor["kv"]
    poly = np.polymul(np.polymul([j, bv], [ell, r]), [1.0, 0.0])
    poly = np.polyadd(poly, [kt * (ka + kt), kt * ka * kv])
    expected = sorted(np.roots(poly), key=lambda z: (abs(z), z.imag))
    for got, want in zip(drive_eig, expected, strict=True):
        assert abs(got - want) < 1e-6 * abs(want)


def test_linearization_predicts_the_monolithic_reference(fig5_setup):
    """A run of the monolithic model from Y0 follows exp(A t) z0 of the linearization."""
    scenario = dataclasses.replace(small_start(), stop_time=1.0, record_interval=0.01)
    result = run_monolithic(scenario)
    op = design.equilibrium(fig5_setup)
    a = design.closed_loop_matrix(fig5_setup, op)
    # the monolithic run starts with zero currents and integrals, Omega(0) at cruise speed
    z0 = np.zeros(9)
    z0[0] = Y0
    z0[5], z0[7] = -op.state[5], -op.state[7]
    z = np.array([expm(a * t) @ z0 for t in result.time])

    def rel_error(column: str, k: int, offset: float = 0.0) -> float:
        got = result[column] - offset
        return float(np.max(np.abs(got - z[:, k])) / np.max(np.abs(got)))

    # the drive block is linear to rounding; the steering sees the drive's 0.1 % speed dip
    # through the v^2 of eq. (13), a bilinear term of that size
    assert rel_error("plant.v", 3, 0.167) < 1e-5
    assert rel_error("plant.i_drive", 5, op.state[5]) < 1e-5
    assert rel_error("plant.y", 0) < 1e-3
    assert rel_error("plant.omega_steer", 4) < 1e-2


def test_check_of_the_paper_design_pairs_every_pole_and_reports_what_moved(fig5_setup):
    designed = design.design_gains(fig5_setup.plant, 1.0, 10.0)
    check = design.check_design(fig5_setup.with_gains(designed), 10.0, 0.25)
    assert check.stable and len(check.eigenvalues) == len(check.matches) == 9
    # path poles: the triple pole split by the finite kv, as eq. (12) with (11) predicts
    quartic = design.reference_poles(designed, design.motor_models(fig5_setup.plant))
    predicted = [q.value for q in quartic["eq. (12)+(11)"][:3]]
    for z in check.eigenvalue("eq. (12)"):
        assert min(abs(z - w) for w in predicted) < 0.05
    # eq. (7) and R/L: the acceleration loop and the armature merged into complex pairs
    for motor in ("drive", "steer"):
        (acc,) = check.eigenvalue(f"eq. (7) {motor}")
        (arm,) = check.eigenvalue(f"R/L {motor}")
        assert abs(acc.imag) > 50 and abs(acc - arm.conjugate()) < 1e-6 * abs(acc)
    text = "\n".join(check.warnings)
    assert "merged into the complex pair" in text and "eq. (12)" in text
    assert "steer: armature R/L / acceleration (7)" in text
    # a separation the design meets is not reported
    assert "acceleration (7) / velocity (8)" not in text


# --- part 3: the sampled-data loop --------------------------------------------------------


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_sampled_loop_tends_to_the_continuous_loop(fig5_setup, algorithm):
    """For h -> 0 every continuous eigenvalue lambda shows up as log(mu) / h."""
    setup = dataclasses.replace(fig5_setup, multiples={"plant": 1, "motor": 1, "path": 1})
    h = 1e-6
    continuous = np.linalg.eigvals(design.closed_loop_matrix(setup))
    mu = design.sampled_loop(setup, h, algorithm).eigenvalues
    sampled = np.log(mu[np.abs(mu) > 1e-9].astype(complex)) / h
    for lam in continuous:
        assert np.min(np.abs(sampled - lam)) < 5e-3 * abs(lam)  # errors O(h |lambda|)


def test_the_master_steps_the_instances_in_the_assumed_order(built_fmus):
    scenario = load_scenario(FIG4)
    with scenario.cosimulation(rebuild=False) as sim:
        order = tuple(sim.execution_order())
    assert order == design.loop_setup(scenario).order == design.GS_ORDER


def _linear_run(setup, h, algorithm, n_periods):
    """The sampled model's trajectory from the master's state at t0 for small_start()."""
    op = design.equilibrium(setup)
    lin = design.linearize_components(setup, op)
    loop = design.sampled_loop(setup, h, algorithm, lin)
    labels = list(loop.labels)
    z = np.zeros(len(labels))
    # deviations from the operating point as the master holds them after initialization:
    # the plant at Y0 with zero current, the motor's integral at zero and its voltage 0 V
    # (eq. (7) before the first step), inputs held as propagated at t0
    z[labels.index("plant.y")] = Y0
    z[labels.index("path.y (held)")] = Y0
    z[labels.index("plant.i_drive")] = -op.state[5]
    z[labels.index("motor.I_drive")] = -op.state[7]
    z[labels.index("plant.u_drive (held)")] = -op.voltages[0]
    z[labels.index("motor.alpha_ref (held)")] = (lin.path_d @ [Y0, 0.0, 0.0])[0]
    rows = [z]
    for _ in range(n_periods):
        rows.append(loop.matrix @ rows[-1])
    return np.array(rows), labels, loop.period


@pytest.mark.parametrize(("algorithm", "h"), [("gauss-seidel", 5e-3), ("jacobi", 2.5e-3)])
def test_sampled_model_reproduces_the_cosimulation(fig5_setup, algorithm, h, built_fmus):
    n_periods = 20
    linear, labels, period = _linear_run(fig5_setup, h, algorithm, n_periods)
    scenario = dataclasses.replace(
        small_start(),
        base_step=h,
        stop_time=n_periods * period * h,
        record_interval=period * h,
        algorithm=algorithm,
    )
    with scenario.cosimulation(rebuild=False) as sim:
        result = sim.run()

    def rel_error(column, label, offset=0.0):
        got = result[column] - offset
        return float(np.max(np.abs(got - linear[:, labels.index(label)])) / np.max(np.abs(got)))

    assert rel_error("plant.y", "plant.y") < 2e-4
    assert rel_error("plant.omega_steer", "plant.alpha_dot") < 1e-2
    v_got = result["plant.v"] - fig5_setup.path["v_cruise"]
    v_lin = linear[:, labels.index("plant.v")]
    if algorithm == "jacobi":
        # plus the plant integrator's own error, within 1e-5 of the speed's range
        # (ETDRK4 substeps, tests/test_plant.py and docs/model.md); measured 3e-7 m/s
        integrator = 1e-5 * fig5_setup.path["v_cruise"]
        assert np.max(np.abs(v_got - v_lin)) < 1e-4 * np.max(np.abs(v_got)) + integrator
    else:
        # Gauss-Seidel: the motor first steps after the plant, so its Omega(0) is the speed
        # at t1, not t0: the drive transient starts ~10 % larger. Its decay per period is
        # what the model predicts (until, below ~1e-6 m/s, the steering's second-order
        # effect on v shows).
        ratios = v_got[3:5] / v_got[2:4]
        assert ratios == pytest.approx(v_lin[3:5] / v_lin[2:4], rel=2e-3)


def _fast_mode_growth(result, period):
    """Largest step-to-step voltage change in the last quarter over that in the first.

    The mode that loses stability oscillates at (nearly) the sampling frequency, so the
    first difference of the voltages isolates it from the slow motion.
    """
    du = np.abs(np.diff(np.c_[result["motor.u_drive"], result["motor.u_steer"]], axis=0))
    du = du.max(axis=1)
    q = max(len(du) // 4, period)
    return float(du[-q:].max() / du[:q].max())


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_predicted_step_limit_is_confirmed_by_cosimulation(fig5_setup, algorithm, built_fmus):
    """Just below the predicted limit the co-simulation settles, just above it diverges."""
    limit = design.step_limit(fig5_setup, algorithm)
    assert 1e-3 < limit < 2e-2  # the paper's 1 ms is inside, with room
    for factor, stable in ((0.97, True), (1.03, False)):
        h = factor * limit
        n_steps = 400  # a multiple of the path's step_multiple 10
        scenario = dataclasses.replace(
            small_start(),
            base_step=h,
            stop_time=n_steps * h,
            record_interval=None,
            algorithm=algorithm,
            record=["motor.u_drive", "motor.u_steer"],
        )
        try:
            with scenario.cosimulation(rebuild=False) as sim:
                result = sim.run()
            failed = False
        except FMUError as err:  # a diverging run ends in NaN; its rows up to there remain
            result, failed = err.result, True
        growth = _fast_mode_growth(result, 10)
        rho = design.spectral_radius(fig5_setup, h, algorithm)
        if stable:
            assert rho < 1.0 and not failed and growth < 0.2, (factor, rho, growth)
        else:
            assert rho > 1.0 and (failed or growth > 10.0), (factor, rho, growth)


def test_jacobi_limit_for_large_steering_motions_is_the_one_without_friction_slope(built_fmus):
    """Between the two Jacobi limits a run with the Fig. 4 steering motion diverges.

    Linearized at a still steering shaft the regularised Coulomb friction is a strong damper
    (c / eps); during the Fig. 4 turn the shaft runs far outside that ramp and the steering
    motor's fast mode goes unstable at the smaller limit computed without it.
    """
    scenario = load_scenario(FIG4).with_overrides(
        {"plant.voltage_limit": 1e6, "motor.voltage_limit": 1e6}
    )
    limits = design.step_limits(design.loop_setup(scenario), "jacobi")
    assert limits.large_motion < limits.small_signal and limits.critical == "drive"
    h = 0.5 * (limits.large_motion + limits.small_signal)
    n_steps = 600
    run = dataclasses.replace(
        scenario,
        base_step=h,
        stop_time=n_steps * h,
        record_interval=None,
        algorithm="jacobi",
        record=["motor.u_drive", "motor.u_steer"],
    )
    try:
        with run.cosimulation(rebuild=False) as sim:
            result = sim.run()
        failed = False
    except FMUError as err:
        result, failed = err.result, True
    assert failed or _fast_mode_growth(result, 10) > 10.0


# --- the command and --write --------------------------------------------------------------


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        timeout=600,
    )


def test_design_command_prints_gains_check_and_limits_and_writes_files(tmp_path):
    out = tmp_path / "out"
    written = tmp_path / "designed.toml"
    proc = cli("design", str(FIG4), "--out", str(out), "--write", str(written))
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    for needle in ("kv = N kp = 30", "ka        = 327.488", "eq. (11)", "gauss-seidel", "jacobi"):
        assert needle in text
    assert "largest stable base step" in text and "warnings:" in text
    for name in ("design_poles.png", "design_spectral_radius.png"):
        assert (out / name).stat().st_size > 20_000
    summary = json.loads((out / "design.json").read_text())
    assert summary["designed_gains"]["kv"] == 30.0
    gs = summary["step_limits"]["gauss-seidel"]
    assert 1e-3 < gs["limit"] <= gs["small_signal"]

    # the written scenario: comments kept, gains set, loads and runs
    body = written.read_text()
    assert body.startswith("# gains from `wmr-cosim design") and "# V s/rad" in body
    scenario = load_scenario(written)
    motor = scenario.instances["motor"].parameters
    assert motor["ka"] == pytest.approx(327.488, abs=1e-3) and motor["kv"] == 30.0
    assert scenario.instances["path"].parameters["k"] == 1.0
    assert tomllib.loads(body)["connections"] == tomllib.loads(FIG4.read_text())["connections"]
    short = dataclasses.replace(scenario, stop_time=0.1)
    with short.cosimulation() as sim:
        result = sim.run()
    assert abs(result["path.e_y"][-1] - 0.05) < 0.01


def run_main(capsys, *args: str) -> tuple[int, str, str]:
    """``wmr-cosim ARGS`` in this process (quicker than a subprocess): status, out, err."""
    from wmr_cosim.cli import main

    status = main(list(args))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_design_options_and_user_errors(capsys, tmp_path):
    status, _, err = run_main(capsys, "design", str(FIG4), "--k", "-1", "--no-plot")
    assert status == 2 and "--k" in err
    status, _, err = run_main(capsys, "design", str(FIG4), "--separation", "0.5", "--no-plot")
    assert status == 2 and "--separation" in err
    # without a path controller: the gains, and a note instead of the check
    status, out, _ = run_main(capsys, "design", str(FIG3), "--no-plot")
    assert status == 0 and "kv = N kp = 30" in out and "no PathController" in out
    status, _, err = run_main(
        capsys, "design", str(FIG3), "--no-plot", "--write", str(tmp_path / "x.toml")
    )
    assert status == 2 and "PathController" in err and not (tmp_path / "x.toml").exists()
    # the scenario's own gains: ka = 300 as in the file; another path pole
    status, out, _ = run_main(
        capsys, "design", str(FIG5), "--scenario-gains", "--k", "2", "--no-plot"
    )
    assert status == 0
    assert "the scenario's own gains (ka = 300" in out and "kp = 3k   = 6" in out


def test_only_the_straight_line_loop_is_analysed():
    curved = load_scenario(FIG4).with_overrides({"path.path_type": 1})
    with pytest.raises(design.DesignError, match="path_type"):
        design.loop_setup(curved)
    velocity_mode = load_scenario(FIG4).with_overrides({"motor.steer_mode": 1})
    with pytest.raises(design.DesignError, match="steer_mode"):
        design.loop_setup(velocity_mode)


def test_write_regenerates_what_it_cannot_edit_in_place(tmp_path):
    """Inline parameter tables and files named relative to the scenario still work."""
    src_dir = tmp_path / "src"
    src_dir.mkdir()
    (src_dir / "ref.csv").write_text("time,v\n0,0.1\n1,0.2\n")
    text = FIG4.read_text().replace(
        '[instances.motor]\nfmu = "MotorControl"\n[instances.motor.parameters]\n'
        "ka = 300.0   # V s/rad\nkv = 30.0    # 1/s\nkp = 3.0     # 1/s (= 3k)\n",
        '[instances.motor]\nfmu = "MotorControl"\nparameters = { ka = 300.0, kv = 30.0 }\n',
    )
    text = text.replace('"motor.v_ref" = "path.v_ref"\n', "")
    text += '\n[sources]\n"motor.v_ref" = { type = "table", file = "ref.csv", column = "v" }\n'
    original = src_dir / "s.toml"
    original.write_text(text)
    scenario = load_scenario(original)
    out = tmp_path / "elsewhere" / "designed.toml"
    design.write_scenario(scenario, {"motor": {"ka": 310.0, "kp": 3.0}}, out)
    data = tomllib.loads(out.read_text())
    assert data["instances"]["motor"]["parameters"] == {"ka": 310.0, "kv": 30.0, "kp": 3.0}
    assert Path(data["sources"]["motor.v_ref"]["file"]) == src_dir / "ref.csv"
    again = load_scenario(out)
    assert again.sources["motor.v_ref"](0.5) == pytest.approx(0.15)
    assert again.instances["path"].step_multiple == 10
