"""Path-error controller of the paper's section III.2 (pure functions).

Errors in the frame of the reference path, eq. (4)::

    [e_x, e_y]^T = Rot(-theta_r) [x - x_r, y - y_r]^T,   e_theta = theta - theta_r

For a straight reference line through (x_r, y_r) with heading theta_r, the reference point is
the projection of R on the line, so e_x is the along-track offset from the line's origin
point and e_y the signed cross-track error (positive to the left of the direction of travel).

Error dynamics, eqs. (5)-(6) with the curvature k_r = 0 of a straight line::

    e_y' = v sin(e_theta),   e_theta' = v tan(alpha) / l   =>   e_y'' ~ (v^2 / l) alpha

Reference dynamics, eq. (12): e_y''' + kp e_y'' + k1 e_y' + k0 e_y = 0 (stable iff kp k1 > k0),
and the control law, eq. (13) with the wheelbase l restored::

    alpha_ref = l / (kp v^2) (-k1 e_y' - k0 e_y)

The paper's example is a triple pole at -k: kp = 3k, k1 = 3k^2, k0 = k^3. The law divides by
v^2, so the speed used in it is bounded below by ``v_min`` (guard near standstill), and the
command is clipped to +-``alpha_max``.

Large errors: written as ``-k1 (e_y' - e_y'_des)`` with the cross-track rate it asks for,
``e_y'_des = -(k0 / k1) e_y``, the law (13) demands an approach faster than the vehicle can
drive once |e_y| > (k1 / k0) v; with the command clipped it then turns in circles for ever
(1 m off the line at the paper's speed). ``e_y'_des`` is therefore bounded by
``v sin(approach_angle)``: far from the line the vehicle heads for it at that angle, and near it
(|e_y| <= (k1 / k0) v sin(approach_angle), 0.43 m in the paper's case) the law is eq. (13)
unchanged.

Curved paths (``paths.py``; the paper only treats the line): the reference point is the
projection of R on the path, eq. (6) reads e_theta' = v (tan(alpha) / l - k_r(s)), and the
steering feed-forward atan(l k_r) is added to eq. (13) (:func:`curvature_feed_forward`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# Largest commanded approach angle to the line [rad] (see the module docstring): 60 degrees.
APPROACH_ANGLE = math.pi / 3.0


@dataclass(frozen=True)
class PathGains:
    """Gains of eq. (12): kp [1/s], k1 [1/s^2], k0 [1/s^3]."""

    kp: float
    k1: float
    k0: float

    @classmethod
    def triple_pole(cls, k: float) -> PathGains:
        """The paper's choice: all three poles of eq. (12) at -k [1/s].

        Args:
            k: the pole magnitude [1/s], > 0; gives kp = 3k, k1 = 3k^2, k0 = k^3.
        """
        return cls(kp=3.0 * k, k1=3.0 * k * k, k0=k**3)

    def is_stable(self) -> bool:
        """Routh-Hurwitz for the cubic of eq. (12)."""
        return self.kp > 0.0 and self.k1 > 0.0 and self.k0 > 0.0 and self.kp * self.k1 > self.k0


def wrap_angle(angle: float) -> float:
    """Wrap to [-pi, pi).

    Args:
        angle: any angle [rad].
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def line_errors(
    x: float, y: float, theta: float, line_x: float, line_y: float, line_heading: float
) -> tuple[float, float, float]:
    """Eq. (4) for a straight line: (e_x [m], e_y [m], e_theta [rad], wrapped).

    Args:
        x: x of the guide point R [m].
        y: y of the guide point R [m].
        theta: heading of the vehicle [rad].
        line_x: x of a point on the line [m] (e_x is measured from it).
        line_y: y of that point [m].
        line_heading: heading theta_r of the line [rad]; e_y > 0 left of it.
    """
    c, s = math.cos(line_heading), math.sin(line_heading)
    dx, dy = x - line_x, y - line_y
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(theta - line_heading)


