"""FMU slave class of the current-limiting amplifier: maps FMI variables to ``model.py``."""

from __future__ import annotations

from typing import Any

from ..fmi_support import ComponentSlave, Port, with_nominals
from . import model

PORTS: tuple[Port, ...] = (
    Port("u_drive_cmd", "input", "V", "commanded drive motor voltage (from the motor control)"),
    Port("u_steer_cmd", "input", "V", "commanded steering motor voltage"),
    Port("i_drive", "input", "A", "measured drive motor armature current"),
    Port("i_steer", "input", "A", "measured steering motor armature current"),
    Port(
        "u_drive",
        "output",
        "V",
        "drive motor voltage: u_drive_cmd - limit_gain * (current beyond current_limit_drive)",
        depends_on=("u_drive_cmd", "i_drive"),
    ),
    Port(
        "u_steer",
        "output",
        "V",
        "steering motor voltage: u_steer_cmd - limit_gain * (current beyond current_limit_steer)",
        depends_on=("u_steer_cmd", "i_steer"),
    ),
    Port(
        "current_limit_drive", "parameter", "A", "drive current limit", 5.0, min=0.0, tunable=True
    ),
    Port(
        "current_limit_steer",
        "parameter",
        "A",
        "steering current limit",
        1.0,
        min=0.0,
        tunable=True,
    ),
    Port(
        "limit_gain",
        "parameter",
        "Ohm",
        "voltage pulled back per ampere beyond the limit, V/A (large: a hard limit)",
        1.0e6,
        min=0.0,
        tunable=True,
    ),
)
PORTS = with_nominals(PORTS)  # nominal magnitudes of the signals (component_core)


class CurrentLimiter(ComponentSlave):
    """Static current-limiting amplifier: voltages in, limited voltages out (model.py)."""

    PORTS = PORTS
    MODEL_DESCRIPTION = (
        "Current-limiting amplifier for the tricycle's two DC motors: passes the commanded "
        "voltages on and pulls them back in proportion to the current beyond the limits"
    )
    DEFAULT_STOP_TIME = 1.0
    DEFAULT_STEP = 1e-3

    def _check_tunable(self) -> None:
        # every parameter is read again at each output (_compute_outputs): all are tunable
        self._require_nonnegative("current_limit_drive", "current_limit_steer", "limit_gain")

    def _setup(self) -> None:
        self._check_tunable()

    def _compute_outputs(self) -> dict[str, float]:
        return {
            "u_drive": model.limited_voltage(
                self.u_drive_cmd, self.i_drive, self.current_limit_drive, self.limit_gain
            ),
            "u_steer": model.limited_voltage(
                self.u_steer_cmd, self.i_steer, self.current_limit_steer, self.limit_gain
            ),
        }

    def _step(self, current_time: float, step_size: float) -> None:
        pass  # static: nothing to advance

    def _internal_state(self) -> dict[str, Any]:
        return {}

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        pass
