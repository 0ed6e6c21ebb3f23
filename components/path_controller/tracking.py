"""What the three path-following FMUs share: the path parameters and the projection state.

``PathController``, ``PurePursuit`` and ``Stanley`` have the same ports and describe their
path with the same parameters (:data:`PATH_PORTS`), so any of them can replace another in a
scenario without changing the path. :class:`Tracker` keeps the arc length of the last
projection as controller state (saved with the FMU state) and projects the next point
locally around it (``paths.Path.project``).

The ``PurePursuit`` and ``Stanley`` FMUs bundle this sub-package (``path_controller``) next to
their own, under their own unique bundle name (``wmr_cosim.build``: ``SHARED_PACKAGES``).
"""

from __future__ import annotations

import math
from typing import Any

from ..fmi_support import ComponentSlave, Port
from . import model, paths

#: The inputs of every path-following FMU (SI units).
INPUT_PORTS: tuple[Port, ...] = (
    Port("x", "input", "m", "x position of the guide point R"),
    Port("y", "input", "m", "y position of the guide point R"),
    Port("theta", "input", "rad", "heading of the vehicle"),
    Port("v", "input", "m/s", "measured speed of R"),
)


def output_ports(steering: str) -> tuple[Port, ...]:
    """The outputs of every path-following FMU; ``steering`` describes alpha_ref.

    Every output may depend on the pose: on a curved path the reference point, its heading
    and the distance left to the end all follow the projection of (x, y).

    Args:
        steering: the description of ``alpha_ref`` (which law computes it).
    """
    return (
        Port("alpha_ref", "output", "rad", steering, depends_on=("x", "y", "theta", "v")),
        Port(
            "v_ref",
            "output",
            "m/s",
            "speed command: v_cruise, braking to 0 at the end of an open path",
            depends_on=("x", "y"),
        ),
        Port(
            "e_x",
            "output",
            "m",
            "along-track coordinate: arc length s of R's projection (line: eq. (4) e_x from "
            "(line_x, line_y))",
            depends_on=("x", "y"),
        ),
        Port(
            "e_y",
            "output",
            "m",
            "cross-track error of eq. (4) of R to the path, positive left",
            depends_on=("x", "y"),
        ),
        Port(
            "e_theta",
            "output",
            "rad",
            "heading error of eq. (4) to the path direction at R's projection, wrapped to "
            "[-pi, pi)",
            depends_on=("x", "y", "theta"),
        ),
        Port(
            "e_y_dot",
            "output",
            "m/s",
            "cross-track error rate v sin(e_theta)",
            depends_on=("x", "y", "theta", "v"),
        ),
    )


#: Path parameters beyond the line's (line_x, line_y, line_heading), same in all three FMUs.
PATH_PORTS: tuple[Port, ...] = (
    Port(
        "path_type",
        "parameter",
        "",
        "0 = straight line (paper), 1 = circle, 2 = figure-eight (lemniscate of Bernoulli), "
        "3 = spline through waypoints",
        0,
        min=0,
        max=3,
        integer=True,
    ),
    Port("center_x", "parameter", "m", "x of the circle's or figure-eight's centre", 0.0),
    Port("center_y", "parameter", "m", "y of the circle's or figure-eight's centre", 1.0),
    Port("radius", "parameter", "m", "radius of the circle", 1.0, min=0.0),
    Port(
        "direction",
        "parameter",
        "",
        "circle: 1 counter-clockwise, -1 clockwise; figure-eight: 1 right lobe "
        "counter-clockwise, -1 its mirror image",
        1,
        min=-1,
        max=1,
        integer=True,
    ),
    Port("lemniscate_a", "parameter", "m", "half-width a of the figure-eight", 2.0, min=0.0),
    Port(
        "waypoints",
        "parameter",
        "",
        "spline waypoints inline, 'x1 y1; x2 y2; ...' in m (used if not empty)",
        "",
        string=True,
    ),
    Port(
        "waypoints_file",
        "parameter",
        "",
        "spline waypoints file, one 'x,y' line per point in m (absolute path, or relative to "
        "the importer's working directory; scenario files resolve it to their folder)",
        "",
        string=True,
    ),
    Port(
        "stop_deceleration",
        "parameter",
        "m/s2",
        "braking deceleration to stop at the end of an open path",
        0.05,
        min=0.0,
    ),
)

#: Names of all path-describing parameters (line included), for :func:`make_path`.
PATH_PARAMETER_NAMES = (
    "path_type",
    "line_x",
    "line_y",
    "line_heading",
    "center_x",
    "center_y",
    "radius",
    "direction",
    "lemniscate_a",
    "waypoints",
    "waypoints_file",
)


def make_path(owner: str, values: Any) -> paths.Path:
    """The path described by a slave's parameters, with errors naming the FMU.

    Args:
        owner: the FMU's model name, for messages.
        values: an object with the attributes of :data:`PATH_PARAMETER_NAMES`.
    """
    kwargs = {name: getattr(values, name) for name in PATH_PARAMETER_NAMES}
    if not math.isfinite(values.stop_deceleration) or values.stop_deceleration <= 0.0:
        raise ValueError(
            f"{owner}: parameter stop_deceleration = {values.stop_deceleration!r}: must be > 0"
        )
    try:
        return paths.make_path(kwargs.pop("path_type"), **kwargs)
    except ValueError as err:
        raise ValueError(f"{owner}: parameter {err}") from None


