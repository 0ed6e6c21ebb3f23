"""Design, part 2: the continuous closed loop, its equilibrium and its linearization."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wmr_components.motor_control import model as motor_model
from wmr_components.path_controller import model as path_model
from wmr_components.tricycle_plant import model as plant_model
from wmr_cosim.robot.design.gains import (
    DEFAULT_SEPARATION,
    DEFAULT_TOLERANCE,
    PLANT_KEEP,
    STATE_NAMES,
    DesignError,
    Pole,
    closed_loop_targets,
    fmt_c,
    motor_models,
    reference_poles,
    sorted_poles,
)
from wmr_cosim.robot.design.loop import LoopSetup


def full_plant_state(xp: Sequence[float]) -> list[float]:
    full = [0.0] * len(plant_model.STATE_NAMES)
    for k, idx in enumerate(PLANT_KEEP):
        full[idx] = float(xp[k])
    return full


def path_command(setup: LoopSetup, gains: path_model.PathGains, y: float, theta: float, v: float):
    """alpha_ref of eq. (13) for the pose (y, theta) and speed v, line = X axis."""
    _, e_y, e_theta = path_model.line_errors(0.0, y, theta, 0.0, 0.0, 0.0)
    e_y_dot = path_model.cross_track_rate(v, e_theta)
    cp = setup.path
    return path_model.steering_command(
        e_y,
        e_y_dot,
        v,
        gains,
        cp["l"],
        cp["v_min"],
        cp["alpha_max"],
        cp.get("approach_angle", path_model.APPROACH_ANGLE),
    )


def motor_voltages(
    setup: LoopSetup, integrals: Sequence[float], omega0: Sequence[float], omega_d, omega_s
) -> tuple[float, float]:
    """Eq. (7) for both motors, clipped as the FMU clips them."""
    m = setup.motor
    drive = motor_model.VelocityLoop(float(integrals[0]), float(omega0[0]))
    steer = motor_model.VelocityLoop(float(integrals[1]), float(omega0[1]))
    return (
        motor_model.clip(drive.voltage(omega_d, m["ka"], m["kv"]), m["voltage_limit"]),
        motor_model.clip(steer.voltage(omega_s, m["ka"], m["kv"]), m["voltage_limit"]),
    )


def motor_targets(setup: LoopSetup, alpha_ref: float, alpha: float) -> tuple[float, float]:
    m = setup.motor
    return (
        motor_model.drive_velocity_reference(
            setup.path["v_cruise"], alpha, m["r"], m["gear_drive"]
        ),
        motor_model.steering_velocity_reference(alpha_ref, alpha, m["kp"], m["gear_steer"]),
    )


def closed_loop_rhs(
    setup: LoopSetup, omega0: Sequence[float] = (0.0, 0.0)
) -> Callable[[np.ndarray], np.ndarray]:
    """Right-hand side z' = f(z) of the continuous closed loop in the reduced state.

    The monolithic model's equations (:mod:`wmr_cosim.robot.monolithic`) without the reference-model
    states (they feed nothing back) and without the anti-windup clamp (inactive near the
    operating point). ``omega0`` is Omega(0) of eq. (7) for drive and steering.

    Args:
        setup: the resolved loop.
        omega0: Omega(0) of eq. (7), drive and steering [rad/s].
    """
    p = setup.plant
    c = plant_model.derived_constants(p)
    gains = setup.path_gains()

    def rhs(z: np.ndarray) -> np.ndarray:
        full = full_plant_state(z[:7])
        alpha, v, alpha_dot = (
            full[plant_model.IALPHA],
            full[plant_model.IV],
            full[plant_model.IALPHA_DOT],
        )
        omega_d, omega_s = plant_model.shaft_speeds(alpha, v, alpha_dot, p)
        alpha_ref = path_command(setup, gains, full[plant_model.IY], full[plant_model.ITHETA], v)
        target_d, target_s = motor_targets(setup, alpha_ref, alpha)
        u_d, u_s = motor_voltages(setup, z[7:9], omega0, omega_d, omega_s)
        dx = plant_model.derivatives(full, u_d, u_s, p, c)
        return np.array([*(dx[i] for i in PLANT_KEEP), target_d - omega_d, target_s - omega_s])

    return rhs


@dataclass(frozen=True)
class OperatingPoint:
    """Straight-line motion along the line at the commanded speed (reduced state)."""

    state: np.ndarray  # STATE_NAMES order
    omega0: tuple[float, float]  # Omega(0) of eq. (7) used (drive, steering) [rad/s]
    voltages: tuple[float, float]  # u_drive, u_steer at the operating point [V]


def equilibrium(setup: LoopSetup) -> OperatingPoint:
    """Solve f(z) = 0 for straight-line motion at v_cruise.

    Omega(0) of the drive is taken as the cruise shaft speed (the paper scenarios start at
    cruise speed, where the controller measures it); it only shifts the integral's value.

    Args:
        setup: the resolved loop.
    """
    p = setup.plant
    v = setup.path["v_cruise"]
    omega_d, _ = plant_model.shaft_speeds(0.0, v, 0.0, p)
    omega0 = (omega_d, 0.0)
    rhs = closed_loop_rhs(setup, omega0)
    # first guess: the current that balances rolling resistance and friction at cruise
    c = plant_model.derived_constants(p)
    q1_at_zero = plant_model.generalized_forces(
        full_plant_state([0, 0, 0, v, 0, 0, 0]), 0, 0, p, c
    )[0]
    i_d = -q1_at_zero * p.wheel_radius / (p.gear_drive * p.torque_constant_drive)
    u_d = p.resistance_drive * i_d + p.torque_constant_drive * omega_d
    m = setup.motor
    guess = np.array([0, 0, 0, v, 0, i_d, 0, u_d / (m["ka"] * m["kv"]), 0], dtype=float)
    scale = np.maximum(np.abs(guess), 1e-3)
    from scipy.optimize import root  # here: importing scipy.optimize costs 0.4 s at start-up

    sol = root(lambda s: rhs(s * scale), guess / scale, method="hybr", tol=1e-14)
    z = sol.x * scale
    residual = float(np.max(np.abs(rhs(z))))
    if not sol.success and residual > 1e-8:
        raise DesignError(
            f"no straight-line operating point at v = {v!r} m/s found ({sol.message}; residual "
            f"{residual:.3g})"
        )
    full = full_plant_state(z[:7])
    sd = plant_model.shaft_speeds(full[plant_model.IALPHA], full[plant_model.IV], 0.0, p)
    volts = motor_voltages(setup, z[7:9], omega0, *sd)
    limit = min(m["voltage_limit"], p.voltage_limit)
    if max(abs(volts[0]), abs(volts[1])) >= limit:
        raise DesignError(
            f"the operating point needs u_drive = {volts[0]:.3g} V, beyond the voltage limit "
            f"{limit:g} V: the linearization would not apply"
        )
    return OperatingPoint(z, omega0, volts)


def jacobian(f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, rel: float = 1e-6):
    """Central-difference Jacobian, steps scaled to each coordinate."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for j in range(len(x0)):
        dx = rel * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += dx
        xm[j] -= dx
        cols.append((np.asarray(f(xp)) - np.asarray(f(xm))) / (2.0 * dx))
    return np.column_stack(cols)


