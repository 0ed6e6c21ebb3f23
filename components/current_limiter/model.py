"""Current-limiting amplifier: the equations as plain functions (no FMI).

Per motor, the amplifier passes the commanded voltage on and pulls it back in proportion to
the armature current beyond the limit::

    u = u_cmd - gain * excess(i),   excess(i) = i - limit  (i > limit)
                                               0          (|i| <= limit)
                                               i + limit  (i < -limit)

It reads the current the plant draws at the same instant, so with a quasi-static armature
(i = (u - ke omega) / R, direct feedthrough) the two close an algebraic loop. Its solution,
for a current beyond the limit, is ``i = (R i_free + gain * limit) / (R + gain)`` with
``i_free = (u_cmd - ke omega) / R`` the current without limiting: the overshoot
``i - limit = (i_free - limit) R / (R + gain)`` vanishes as the gain grows (an ideal limiter
is the limit gain -> infinity). The loop gain is ``gain / R``; above 1 a plain fixed-point
iteration of the loop diverges and Newton's method is needed.
"""

from __future__ import annotations


def excess(current: float, limit: float) -> float:
    """How far a current is beyond +-limit [A] (0 within).

    Args:
        current: the armature current [A].
        limit: the current limit [A], >= 0.
    """
    if current > limit:
        return current - limit
    if current < -limit:
        return current + limit
    return 0.0


def limited_voltage(command: float, current: float, limit: float, gain: float) -> float:
    """The amplifier's output voltage [V] for a commanded voltage and the measured current.

    Args:
        command: the commanded voltage [V].
        current: the measured armature current [A].
        limit: the current limit [A].
        gain: the limiting gain [V/A].
    """
    return command - gain * excess(current, limit)
