"""Plain PI velocity loops, the alternative to the paper's acceleration feedback (pure functions).

For each motor, instead of eq. (7)::

    u = Kp (Omega_ref - Omega) + Ki integral(Omega_ref - Omega) dt,  clipped at +-u_max

Tuning (``gain_mode`` 0): pole-zero cancellation on the nominal motor. A DC motor with
inductance neglected is Omega' = b u - a Omega (+ load), with b = kt / (R J) [rad/(s^2 V)]
and a = (kt ke / R + b_visc) / J [1/s] for the inertia J it drives. Choosing
Ki / Kp = a cancels the motor pole, the open loop becomes b Kp / s and the closed loop
Omega / Omega_ref = kv / (s + kv) with

    Kp = kv / b,   Ki = kv a / b,

exactly the reference model of eq. (8) that the acceleration-feedback loop only approaches
for b ka >> kv: the same nominal bandwidth kv. What differs is the loop gain: here b Kp = kv
(30 1/s) at every frequency above a, there b ka (~280 1/s) in the acceleration loop, so a
change of b (inertia, load) or a disturbance torque moves this loop about ten times more.
The integral's time constant Kp / Ki = 1 / a (~10 s for the drive) makes the rejection of a
constant load slow: that is the price of the cancellation (the cancelled pole stays in the
load-to-speed response).

``gain_mode`` 1 takes Kp and Ki as given; Kp = ka, Ki = ka kv gives the loop gain of eq. (7)
(the same characteristic polynomial), with a zero at -kv instead of eq. (7)'s reference model.

Discrete time at the controller's step h: forward rectangle rule. Anti-windup by conditional
integration: while the output is clipped and the error pushes further into the limit, the
integral is held, and Ki * integral is kept within +-u_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class PIGains:
    """Kp [V s/rad] and Ki [V/rad] of one PI velocity loop."""

    kp: float
    ki: float

    @classmethod
    def cancellation(cls, kv: float, accel_per_volt: float, damping: float) -> PIGains:
        """Pole-zero cancellation: Kp = kv / b, Ki = kv a / b (closed loop kv / (s + kv)).

        Args:
            kv: closed-loop bandwidth [1/s] (as kv of eq. (8)).
            accel_per_volt: b = kt / (R J) of the nominal motor [rad/(s^2 V)], > 0.
            damping: a = (kt ke / R + b_visc) / J of the nominal motor [1/s], >= 0.
        """
        return cls(kp=kv / accel_per_volt, ki=kv * damping / accel_per_volt)


@dataclass
class PIVelocityLoop:
    """State of one PI velocity loop: ``integral`` = integral(Omega_ref - Omega) dt [rad]."""

    integral: float = 0.0

    def voltage(self, omega_ref: float, omega: float, gains: PIGains) -> float:
        """Unclipped voltage Kp e + Ki integral [V], e = Omega_ref - Omega.

        Args:
            omega_ref: speed reference [rad/s].
            omega: measured shaft speed [rad/s].
            gains: Kp, Ki.
        """
        return gains.kp * (omega_ref - omega) + gains.ki * self.integral

    def update(
        self, omega_ref: float, omega: float, gains: PIGains, u_max: float, h: float
    ) -> None:
        """Advance the integral over one step h [s] (conditional integration).

        Args:
            omega_ref: speed reference held over the step [rad/s].
            omega: measured shaft speed at the start of the step [rad/s].
            gains: Kp, Ki.
            u_max: voltage limit [V].
            h: the step [s].
        """
        error = omega_ref - omega
        u = self.voltage(omega_ref, omega, gains)
        if abs(u) > u_max and error * u > 0.0:
            return  # clipped, and the error would push further into the limit: hold
        self.integral += h * error
        if gains.ki > 0.0 and abs(gains.ki * self.integral) > u_max:
            self.integral = math.copysign(u_max / gains.ki, self.integral)
