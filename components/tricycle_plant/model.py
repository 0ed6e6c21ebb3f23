"""Tricycle plant: nonholonomic rigid-body dynamics with two DC motors (pure functions).

No FMI in here: the FMU slave (``slave.py``) only maps FMI variables to these functions, and
the tests of the physics call them directly.

State vector (SI units), ``STATE_NAMES`` gives the order::

    x, y        position of the guide point R (mid-point of the rear axle)   [m]
    theta       heading of the platform                                      [rad]
    alpha       steering angle of the front wheel                            [rad]
    v           speed of R along the heading (quasi-velocity 1)              [m/s]
    alpha_dot   steering rate (quasi-velocity 2)                             [rad/s]
    i_drive     armature current of the drive motor                          [A]
    i_steer     armature current of the steering motor                       [A]
    beta_1..3   rotation angles of left rear, right rear and front wheel     [rad]

The equations of motion are Kane's equations in the quasi-velocities (v, alpha_dot), which
agree with the Boltzmann-Hamel equations the paper uses; see ``docs/model.md`` for the
derivation. In matrix form (eq. (3) of the paper, with the motors' electrical equations added)::

    M(alpha) [v', alpha_dot']^T + C(alpha, v, alpha_dot) = Q(state, u)
    L_d i_drive' = u_drive - R_d i_drive - ke_d omega_drive
    L_s i_steer' = u_steer - R_s i_steer - ke_s omega_steer
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields

GRAVITY = 9.80665  # m/s^2, standard gravity

STATE_NAMES: tuple[str, ...] = (
    "x",
    "y",
    "theta",
    "alpha",
    "v",
    "alpha_dot",
    "i_drive",
    "i_steer",
    "beta_1",
    "beta_2",
    "beta_3",
)
IX, IY, ITHETA, IALPHA, IV, IALPHA_DOT, II_DRIVE, II_STEER, IB1, IB2, IB3 = range(11)


@dataclass(frozen=True)
class PlantParameters:
    """Physical constants of the vehicle and its motors (SI units).

    Paper values: ``wheelbase``, ``wheel_radius``, ``mass_platform``, ``mass_front``.
    Everything else is a documented choice (``docs/model.md``, parameter table).
    """

    # geometry (paper: l = 0.16 m, r = 0.06 m)
    wheelbase: float = 0.16  # m, R to the steering axis
    wheel_radius: float = 0.06  # m, all three wheels
    rear_half_track: float = 0.07  # m, R to each rear wheel
    com_offset: float = 0.05  # m, platform centre of mass ahead of R
    # masses and inertias (paper: 22 kg platform, 2.5 kg front mechanism)
    mass_platform: float = 22.0  # kg, includes the rear wheels
    inertia_platform: float = 0.25  # kg m^2, yaw inertia about the platform's centre of mass
    mass_front: float = 2.5  # kg, front steering-and-drive mechanism incl. wheel and motors
    inertia_front: float = 0.005  # kg m^2, yaw inertia of the front mechanism about its axis
    inertia_wheel_front: float = 9.0e-4  # kg m^2, spin inertia of the front wheel
    inertia_wheel_rear: float = 4.5e-4  # kg m^2, spin inertia of each rear wheel
    # drive motor (direct-drive hub motor in the front wheel)
    gear_drive: float = 1.0  # 1, motor shaft turns per wheel turn
    resistance_drive: float = 1.2  # Ohm
    inductance_drive: float = 1.2e-3  # H
    torque_constant_drive: float = 0.1  # N m/A (= back-EMF constant in V s/rad)
    inertia_rotor_drive: float = 1.0e-3  # kg m^2
    viscous_drive: float = 1.0e-3  # N m s/rad, at the motor shaft
    coulomb_drive: float = 5.0e-3  # N m, at the motor shaft
    # steering motor (direct drive on the steering axis)
    gear_steer: float = 1.0  # 1, motor shaft turns per steering-axis turn (alpha_dot = omega/n)
    resistance_steer: float = 6.0  # Ohm
    inductance_steer: float = 6.0e-3  # H
    torque_constant_steer: float = 0.03  # N m/A (= back-EMF constant in V s/rad)
    inertia_rotor_steer: float = 2.0e-4  # kg m^2
    viscous_steer: float = 1.0e-4  # N m s/rad, at the motor shaft
    coulomb_steer: float = 1.0e-3  # N m, at the motor shaft
    # losses and limits
    rolling_resistance: float = 0.01  # 1, rolling-resistance coefficient of every wheel
    voltage_limit: float = 24.0  # V, amplifiers saturate the armature voltages at +-this
    steer_limit: float = 0.6  # rad, steering end stops at +-this
    stop_stiffness: float = 50.0  # N m/rad, end-stop spring
    stop_damping: float = 1.0  # N m s/rad, end-stop damper (acts only while in contact)
    # regularisation of sign() in Coulomb friction and rolling resistance
    friction_smoothing: float = 1.0e-2  # rad/s, width of the tanh ramp at the motor shafts
    rolling_smoothing: float = 1.0e-2  # m/s, width of the tanh ramp of rolling resistance

    def replace(self, **changes: float) -> PlantParameters:
        """A copy with some fields changed (unknown names raise TypeError).

        Args:
            **changes: field name -> new value, e.g. ``wheelbase=0.2``.
        """
        values = asdict(self)
        for name in changes:
            if name not in values:
                raise TypeError(f"PlantParameters has no field {name!r}")
        values.update(changes)
        return PlantParameters(**values)

    def check(self) -> None:
        """Raise ValueError naming the first non-physical value."""
        positive = (
            "wheelbase",
            "wheel_radius",
            "mass_platform",
            "inertia_platform",
            "mass_front",
            "inertia_front",
            "gear_drive",
            "resistance_drive",
            "inductance_drive",
            "torque_constant_drive",
            "inertia_rotor_drive",
            "gear_steer",
            "resistance_steer",
            "inductance_steer",
            "torque_constant_steer",
            "inertia_rotor_steer",
            "voltage_limit",
            "steer_limit",
            "friction_smoothing",
            "rolling_smoothing",
        )
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"{f.name} = {value!r}: must be finite")
            if f.name in positive and value <= 0.0:
                raise ValueError(f"{f.name} = {value!r}: must be > 0")
            if value < 0.0:
                raise ValueError(f"{f.name} = {value!r}: must be >= 0")
        if self.com_offset >= self.wheelbase:
            raise ValueError(
                f"com_offset = {self.com_offset!r}: must be less than "
                f"wheelbase = {self.wheelbase!r}"
            )
        if self.steer_limit >= 1.4:
            raise ValueError(
                f"steer_limit = {self.steer_limit!r}: must be < 1.4 rad (tan blows up)"
            )


@dataclass(frozen=True)
class DerivedConstants:
    """Lumped constants of the equations of motion, computed once from the parameters."""

    m_rear: float  # kg, translational mass moving with R (platform + rear-wheel spin)
    m_front: float  # kg, mass moving with the front contact point (front mass + spin inertias)
    yaw_inertia: float  # kg m^2, everything that yaws with the platform, about R
    steer_inertia: float  # kg m^2, I_f + n_s^2 J_s (steering axis, seen from the axis)
    steer_coupling: float  # kg m^2, I_f + n_s J_s (yaw <-> steering coupling)
    normal_rear: float  # N, static load on both rear wheels together
    normal_front: float  # N, static load on the front wheel


def derived_constants(p: PlantParameters) -> DerivedConstants:
    """Lump the parameters into the constants of the mass matrix (see docs/model.md).

    Args:
        p: the vehicle's :class:`PlantParameters`.
    """
    r2 = p.wheel_radius**2
    m_rear = p.mass_platform + 2.0 * p.inertia_wheel_rear / r2
    m_front = p.mass_front + (p.inertia_wheel_front + p.gear_drive**2 * p.inertia_rotor_drive) / r2
    yaw_inertia = (
        p.inertia_platform
        + p.mass_platform * p.com_offset**2
        + 2.0 * p.inertia_wheel_rear * p.rear_half_track**2 / r2
        + p.inertia_front
        + p.inertia_rotor_steer
    )
    steer_inertia = p.inertia_front + p.gear_steer**2 * p.inertia_rotor_steer
    steer_coupling = p.inertia_front + p.gear_steer * p.inertia_rotor_steer
    # static loads: platform mass at com_offset, front mass on the steering axis
    share_front = p.com_offset / p.wheelbase
    normal_front = GRAVITY * (p.mass_front + p.mass_platform * share_front)
    normal_rear = GRAVITY * p.mass_platform * (1.0 - share_front)
    return DerivedConstants(
        m_rear, m_front, yaw_inertia, steer_inertia, steer_coupling, normal_rear, normal_front
    )


def mass_matrix(
    alpha: float, p: PlantParameters, c: DerivedConstants
) -> tuple[float, float, float]:
    """Entries (M11, M12, M22) of the symmetric 2x2 inertia matrix M(alpha) of eq. (3).

    M11 [kg], M12 [kg m], M22 [kg m^2]. Kinetic energy T = 1/2 [v, alpha_dot] M [v, alpha_dot]^T.

    Args:
        alpha: steering angle [rad].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
    """
    tau = math.tan(alpha) / p.wheelbase  # yaw rate per unit speed, 1/m
    sec2 = 1.0 + math.tan(alpha) ** 2
    m11 = c.m_rear + c.m_front * sec2 + c.yaw_inertia * tau * tau
    m12 = c.steer_coupling * tau
    m22 = c.steer_inertia
    return m11, m12, m22


def coriolis(
    alpha: float, v: float, alpha_dot: float, p: PlantParameters, c: DerivedConstants
) -> tuple[float, float]:
    """Velocity-product terms C(q, q') of eq. (3): (C1 [N], C2 [N m]).

    They are exactly the terms that make d/dt(T) = [v, alpha_dot] . Q (no work by constraints).

    Args:
        alpha: steering angle [rad].
        v: speed of the guide point R [m/s].
        alpha_dot: steering rate [rad/s].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
    """
    ta = math.tan(alpha)
    sec2 = 1.0 + ta * ta
    tau = ta / p.wheelbase
    dtau = sec2 / p.wheelbase  # d tau / d alpha
    c1 = (c.yaw_inertia * tau * dtau + c.m_front * sec2 * ta) * v * alpha_dot
    c2 = c.steer_coupling * dtau * v * alpha_dot
    return c1, c2


def shaft_speeds(
    alpha: float, v: float, alpha_dot: float, p: PlantParameters
) -> tuple[float, float]:
    """Motor shaft speeds (omega_drive, omega_steer) [rad/s].

    The front wheel rolls at v / cos(alpha) (it drives, R is the guide point).

    Args:
        alpha: steering angle [rad].
        v: speed of the guide point R [m/s].
        alpha_dot: steering rate [rad/s].
        p: the vehicle's :class:`PlantParameters`.
    """
    omega_drive = p.gear_drive * v / (p.wheel_radius * math.cos(alpha))
    omega_steer = p.gear_steer * alpha_dot
    return omega_drive, omega_steer


def saturate(u: float, limit: float) -> float:
    """Clip a voltage to +-limit.

    Args:
        u: the voltage [V].
        limit: the amplifier limit [V], > 0.
    """
    return limit if u > limit else (-limit if u < -limit else u)


def stop_torque(
    alpha: float, alpha_dot: float, p: PlantParameters, contact: int | None = None
) -> float:
    """Torque of the steering end stops on the steering axis [N m] (spring-damper in contact).

    The torque jumps by ``stop_damping * alpha_dot`` when the wheel reaches a stop, a
    discontinuity a fixed-step integrator straddles. An integrator that locates the contact
    (the Model Exchange edition, through :func:`stop_event_indicators`) passes the contact
    ``mode`` it holds between events: the right-hand side is then smooth between events.

    Args:
        alpha: steering angle [rad]; the stops act beyond +-``p.steer_limit``.
        alpha_dot: steering rate [rad/s].
        p: the vehicle's :class:`PlantParameters`.
        contact: None (decide from ``alpha``: the co-simulation integrator), or a contact
            mode held between events: +1 at the upper stop, -1 at the lower, 0 free (the
            spring then extends smoothly past the contact point, as an event locator needs).
    """
    if contact is None:
        over = abs(alpha) - p.steer_limit
        if over <= 0.0:
            return 0.0
        side = 1.0 if alpha > 0.0 else -1.0
    elif contact == 0:
        return 0.0
    else:
        side = 1.0 if contact > 0 else -1.0
        over = side * alpha - p.steer_limit
    torque = -side * p.stop_stiffness * over - p.stop_damping * alpha_dot
    # a stop pushes, it never pulls the wheel into the stop
    return min(torque, 0.0) if side > 0.0 else max(torque, 0.0)


# How close to a stop (rad) the steering counts as touching it when moving into it: an event
# locator reports the contact within its root tolerance, on either side of the stop.
CONTACT_TOLERANCE = 1e-8


def stop_contact(alpha: float, alpha_dot: float, p: PlantParameters) -> int:
    """The end-stop contact mode at a state: +1 upper stop, -1 lower stop, 0 free.

    Beyond a stop is contact; within :data:`CONTACT_TOLERANCE` of it, contact if the steering
    moves into the stop (so that a contact located a hair early still starts it).

    Args:
        alpha: steering angle [rad].
        alpha_dot: steering rate [rad/s].
        p: the vehicle's :class:`PlantParameters`.
    """
    for side in (1, -1):
        over = side * alpha - p.steer_limit
        if over > 0.0 or (over > -CONTACT_TOLERANCE and side * alpha_dot > 0.0):
            return side
    return 0


def stop_event_indicators(alpha: float, p: PlantParameters) -> tuple[float, float]:
    """Event indicators of the end stops [rad]: zero when the steering touches one.

    (steer_limit - alpha, alpha + steer_limit): both positive between the stops, the first
    crosses zero at the upper stop, the second at the lower.

    Args:
        alpha: steering angle [rad].
        p: the vehicle's :class:`PlantParameters`.
    """
    return p.steer_limit - alpha, alpha + p.steer_limit


def generalized_forces(
    state: list[float],
    u_drive: float,
    u_steer: float,
    p: PlantParameters,
    c: DerivedConstants,
    load_force: float = 0.0,
    contact: int | None = None,
) -> tuple[float, float]:
    """Generalized active forces (Q1 [N] along v, Q2 [N m] on alpha) for saturated voltages.

    The voltages only enter through the currents (state); they are arguments for symmetry.
    ``load_force`` is an external resistive force at R along the heading, opposing the
    motion like rolling resistance (a towed load, a brake, or on a slope m g sin(slope)
    while driving uphill); R's partial velocity along the heading is 1, so it enters Q1
    as -load_force tanh(v / rolling_smoothing).

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        load_force: resistive force at R [N] (>= 0 opposes the motion; default 0).
        contact: the end-stop contact mode (:func:`stop_torque`; None: from alpha).
    """
    alpha, v, alpha_dot = state[IALPHA], state[IV], state[IALPHA_DOT]
    omega_d, omega_s = shaft_speeds(alpha, v, alpha_dot, p)
    eps = p.friction_smoothing
    # motor shaft torques: electromagnetic - viscous - Coulomb (regularised)
    torque_d = (
        p.torque_constant_drive * state[II_DRIVE]
        - p.viscous_drive * omega_d
        - p.coulomb_drive * math.tanh(omega_d / eps)
    )
    torque_s = (
        p.torque_constant_steer * state[II_STEER]
        - p.viscous_steer * omega_s
        - p.coulomb_steer * math.tanh(omega_s / eps)
    )
    sec = 1.0 / math.cos(alpha)
    # partial velocity of the drive shaft w.r.t. v is n_d sec(alpha) / r
    q1 = torque_d * p.gear_drive * sec / p.wheel_radius
    # rolling resistance at each wheel, opposing its rolling speed (rear: ~v, front: v sec)
    rolling = p.rolling_resistance * (c.normal_rear + c.normal_front * sec)
    q1 -= rolling * math.tanh(v / p.rolling_smoothing)
    if load_force:
        q1 -= load_force * math.tanh(v / p.rolling_smoothing)
    q2 = torque_s * p.gear_steer + stop_torque(alpha, alpha_dot, p, contact)
    return q1, q2


def derivatives(
    state: list[float],
    u_drive: float,
    u_steer: float,
    p: PlantParameters,
    c: DerivedConstants,
    load_force: float = 0.0,
    contact: int | None = None,
) -> list[float]:
    """Time derivative of the state for armature voltages (u_drive, u_steer) [V].

    The voltages are saturated at +-voltage_limit here (amplifier limit).

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        load_force: resistive force at R [N] (:func:`generalized_forces`).
        contact: the end-stop contact mode (:func:`stop_torque`; None: from alpha).

    Returns:
        The 11 derivatives, in the order of the state.
    """
    x, y, theta, alpha, v, alpha_dot = state[:6]
    ud = saturate(u_drive, p.voltage_limit)
    us = saturate(u_steer, p.voltage_limit)
    ta = math.tan(alpha)
    tau = ta / p.wheelbase
    omega = v * tau  # yaw rate
    omega_d, omega_s = shaft_speeds(alpha, v, alpha_dot, p)

    m11, m12, m22 = mass_matrix(alpha, p, c)
    c1, c2 = coriolis(alpha, v, alpha_dot, p, c)
    q1, q2 = generalized_forces(state, ud, us, p, c, load_force, contact)
    r1, r2 = q1 - c1, q2 - c2
    det = m11 * m22 - m12 * m12
    v_dot = (m22 * r1 - m12 * r2) / det
    alpha_ddot = (m11 * r2 - m12 * r1) / det

    di_d = (ud - p.resistance_drive * state[II_DRIVE] - p.torque_constant_drive * omega_d) / (
        p.inductance_drive
    )
    di_s = (us - p.resistance_steer * state[II_STEER] - p.torque_constant_steer * omega_s) / (
        p.inductance_steer
    )
    rr = p.wheel_radius
    return [
        v * math.cos(theta),
        v * math.sin(theta),
        omega,
        alpha_dot,
        v_dot,
        alpha_ddot,
        di_d,
        di_s,
        (v - omega * p.rear_half_track) / rr,  # left rear wheel
        (v + omega * p.rear_half_track) / rr,  # right rear wheel
        v / (rr * math.cos(alpha)),  # front wheel
    ]


def initial_state(
    p: PlantParameters,
    x0: float = 0.0,
    y0: float = 0.0,
    theta0: float = 0.0,
    alpha0: float = 0.0,
    v0: float = 0.0,
) -> list[float]:
    """State at rest in the steering (alpha_dot = 0), zero currents, wheel angles zero.

    Args:
        p: the vehicle's :class:`PlantParameters`.
        x0: x of the guide point R [m].
        y0: y of the guide point R [m].
        theta0: heading [rad].
        alpha0: steering angle [rad].
        v0: speed of R [m/s].
    """
    return [x0, y0, theta0, alpha0, v0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def kinetic_energy(state: list[float], p: PlantParameters, c: DerivedConstants) -> float:
    """Kinetic energy T = 1/2 p'^T M p' of the whole vehicle incl. rotors [J].

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
    """
    m11, m12, m22 = mass_matrix(state[IALPHA], p, c)
    v, ad = state[IV], state[IALPHA_DOT]
    return 0.5 * (m11 * v * v + 2.0 * m12 * v * ad + m22 * ad * ad)


def stored_energy(state: list[float], p: PlantParameters, c: DerivedConstants) -> float:
    """Kinetic + magnetic (1/2 L i^2) + end-stop spring energy [J].

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
    """
    over = max(abs(state[IALPHA]) - p.steer_limit, 0.0)
    return (
        kinetic_energy(state, p, c)
        + 0.5 * p.inductance_drive * state[II_DRIVE] ** 2
        + 0.5 * p.inductance_steer * state[II_STEER] ** 2
        + 0.5 * p.stop_stiffness * over * over
    )


def power_balance(
    state: list[float],
    u_drive: float,
    u_steer: float,
    p: PlantParameters,
    c: DerivedConstants,
    load_force: float = 0.0,
) -> dict[str, float]:
    """Instantaneous powers [W] for the energy balance of the plant.

    ``electrical_in`` = ``d stored/dt`` + ``copper`` + ``friction`` (+ the end-stop damper)
    + ``load``, where ``friction`` collects viscous, Coulomb and rolling-resistance losses and
    ``load`` is the power taken by the external load force.

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        load_force: resistive force at R [N] (:func:`generalized_forces`).

    Returns:
        ``{"electrical_in", "copper", "friction", "stop_damper", "load"}`` -> power [W].
    """
    alpha, v, alpha_dot = state[IALPHA], state[IV], state[IALPHA_DOT]
    ud = saturate(u_drive, p.voltage_limit)
    us = saturate(u_steer, p.voltage_limit)
    omega_d, omega_s = shaft_speeds(alpha, v, alpha_dot, p)
    eps = p.friction_smoothing
    sec = 1.0 / math.cos(alpha)
    id_, is_ = state[II_DRIVE], state[II_STEER]
    friction = (
        p.viscous_drive * omega_d**2
        + p.coulomb_drive * math.tanh(omega_d / eps) * omega_d
        + p.viscous_steer * omega_s**2
        + p.coulomb_steer * math.tanh(omega_s / eps) * omega_s
        + p.rolling_resistance
        * (c.normal_rear + c.normal_front * sec)
        * math.tanh(v / p.rolling_smoothing)
        * v
    )
    over = abs(alpha) - p.steer_limit
    spring_and_damper = stop_torque(alpha, alpha_dot, p) * alpha_dot
    spring = (
        -p.stop_stiffness * over * (1.0 if alpha > 0 else -1.0) * alpha_dot if over > 0 else 0.0
    )
    # the stop torque's work is spring power (stored) plus damper loss; the loss is the rest
    stop_loss = -(spring_and_damper - spring)
    return {
        "electrical_in": ud * id_ + us * is_,
        "copper": p.resistance_drive * id_**2 + p.resistance_steer * is_**2,
        "friction": friction,
        "stop_damper": stop_loss,
        "load": load_force * math.tanh(v / p.rolling_smoothing) * v,
    }


def max_stable_substep(p: PlantParameters, c: DerivedConstants) -> float:
    """Largest substep [s] of the integrator used inside a communication step.

    The stiffest modes, the electrical poles R/L, are integrated exactly by
    :func:`etd_rk4_step`, so the substep is sized from the fastest of the remaining
    eigenvalues (the end-stop contact, the regularised friction slopes, the
    electro-mechanical coupling): h_sub * |lambda_max| <= 0.25, which keeps RK4 (stability
    limit 2.78) accurate to about 1e-5 relative per substep.

    Args:
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
    """
    j_drive = _drive_inertia_at_shaft(p, c)
    rates = [
        *_mechanical_rates(p, c),
        # current <-> speed coupling through kt and ke (treated explicitly)
        math.sqrt(p.torque_constant_drive**2 / (p.inductance_drive * j_drive)),
        math.sqrt(
            p.torque_constant_steer**2 * p.gear_steer**2 / (p.inductance_steer * c.steer_inertia)
        ),
    ]
    return 0.25 / max(rates)


def _drive_inertia_at_shaft(p: PlantParameters, c: DerivedConstants) -> float:
    return (c.m_rear + c.m_front) * p.wheel_radius**2 / p.gear_drive**2


def _mechanical_rates(p: PlantParameters, c: DerivedConstants) -> list[float]:
    """The plant's fastest mechanical rates [1/s]: end stop, friction ramps, viscous damping."""
    j_drive = _drive_inertia_at_shaft(p, c)
    return [
        math.sqrt(p.stop_stiffness / c.steer_inertia),
        p.stop_damping / c.steer_inertia,
        p.coulomb_steer * p.gear_steer**2 / (p.friction_smoothing * c.steer_inertia),
        p.coulomb_drive * p.gear_drive**2 / (p.friction_smoothing * c.m_rear * p.wheel_radius**2),
        p.rolling_resistance * (c.normal_rear + c.normal_front) / (p.rolling_smoothing * c.m_rear),
        p.viscous_steer * p.gear_steer**2 / c.steer_inertia,
        p.viscous_drive / j_drive,
    ]


@functools.lru_cache(maxsize=256)  # a run uses a handful of (rate, substep) pairs
def _etd_coefficients(rate: float, h: float) -> tuple[float, float, float, float, float, float]:
    """ETDRK4 weights for y' = -rate y + N over a step h (Cox & Matthews, 2002).

    Returns (e_half, q, e_full, f1, f2, f3) with z = -rate h: e_half = exp(z/2),
    q = h (exp(z/2) - 1) / z, e_full = exp(z) and f_i = h g_i(z) / z^3. For small |z| the
    closed forms of g_i lose digits to cancellation, so their Taylor series are summed
    instead (exact to rounding; at z = 0 they are the classical RK4 weights h/6, h/3, h/6).

    Args:
        rate: R/L of the armature [1/s], > 0.
        h: the step [s].
    """
    z = -rate * h
    e_half, e_full = math.exp(0.5 * z), math.exp(z)
    q = h * 0.5 if z == 0.0 else h * math.expm1(0.5 * z) / z
    if abs(z) < 0.2:
        # g_i / z^3 = sum over n >= 3 of a_n z^(n-3); 12 terms reach double precision here
        g1 = g2 = g3 = 0.0
        zk = 1.0
        for n in range(3, 15):
            fn, fn1, fn2 = math.factorial(n), math.factorial(n - 1), math.factorial(n - 2)
            g1 += (4.0 / fn - 3.0 / fn1 + 1.0 / fn2) * zk
            g2 += (2.0 / fn1 - 4.0 / fn) * zk
            g3 += (4.0 / fn - 1.0 / fn1) * zk
            zk *= z
        return e_half, q, e_full, h * g1, h * g2, h * g3
    z3 = z**3
    f1 = h * (-4.0 - z + e_full * (4.0 - 3.0 * z + z * z)) / z3
    f2 = h * 2.0 * (2.0 + z + e_full * (z - 2.0)) / z3
    f3 = h * (-4.0 - 3.0 * z - z * z + e_full * (4.0 - z)) / z3
    return e_half, q, e_full, f1, f2, f3


def etd_rk4_step(
    state: list[float],
    u_drive: float,
    u_steer: float,
    h: float,
    p: PlantParameters,
    c: DerivedConstants,
    load_force: float = 0.0,
) -> list[float]:
    """One exponential-time-differencing RK4 step (ETDRK4) of length h [s], voltages held.

    The armature equations L i' = u - R i - ke omega are split into the stiff linear part
    -(R/L) i, integrated exactly, and the rest, integrated with the fourth-order ETDRK4
    scheme of Cox and Matthews (J. Comput. Phys. 176, 2002); on every other state the
    weights reduce to classical RK4. The scheme is exact for a constant remainder, so the
    quasi-static current (u - ke omega) / R is right at any substep, and the substep only
    has to resolve the mechanical modes, not the 1 ms electrical time constant.

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        h: the step [s].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        load_force: resistive force at R [N], held over the step.
    """
    rate_d = p.resistance_drive / p.inductance_drive
    rate_s = p.resistance_steer / p.inductance_steer
    id_, is_ = II_DRIVE, II_STEER
    w_d = _etd_coefficients(rate_d, h)
    w_s = _etd_coefficients(rate_s, h)

    def rest(y: list[float]) -> list[float]:
        """The derivative without the stiff linear part -(R/L) i."""
        d = derivatives(y, u_drive, u_steer, p, c, load_force)
        d[id_] += rate_d * y[id_]
        d[is_] += rate_s * y[is_]
        return d

    half = 0.5 * h
    n1 = rest(state)
    a = [y + half * k for y, k in zip(state, n1, strict=True)]
    for i, (e_half, q, *_rest) in ((id_, w_d), (is_, w_s)):
        a[i] = e_half * state[i] + q * n1[i]
    n2 = rest(a)
    b = [y + half * k for y, k in zip(state, n2, strict=True)]
    for i, (e_half, q, *_rest) in ((id_, w_d), (is_, w_s)):
        b[i] = e_half * state[i] + q * n2[i]
    n3 = rest(b)
    cc = [y + h * k for y, k in zip(state, n3, strict=True)]
    for i, (e_half, q, *_rest) in ((id_, w_d), (is_, w_s)):
        cc[i] = e_half * a[i] + q * (2.0 * n3[i] - n1[i])
    n4 = rest(cc)
    out = [
        y + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
        for y, k1, k2, k3, k4 in zip(state, n1, n2, n3, n4, strict=True)
    ]
    for i, (_e_half, _q, e_full, f1, f2, f3) in ((id_, w_d), (is_, w_s)):
        out[i] = e_full * state[i] + f1 * n1[i] + f2 * (n2[i] + n3[i]) + f3 * n4[i]
    return out


def rk4_step(
    state: list[float],
    u_drive: float,
    u_steer: float,
    h: float,
    p: PlantParameters,
    c: DerivedConstants,
    load_force: float = 0.0,
    rates: Callable[..., list[float]] | None = None,
) -> list[float]:
    """One classical Runge-Kutta step of length h [s] with the voltages held (zero-order hold).

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        h: the step [s].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        load_force: resistive force at R [N], held over the step.
        rates: the derivative function (None: :func:`derivatives`; the quasi-static plant
            passes :func:`derivatives_quasi_static`).
    """
    f = rates or derivatives
    k1 = f(state, u_drive, u_steer, p, c, load_force)
    s2 = [s + 0.5 * h * k for s, k in zip(state, k1, strict=True)]
    k2 = f(s2, u_drive, u_steer, p, c, load_force)
    s3 = [s + 0.5 * h * k for s, k in zip(state, k2, strict=True)]
    k3 = f(s3, u_drive, u_steer, p, c, load_force)
    s4 = [s + h * k for s, k in zip(state, k3, strict=True)]
    k4 = f(s4, u_drive, u_steer, p, c, load_force)
    return [
        s + h / 6.0 * (a + 2.0 * b + 2.0 * cc + d)
        for s, a, b, cc, d in zip(state, k1, k2, k3, k4, strict=True)
    ]


def advance(
    state: list[float],
    u_drive: float,
    u_steer: float,
    step: float,
    p: PlantParameters,
    c: DerivedConstants,
    max_substep: float | None = None,
    load_force: float = 0.0,
) -> list[float]:
    """Integrate over one communication step of any length with the voltages held.

    The step is split into ``n = ceil(step / max_substep)`` equal substeps of
    :func:`etd_rk4_step` (an integer count, so the substep grid is exact).

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        step: the communication step [s], any length.
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        max_substep: largest substep [s] (None: :func:`max_stable_substep`).
        load_force: resistive force at R [N], held over the step.

    Returns:
        The state at the end of the step.
    """
    h_max = max_substep if max_substep is not None else max_stable_substep(p, c)
    n = max(1, math.ceil(step / h_max - 1e-9))
    h = step / n
    for _ in range(n):
        state = etd_rk4_step(state, u_drive, u_steer, h, p, c, load_force)
    return state


def outputs(state: list[float], p: PlantParameters) -> dict[str, float]:
    """The plant's output ports from its state (no direct feedthrough from the voltages).

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        p: the vehicle's :class:`PlantParameters`.

    Returns:
        Output port name (as in the FMU) -> value, SI units.
    """
    alpha, v, alpha_dot = state[IALPHA], state[IV], state[IALPHA_DOT]
    omega_d, omega_s = shaft_speeds(alpha, v, alpha_dot, p)
    return {
        "x": state[IX],
        "y": state[IY],
        "theta": state[ITHETA],
        "alpha": alpha,
        "v": v,
        "alpha_dot": alpha_dot,
        "yaw_rate": v * math.tan(alpha) / p.wheelbase,
        "omega_drive": omega_d,
        "omega_steer": omega_s,
        "i_drive": state[II_DRIVE],
        "i_steer": state[II_STEER],
        "beta_1": state[IB1],
        "beta_2": state[IB2],
        "beta_3": state[IB3],
    }


# --------------------------------------------------------------------------------------------
# Quasi-static armature (inductance neglected): the TricyclePlantQuasiStatic variant.
#
# With L = 0 the armature equation L i' = u - R i - ke omega becomes algebraic,
# i = (u - ke omega) / R: the current follows the voltage within a communication point
# (direct feedthrough u -> i) and is no longer a state. The current entries of the state
# vector then hold the last quasi-static currents (for outputs and energy), never integrated.


def quasi_static_currents(
    state: list[float], u_drive: float, u_steer: float, p: PlantParameters
) -> tuple[float, float]:
    """Armature currents (i_drive, i_steer) [A] with the inductances neglected.

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V] (saturated here at voltage_limit).
        u_steer: armature voltage of the steering motor [V] (saturated likewise).
        p: the vehicle's :class:`PlantParameters` (inductances unused).
    """
    omega_d, omega_s = shaft_speeds(state[IALPHA], state[IV], state[IALPHA_DOT], p)
    ud = saturate(u_drive, p.voltage_limit)
    us = saturate(u_steer, p.voltage_limit)
    return (
        (ud - p.torque_constant_drive * omega_d) / p.resistance_drive,
        (us - p.torque_constant_steer * omega_s) / p.resistance_steer,
    )


def with_quasi_static_currents(
    state: list[float], u_drive: float, u_steer: float, p: PlantParameters
) -> list[float]:
    """A copy of ``state`` whose currents are :func:`quasi_static_currents`.

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        p: the vehicle's :class:`PlantParameters`.
    """
    out = list(state)
    out[II_DRIVE], out[II_STEER] = quasi_static_currents(state, u_drive, u_steer, p)
    return out


def derivatives_quasi_static(
    state: list[float],
    u_drive: float,
    u_steer: float,
    p: PlantParameters,
    c: DerivedConstants,
    load_force: float = 0.0,
    contact: int | None = None,
) -> list[float]:
    """Time derivative of the state with quasi-static currents (the current rates are 0).

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        load_force: resistive force at R [N] (:func:`generalized_forces`).
        contact: the end-stop contact mode (:func:`stop_torque`; None: from alpha).
    """
    quasi = with_quasi_static_currents(state, u_drive, u_steer, p)
    d = derivatives(quasi, u_drive, u_steer, p, c, load_force, contact)
    d[II_DRIVE] = d[II_STEER] = 0.0
    return d


def max_stable_substep_quasi_static(p: PlantParameters, c: DerivedConstants) -> float:
    """Largest RK4 substep [s] without the electrical poles: as :func:`max_stable_substep`,
    with the current <-> speed coupling replaced by the electrical damping kt ke / (R J).

    Args:
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
    """
    j_drive = _drive_inertia_at_shaft(p, c)
    rates = [
        *_mechanical_rates(p, c),
        p.torque_constant_drive**2 / (p.resistance_drive * j_drive),
        p.torque_constant_steer**2 * p.gear_steer**2 / (p.resistance_steer * c.steer_inertia),
    ]
    return 0.25 / max(rates)


def advance_quasi_static(
    state: list[float],
    u_drive: float,
    u_steer: float,
    step: float,
    p: PlantParameters,
    c: DerivedConstants,
    max_substep: float | None = None,
    load_force: float = 0.0,
) -> list[float]:
    """Integrate one communication step with quasi-static currents and the voltages held.

    ``n = ceil(step / max_substep)`` classical RK4 substeps of
    :func:`derivatives_quasi_static`; the returned state holds the quasi-static currents of
    its end.

    Args:
        state: the state, 11 values in the order of :data:`STATE_NAMES` (SI units).
        u_drive: armature voltage of the drive motor [V].
        u_steer: armature voltage of the steering motor [V].
        step: the communication step [s], any length.
        p: the vehicle's :class:`PlantParameters`.
        c: its lumped constants, :func:`derived_constants` of ``p``.
        max_substep: largest substep [s] (None: :func:`max_stable_substep_quasi_static`).
        load_force: resistive force at R [N], held over the step.
    """
    h_max = max_substep if max_substep is not None else max_stable_substep_quasi_static(p, c)
    n = max(1, math.ceil(step / h_max - 1e-9))
    h = step / n
    for _ in range(n):
        state = rk4_step(state, u_drive, u_steer, h, p, c, load_force, derivatives_quasi_static)
    return with_quasi_static_currents(state, u_drive, u_steer, p)