def cross_track_rate(v: float, e_theta: float) -> float:
    """e_y' = v sin(e_theta) [m/s] (eq. (5) before linearisation).

    Args:
        v: speed of the guide point R [m/s].
        e_theta: heading error [rad].
    """
    return v * math.sin(e_theta)


def steering_command(
    e_y: float,
    e_y_dot: float,
    v: float,
    gains: PathGains,
    wheelbase: float,
    v_min: float,
    alpha_max: float,
    approach_angle: float = APPROACH_ANGLE,
    feed_forward: float = 0.0,
) -> float:
    """Eq. (13) with the wheelbase restored, guarded near standstill and clipped [rad].

    The cross-track rate the law asks for, -(k0 / k1) e_y, is bounded by
    v sin(approach_angle) (v guarded as in the divisor), so that a large e_y makes the vehicle
    approach the line at that angle instead of circling; for small e_y this is eq. (13).

    Args:
        e_y: cross-track error [m].
        e_y_dot: its rate v sin(e_theta) [m/s] (:func:`cross_track_rate`).
        v: measured speed of R [m/s]; the divisor uses max(|v|, v_min).
        gains: kp, k1, k0 of eq. (12) (:class:`PathGains`).
        wheelbase: the vehicle's wheelbase l [m].
        v_min: speed floor of the divisor [m/s] (standstill guard).
        alpha_max: the command is clipped at +-alpha_max [rad].
        approach_angle: largest approach angle to the line asked for [rad].
        feed_forward: steering angle added before clipping [rad]; on a curved path
            atan(l k_r) (:func:`curvature_feed_forward`), 0 on the line.
    """
    v_eff = max(abs(v), v_min)
    pull = gains.k0 * e_y  # k1 times the cross-track rate asked for, -k1 e_y'_des
    limit = gains.k1 * v_eff * math.sin(approach_angle)
    if abs(pull) > limit:
        pull = math.copysign(limit, pull)
    alpha_ref = wheelbase / (gains.kp * v_eff * v_eff) * (-gains.k1 * e_y_dot - pull)
    if feed_forward:  # (skipped at 0 so that the line's command is bit for bit eq. (13))
        alpha_ref += feed_forward
    return max(-alpha_max, min(alpha_max, alpha_ref))


def curvature_feed_forward(curvature: float, wheelbase: float) -> float:
    """Steering angle that drives R along a curve of curvature k_r: atan(l k_r) [rad].

    It makes e_theta' = v (tan(alpha) / l - k_r) of eq. (6) vanish on the path, so eq. (13)
    only corrects the errors.

    Args:
        curvature: path curvature k_r at the projection of R [1/m], > 0 turning left.
        wheelbase: the vehicle's wheelbase l [m].
    """
    return math.atan(wheelbase * curvature)


def triple_pole_solution(
    t: float, k: float, e_y0: float, e_y_dot0: float, e_y_ddot0: float = 0.0
) -> float:
    """Analytic solution of eq. (12) with a triple pole at -k [m].

    e_y(t) = (c0 + c1 t + c2 t^2) exp(-k t), c0 = e_y0, c1 = e_y'0 + k c0,
    c2 = (e_y''0 + 2 k e_y'0 + k^2 c0) / 2.

    Args:
        t: time since the start [s].
        k: the pole magnitude [1/s].
        e_y0: cross-track error at the start [m].
        e_y_dot0: its rate at the start [m/s].
        e_y_ddot0: its second derivative at the start [m/s^2], (v^2 / l) tan(alpha0)
            cos(e_theta0).
    """
    c0 = e_y0
    c1 = e_y_dot0 + k * c0
    c2 = 0.5 * (e_y_ddot0 + 2.0 * k * e_y_dot0 + k * k * c0)
    return (c0 + c1 * t + c2 * t * t) * math.exp(-k * t)
