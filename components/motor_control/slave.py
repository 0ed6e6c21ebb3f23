"""FMU slave class of the motor-control loops: maps FMI variables to ``model.py``."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from ..fmi_support import ComponentSlave, Port, with_nominals
from . import model

PORTS: tuple[Port, ...] = (
    Port("alpha_ref", "input", "rad", "steering angle command (from the path controller)"),
    Port("v_ref", "input", "m/s", "speed command for the guide point R"),
    Port("alpha", "input", "rad", "measured steering angle"),
    Port(
        "omega_steer", "input", "rad/s", "measured steering motor shaft speed", display_unit="rpm"
    ),
    Port("omega_drive", "input", "rad/s", "measured drive motor shaft speed", display_unit="rpm"),
    Port(
        "omega_steer_ref",
        "input",
        "rad/s",
        "steering motor speed command (steer_mode = 1)",
        display_unit="rpm",
    ),
    Port(
        "u_drive",
        "output",
        "V",
        "drive motor voltage, eq. (7), clipped at voltage_limit",
        # the references enter eq. (7) only through its integral: no direct feedthrough
        depends_on=("omega_drive",),
    ),
    Port(
        "u_steer",
        "output",
        "V",
        "steering motor voltage, eq. (7) (+ eq. (10) in steer_mode 0), clipped",
        depends_on=("omega_steer",),
    ),
    Port(
        "omega_steer_model",
        "output",
        "rad/s",
        "reference model Omega* of eq. (8), steering",
        display_unit="rpm",
    ),
    Port(
        "omega_drive_model",
        "output",
        "rad/s",
        "reference model Omega* of eq. (8), drive",
        display_unit="rpm",
    ),
    Port("alpha_model", "output", "rad", "reference model alpha* of eq. (9)"),
    Port(
        "omega_steer_target",
        "output",
        "rad/s",
        "steering motor speed reference Omega_ref in use (eq. (10) or omega_steer_ref)",
        depends_on=("alpha_ref", "alpha", "omega_steer_ref"),
        display_unit="rpm",
    ),
    Port(
        "omega_drive_target",
        "output",
        "rad/s",
        "drive motor speed reference n_d v_ref / (r cos(alpha))",
        depends_on=("v_ref", "alpha"),
        display_unit="rpm",
    ),
    Port(
        "ka",
        "parameter",
        "V.s/rad",
        "acceleration-loop gain ka of eq. (7)",
        300.0,
        min=0.0,
        tunable=True,
    ),
    Port(
        "kv",
        "parameter",
        "1/s",
        "velocity-loop gain kv of eqs. (7)-(8)",
        30.0,
        min=0.0,
        tunable=True,
    ),
    Port(
        "kp",
        "parameter",
        "1/s",
        "steering-angle gain kp of eqs. (9)-(10)",
        3.0,
        min=0.0,
        tunable=True,
    ),
    Port(
        "gear_drive",
        "parameter",
        "1",
        "drive gear ratio n_d (as in the plant)",
        1.0,
        min=0.0,
        tunable=True,
    ),
    Port(
        "gear_steer",
        "parameter",
        "1",
        "steering gear ratio n_s (as in the plant)",
        1.0,
        min=0.0,
        tunable=True,
    ),
    Port("r", "parameter", "m", "wheel radius (as in the plant)", 0.06, min=0.0, tunable=True),
    Port(
        "voltage_limit",
        "parameter",
        "V",
        "output voltages are clipped at +-this",
        24.0,
        min=0.0,
        tunable=True,
    ),
    Port(
        "steer_mode",
        "parameter",
        "",
        "0 = steering-angle loop (eq. (10)); 1 = velocity loop on omega_steer_ref",
        0,
        min=0,
        max=1,
        integer=True,
    ),
)
PORTS = with_nominals(PORTS)  # nominal magnitudes of the signals (component_core)

_POSITIVE = ("ka", "kv", "kp", "gear_drive", "gear_steer", "r", "voltage_limit")


class MotorControl(ComponentSlave):
    """Acceleration-feedback velocity loops (eq. (7)) and the steering-angle loop (eq. (10))."""

    PORTS = PORTS
    MODEL_DESCRIPTION = (
        "Petrov (IECON'91) motor control: acceleration-feedback velocity loops, eq. (7), for "
        "drive and steering motors, steering-angle loop, eq. (10), reference models (8), (9)"
    )
    DEFAULT_STOP_TIME = 1.0
    DEFAULT_STEP = 1e-3

    def _check_tunable(self) -> None:
        self._require_positive(*_POSITIVE)

    def _setup(self) -> None:
        self._require_positive(*_POSITIVE)
        self._require_choice("steer_mode")
        self._drive = model.VelocityLoop()
        self._steer = model.VelocityLoop()
        self._started = False  # Omega(0) and the reference models start at the first step
        self._omega_drive_model = 0.0
        self._omega_steer_model = 0.0
        self._alpha_model = 0.0

    def _targets(self) -> tuple[float, float]:
        drive = model.drive_velocity_reference(self.v_ref, self.alpha, self.r, self.gear_drive)
        if self.steer_mode == 1:
            steer = self.omega_steer_ref
        else:
            steer = model.steering_velocity_reference(
                self.alpha_ref, self.alpha, self.kp, self.gear_steer
            )
        return drive, steer

    def _start(self) -> None:
        self._drive.omega_initial = self.omega_drive
        self._steer.omega_initial = self.omega_steer
        self._omega_drive_model = self.omega_drive
        self._omega_steer_model = self.omega_steer
        self._alpha_model = self.alpha
        self._started = True

    def _compute_outputs(self) -> dict[str, float]:
        drive_target, steer_target = self._targets()
        if self._started:
            u_drive = self._drive.voltage(self.omega_drive, self.ka, self.kv)
            u_steer = self._steer.voltage(self.omega_steer, self.ka, self.kv)
            models = (self._omega_steer_model, self._omega_drive_model, self._alpha_model)
        else:
            # before the first step Omega(0) is the current measurement: eq. (7) gives 0 V
            u_drive = u_steer = 0.0
            models = (self.omega_steer, self.omega_drive, self.alpha)
        return {
            "u_drive": model.clip(u_drive, self.voltage_limit),
            "u_steer": model.clip(u_steer, self.voltage_limit),
            "omega_steer_model": models[0],
            "omega_drive_model": models[1],
            "alpha_model": models[2],
            "omega_steer_target": steer_target,
            "omega_drive_target": drive_target,
        }

    def _step(self, current_time: float, step_size: float) -> None:
        if not self._started:
            self._start()
        drive_target, steer_target = self._targets()
        h, ka, kv, u_max = step_size, self.ka, self.kv, self.voltage_limit
        self._drive.update(drive_target, self.omega_drive, ka, kv, u_max, h)
        self._steer.update(steer_target, self.omega_steer, ka, kv, u_max, h)
        self._omega_drive_model = model.first_order_step(
            self._omega_drive_model, drive_target, kv, h
        )
        self._omega_steer_model = model.first_order_step(
            self._omega_steer_model, steer_target, kv, h
        )
        alpha_cmd = self.alpha_ref if self.steer_mode == 0 else self._alpha_model
        self._alpha_model = model.first_order_step(self._alpha_model, alpha_cmd, self.kp, h)

    def _internal_state(self) -> dict[str, Any]:
        return {
            "drive": asdict(self._drive),
            "steer": asdict(self._steer),
            "started": self._started,
            "models": [self._omega_drive_model, self._omega_steer_model, self._alpha_model],
        }

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        self._drive = model.VelocityLoop(**state["drive"])
        self._steer = model.VelocityLoop(**state["steer"])
        self._started = bool(state["started"])
        self._omega_drive_model, self._omega_steer_model, self._alpha_model = state["models"]
