"""Stanley steering (Thrun et al. 2006, Hoffmann et al. 2007) for the tricycle (pure functions).

The law acts at the front axle F = R + l (cos theta, sin theta), the steered wheel's contact
point, with F's own projection on the path (arc length s_F, direction theta_F)::

    e_F       = signed distance of F from the path, positive left      [m]
    psi_F     = wrap(theta - theta_F)                                  [rad]
    alpha_ref = -psi_F - atan(k e_F / (k_soft + |v|))

clipped at +-alpha_max (signs for e > 0 left and alpha > 0 turning left; Hoffmann writes
delta = psi + atan(k e / (k_soft + v)) with psi = theta_path - theta and e to the right).
The front wheel rolls along theta + alpha, so with ideal steering e_F' = (v / cos alpha)
sin(-atan(k e_F / (k_soft + v))), i.e. e_F' ~ -k e_F for small errors (k_soft << v): the
front axle converges exponentially at the rate k, whatever the curvature. The guide point R
then runs inside a curve by l^2 / (2 R_c) (for a circle of radius R_c >> l): what Stanley
tracks is the front axle, not R.
"""

from __future__ import annotations

import math


def front_axle(x: float, y: float, theta: float, wheelbase: float) -> tuple[float, float]:
    """The front-axle point F = R + l (cos theta, sin theta) [m].

    Args:
        x: x of R [m].
        y: y of R [m].
        theta: heading [rad].
        wheelbase: l [m].
    """
    return x + wheelbase * math.cos(theta), y + wheelbase * math.sin(theta)


def stanley_steering(
    front_error: float, heading_error: float, v: float, gain: float, softening: float
) -> float:
    """alpha = -psi_F - atan(k e_F / (k_soft + |v|)) [rad] (unclipped).

    Args:
        front_error: e_F, F's signed distance from the path, positive left [m].
        heading_error: psi_F = theta - theta_F, wrapped [rad].
        v: speed of R [m/s].
        gain: k [1/s].
        softening: k_soft [m/s], > 0 (keeps the law finite at standstill).
    """
    return -heading_error - math.atan(gain * front_error / (softening + abs(v)))
