"""Motor-control loops of the paper's section III.1 (pure functions, discrete time).

Each motor has the acceleration-feedback velocity loop of eq. (7)::

    u(t) = kv ka integral(Omega_ref - Omega) dt + ka (Omega(0) - Omega)

an I-P controller: integral action on the error, proportional action on -Omega only, so no
acceleration sensor is needed. With ka large the loop follows the reference model, eq. (8)::

    Omega*' + kv Omega* = kv Omega_ref

The steering-angle loop, eq. (10), commands the steering motor's velocity loop::

    Omega_ref,steer = n_s kp (alpha_ref - alpha)        (alpha' = Omega_steer / n_s)

and follows eq. (11) (alpha'' + kv alpha' + kv kp alpha = kv kp alpha_ref), close to the
first-order reference, eq. (9): alpha*' + kp alpha* = kp alpha_ref.

The drive loop holds the commanded speed v_ref of the guide point R; the front wheel drives,
so its motor must turn at Omega_ref,drive = n_d v_ref / (r cos(alpha)).

Discrete time at the controller's step h (its communication step): the integral is the
forward rectangle rule, the reference models use the exact solution for a held input.
Saturation: the voltage is clipped at +-u_max. Anti-windup: before each step's error is
integrated, the integral is moved back to where eq. (7) gives the clipped voltage actually
applied (back-calculation onto the limit, i.e. eq. (7) in incremental form with a clipped
output). No surplus is stored, so the loop leaves the limit as soon as the error turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class VelocityLoop:
    """State of one acceleration-feedback velocity loop, eq. (7).

    ``integral`` is integral(Omega_ref - Omega) dt [rad]; ``omega_initial`` is Omega(0) [rad/s].
    """

    integral: float = 0.0
    omega_initial: float = 0.0

    def voltage(self, omega: float, ka: float, kv: float) -> float:
        """Unclipped control voltage of eq. (7) [V] for the measured shaft speed [rad/s].

        Args:
            omega: measured shaft speed Omega [rad/s].
            ka: acceleration-loop gain [V s/rad].
            kv: velocity-loop gain [1/s].
        """
        return ka * (kv * self.integral + self.omega_initial - omega)

    def update(
        self, omega_ref: float, omega: float, ka: float, kv: float, u_max: float, h: float
    ) -> None:
        """Advance the integral over one step h [s] with anti-windup clamping.

        Args:
            omega_ref: speed reference Omega_ref held over the step [rad/s].
            omega: measured shaft speed at the start of the step [rad/s].
            ka: acceleration-loop gain [V s/rad].
            kv: velocity-loop gain [1/s].
            u_max: voltage limit [V]; the integral is first moved back so that eq. (7)
                gives the voltage actually applied (+-u_max when clipped), then integrated.
            h: the step [s].
        """
        u = self.voltage(omega, ka, kv)
        if abs(u) > u_max:
            # Anti-windup: put the integral where eq. (7) gives the clipped voltage that is
            # being applied, before adding this step's error. This is eq. (7) in incremental
            # form, u_next = clip(u) + ka kv h e - ka dOmega: the output stays on the limit
            # under sustained saturation (whatever speed the next output is computed from)
            # and leaves it as soon as the error turns.
            self.integral = (math.copysign(u_max, u) / ka - self.omega_initial + omega) / kv
        self.integral += h * (omega_ref - omega)


def clip(value: float, limit: float) -> float:
    """Clip to +-limit.

    Args:
        value: the number to clip.
        limit: the bound, > 0.
    """
    return limit if value > limit else (-limit if value < -limit else value)


def steering_velocity_reference(
    alpha_ref: float, alpha: float, kp: float, gear_steer: float
) -> float:
    """Eq. (10): steering motor speed reference Omega_ref = n kp (alpha_ref - alpha) [rad/s].

    Args:
        alpha_ref: steering angle command [rad].
        alpha: measured steering angle [rad].
        kp: steering-angle gain [1/s].
        gear_steer: steering gear ratio n_s.
    """
    return gear_steer * kp * (alpha_ref - alpha)


def drive_velocity_reference(
    v_ref: float, alpha: float, wheel_radius: float, gear_drive: float
) -> float:
    """Drive motor speed [rad/s] that gives speed v_ref [m/s] at R for steering angle alpha.

    Args:
        v_ref: speed command for the guide point R [m/s].
        alpha: steering angle [rad] (the front wheel rolls at v / cos(alpha)).
        wheel_radius: wheel radius r [m].
        gear_drive: drive gear ratio n_d.
    """
    return gear_drive * v_ref / (wheel_radius * math.cos(alpha))


def first_order_step(y: float, target: float, rate: float, h: float) -> float:
    """Exact step of y' = rate (target - y) over h with the target held (eqs. (8), (9)).

    Args:
        y: value at the start of the step.
        target: the input held over the step.
        rate: the pole magnitude [1/s] (kv for eq. (8), kp for eq. (9)).
        h: the step [s].
    """
    return target + (y - target) * math.exp(-rate * h)


def velocity_loop_closed_form(t: float, step: float, kv: float, accel_pole: float) -> float:
    """Step response of eq. (7) around a plant Omega' = b u (no friction, no inductance).

    The closed loop is Omega'' + p Omega' + p kv Omega = p kv Omega_ref with p = b ka, started
    at rest with u(0) = 0. For p -> infinity it tends to eq. (8). Used by tests and docs.

    Args:
        t: time since the step [s].
        step: height of the step of Omega_ref [rad/s].
        kv: velocity-loop gain [1/s].
        accel_pole: p = b ka [1/s]; must exceed 4 kv (overdamped).
    """
    p = accel_pole
    disc = p * p - 4.0 * p * kv
    if disc <= 0.0:
        raise ValueError("accel_pole must exceed 4 kv for the overdamped form used here")
    s1 = (-p + math.sqrt(disc)) / 2.0
    s2 = (-p - math.sqrt(disc)) / 2.0
    # Omega = step (1 + A e^{s1 t} + B e^{s2 t}), Omega(0) = 0, Omega'(0) = 0
    a = s2 / (s1 - s2)
    b = -s1 / (s1 - s2)
    return step * (1.0 + a * math.exp(s1 * t) + b * math.exp(s2 * t))