class Tracker:
    """Projection of a moving point on a path, with the last arc length as state.

    Args:
        path: the path to project on.
    """

    def __init__(self, path: paths.Path):
        self.path = path
        self.s: float | None = None  # arc length of the last committed projection

    def locate(self, x: float, y: float, heading: float) -> paths.PathPoint:
        """The projection of (x, y) [m], near the last committed one (no side effect).

        Args:
            x: x of the point [m].
            y: y of the point [m].
            heading: the vehicle's heading [rad] (breaks ties on the first projection).
        """
        return self.path.project(x, y, self.s, heading)

    def commit(self, point: paths.PathPoint) -> None:
        """Keep ``point`` as the last projection (called once per communication step).

        Args:
            point: the projection to keep.
        """
        self.s = point.s

    def state(self) -> dict[str, Any]:
        """JSON-serialisable state."""
        return {"s": self.s}

    def restore(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state`.

        Args:
            state: what :meth:`state` returned.
        """
        self.s = None if state["s"] is None else float(state["s"])


def path_errors(
    path: paths.Path, point: paths.PathPoint, x: float, y: float, theta: float, v: float
) -> tuple[float, float, float, float]:
    """(e_x [m], e_y [m], e_theta [rad], e_y_dot [m/s]) of eq. (4) at the projection.

    On the line these are exactly ``model.line_errors`` (e_x measured from the line's
    origin point); on other paths e_x is the arc length of the projection.

    Args:
        path: the path.
        point: the projection of (x, y) on it.
        x: x of R [m].
        y: y of R [m].
        theta: heading [rad].
        v: speed of R [m/s].
    """
    if isinstance(path, paths.Line):
        e_x, e_y, e_theta = model.line_errors(x, y, theta, path.x0, path.y0, path.heading)
    else:
        e_x = point.s
        e_y = paths.lateral_error(point, x, y)
        e_theta = model.wrap_angle(theta - point.theta)
    return e_x, e_y, e_theta, model.cross_track_rate(v, e_theta)


#: Parameters every follower has besides the path: the wheelbase, cruise speed, limit.
FOLLOWER_PORTS: tuple[Port, ...] = (
    Port("l", "parameter", "m", "wheelbase l (R to the front axle)", 0.16, min=0.0),
    # re-read at every output (Follower._compute_outputs): tunable
    Port("v_cruise", "parameter", "m/s", "commanded speed v_ref", 0.167, tunable=True),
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
    Port("line_x", "parameter", "m", "x of a point on the reference line", 0.0),
    Port("line_y", "parameter", "m", "y of a point on the reference line", 0.0),
    Port("line_heading", "parameter", "rad", "heading theta_r of the reference line", 0.0),
)


class PathFollower(ComponentSlave):
    """Base of the path followers that replace ``PathController`` (same ports).

    A subclass names its steering law in :meth:`_steering` and the points it projects on the
    path in :meth:`_points` (always ``"rear"``, the guide point R, whose errors are the
    outputs). Each point has its own :class:`Tracker`, committed once per communication step
    with the inputs at its start, and saved with the FMU state.

    Args:
        **kwargs: pythonfmu's instance arguments (``instance_name``, ``resources``, ...).
    """

    DEFAULT_STOP_TIME = 20.0
    DEFAULT_STEP = 1e-2

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._setup()

    # -- hooks -----------------------------------------------------------------------------
    def _check_gains(self) -> None:
        """Raise ValueError naming a bad law parameter."""

    def _points(self) -> dict[str, tuple[float, float, float]]:
        """Name -> (x [m], y [m], heading [rad]) of every point projected on the path."""
        return {"rear": (self.x, self.y, self.theta)}

    def _steering(self, rear: paths.PathPoint, e_y: float, e_theta: float) -> float:
        """alpha_ref [rad] (unclipped) from the current inputs and R's projection."""
        raise NotImplementedError

    # -- shared ----------------------------------------------------------------------------
    def _check_tunable(self) -> None:
        for name in ("l", "alpha_max"):
            if not getattr(self, name) > 0.0:
                raise ValueError(
                    f"{self.modelName}: parameter {name} = {getattr(self, name)!r}: must be > 0"
                )

    def _setup(self) -> None:
        self._check_tunable()
        self._check_gains()
        self._path = make_path(self.modelName, self)
        self._trackers = {name: Tracker(self._path) for name in self._points()}
        self._located: dict[str, tuple[tuple[float | None, ...], paths.PathPoint]] = {}

    def _locate(self, name: str, key: tuple[float, float, float]) -> paths.PathPoint:
        """Projection of a point, a pure function of the point and the committed arc length
        (cached while neither changes), so that setting an input back restores the outputs
        bit for bit."""
        tracker = self._trackers[name]
        full = (*key, tracker.s)
        hit = self._located.get(name)
        if hit is None or hit[0] != full:
            hit = (full, tracker.locate(*key))
            self._located[name] = hit
        return hit[1]

    def _compute_outputs(self) -> dict[str, float]:
        rear = self._locate("rear", (self.x, self.y, self.theta))
        e_x, e_y, e_theta, e_y_dot = path_errors(
            self._path, rear, self.x, self.y, self.theta, self.v
        )
        alpha = self._steering(rear, e_y, e_theta)
        return {
            "alpha_ref": max(-self.alpha_max, min(self.alpha_max, alpha)),
            "v_ref": paths.stop_speed(self._path, rear.s, self.v_cruise, self.stop_deceleration),
            "e_x": e_x,
            "e_y": e_y,
            "e_theta": e_theta,
            "e_y_dot": e_y_dot,
        }

    def _step(self, current_time: float, step_size: float) -> None:
        # the laws are static; the projections at this communication point are kept so that
        # the next ones search near them
        for name, key in self._points().items():
            self._trackers[name].commit(self._locate(name, key))

    def _internal_state(self) -> dict[str, Any]:
        return {name: tracker.state() for name, tracker in self._trackers.items()}

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        self._setup()
        for name, tracker in self._trackers.items():
            tracker.restore(state[name])
