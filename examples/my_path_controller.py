"""A user's own path controller as a pythonfmu script (line-of-sight steering); an FMU source.

Not an example to run: ``swap_path_controller.py`` builds it into an FMU with
``pythonfmu build -f examples/my_path_controller.py`` and runs it in place of the project's
PathController. Everything is in this one file (pythonfmu imports it in the FMU under its
file name, so the name must be unique among the FMUs of a process).

Ports (the scenario connects them by name, as for PathController):

    inputs      x, y [m], theta [rad], v [m/s]     pose and speed of the guide point R
    outputs     alpha_ref [rad], v_ref [m/s], e_y [m]
    parameters  lookahead [m], k_heading [1], v_cruise [m/s], alpha_max [rad],
                line_x, line_y [m], line_heading [rad]

Law: head for the point ``lookahead`` ahead on the line, and steer in proportion to the
heading error::

    e_y      = -sin(line_heading) (x - line_x) + cos(line_heading) (y - line_y)
    e_theta  = wrap(theta - line_heading)
    alpha_ref = clip(k_heading * wrap(atan2(-e_y, lookahead) - e_theta), +-alpha_max)

Linearised around the line with an ideal steering loop (e_y' = v e_theta, e_theta' =
v alpha / l): e_y'' + (k v / l) e_y' + (k v^2 / (l lookahead)) e_y = 0, damping 0.7 for the
defaults at the paper's speed.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


def _wrap(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class MyPathController(Fmi2Slave):
    """Line-of-sight steering to a straight line; outputs are static functions of the inputs."""

    author = "a wmr-cosim user"
    description = "Line-of-sight path controller (wmr-cosim example)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = self.y = self.theta = self.v = 0.0
        self.lookahead = 0.3  # m
        self.k_heading = 1.0  # rad of steering per rad of heading error
        self.v_cruise = 0.167  # m/s
        self.alpha_max = 0.5  # rad
        self.line_x = self.line_y = self.line_heading = 0.0
        for name in ("x", "y", "theta", "v"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in (
            "lookahead",
            "k_heading",
            "v_cruise",
            "alpha_max",
            "line_x",
            "line_y",
            "line_heading",
        ):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        # outputs computed by their getters from the inputs set at this communication point
        self.register_variable(
            Real("alpha_ref", causality=Fmi2Causality.output, getter=self._alpha_ref)
        )
        self.register_variable(
            Real("v_ref", causality=Fmi2Causality.output, getter=lambda: self.v_cruise)
        )
        self.register_variable(Real("e_y", causality=Fmi2Causality.output, getter=self._e_y))

    def _e_y(self):
        c, s = math.cos(self.line_heading), math.sin(self.line_heading)
        return -s * (self.x - self.line_x) + c * (self.y - self.line_y)

    def _alpha_ref(self):
        e_theta = _wrap(self.theta - self.line_heading)
        heading_error = _wrap(math.atan2(-self._e_y(), self.lookahead) - e_theta)
        command = self.k_heading * heading_error
        return max(-self.alpha_max, min(self.alpha_max, command))

    def do_step(self, current_time, step_size):
        return True  # no state: the law is static
