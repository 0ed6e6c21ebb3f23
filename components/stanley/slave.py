"""FMU slave class of the Stanley follower: maps FMI variables to ``model.py``."""

from __future__ import annotations

from ..fmi_support import Port, with_nominals
from ..path_controller import model as path_model
from ..path_controller import paths, tracking
from . import model

PORTS: tuple[Port, ...] = (
    *tracking.INPUT_PORTS,
    *tracking.output_ports(
        "steering command -psi_F - atan(k e_F / (k_soft + |v|)) from the front axle's errors, "
        "clipped at alpha_max"
    ),
    *tracking.FOLLOWER_PORTS,
    Port("k_stanley", "parameter", "1/s", "gain k on the front-axle cross-track error", 1.0),
    Port(
        "k_soft",
        "parameter",
        "m/s",
        "softening speed k_soft in atan(k e_F / (k_soft + |v|))",
        0.05,
        min=0.0,
    ),
    *tracking.PATH_PORTS,
)
PORTS = with_nominals(PORTS)  # nominal magnitudes of the signals (component_core)


class Stanley(tracking.PathFollower):
    """Stanley law on the front-axle cross-track error (PathController's ports)."""

    PORTS = PORTS
    MODEL_DESCRIPTION = (
        "Stanley path follower (Thrun et al. 2006) on the front-axle cross-track error, for the "
        "tricycle of Petrov (IECON'91), with the ports of PathController"
    )

    def _check_gains(self) -> None:
        if not self.k_stanley > 0.0:
            raise ValueError(f"Stanley: parameter k_stanley = {self.k_stanley!r}: must be > 0")
        if not self.k_soft > 0.0:
            raise ValueError(f"Stanley: parameter k_soft = {self.k_soft!r}: must be > 0")

    def _points(self) -> dict[str, tuple[float, float, float]]:
        front = model.front_axle(self.x, self.y, self.theta, self.l)
        return {"rear": (self.x, self.y, self.theta), "front": (*front, self.theta)}

    def _steering(self, rear: paths.PathPoint, e_y: float, e_theta: float) -> float:
        fx, fy, theta = self._points()["front"]
        front = self._locate("front", (fx, fy, theta))
        e_front = paths.lateral_error(front, fx, fy)
        psi = path_model.wrap_angle(theta - front.theta)
        return model.stanley_steering(e_front, psi, self.v, self.k_stanley, self.k_soft)
