"""FMU slave class of the pure-pursuit follower: maps FMI variables to ``model.py``."""

from __future__ import annotations

from ..fmi_support import Port, with_nominals
from ..path_controller import paths, tracking
from . import model

PORTS: tuple[Port, ...] = (
    *tracking.INPUT_PORTS,
    *tracking.output_ports(
        "steering command atan(l kappa), kappa = 2 g_y / |G - R|^2 to the goal point G, "
        "clipped at alpha_max"
    ),
    *tracking.FOLLOWER_PORTS,
    Port(
        "lookahead_min",
        "parameter",
        "m",
        "smallest lookahead distance L_d along the path",
        0.15,
        min=0.0,
    ),
    Port(
        "lookahead_time",
        "parameter",
        "s",
        "lookahead per unit speed: L_d = max(lookahead_min, lookahead_time |v|)",
        1.5,
        min=0.0,
    ),
    *tracking.PATH_PORTS,
)
PORTS = with_nominals(PORTS)  # nominal magnitudes of the signals (component_core)


class PurePursuit(tracking.PathFollower):
    """Pure pursuit of a goal point L_d ahead on the path (PathController's ports)."""

    PORTS = PORTS
    MODEL_DESCRIPTION = (
        "Pure-pursuit path follower (Coulter 1992) for the tricycle of Petrov (IECON'91), with "
        "the ports of PathController: line, circle, figure-eight or waypoint spline"
    )

    def _check_gains(self) -> None:
        self._require_positive("lookahead_min")
        self._require_nonnegative("lookahead_time")

    def _steering(self, rear: paths.PathPoint, e_y: float, e_theta: float) -> float:
        ahead = model.lookahead_distance(self.v, self.lookahead_min, self.lookahead_time)
        goal = self._path.point(rear.s + ahead)
        curvature = model.pursuit_curvature(self.x, self.y, self.theta, goal.x, goal.y)
        return model.pursuit_steering(curvature, self.l)