def closed_loop_matrix(setup: LoopSetup, op: OperatingPoint | None = None) -> np.ndarray:
    """The 9 x 9 Jacobian of the continuous closed loop at the operating point.

    Central differences with steps of 1e-6 of the coordinate (at least 1e-6 absolute): small
    against the regularised friction's ramp (1e-2 rad/s), so its slope is resolved.

    Args:
        setup: the resolved loop.
        op: the operating point (None: computed with :func:`equilibrium`).
    """
    op = op or equilibrium(setup)
    return jacobian(closed_loop_rhs(setup, op.omega0), op.state)


DRIVE_STATES = ("v", "i_drive", "I_drive")


def drive_share(a: np.ndarray, labels: Sequence[str], drive: Sequence[str]) -> np.ndarray:
    """Per eigenvalue of ``a`` (in ``np.linalg.eig`` order), its participation in ``drive``.

    Participation factors |v_ki w_ik| (right and left eigenvectors) are independent of the
    states' units; the share is the drive states' part of their sum.

    Args:
        a: a square matrix.
        labels: the name of each of its states.
        drive: the names of the drive block's states.
    """
    values, right = np.linalg.eig(a)
    left = np.linalg.inv(right)
    part = np.abs(right * left.T)
    idx = [labels.index(n) for n in drive]
    total = part.sum(axis=0)
    return part[idx].sum(axis=0) / np.where(total > 0, total, 1.0)


@dataclass
class DesignCheck:
    """Result of :func:`check_design`: eigenvalues beside targets, separations, warnings."""

    eigenvalues: np.ndarray  # of the linearized closed loop, sorted by |lambda|
    matches: list[tuple[Pole, complex, float]]  # (target, eigenvalue, relative move)
    separations: list[dict[str, Any]]  # {"name", "reference", "actual", "target"}
    warnings: list[str] = field(default_factory=list)
    operating_point: OperatingPoint | None = None
    matrix: np.ndarray | None = None  # the Jacobian, STATE_NAMES order

    @property
    def stable(self) -> bool:
        """All eigenvalues in the open left half-plane."""
        return bool(np.all(self.eigenvalues.real < 0.0))

    def eigenvalue(self, source: str) -> list[complex]:
        """The eigenvalue(s) paired with the target(s) of ``source`` (e.g. "eq. (7) drive").

        Args:
            source: a target's ``source``, e.g. ``"eq. (7) drive"``.
        """
        return [v for t, v, _ in self.matches if t.source == source]


def _assign(targets: Sequence[Pole], eig: Sequence[complex]) -> list[tuple[Pole, complex, float]]:
    from scipy.optimize import linear_sum_assignment  # as in the steady state above

    cost = np.array([[abs(e - t.value) / abs(t.value) for e in eig] for t in targets])
    rows, cols = linear_sum_assignment(cost)
    return [
        (targets[r], complex(eig[c]), float(cost[r, c])) for r, c in zip(rows, cols, strict=True)
    ]


