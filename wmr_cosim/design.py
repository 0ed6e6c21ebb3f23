"""The paper's design procedure (section III) as a tool: gains, check, step limit.

Three parts, each usable on its own:

1. **Gains from poles** (:func:`design_gains`). Pick the path pole k; eq. (12) with a triple
   pole at -k gives kp = 3k, k1 = 3k^2, k0 = k^3. Each inner loop is then made N times
   faster than the loop around it: the velocity loop of eq. (8), kv = N kp; the acceleration
   loop of eq. (7), whose pole for a motor with acceleration per volt b (load reflected) and
   self-damping a (back-EMF and viscous friction) is b ka + a, is put at N kv for the slower
   of the two motors (MotorControl has one ka for both).
2. **Check** (:func:`check_design`). The whole closed loop (plant, motor control, path
   control, in continuous time as in :mod:`wmr_cosim.monolithic`) is linearized numerically
   about straight-line motion at the commanded speed, and its eigenvalues are put beside the
   poles the design intends; separations below N and poles that moved more than a stated
   fraction are reported.
3. **Step limit** (:func:`sampled_loop`, :func:`step_limit`). The sampled-data loop the
   master actually runs (zero-order hold between the instances, their step multiples, and
   the master's Gauss-Seidel or Jacobi call order) is a linear map per period; the largest
   base step for which its spectral radius stays below 1 is the predicted stability limit.

The linearizations call the component model functions (``wmr_components.*.model``); no
equation is written twice. The reduced state of the linearization drops x and the wheel
angles (cyclic): (y, theta, alpha, v, alpha_dot, i_drive, i_steer, I_drive, I_steer), where
I is the integral of eq. (7). The problem is invariant under moving and turning the line, so
the linearization always uses the X axis as the line.

``wmr-cosim design`` (:func:`add_subcommand`) prints all three and draws the plots;
``docs/design.md`` walks through it for the paper's vehicle.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import re
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from wmr_components.motor_control import model as motor_model
from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
from wmr_components.path_controller import model as path_model
from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_components.tricycle_plant import model as plant_model
from wmr_components.tricycle_plant.slave import PORTS as PLANT_PORTS

from . import graph, output_folder
from .errors import ScenarioError, WmrCosimError
from .roles import paper_roles, port_defaults
from .scenario import Scenario, load_scenario

__all__ = [
    "DEFAULT_SEPARATION",
    "DEFAULT_TOLERANCE",
    "DRIVE_STATES",
    "GS_ORDER",
    "STATE_NAMES",
    "DesignCheck",
    "DesignError",
    "DesignReport",
    "Gains",
    "Linearization",
    "LoopSetup",
    "MotorModel",
    "OperatingPoint",
    "Pole",
    "SampledLoop",
    "StepLimit",
    "add_subcommand",
    "check_design",
    "closed_loop_matrix",
    "closed_loop_rhs",
    "closed_loop_targets",
    "design_gains",
    "drive_share",
    "equilibrium",
    "format_report",
    "linearize_components",
    "loop_setup",
    "motor_models",
    "plant_parameters",
    "plot_design",
    "reference_poles",
    "run_design",
    "sampled_loop",
    "spectral_radius",
    "step_limit",
    "step_limits",
    "without_coulomb",
    "write_scenario",
]

DEFAULT_SEPARATION = 10.0  # the paper's "much faster": each loop ten times the next
DEFAULT_TOLERANCE = 0.25  # a closed-loop pole this far (relative) from its target is reported

#: Names of the reduced state of the linearized closed loop.
STATE_NAMES: tuple[str, ...] = (
    "y",
    "theta",
    "alpha",
    "v",
    "alpha_dot",
    "i_drive",
    "i_steer",
    "I_drive",
    "I_steer",
)
# plant-state indices kept in the reduced state, in the order of STATE_NAMES[:7]
_PLANT_KEEP = (
    plant_model.IY,
    plant_model.ITHETA,
    plant_model.IALPHA,
    plant_model.IV,
    plant_model.IALPHA_DOT,
    plant_model.II_DRIVE,
    plant_model.II_STEER,
)
# The Gauss-Seidel order the master derives for the standard wiring (wmr_cosim.graph; the
# setup computes it from the components' declared output dependencies, see _gs_order).
GS_ORDER: tuple[str, ...] = ("plant", "path", "motor")


class DesignError(WmrCosimError):
    """The design tool cannot do what was asked (bad option, unsupported scenario, ...)."""


# --------------------------------------------------------------------------------------------
# Part 1: motors, gains, reference poles


@dataclass(frozen=True)
class MotorModel:
    """One motor's loop constants with its load reflected to the shaft (L neglected).

    For armature voltage u the shaft speed obeys Omega' = b u - a Omega (+ load terms), so with
    eq. (7) the acceleration loop's pole is b ka + a.
    """

    name: str  # "drive" or "steer"
    inertia: float  # kg m^2, inertia at the motor shaft with the load reflected
    accel_per_volt: float  # rad/(s^2 V), b = kt / (R J)
    damping: float  # 1/s, a = (kt ke / R + viscous) / J (back-EMF and viscous friction)
    electrical_pole: float  # 1/s, R / L of the armature

    def accel_pole(self, ka: float) -> float:
        """Acceleration-loop pole b ka + a [1/s] of eq. (7) for the gain ka [V s/rad].

        Args:
            ka: acceleration-loop gain [V s/rad].
        """
        return self.accel_per_volt * ka + self.damping

    def ka_for(self, pole: float) -> float:
        """The ka [V s/rad] that puts this motor's acceleration-loop pole at ``pole`` [1/s].

        Args:
            pole: the wanted pole magnitude [1/s].
        """
        return (pole - self.damping) / self.accel_per_volt


def motor_models(p: plant_model.PlantParameters) -> tuple[MotorModel, MotorModel]:
    """The drive and steering motors of the plant, at alpha = 0 (straight-line motion).

    Drive: J = M11(0) r^2 / n_d^2 (the whole vehicle's inertia seen at the hub motor).
    Steering: J = I_f + n_s^2 J_s. The torque constant equals the back-EMF constant (SI).
    Coulomb friction and rolling resistance are left out: their regularised slopes are a
    numerical device (the check below shows what they do at the operating point).

    Args:
        p: the plant parameters.
    """
    c = plant_model.derived_constants(p)
    m11, _, _ = plant_model.mass_matrix(0.0, p, c)
    j_drive = m11 * p.wheel_radius**2 / p.gear_drive**2
    kt_d, r_d = p.torque_constant_drive, p.resistance_drive
    drive = MotorModel(
        "drive",
        j_drive,
        kt_d / (r_d * j_drive),
        (kt_d * kt_d / r_d + p.viscous_drive) / j_drive,
        r_d / p.inductance_drive,
    )
    j_steer = c.steer_inertia
    kt_s, r_s = p.torque_constant_steer, p.resistance_steer
    steer = MotorModel(
        "steer",
        j_steer,
        kt_s / (r_s * j_steer),
        (kt_s * kt_s / r_s + p.viscous_steer) / j_steer,
        r_s / p.inductance_steer,
    )
    return drive, steer


@dataclass(frozen=True)
class Gains:
    """Controller gains: path eq. (12) (kp, k1, k0; k if a triple pole), motor kv and ka."""

    kp: float  # 1/s, eq. (12) and the steering-angle loop (9)-(10)
    k1: float  # 1/s^2
    k0: float  # 1/s^3
    kv: float  # 1/s, velocity loops (7)-(8)
    ka: float  # V s/rad, acceleration loops (7)
    k: float | None = None  # 1/s, the triple pole of eq. (12), if the gains are of that form


def design_gains(
    p: plant_model.PlantParameters, k: float, separation: float = DEFAULT_SEPARATION
) -> Gains:
    """Section III's procedure: triple pole -k for eq. (12), then each loop N x faster.

    kp = 3k, k1 = 3k^2, k0 = k^3 (eq. (12)); kv = N kp (eq. (8) N times faster than eq. (9));
    ka such that the slower motor's acceleration-loop pole b ka + a is N kv.

    Args:
        p: the plant parameters (the motors' constants come from them).
        k: the path pole [1/s], > 0: eq. (12) gets a triple pole at -k.
        separation: N > 1: each loop N times faster than the one around it.
    """
    if not (math.isfinite(k) and k > 0.0):
        raise DesignError(f"--k {k!r}: the path pole must be a positive number [1/s]")
    if not (math.isfinite(separation) and separation > 1.0):
        raise DesignError(f"--separation {separation!r}: must be a number > 1")
    try:
        path = path_model.PathGains.triple_pole(k)
        kv = separation * path.kp
        ka = max(m.ka_for(separation * kv) for m in motor_models(p))
        finite = all(math.isfinite(g) for g in (path.kp, path.k1, path.k0, kv, ka))
    except OverflowError:  # k**3 of a huge k
        finite = False
    if not finite:
        raise DesignError(
            f"k = {k!r}, N = {separation!r}: the gains overflow the float range (k0 = k^3, "
            "ka grows with N^2 k); choose a smaller k or N"
        )
    if ka <= 0.0:
        raise DesignError(f"k = {k!r}, N = {separation!r}: no positive ka reaches N kv")
    return Gains(kp=path.kp, k1=path.k1, k0=path.k0, kv=kv, ka=ka, k=k)


@dataclass(frozen=True)
class Pole:
    """A pole with where it comes from.

    ``group`` is the loop ("path", "steering", "velocity", "acceleration", "armature"),
    ``source`` the equation, ``block`` the part of the linearized loop it belongs to: at
    alpha = 0 the drive ("drive": v, i_drive, I_drive) and the steering with the path
    ("steer": the other six states) decouple.
    """

    value: complex
    group: str
    source: str
    block: str


def reference_poles(gains: Gains, motors: Sequence[MotorModel]) -> dict[str, list[Pole]]:
    """The reference-model poles of the cascade design, by equation.

    ``"eq. (7)"``: -(b ka + a) of each motor; ``"eq. (8)"``: -kv; ``"eq. (9)"``: -kp;
    ``"eq. (11)"``: roots of s^2 + kv s + kv kp; ``"eq. (12)"``: roots of
    s^3 + kp s^2 + k1 s + k0; ``"eq. (12)+(11)"``: eq. (12) with the steering loop of
    eq. (11) in place of eq. (9), the roots of s^4 + kv s^3 + kv kp s^2 + kv k1 s + kv k0
    (what a finite kv does to the path poles); ``"armature"``: -R/L of each motor (the
    plant's fastest poles, which eq. (7)'s design neglects).

    Args:
        gains: the gains (designed or a scenario's).
        motors: the drive and steering motors (:func:`motor_models`).
    """
    eq11 = np.roots([1.0, gains.kv, gains.kv * gains.kp])
    if gains.k is not None:
        eq12 = [complex(-gains.k)] * 3  # np.roots would split the triple root by ~1e-5
    else:
        eq12 = [complex(z) for z in np.roots([1.0, gains.kp, gains.k1, gains.k0])]
    kv = gains.kv
    quartic = np.roots([1.0, kv, kv * gains.kp, kv * gains.k1, kv * gains.k0])
    return {
        "eq. (12)": [Pole(z, "path", "eq. (12)", "steer") for z in sorted(eq12, key=abs)],
        "eq. (9)": [Pole(complex(-gains.kp), "steering", "eq. (9)", "steer")],
        "eq. (11)": [
            Pole(complex(z), "steering", "eq. (11)", "steer") for z in sorted(eq11, key=abs)
        ],
        "eq. (12)+(11)": [
            Pole(complex(z), "path", "eq. (12)+(11)", "steer") for z in _sorted_poles(quartic)
        ],
        "eq. (8)": [Pole(complex(-gains.kv), "velocity", "eq. (8)", "both")],
        "eq. (7)": [
            Pole(complex(-m.accel_pole(gains.ka)), "acceleration", f"eq. (7) {m.name}", m.name)
            for m in motors
        ],
        "armature": [
            Pole(complex(-m.electrical_pole), "armature", f"R/L {m.name}", m.name) for m in motors
        ],
    }


def _sorted_poles(values: Sequence[complex]) -> list[complex]:
    """By modulus, then negative imaginary part first (stable order for conjugate pairs)."""
    return sorted((complex(v) for v in values), key=lambda z: (round(abs(z), 9), z.imag))


def closed_loop_targets(gains: Gains, motors: Sequence[MotorModel]) -> list[Pole]:
    """The nine poles the design intends for the whole linearized loop.

    Path eq. (12) (three), a velocity loop eq. (8) per motor, an acceleration loop eq. (7)
    per motor, an armature pole R/L per motor. Eqs. (9) and (11) are not among them: inside
    the path loop the steering-angle loop is the kp term of eq. (12).

    Args:
        gains: the gains.
        motors: the drive and steering motors.
    """
    ref = reference_poles(gains, motors)
    velocity = [Pole(complex(-gains.kv), "velocity", f"eq. (8) {m.name}", m.name) for m in motors]
    return [*ref["eq. (12)"], *velocity, *ref["eq. (7)"], *ref["armature"]]


# --------------------------------------------------------------------------------------------
# The scenario's loop, resolved


@dataclass(frozen=True)
class LoopSetup:
    """The standard plant-motor-path loop of a scenario with every parameter resolved."""

    plant: plant_model.PlantParameters
    motor: dict[str, float]  # MotorControl parameters (defaults filled in)
    path: dict[str, float]  # PathController parameters (defaults filled in)
    names: dict[str, str]  # role ("plant", "motor", "path") -> instance name
    multiples: dict[str, int]  # role -> step_multiple
    base_step: float  # s
    algorithm: str
    order: tuple[str, ...] = GS_ORDER  # roles in the master's Gauss-Seidel order

    @property
    def gains(self) -> Gains:
        """The gains in use (path: triple pole or explicit, by ``gain_mode``)."""
        if int(self.path["gain_mode"]) == 0:
            pg = path_model.PathGains.triple_pole(self.path["k"])
            k: float | None = self.path["k"]
        else:
            pg = path_model.PathGains(self.path["kp"], self.path["k1"], self.path["k0"])
            k = None
        return Gains(pg.kp, pg.k1, pg.k0, self.motor["kv"], self.motor["ka"], k)

    def path_gains(self) -> path_model.PathGains:
        """The gains of eq. (12) the path controller uses."""
        g = self.gains
        return path_model.PathGains(g.kp, g.k1, g.k0)

    def with_gains(self, gains: Gains) -> LoopSetup:
        """A copy with the motor's ka, kv, kp and the path's gains set from ``gains``.

        Args:
            gains: the gains to use.
        """
        motor = {**self.motor, "ka": gains.ka, "kv": gains.kv, "kp": gains.kp}
        path = dict(self.path)
        if gains.k is not None and int(path["gain_mode"]) == 0:
            path["k"] = gains.k
        else:
            path.update(gain_mode=1, kp=gains.kp, k1=gains.k1, k0=gains.k0)
        return replace(self, motor=motor, path=path)

    def parameter_changes(self, gains: Gains) -> dict[str, dict[str, float | int]]:
        """Instance name -> parameters to set in the scenario so that it uses ``gains``.

        Args:
            gains: the gains to write.
        """
        motor = {"ka": gains.ka, "kv": gains.kv, "kp": gains.kp}
        if gains.k is not None and int(self.path["gain_mode"]) == 0:
            path: dict[str, float | int] = {"k": gains.k}
        else:
            path = {"gain_mode": 1, "kp": gains.kp, "k1": gains.k1, "k0": gains.k0}
        return {self.names["motor"]: motor, self.names["path"]: path}


# the path controller's parameters the straight-line analysis reads
_PATH_NUMBERS = (
    "k",
    "l",
    "v_cruise",
    "gain_mode",
    "kp",
    "k1",
    "k0",
    "v_min",
    "alpha_max",
    "approach_angle",
)


def _roles(scenario: Scenario) -> dict[str, str]:
    return paper_roles(scenario, who=f"scenario {scenario.name}", error=DesignError)


def plant_parameters(scenario: Scenario) -> plant_model.PlantParameters:
    """The plant parameters of a scenario's TricyclePlant instance (defaults filled in).

    Args:
        scenario: a loaded scenario with one TricyclePlant instance.
    """
    roles = _roles(scenario)
    if "plant" not in roles:
        raise DesignError(f"scenario {scenario.name}: no TricyclePlant instance")
    names = [f.name for f in fields(plant_model.PlantParameters)]
    pp = _numbers(
        {**port_defaults(PLANT_PORTS), **scenario.instances[roles["plant"]].parameters},
        roles["plant"],
        names,
    )
    p = plant_model.PlantParameters(
        **{f.name: pp[f.name] for f in fields(plant_model.PlantParameters)}
    )
    try:
        p.check()
    except ValueError as err:
        raise ScenarioError(f"scenario {scenario.name}: plant parameter {err}") from None
    return p


def _numbers(
    values: dict[str, Any], instance: str, required: Sequence[str] = ()
) -> dict[str, float]:
    """The numeric parameters as floats (text parameters such as file names are left out).

    A name in ``required`` whose value is not a number is the scenario's error.
    """
    out = {}
    for key, value in values.items():
        if isinstance(value, int | float):
            out[key] = float(value)
        elif key in required:
            raise ScenarioError(
                f"instances.{instance}.parameters.{key}: expected a number, got {value!r}"
            )
    return out


def _gs_order(scenario: Scenario, roles: dict[str, str]) -> tuple[str, ...]:
    """The master's Gauss-Seidel order, as roles, from the components' declared feedthrough.

    The same rule and the same dependency tables as the master (which reads them from the
    model descriptions the build writes from these ``Port`` tables), without needing FMUs.
    """
    ports = {"plant": PLANT_PORTS, "motor": MOTOR_PORTS, "path": PATH_PORTS}
    role_of = {name: role for role, name in roles.items()}
    feedthrough = {
        name: {p.name: frozenset(p.depends_on) for p in ports[role] if p.causality == "output"}
        for role, name in roles.items()
    }
    edges = []
    for src, dst in scenario.connections:
        si, _, sv = src.partition(".")
        di, _, dv = dst.partition(".")
        edges.append((si, sv, di, dv))
    order = graph.execution_order(list(scenario.instances), edges, feedthrough)
    return tuple(role_of[name] for name in order)


def loop_setup(scenario: Scenario) -> LoopSetup:
    """Resolve a scenario's standard closed loop (plant, motor control, path control).

    Raises :class:`DesignError` unless the scenario is that loop with the standard wiring and
    the steering-angle loop on (``steer_mode = 0``).

    Args:
        scenario: a loaded scenario.
    """
    roles = _roles(scenario)
    missing = {"plant", "motor", "path"} - set(roles)
    if missing:
        raise DesignError(
            f"scenario {scenario.name}: the closed-loop check needs a TricyclePlant, a "
            f"MotorControl and a PathController; missing {', '.join(sorted(missing))}"
        )
    motor = {**port_defaults(MOTOR_PORTS), **scenario.instances[roles["motor"]].parameters}
    path = {**port_defaults(PATH_PORTS), **scenario.instances[roles["path"]].parameters}
    if int(motor["steer_mode"]) != 0:
        raise DesignError(
            f"scenario {scenario.name}: motor steer_mode = {motor['steer_mode']!r}; the "
            "closed loop needs the steering-angle loop (steer_mode = 0)"
        )
    if int(path.get("path_type", 0)) != 0:
        raise DesignError(
            f"scenario {scenario.name}: path path_type = {path['path_type']!r}; the design "
            "tool linearizes about straight-line motion (path_type = 0)"
        )
    if not float(path["v_cruise"]) > 0.0:
        raise DesignError(
            f"scenario {scenario.name}: path v_cruise = {path['v_cruise']!r}; the "
            "linearization is about forward motion (v_cruise > 0)"
        )
    return LoopSetup(
        plant=plant_parameters(scenario),
        motor=_numbers(motor, roles["motor"], list(port_defaults(MOTOR_PORTS))),
        path=_numbers(path, roles["path"], _PATH_NUMBERS),
        names=roles,
        multiples={role: scenario.instances[name].step_multiple for role, name in roles.items()},
        base_step=scenario.base_step,
        algorithm=scenario.algorithm,
        order=_gs_order(scenario, roles),
    )


# --------------------------------------------------------------------------------------------
# Part 2: the continuous closed loop, its equilibrium and linearization


def _full_plant_state(xp: Sequence[float]) -> list[float]:
    full = [0.0] * len(plant_model.STATE_NAMES)
    for k, idx in enumerate(_PLANT_KEEP):
        full[idx] = float(xp[k])
    return full


def _path_command(setup: LoopSetup, gains: path_model.PathGains, y: float, theta: float, v: float):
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


def _motor_voltages(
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


def _motor_targets(setup: LoopSetup, alpha_ref: float, alpha: float) -> tuple[float, float]:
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

    The monolithic model's equations (:mod:`wmr_cosim.monolithic`) without the reference-model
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
        full = _full_plant_state(z[:7])
        alpha, v, alpha_dot = (
            full[plant_model.IALPHA],
            full[plant_model.IV],
            full[plant_model.IALPHA_DOT],
        )
        omega_d, omega_s = plant_model.shaft_speeds(alpha, v, alpha_dot, p)
        alpha_ref = _path_command(setup, gains, full[plant_model.IY], full[plant_model.ITHETA], v)
        target_d, target_s = _motor_targets(setup, alpha_ref, alpha)
        u_d, u_s = _motor_voltages(setup, z[7:9], omega0, omega_d, omega_s)
        dx = plant_model.derivatives(full, u_d, u_s, p, c)
        return np.array([*(dx[i] for i in _PLANT_KEEP), target_d - omega_d, target_s - omega_s])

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
        _full_plant_state([0, 0, 0, v, 0, 0, 0]), 0, 0, p, c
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
    full = _full_plant_state(z[:7])
    sd = plant_model.shaft_speeds(full[plant_model.IALPHA], full[plant_model.IV], 0.0, p)
    volts = _motor_voltages(setup, z[7:9], omega0, *sd)
    limit = min(m["voltage_limit"], p.voltage_limit)
    if max(abs(volts[0]), abs(volts[1])) >= limit:
        raise DesignError(
            f"the operating point needs u_drive = {volts[0]:.3g} V, beyond the voltage limit "
            f"{limit:g} V: the linearization would not apply"
        )
    return OperatingPoint(z, omega0, volts)


def _jacobian(f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, rel: float = 1e-6):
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
    return _jacobian(closed_loop_rhs(setup, op.omega0), op.state)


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
    eig = np.array(_sorted_poles(eig))

    warnings = []
    if not math.isclose(setup.motor["kp"], gains.kp, rel_tol=1e-9):
        warnings.append(
            f"the motor's kp = {setup.motor['kp']:g} 1/s differs from the path's kp = "
            f"{gains.kp:g} 1/s: eq. (12) takes the steering loop's kp as its own"
        )
    if not np.all(eig.real < 0.0):
        worst = eig[np.argmax(eig.real)]
        warnings.append(f"the linearized closed loop is unstable: eigenvalue {_fmt_c(worst)} 1/s")
    ref = reference_poles(gains, motors)
    for source in dict.fromkeys(t.source for t, _, _ in matches):
        group = [(t, v, moved) for t, v, moved in matches if t.source == source]
        worst = max(moved for _, _, moved in group)
        if worst <= tolerance:
            continue
        design = ", ".join(_fmt_c(t.value) for t, _, _ in group)
        found = ", ".join(_fmt_c(v) for _, v, _ in group)
        text = (
            f"{source}: design {design} 1/s, closed loop {found} 1/s (moved up to {worst:.0%}, "
            f"more than {tolerance:.0%})"
        )
        if source == "eq. (12)":
            text += (
                "; eq. (12) with the steering loop (11) in place of (9) predicts "
                + ", ".join(_fmt_c(p.value) for p in ref["eq. (12)+(11)"][:3])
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
                    f"; the two poles merged into the complex pair {_fmt_c(zi)} 1/s "
                    f"(|s| = {abs(zi):.4g} 1/s)"
                )
            warnings.append(text)
    return DesignCheck(eig, matches, seps, warnings, op, a)


# --------------------------------------------------------------------------------------------
# Part 3: the sampled-data loop the master runs


@dataclass(frozen=True)
class _Unit:
    """One instance as a discrete linear system over its own step: s+ = A s + B w; y = C s + D w.

    ``w`` are the inputs as last set by the master (held), ``y`` the outputs as read.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    multiple: int
    states: tuple[str, ...]
    inputs: tuple[str, ...]


@dataclass(frozen=True)
class Linearization:
    """The instances linearized one by one at the operating point (continuous plant)."""

    plant_a: np.ndarray  # 7 x 7, reduced plant state (STATE_NAMES[:7])
    plant_b: np.ndarray  # 7 x 2, voltages (u_drive, u_steer)
    plant_c: np.ndarray  # outputs PLANT_OUT from the plant state
    path_d: np.ndarray  # 1 x 3: alpha_ref from (y, theta, v)
    motor_step: Callable[[float], tuple[np.ndarray, np.ndarray]]  # h -> (A, B) of the integrals
    motor_c: np.ndarray  # 2 x 2: voltages from the integrals
    motor_d: np.ndarray  # 2 x 4: voltages from the inputs MOTOR_IN


PLANT_OUT = ("y", "theta", "v", "alpha", "omega_steer", "omega_drive")
PATH_IN = ("y", "theta", "v")
MOTOR_IN = ("alpha_ref", "alpha", "omega_steer", "omega_drive")


def linearize_components(setup: LoopSetup, op: OperatingPoint | None = None) -> Linearization:
    """Each instance's model functions linearized at the operating point (central differences).

    The motor's and the path's functions are affine near the operating point, so the
    differences are exact there; the plant's are the Jacobians of ``derivatives``.

    Args:
        setup: the resolved loop.
        op: the operating point (None: computed with :func:`equilibrium`).
    """
    op = op or equilibrium(setup)
    p = setup.plant
    c = plant_model.derived_constants(p)
    xp0, u0 = op.state[:7], np.array(op.voltages)

    def f_plant(xu: np.ndarray) -> np.ndarray:
        dx = plant_model.derivatives(_full_plant_state(xu[:7]), xu[7], xu[8], p, c)
        return np.array([dx[i] for i in _PLANT_KEEP])

    jac = _jacobian(f_plant, np.concatenate([xp0, u0]))

    def g_plant(xp: np.ndarray) -> np.ndarray:
        out = plant_model.outputs(_full_plant_state(xp), p)
        return np.array([out[n] for n in PLANT_OUT])

    plant_c = _jacobian(g_plant, xp0)
    gains = setup.path_gains()
    w_path0 = np.array([xp0[0], xp0[1], xp0[3]])
    path_d = _jacobian(lambda w: np.array([_path_command(setup, gains, *w)]), w_path0)

    y0 = g_plant(xp0)
    w_motor0 = np.array([_path_command(setup, gains, *w_path0), y0[3], y0[4], y0[5]])
    m = setup.motor

    def motor_update(sw: np.ndarray, h: float) -> np.ndarray:
        alpha_ref, alpha, omega_s, omega_d = sw[2:]
        target_d, target_s = _motor_targets(setup, alpha_ref, alpha)
        loops = []
        for k, (target, omega) in enumerate(((target_d, omega_d), (target_s, omega_s))):
            loop = motor_model.VelocityLoop(float(sw[k]), op.omega0[k])
            loop.update(target, omega, m["ka"], m["kv"], m["voltage_limit"], h)
            loops.append(loop.integral)
        return np.array(loops)

    sw0 = np.concatenate([op.state[7:9], w_motor0])

    def motor_step(h: float) -> tuple[np.ndarray, np.ndarray]:
        jm = _jacobian(lambda sw: motor_update(sw, h), sw0)
        return jm[:, :2], jm[:, 2:]

    def motor_out(sw: np.ndarray) -> np.ndarray:
        return np.array(_motor_voltages(setup, sw[:2], op.omega0, sw[5], sw[4]))

    jo = _jacobian(motor_out, sw0)
    return Linearization(jac[:, :7], jac[:, 7:], plant_c, path_d, motor_step, jo[:, :2], jo[:, 2:])


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with an 18-term Taylor series.

    For the 9 x 9 matrices here this is ~100 x faster than ``scipy.linalg.expm`` (whose
    overhead dominates at this size), which matters for the step scans; after scaling to a
    norm <= 1/2 the truncation error is below 1e-21 (tests compare with scipy).
    """
    norm = float(np.max(np.sum(np.abs(m), axis=0))) if m.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.5))) if norm > 0.5 else 0
    x = m / 2.0**squarings
    term = np.eye(len(m))
    total = term.copy()
    for j in range(1, 19):
        term = term @ x / j
        total += term
    for _ in range(squarings):
        total = total @ total
    return total


def _zoh(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization over h (the plant's RK4 substeps resolve it)."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a * h
    big[:n, n:] = b * h
    e = _expm(big)
    return e[:n, :n], e[:n, n:]


@dataclass
class SampledLoop:
    """The master's loop as a linear map over one period of ``period`` base steps.

    The state stacks, per instance, its internal state and its held inputs: plant (7 + 2),
    path (0 + 3), motor (2 + 4). ``matrix`` maps the state at t_n to t_n+period.
    """

    matrix: np.ndarray
    period: int  # base steps (lcm of the step multiples)
    base_step: float
    algorithm: str
    labels: tuple[str, ...] = ()  # "instance.name" of each state (inputs: "(held)")

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the period map."""
        return np.linalg.eigvals(self.matrix)

    @property
    def spectral_radius(self) -> float:
        """Spectral radius per base step, rho(period map) ** (1 / period)."""
        return float(np.max(np.abs(self.eigenvalues))) ** (1.0 / self.period)

    def critical_mode(self) -> tuple[complex, float]:
        """The eigenvalue of largest modulus (period map) and its share in the drive block.

        The drive block is the speed, the drive current and integral and the values the
        master carries between them (held u_drive, omega_drive, the path's v input).
        """
        drive = [
            lab
            for lab in self.labels
            if lab.split(".")[1].split()[0] in ("v", "i_drive", "I_drive", "u_drive", "omega_drive")
        ]
        share = drive_share(self.matrix, list(self.labels), drive)
        values = np.linalg.eigvals(self.matrix)
        k = int(np.argmax(np.abs(values)))
        return complex(values[k]), float(share[k])


def _units(lin: Linearization, setup: LoopSetup, h: float) -> dict[str, _Unit]:
    mult = setup.multiples
    pa, pb = _zoh(lin.plant_a, lin.plant_b, mult["plant"] * h)
    ma, mb = lin.motor_step(mult["motor"] * h)
    return {
        "plant": _Unit(
            "plant",
            pa,
            pb,
            lin.plant_c,
            np.zeros((len(PLANT_OUT), 2)),
            mult["plant"],
            STATE_NAMES[:7],
            ("u_drive", "u_steer"),
        ),
        "path": _Unit(
            "path",
            np.zeros((0, 0)),
            np.zeros((0, 3)),
            np.zeros((1, 0)),
            lin.path_d,
            mult["path"],
            (),
            PATH_IN,
        ),
        "motor": _Unit(
            "motor", ma, mb, lin.motor_c, lin.motor_d, mult["motor"], STATE_NAMES[7:], MOTOR_IN
        ),
    }


# input of instance -> (source instance, index of its output)
_FEEDS: dict[str, list[tuple[str, int]]] = {
    "plant": [("motor", 0), ("motor", 1)],
    "path": [("plant", PLANT_OUT.index(n)) for n in PATH_IN],
    "motor": [("path", 0)] + [("plant", PLANT_OUT.index(n)) for n in MOTOR_IN[1:]],
}


def sampled_loop(
    setup: LoopSetup,
    base_step: float,
    algorithm: str = "gauss-seidel",
    lin: Linearization | None = None,
) -> SampledLoop:
    """The linear map of the master's macro steps over one period, at ``base_step``.

    Reproduces :mod:`wmr_cosim.master`: at macro step n every instance with
    ``n % step_multiple == 0`` is due. Gauss-Seidel goes in ``setup.order`` (plant -> path
    -> motor for the standard wiring); each due
    instance sets its inputs from the newest outputs (ones read earlier in the same macro
    step included), steps, and its outputs are read. Jacobi sets all due inputs from the
    outputs read at the end of the previous macro step, then steps all. An output with direct
    feedthrough, read after doStep, uses the inputs set before it (FMU semantics).

    Args:
        setup: the resolved loop (step multiples and Gauss-Seidel order from it).
        base_step: the master's base step h [s].
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations (None: computed here; pass them when calling this often).
    """
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise DesignError(f"algorithm {algorithm!r}: expected 'gauss-seidel' or 'jacobi'")
    lin = lin or linearize_components(setup)
    units = _units(lin, setup, base_step)
    # layout of the master's state: per unit [internal state, held inputs]
    offset: dict[str, tuple[slice, slice]] = {}
    labels: list[str] = []
    k = 0
    for name in GS_ORDER:
        u = units[name]
        ns, ni = u.A.shape[0], u.B.shape[1]
        offset[name] = (slice(k, k + ns), slice(k + ns, k + ns + ni))
        labels += [f"{name}.{s}" for s in u.states] + [f"{name}.{i} (held)" for i in u.inputs]
        k += ns + ni
    n = k
    # outputs of all units as rows of one matrix O: y = O z
    out_rows: dict[str, np.ndarray] = {}
    for name, u in units.items():
        s, w = offset[name]
        o = np.zeros((u.C.shape[0], n))
        o[:, s] = u.C
        o[:, w] = u.D
        out_rows[name] = o

    def set_inputs(name: str) -> np.ndarray:
        """z -> z with the held inputs of ``name`` replaced by the outputs feeding them."""
        t = np.eye(n)
        _, w = offset[name]
        rows = np.vstack([out_rows[src][j] for src, j in _FEEDS[name]])
        t[w, :] = rows
        return t

    def do_step(name: str) -> np.ndarray:
        t = np.eye(n)
        s, w = offset[name]
        u = units[name]
        if u.A.size:
            t[s, :] = 0.0
            t[s, s] = u.A
            t[s, w] = u.B
        return t

    period = math.lcm(*(u.multiple for u in units.values()))
    macro: dict[tuple[str, ...], np.ndarray] = {}  # the map of one macro step, by who is due
    total = np.eye(n)
    for step in range(period):
        due = tuple(name for name in setup.order if step % units[name].multiple == 0)
        if due not in macro:
            t = np.eye(n)
            if algorithm == "gauss-seidel":
                for name in due:
                    t = do_step(name) @ set_inputs(name) @ t
            else:
                # all due inputs from the values held at t_n: one simultaneous update
                for name in due:
                    _, w = offset[name]
                    t[w, :] = set_inputs(name)[w, :]
                for name in due:
                    t = do_step(name) @ t
            macro[due] = t
        total = macro[due] @ total
    return SampledLoop(total, period, base_step, algorithm, tuple(labels))


def spectral_radius(
    setup: LoopSetup,
    base_step: float,
    algorithm: str = "gauss-seidel",
    lin: Linearization | None = None,
) -> float:
    """Spectral radius per base step of the sampled loop at ``base_step`` [s].

    Args:
        setup: the resolved loop.
        base_step: the base step h [s].
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations (None: computed here).
    """
    return sampled_loop(setup, base_step, algorithm, lin).spectral_radius


def step_limit(
    setup: LoopSetup,
    algorithm: str = "gauss-seidel",
    lin: Linearization | None = None,
    h_min: float = 1e-5,
    h_max: float = 1.0,
    rel_tol: float = 1e-6,
) -> float:
    """The smallest base step [s] at which the sampled loop's spectral radius reaches 1.

    Scanned on a logarithmic grid from ``h_min`` (60 points per decade) for the first step
    with rho >= 1, then bisected to ``rel_tol``. Returns ``math.inf`` if the loop stays
    stable up to ``h_max``; raises :class:`DesignError` if it is unstable already at ``h_min``.

    Args:
        setup: the resolved loop.
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations (None: computed here).
        h_min: smallest base step scanned [s].
        h_max: largest base step scanned [s].
        rel_tol: relative accuracy of the bisection.
    """
    lin = lin or linearize_components(setup)

    def rho(h: float) -> float:
        return spectral_radius(setup, h, algorithm, lin)

    if rho(h_min) >= 1.0:
        raise DesignError(
            f"{algorithm}: the sampled loop is unstable already at a base step of {h_min:g} s"
        )
    n_points = int(round(60 * math.log10(h_max / h_min))) + 1
    grid = np.geomspace(h_min, h_max, n_points)
    lo = h_min
    for h in grid[1:]:
        if rho(float(h)) >= 1.0:
            hi = float(h)
            break
        lo = float(h)
    else:
        return math.inf
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        if rho(mid) >= 1.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------------------------
# --write: a scenario with the designed gains


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        return text if any(ch in text for ch in ".en") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
        )
    raise TypeError(f"cannot write {value!r} as TOML")


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _toml_document(data: dict[str, Any]) -> str:
    """A TOML text for the scenario format's nesting (tables of tables, inline sources)."""
    lines: list[str] = []

    def table(prefix: list[str], body: dict[str, Any]) -> None:
        # the values of [sources] are inline tables; every other dict is a table of its own
        inline = prefix == ["sources"]
        scalars = {k: v for k, v in body.items() if inline or not isinstance(v, dict)}
        subtables = {k: v for k, v in body.items() if k not in scalars}
        if prefix and (scalars or not subtables):
            lines.append("")
            lines.append("[" + ".".join(_toml_key(p) for p in prefix) + "]")
        for k, v in scalars.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in subtables.items():
            table([*prefix, k], v)

    top = {k: v for k, v in data.items() if not isinstance(v, dict)}
    for k, v in top.items():  # only "connections" as a list can be here
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    table([], {k: v for k, v in data.items() if isinstance(v, dict)})
    return "\n".join(lines).lstrip("\n") + "\n"


_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")
_ASSIGN = re.compile(r"^(\s*)([A-Za-z0-9_-]+)(\s*=\s*)([^#]*?)(\s*#.*)?$")


def _edit_parameters(text: str, changes: dict[str, dict[str, Any]]) -> str:
    """Set ``[instances.NAME.parameters]`` values in the text, keeping layout and comments."""
    lines = text.splitlines()
    for inst, values in changes.items():
        header = f"instances.{inst}.parameters"
        start = None
        for k, line in enumerate(lines):
            m = _HEADER.match(line)
            if m and re.sub(r"\s", "", m.group(1)) == header:
                start = k
                break
        pending = dict(values)
        if start is None:
            # no parameter table yet: append one after the instance's table (or at the end)
            lines += ["", f"[{header}]"] + [f"{k} = {_toml_value(v)}" for k, v in pending.items()]
            continue
        end = len(lines)
        for k in range(start + 1, len(lines)):
            if _HEADER.match(lines[k]) or lines[k].lstrip().startswith("[["):
                end = k
                break
        for k in range(start + 1, end):
            m = _ASSIGN.match(lines[k])
            if m and m.group(2) in pending:
                value = _toml_value(pending.pop(m.group(2)))
                lines[k] = f"{m.group(1)}{m.group(2)}{m.group(3)}{value}{m.group(5) or ''}"
        # keys not present yet go right after the last assignment of the table
        last = start
        for k in range(start + 1, end):
            if _ASSIGN.match(lines[k]):
                last = k
        lines[last + 1 : last + 1] = [f"{k} = {_toml_value(v)}" for k, v in pending.items()]
    return "\n".join(lines) + "\n"


def _apply_changes(data: dict[str, Any], changes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    out = copy.deepcopy(data)
    for inst, values in changes.items():
        out["instances"][inst].setdefault("parameters", {}).update(values)
    return out


def _file_tables(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The tables that may name a file relative to the scenario: sources, file parameters."""
    tables = [t for t in data.get("sources", {}).values() if isinstance(t, dict)]
    for inst in data.get("instances", {}).values():
        tables += [v for v in inst.get("parameters", {}).values() if isinstance(v, dict)]
    return tables


def write_scenario(
    scenario: Scenario, changes: dict[str, dict[str, Any]], out: Path, note: str = ""
) -> Path:
    """Write a copy of ``scenario``'s file with parameters changed; it loads and runs as is.

    The original text is edited where it can be (comments and layout stay); if the edit does
    not read back as exactly the intended data, or the copy goes to another folder and the
    scenario names files relative to its own (FMUs, table sources), the file is regenerated
    from the data instead, with those paths made absolute.

    Args:
        scenario: the loaded scenario (it must have been read from a file).
        changes: instance name -> {parameter: value} to set.
        out: the file to write.
        note: a comment line put at the top (none if empty).
    """
    if scenario.path is None:
        raise DesignError("--write needs a scenario read from a file")
    text = scenario.path.read_text(encoding="utf-8")
    data = tomllib.loads(text)
    wanted = _apply_changes(data, changes)
    relocated = out.resolve().parent != scenario.path.resolve().parent
    has_relative = any(
        inst.get("fmu", "").endswith(".fmu") and not Path(inst["fmu"]).is_absolute()
        for inst in data.get("instances", {}).values()
    ) or any(
        isinstance(src, dict) and "file" in src and not Path(src["file"]).is_absolute()
        for src in _file_tables(data)
    )
    edited = (f"# {note}\n" if note else "") + _edit_parameters(text, changes)
    try:
        same = tomllib.loads(edited) == wanted
    except tomllib.TOMLDecodeError:
        same = False
    if not same or (relocated and has_relative):
        base = scenario.path.resolve().parent
        for inst in wanted.get("instances", {}).values():
            fmu = inst.get("fmu", "")
            if fmu.endswith(".fmu") and not Path(fmu).is_absolute():
                inst["fmu"] = str(base / fmu)
        for src in _file_tables(wanted):
            if "file" in src and not Path(src["file"]).is_absolute():
                src["file"] = str(base / src["file"])
        edited = (f"# {note}\n" if note else "") + _toml_document(wanted)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(edited, encoding="utf-8")
    load_scenario(out)  # the copy must load; a ScenarioError here is a bug worth seeing
    return out


# --------------------------------------------------------------------------------------------
# Report, plots and the command


def without_coulomb(setup: LoopSetup) -> LoopSetup:
    """``setup`` with the plant's Coulomb friction removed.

    Linearized at a standstill of the steering shaft, the regularised Coulomb friction
    c tanh(omega / eps) acts like a viscous damper c / eps (1000 x the real viscous friction
    with the defaults). That holds only while |omega| stays well inside eps; for motions well
    beyond it the slope is gone, which this variant models.

    Args:
        setup: the resolved loop.
    """
    return replace(setup, plant=setup.plant.replace(coulomb_drive=0.0, coulomb_steer=0.0))


@dataclass(frozen=True)
class StepLimit:
    """Predicted largest stable base step of one algorithm [s] and what limits it."""

    algorithm: str
    small_signal: float  # linearized as is (friction's regularised slope included)
    large_motion: float  # Coulomb friction's slope removed (motions well beyond its ramp)
    critical: str  # "drive" or "steer": the motor whose fast mode reaches |z| = 1 first
    rho_at_base_step: float  # spectral radius per base step at the scenario's base step

    @property
    def limit(self) -> float:
        """The smaller of the two: stable for small and for large motions below it."""
        return min(self.small_signal, self.large_motion)


def step_limits(setup: LoopSetup, algorithm: str, lin: Linearization | None = None) -> StepLimit:
    """:func:`step_limit` for the loop as linearized and for :func:`without_coulomb`.

    Args:
        setup: the resolved loop.
        algorithm: ``"gauss-seidel"`` or ``"jacobi"``.
        lin: the instances' linearizations for ``setup`` (None: computed here).
    """
    lin = lin or linearize_components(setup)
    small = step_limit(setup, algorithm, lin)
    large = step_limit(without_coulomb(setup), algorithm)
    critical = "-"
    if math.isfinite(small):
        _, share = sampled_loop(setup, small * (1 + 1e-4), algorithm, lin).critical_mode()
        critical = "drive" if share > 0.5 else "steer"
    rho = spectral_radius(setup, setup.base_step, algorithm, lin)
    return StepLimit(algorithm, small, large, critical, rho)


@dataclass
class DesignReport:
    """Everything ``wmr-cosim design`` prints: gains, poles, check and step limits."""

    scenario: str
    k: float
    separation: float
    motors: tuple[MotorModel, MotorModel]
    designed: Gains
    reference: dict[str, list[Pole]]
    analysed: Gains | None = None  # the gains the check and the limits are for
    analysed_label: str = ""
    setup: LoopSetup | None = None
    check: DesignCheck | None = None
    limits: dict[str, StepLimit] = field(default_factory=dict)
    lin: Linearization | None = None

    def to_json(self) -> dict[str, Any]:
        """The report as JSON-ready data (complex numbers as [re, im])."""

        def gains(g: Gains) -> dict[str, float]:
            return {"kp": g.kp, "k1": g.k1, "k0": g.k0, "kv": g.kv, "ka": g.ka}

        out: dict[str, Any] = {
            "scenario": self.scenario,
            "k": self.k,
            "separation": self.separation,
            "motors": [
                {
                    "name": m.name,
                    "inertia": m.inertia,
                    "accel_per_volt": m.accel_per_volt,
                    "damping": m.damping,
                    "electrical_pole": m.electrical_pole,
                }
                for m in self.motors
            ],
            "designed_gains": gains(self.designed),
            "reference_poles": {
                eq: [_jsonable_c(p.value) for p in poles] for eq, poles in self.reference.items()
            },
        }
        if self.check is not None and self.analysed is not None and self.setup is not None:
            out["analysed"] = {"what": self.analysed_label, "gains": gains(self.analysed)}
            out["check"] = {
                "stable": self.check.stable,
                "eigenvalues": [_jsonable_c(z) for z in self.check.eigenvalues],
                "pairs": [
                    {
                        "source": t.source,
                        "design": _jsonable_c(t.value),
                        "eigenvalue": _jsonable_c(v),
                        "moved": moved,
                    }
                    for t, v, moved in self.check.matches
                ],
                "separations": self.check.separations,
                "warnings": self.check.warnings,
            }
            out["base_step"] = self.setup.base_step
            out["step_multiples"] = self.setup.multiples
            out["step_limits"] = {
                a: {
                    "small_signal": lim.small_signal,
                    "large_motion": lim.large_motion,
                    "limit": lim.limit,
                    "critical_motor": lim.critical,
                    "rho_at_base_step": lim.rho_at_base_step,
                }
                for a, lim in self.limits.items()
            }
        return out


def run_design(
    scenario: Scenario,
    k: float | None = None,
    separation: float = DEFAULT_SEPARATION,
    tolerance: float = DEFAULT_TOLERANCE,
    scenario_gains: bool = False,
) -> DesignReport:
    """Design, check and predict for ``scenario``; the check and limits need a path instance.

    ``k`` defaults to the scenario's path pole (1 1/s if there is none). The check and the
    step limits are for the designed gains, or for the scenario's own with ``scenario_gains``.

    Args:
        scenario: a loaded scenario.
        k: the path pole [1/s] (None: the scenario's).
        separation: N, each loop N times faster than the next.
        tolerance: see :func:`check_design`.
        scenario_gains: check and predict for the scenario's gains, not the designed.
    """
    p = plant_parameters(scenario)
    roles = _roles(scenario)
    if k is None:
        k = 1.0
        if "path" in roles:
            cp = {**port_defaults(PATH_PORTS), **scenario.instances[roles["path"]].parameters}
            if int(cp["gain_mode"]) == 0:
                k = float(cp["k"])
    motors = motor_models(p)
    designed = design_gains(p, k, separation)
    report = DesignReport(
        scenario.name, k, separation, motors, designed, reference_poles(designed, motors)
    )
    if "path" not in roles:
        return report
    setup = loop_setup(scenario)
    if not scenario_gains:
        setup = setup.with_gains(designed)
    report.setup = setup
    report.analysed = setup.gains
    report.analysed_label = "the scenario's own gains" if scenario_gains else "the designed gains"
    report.check = check_design(setup, separation, tolerance)
    report.lin = linearize_components(setup, report.check.operating_point)
    report.limits = {a: step_limits(setup, a, report.lin) for a in ("gauss-seidel", "jacobi")}
    return report


def format_report(report: DesignReport) -> str:
    """The report as the text ``wmr-cosim design`` prints.

    Args:
        report: from :func:`run_design`.
    """
    out: list[str] = []
    add = out.append
    d = report.designed
    add(
        f"design for scenario {report.scenario}: path pole k = {report.k:g} 1/s, separation "
        f"N = {report.separation:g}"
    )
    add("  motors (load reflected to the shaft, armature inductance neglected):")
    for m in report.motors:
        add(
            f"    {m.name:6s} J = {m.inertia:.4g} kg m^2, b = kt/(R J) = {m.accel_per_volt:.4g} "
            f"rad/(s^2 V), a = {m.damping:.3g} 1/s, R/L = {m.electrical_pole:.4g} 1/s"
        )
    slow = min(report.motors, key=lambda m: m.accel_pole(d.ka))
    add("  gains:")
    add(f"    kp = 3k   = {d.kp:<10.6g} 1/s      eq. (12); also the steering loop, eqs. (9)-(10)")
    add(f"    k1 = 3k^2 = {d.k1:<10.6g} 1/s^2")
    add(f"    k0 = k^3  = {d.k0:<10.6g} 1/s^3")
    add(f"    kv = N kp = {d.kv:<10.6g} 1/s      eq. (8)")
    add(
        f"    ka        = {d.ka:<10.6g} V s/rad  eq. (7): {slow.name} motor (the slower) "
        f"b ka + a = N kv"
    )
    add("  reference-model poles [1/s]:")
    for eq, poles in report.reference.items():
        text = ", ".join(
            _fmt_c(p.value)
            + (
                f" ({p.block})"
                if p.block in ("drive", "steer") and p.group in ("acceleration", "armature")
                else ""
            )
            for p in poles
        )
        add(f"    {eq:14s} {text}")
    if report.check is None or report.setup is None or report.analysed is None:
        add("  (no PathController in this scenario: no closed-loop check, no step limit)")
        return "\n".join(out)

    setup, check, g = report.setup, report.check, report.analysed
    op = check.operating_point
    assert op is not None
    add("")
    add(
        f"check with {report.analysed_label} (ka = {g.ka:.4g} V s/rad, kv = {g.kv:.4g} 1/s, "
        f"kp = {g.kp:.4g} 1/s): the closed loop linearized about straight-line motion at "
        f"v = {setup.path['v_cruise']:g} m/s"
    )
    add(
        "  operating point: "
        + ", ".join(f"{n} = {v:.4g}" for n, v in zip(STATE_NAMES, op.state, strict=True))
        + f"; u_drive = {op.voltages[0]:.4g} V"
    )
    add(f"  {'closed loop [1/s]':22s} {'design [1/s]':14s} {'from':16s} moved")
    for target, value, moved in sorted(check.matches, key=lambda m: (abs(m[1]), m[1].imag)):
        add(f"    {_fmt_c(value):20s} {_fmt_c(target.value):14s} {target.source:16s} {moved:6.1%}")
    add(f"  {'separations (inner / outer)':44s} design  closed loop")
    for s in check.separations:
        add(f"    {s['name']:42s} {s['reference']:6.3g}  {s['actual']:8.3g}")

    mult = ", ".join(f"{r} x{m}" for r, m in setup.multiples.items())
    add("")
    add(
        f"sampled-data loop at the scenario's step multiples ({mult}), zero-order hold, the "
        "master's call order:"
    )
    for algorithm, lim in report.limits.items():

        def ms(h: float) -> str:
            return f"{h * 1e3:.4g} ms" if math.isfinite(h) else "none up to 1 s"

        add(
            f"  {algorithm:12s} largest stable base step {ms(lim.limit)} (small signals "
            f"{ms(lim.small_signal)}, {lim.critical} motor first; motions beyond the friction "
            f"ramp {ms(lim.large_motion)})"
        )
        add(
            f"  {'':12s} at the scenario's {setup.base_step * 1e3:g} ms: rho = "
            f"{lim.rho_at_base_step:.6f} per step, {setup.base_step / lim.limit:.2f} of the limit"
        )
    warnings = list(check.warnings)
    lim = report.limits.get(setup.algorithm)
    if lim is not None and setup.base_step >= lim.limit:
        warnings.append(
            f"the scenario's base step {setup.base_step:g} s is at or beyond the "
            f"{setup.algorithm} limit {lim.limit:.4g} s: the co-simulation will not settle"
        )
    if warnings:
        add("")
        add("warnings:")
        out.extend(f"  - {w}" for w in warnings)
    return "\n".join(out)


def _fmt_c(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.4g}j"


def _jsonable_c(z: complex) -> list[float]:
    return [float(complex(z).real), float(complex(z).imag)]


def _moduli_per_step(loop: SampledLoop) -> np.ndarray:
    """|eigenvalue| per base step, |mu| ** (1 / period), without the map's numerical zeros.

    Held inputs that are overwritten before they are used give eigenvalues 0, which come out
    of the eigensolver as ~1e-17 (their period-th roots would look like real modes).
    """
    mu = np.abs(loop.eigenvalues)
    return mu[mu > 1e-12] ** (1.0 / loop.period)


def plot_design(report: DesignReport, out_dir: Path) -> list[Path]:
    """Draw ``design_poles.png`` and ``design_spectral_radius.png`` into ``out_dir``.

    Args:
        report: from :func:`run_design`.
        out_dir: folder for the PNG files.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if report.check is None or report.setup is None:
        return []
    setup, check = report.setup, report.check
    lin = report.lin or linearize_components(setup, check.operating_point)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []

    # poles: continuous (s-plane, symmetric-log real axis) and sampled (z-plane)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12.5, 5.0))
    colours = {"path": "C0", "velocity": "C1", "acceleration": "C2", "armature": "C3"}
    for target, value, _ in check.matches:
        col = colours[target.group]
        ax1.plot(target.value.real, target.value.imag, "x", color=col, ms=9, mew=2)
        ax1.plot(value.real, value.imag, "o", mfc="none", color=col, ms=8)
        ax1.annotate(
            "",
            xy=(value.real, value.imag),
            xytext=(target.value.real, target.value.imag),
            arrowprops={"arrowstyle": "->", "color": col, "lw": 0.8},
        )
    quartic = report.reference.get("eq. (12)+(11)", [])
    if report.analysed is not None:
        quartic = reference_poles(report.analysed, report.motors)["eq. (12)+(11)"]
    ax1.plot(
        [p.value.real for p in quartic],
        [p.value.imag for p in quartic],
        "+",
        color="0.3",
        ms=10,
        label="eq. (12) with eq. (11) for the steering",
    )
    for group, col in colours.items():
        ax1.plot([], [], "s", color=col, label=group)
    ax1.plot([], [], "kx", label="design (reference models)")
    ax1.plot([], [], "ko", mfc="none", label="linearized closed loop")
    ax1.set_xscale("symlog", linthresh=1.0)
    ax1.set_yscale("symlog", linthresh=1.0)
    ax1.axvline(0.0, color="k", lw=0.6)
    ax1.set_xlabel("Re s [1/s] (symmetric log)")
    ax1.set_ylabel("Im s [1/s] (symmetric log)")
    ax1.set_title("continuous closed loop: eigenvalues beside the design")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=7, loc="upper center")

    theta = np.linspace(0, 2 * np.pi, 400)
    ax2.plot(np.cos(theta), np.sin(theta), "k-", lw=0.8)
    # Multi-rate loops have a map per period only, whose eigenvalues hide where a mode
    # crosses (z = -1 per base step shows as +1 over an even period). The z-plane shows the
    # loop with every instance stepped every base step instead; its fast modes, which set
    # the limit, are the same loop of plant and motor.
    single = replace(setup, multiples=dict.fromkeys(setup.multiples, 1))
    lin1 = linearize_components(single, check.operating_point)
    j = 0
    spread = 0.0  # how far the single-rate limits are from the scenario's
    for algorithm, marker in (("gauss-seidel", "o"), ("jacobi", "s")):
        h_lim = step_limit(single, algorithm, lin1)
        own = report.limits[algorithm].small_signal
        if math.isfinite(h_lim) and math.isfinite(own):
            spread = max(spread, abs(h_lim / own - 1.0))
        steps = [0.97 * h_lim, 1.03 * h_lim] if math.isfinite(h_lim) else []
        if algorithm == "gauss-seidel":
            steps.insert(0, setup.base_step)
        for h in steps:
            loop = sampled_loop(single, h, algorithm, lin1)
            mu = loop.eigenvalues
            mu = mu[np.abs(mu) > 1e-12]
            ax2.plot(
                mu.real,
                mu.imag,
                marker,
                ms=5,
                mfc="none",
                color=f"C{j}",
                label=f"{algorithm}, h = {h * 1e3:.3g} ms, rho = {loop.spectral_radius:.4f}",
            )
            j += 1
    ax2.set_aspect("equal")
    ax2.set_xlim(-1.4, 1.4)  # an unstable mode far outside is told by its rho in the legend
    ax2.set_ylim(-1.15, 1.15)
    ax2.set_xlabel("Re z")
    ax2.set_ylabel("Im z")
    title = "sampled loop: eigenvalues per base step"
    if any(m != 1 for m in setup.multiples.values()):
        title += (
            "\n(all instances every base step; the limits differ from the multi-rate "
            f"scenario's by {100 * spread:.2g} %)"
        )
    ax2.set_title(title, fontsize=9)
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out_dir / "design_poles.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    # spectral radius against the base step
    finite = [lim.small_signal for lim in report.limits.values() if math.isfinite(lim.small_signal)]
    h_hi = 1.6 * max(finite) if finite else 0.1
    grid = np.geomspace(min(2e-4, 0.2 * setup.base_step), h_hi, 200)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12.5, 4.6))
    for j, (algorithm, lim) in enumerate(report.limits.items()):
        col = f"C{j}"
        radii, moduli = [], []
        for h in grid:
            mu = _moduli_per_step(sampled_loop(setup, float(h), algorithm, lin))
            radii.append(float(mu.max()))
            moduli.append(mu)
        ax1.plot(grid * 1e3, radii, "-", color=col, label=algorithm)
        if math.isfinite(lim.small_signal):
            ax1.axvline(lim.small_signal * 1e3, color=col, ls="--", lw=0.8)
            ax1.annotate(
                f"{lim.small_signal * 1e3:.3g} ms",
                (lim.small_signal * 1e3, 1.0),
                color=col,
                fontsize=8,
                xytext=(4, -14 - 12 * j),
                textcoords="offset points",
            )
        for h, mods in zip(grid, moduli, strict=True):
            ax2.plot(np.full(len(mods), h * 1e3), mods, ".", color=col, ms=1.5)
        ax2.plot([], [], ".", color=col, ms=6, label=algorithm)
    for ax in (ax1, ax2):
        ax.axhline(1.0, color="k", lw=0.8)
        ax.axvline(setup.base_step * 1e3, color="0.5", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel("base step h [ms]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    ax1.set_ylim(0.9, 1.5)
    ax1.set_ylabel("spectral radius per base step")
    ax1.set_title(
        f"spectral radius against the step (dotted: scenario's {setup.base_step * 1e3:g} ms)",
        fontsize=10,
    )
    ax2.set_yscale("log")
    ax2.set_ylim(0.05, 3.0)  # the period map hides smaller ones (numerical zeros)
    ax2.set_ylabel("|eigenvalue| per base step")
    ax2.set_title("moduli of all eigenvalues of the sampled loop", fontsize=10)
    fig.tight_layout()
    path = out_dir / "design_spectral_radius.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written


def _cmd_design(args: argparse.Namespace) -> int:
    from .cli import default_scenario

    scenario = load_scenario(args.scenario or default_scenario())
    if not (math.isfinite(args.tolerance) and args.tolerance > 0.0):
        raise DesignError(f"--tolerance {args.tolerance!r}: must be a positive fraction")
    if args.write:
        if Path(args.write).is_dir():
            raise DesignError(f"--write {args.write}: is a folder; give the new scenario's file")
        setup = loop_setup(scenario)  # --write needs the whole loop: fail before the work
    out_dir = None
    if args.out or not args.no_plot:  # made (or refused) before the work
        out_dir = output_folder.prepare(
            args.out or Path("results") / f"{scenario.name}_design", "--out"
        )
    try:
        report = run_design(
            scenario, args.k, args.separation, args.tolerance, scenario_gains=args.scenario_gains
        )
    except (ArithmeticError, np.linalg.LinAlgError, ValueError) as err:
        raise DesignError(
            f"the design cannot be computed for these numbers ({type(err).__name__}: {err}); "
            "are --k and --separation within a physical range?"
        ) from None
    print(format_report(report))
    if args.write:
        source = scenario.path.name if scenario.path else scenario.name
        out = write_scenario(
            scenario,
            setup.parameter_changes(report.designed),
            Path(args.write),
            note=f"gains from `wmr-cosim design --k {report.k:g} --separation "
            f"{report.separation:g}` applied to {source}",
        )
        print(f"\nwrote {out} (the scenario with the designed gains)")
    if out_dir is not None:
        summary = out_dir / "design.json"
        summary.write_text(json.dumps(report.to_json(), indent=2) + "\n")
        print(f"\n  summary: {summary}")
        if not args.no_plot:
            for path in plot_design(report, out_dir):
                print(f"  plot:    {path}")
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim design`` (called by :func:`wmr_cosim.cli.make_parser`).

    Args:
        subparsers: the CLI's ``add_subparsers()`` object.
    """
    p = subparsers.add_parser(
        "design",
        help="gains from the path pole (section III), closed-loop check, largest stable step",
        description=(
            "Design the cascade of the paper's section III from the path pole k and the "
            "separation N, check it on the linearized closed loop, and predict the largest "
            "stable communication step for Gauss-Seidel and Jacobi. Writes design.json and "
            "the plots into --out (default results/<scenario>_design)."
        ),
    )
    p.add_argument("scenario", nargs="?", type=Path, help="scenario TOML (default: Fig. 4)")
    p.add_argument("--k", type=float, help="path pole k [1/s] (default: the scenario's path k)")
    p.add_argument(
        "--separation",
        type=float,
        default=DEFAULT_SEPARATION,
        metavar="N",
        help=f"each loop N times faster than the next (default {DEFAULT_SEPARATION:g})",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        metavar="F",
        help="report closed-loop poles further than this fraction from the design's (default "
        f"{DEFAULT_TOLERANCE:g})",
    )
    p.add_argument(
        "--scenario-gains",
        action="store_true",
        help="check and predict for the scenario's own gains instead of the designed ones",
    )
    p.add_argument(
        "--write",
        type=Path,
        metavar="OUT.toml",
        help="write a copy of the scenario with the designed gains",
    )
    p.add_argument("--out", type=Path, help="folder for design.json and the plots")
    p.add_argument("--no-plot", action="store_true", help="no plots (and no files unless --out)")
    p.set_defaults(func=_cmd_design)
