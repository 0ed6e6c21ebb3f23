"""Pure-pursuit steering (Coulter 1992) for the tricycle, guide point R (pure functions).

The vehicle steers R onto the circle through R, tangent to its heading, that passes through a
goal point G on the path a lookahead distance L_d ahead::

    L_d   = max(lookahead_min, lookahead_time |v|)
    G     = path point at s_R + L_d           (s_R: arc length of R's projection)
    (g_x, g_y) = Rot(-theta) (G - R)          (G in the vehicle frame: g_x ahead, g_y left)
    kappa = 2 g_y / (g_x^2 + g_y^2)           (curvature of that circle)
    alpha_ref = atan(l kappa)                 (tricycle kinematics: theta' = v tan(alpha) / l)

clipped at +-alpha_max. Coulter places G at the Euclidean distance L_d from R; here it is L_d
along the path from R's projection, which is the same when |e_y| << L_d and stays defined far
from the path. Linearized on a straight line with ideal steering (e_y' = v e_theta,
g_y = -e_y - L_d e_theta): e_y'' + (2 v / L_d) e_y' + (2 v^2 / L_d^2) e_y = 0, i.e.
omega_n = sqrt(2) v / L_d and damping 1/sqrt(2); on a circle of radius R_c the vehicle cuts
inside by about L_d^2 / (2 R_c) (the chord of the goal circle), the method's known bias.
"""

from __future__ import annotations

import math


def lookahead_distance(v: float, lookahead_min: float, lookahead_time: float) -> float:
    """L_d = max(lookahead_min, lookahead_time |v|) [m].

    Args:
        v: speed of R [m/s].
        lookahead_min: smallest lookahead [m], > 0.
        lookahead_time: lookahead per unit speed [s].
    """
    return max(lookahead_min, lookahead_time * abs(v))


def pursuit_curvature(x: float, y: float, theta: float, goal_x: float, goal_y: float) -> float:
    """kappa = 2 g_y / |G - R|^2 [1/m]: the circle from R, tangent to the heading, through G.

    Args:
        x: x of R [m].
        y: y of R [m].
        theta: heading [rad].
        goal_x: x of the goal point G [m].
        goal_y: y of G [m].
    """
    dx, dy = goal_x - x, goal_y - y
    g_y = -math.sin(theta) * dx + math.cos(theta) * dy
    return 2.0 * g_y / (dx * dx + dy * dy)


def pursuit_steering(curvature: float, wheelbase: float) -> float:
    """alpha = atan(l kappa) [rad] (unclipped).

    Args:
        curvature: kappa [1/m].
        wheelbase: l [m].
    """
    return math.atan(wheelbase * curvature)