def check_design(
    setup: LoopSetup,
    separation: float = DEFAULT_SEPARATION,
    tolerance: float = DEFAULT_TOLERANCE,
) -> DesignCheck:
    """Linearize the closed loop of ``setup`` and compare it with the design's poles.

    Eigenvalues are sorted into the drive block and the steering-and-path block by their
    participation factors, then each of the nine target poles (:func:`closed_loop_targets`)
    is paired with one eigenvalue of its block (an assignment that minimises the total
    relative distance); where a pair is further apart than ``tolerance`` (relative to the
    target) it is reported. The separations of neighbouring loops along each motor's chain
    (velocity / steering angle, acceleration / velocity, armature / acceleration) are computed
    from the design's poles and from the eigenvalues; below ``separation`` is reported.

    Args:
        setup: the resolved loop with the gains to check.
        separation: N: separations below it are reported.
        tolerance: relative distance from a design pole above which it is reported.
    """
    op = equilibrium(setup)
    a = closed_loop_matrix(setup, op)
    eig = np.linalg.eigvals(a)
    share = drive_share(a, list(STATE_NAMES), DRIVE_STATES)
    gains = setup.gains
    motors = motor_models(setup.plant)
    targets = closed_loop_targets(gains, motors)
    drive_eig = [complex(z) for z, s in zip(eig, share, strict=True) if s > 0.5]
    drive_targets = [t for t in targets if t.block == "drive"]
    if len(drive_eig) == len(drive_targets):
        steer_eig = [complex(z) for z, s in zip(eig, share, strict=True) if s <= 0.5]
        matches = _assign(drive_targets, drive_eig) + _assign(
            [t for t in targets if t.block != "drive"], steer_eig
        )
    else:  # the blocks do not separate (they should at alpha = 0): pair over all
        matches = _assign(targets, list(eig))
    matches.sort(key=lambda m: (abs(m[0].value), m[0].source, m[1].imag))
    eig = np.array(sorted_poles(eig))

    warnings = []
    if not math.isclose(setup.motor["kp"], gains.kp, rel_tol=1e-9):
        warnings.append(
            f"the motor's kp = {setup.motor['kp']:g} 1/s differs from the path's kp = "
            f"{gains.kp:g} 1/s: eq. (12) takes the steering loop's kp as its own"
        )
    if not np.all(eig.real < 0.0):
        worst = eig[np.argmax(eig.real)]
        warnings.append(f"the linearized closed loop is unstable: eigenvalue {fmt_c(worst)} 1/s")
    ref = reference_poles(gains, motors)
    for source in dict.fromkeys(t.source for t, _, _ in matches):
        group = [(t, v, moved) for t, v, moved in matches if t.source == source]
        worst = max(moved for _, _, moved in group)
        if worst <= tolerance:
            continue
        design = ", ".join(fmt_c(t.value) for t, _, _ in group)
        found = ", ".join(fmt_c(v) for _, v, _ in group)
        text = (
            f"{source}: design {design} 1/s, closed loop {found} 1/s (moved up to {worst:.0%}, "
            f"more than {tolerance:.0%})"
        )
        if source == "eq. (12)":
            text += (
                "; eq. (12) with the steering loop (11) in place of (9) predicts "
                + ", ".join(fmt_c(p.value) for p in ref["eq. (12)+(11)"][:3])
                + ": the split of the triple pole comes from the finite kv"
            )
        warnings.append(text)

    def pole(source: str, which: str) -> complex:
        if source == "eq. (9)":
            return complex(-gains.kp)
        for t, v, _ in matches:
            if t.source == source:
                return t.value if which == "reference" else v
        raise KeyError(source)

    seps = []
    chains = [("steer", "velocity (8) / steering angle (9)", "eq. (8) steer", "eq. (9)")]
    for m in ("steer", "drive"):
        chains += [
            (m, "acceleration (7) / velocity (8)", f"eq. (7) {m}", f"eq. (8) {m}"),
            (m, "armature R/L / acceleration (7)", f"R/L {m}", f"eq. (7) {m}"),
        ]
    for motor, name, inner, outer in chains:
        entry: dict[str, Any] = {"name": f"{motor}: {name}", "target": separation}
        for which in ("reference", "actual"):
            entry[which] = abs(pole(inner, which)) / abs(pole(outer, which))
        seps.append(entry)
        # the design meets N exactly (up to rounding) for the slower motor
        low = [w for w in ("reference", "actual") if entry[w] < separation * (1.0 - 1e-9)]
        if low:
            text = (
                f"separation {entry['name']}: design {entry['reference']:.3g}, closed loop "
                f"{entry['actual']:.3g}, below N = {separation:g}"
            )
            zi, zo = pole(inner, "actual"), pole(outer, "actual")
            if abs(zi - zo.conjugate()) < 1e-6 * abs(zi) and abs(zi.imag) > 0:
                text += (
                    f"; the two poles merged into the complex pair {fmt_c(zi)} 1/s "
                    f"(|s| = {abs(zi):.4g} 1/s)"
                )
            warnings.append(text)
    return DesignCheck(eig, matches, seps, warnings, op, a)
