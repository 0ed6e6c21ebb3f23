"""FMU slave class of the path-error controller: maps FMI variables to ``model.py``."""

from __future__ import annotations

import math
from typing import Any

from ..fmi_support import ComponentSlave, Port, with_nominals
from . import model, paths, tracking

PORTS: tuple[Port, ...] = (
    *tracking.INPUT_PORTS,
    *tracking.output_ports(
        "steering command: eq. (13) plus atan(l k_r) on curved paths, guarded near standstill "
        "and clipped at alpha_max"
    ),
    Port("k", "parameter", "1/s", "triple pole of eq. (12) at -k (gain_mode 0)", 1.0, min=0.0),
    Port("l", "parameter", "m", "wheelbase l used in eq. (13)", 0.16, min=0.0, tunable=True),
    Port("v_cruise", "parameter", "m/s", "commanded speed v_ref", 0.167, tunable=True),
    Port("line_x", "parameter", "m", "x of a point on the reference line", 0.0),
    Port("line_y", "parameter", "m", "y of a point on the reference line", 0.0),
    Port("line_heading", "parameter", "rad", "heading theta_r of the reference line", 0.0),
    Port(
        "gain_mode",
        "parameter",
        "",
        "0 = kp, k1, k0 from the triple pole k; 1 = kp, k1, k0 as given",
        0,
        min=0,
        max=1,
        integer=True,
    ),
    Port("kp", "parameter", "1/s", "kp of eq. (12) (gain_mode 1; equals the steering kp)", 3.0),
    Port("k1", "parameter", "1/s2", "k1 of eq. (12) (gain_mode 1)", 3.0),
    Port("k0", "parameter", "1/s3", "k0 of eq. (12) (gain_mode 1)", 1.0),
    Port(
        "v_min",
        "parameter",
        "m/s",
        "speed floor in eq. (13) (standstill guard)",
        0.05,
        min=0.0,
        tunable=True,
    ),
    Port(
        "alpha_max",
        "parameter",
        "rad",
        "steering command limit",
        0.5,
        min=0.0,
        max=1.4,
        tunable=True,
    ),
    Port(
        "approach_angle",
        "parameter",
        "rad",
        "largest approach angle to the line commanded for large e_y (eq. (13) near the line)",
        model.APPROACH_ANGLE,
        min=0.0,
        max=math.pi / 2.0,
        tunable=True,
    ),
    *tracking.PATH_PORTS,
)
PORTS = with_nominals(PORTS)  # nominal magnitudes of the signals (component_core)


class PathController(ComponentSlave):
    """Path-error control of eqs. (4)-(13): the paper's straight line, or a curved path."""

    PORTS = PORTS
    MODEL_DESCRIPTION = (
        "Petrov (IECON'91) path-error controller: errors of eq. (4) to a straight line (or a "
        "circle, figure-eight, waypoint spline), steering law (13) with reference dynamics "
        "(12) plus curvature feed-forward"
    )
    DEFAULT_STOP_TIME = 20.0
    DEFAULT_STEP = 1e-2

    def _check_tunable(self) -> None:
        self._require_positive("l", "v_min", "alpha_max")
        if not 0.0 < self.approach_angle < math.pi / 2.0:
            raise ValueError(
                f"PathController: parameter approach_angle = {self.approach_angle!r}: must be "
                "between 0 and pi/2 rad (at pi/2 a large offset makes the vehicle circle)"
            )

    def _setup(self) -> None:
        self._check_tunable()
        if self.gain_mode == 0:
            if not self.k > 0.0:
                raise ValueError(f"PathController: parameter k = {self.k!r}: must be > 0")
            self._gains = model.PathGains.triple_pole(self.k)
        elif self.gain_mode == 1:
            self._gains = model.PathGains(self.kp, self.k1, self.k0)
            if not self._gains.is_stable():
                raise ValueError(
                    f"PathController: parameters kp = {self.kp!r}, k1 = {self.k1!r}, k0 = "
                    f"{self.k0!r}: eq. (12) needs kp, k1, k0 > 0 and kp k1 > k0"
                )
        else:
            raise ValueError(
                f"PathController: parameter gain_mode = {self.gain_mode!r}: must be 0 or 1"
            )
        self._path = tracking.make_path("PathController", self)
        self._tracker = tracking.Tracker(self._path)
        self._located: tuple[tuple[float, ...], paths.PathPoint] | None = None

    def _locate(self) -> paths.PathPoint | None:
        """Projection of the current (x, y) on a curved path (None on the line: closed form)."""
        if isinstance(self._path, paths.Line):
            return None
        # a pure function of the inputs and the committed arc length (which is in the key),
        # so that setting an input back restores the outputs bit for bit
        key = (self.x, self.y, self.theta, self._tracker.s)
        if self._located is None or self._located[0] != key:
            self._located = (key, self._tracker.locate(*key[:3]))
        return self._located[1]

    def _compute_outputs(self) -> dict[str, float]:
        point = self._locate()
        if point is None:  # the paper's line: eq. (4) in closed form
            e_x, e_y, e_theta = model.line_errors(
                self.x, self.y, self.theta, self.line_x, self.line_y, self.line_heading
            )
            e_y_dot = model.cross_track_rate(self.v, e_theta)
            feed_forward = 0.0
            v_ref = self.v_cruise
        else:
            e_x, e_y, e_theta, e_y_dot = tracking.path_errors(
                self._path, point, self.x, self.y, self.theta, self.v
            )
            feed_forward = model.curvature_feed_forward(point.k, self.l)
            v_ref = paths.stop_speed(self._path, point.s, self.v_cruise, self.stop_deceleration)
        alpha_ref = model.steering_command(
            e_y,
            e_y_dot,
            self.v,
            self._gains,
            self.l,
            self.v_min,
            self.alpha_max,
            self.approach_angle,
            feed_forward,
        )
        return {
            "alpha_ref": alpha_ref,
            "v_ref": v_ref,
            "e_x": e_x,
            "e_y": e_y,
            "e_theta": e_theta,
            "e_y_dot": e_y_dot,
        }

    def _step(self, current_time: float, step_size: float) -> None:
        # the law is static; on a curved path the projection at this communication point is
        # kept, so that the next one searches near it (no jump between branches)
        point = self._locate()
        if point is not None:
            self._tracker.commit(point)

    def _internal_state(self) -> dict[str, Any]:
        return {"tracker": self._tracker.state()}

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        self._setup()
        self._tracker.restore(state["tracker"])
