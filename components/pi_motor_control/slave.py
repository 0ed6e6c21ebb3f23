"""FMU slave class of the PI velocity loops: MotorControl's ports, no acceleration feedback."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from ..fmi_support import ComponentSlave, Port, with_nominals
from ..motor_control import model as mc
from ..motor_control.slave import PORTS as MOTOR_PORTS
from ..motor_control.slave import MotorControl
from . import model

# Nominal motors of TricyclePlant's default parameters (docs/model.md, section 3), at the
# motor shafts: b = kt / (R J), a = (kt ke / R + b_visc) / J, with J = M11(0) r^2 / n_d^2 =
# 0.091 kg m^2 for the drive and I_f + n_s^2 J_s = 0.0052 kg m^2 for the steering
# (tests/test_pi_motor_control.py recomputes them from the plant's model).
NOMINAL_B_DRIVE = 0.915751  # rad/(s^2 V)
NOMINAL_A_DRIVE = 0.102564  # 1/s
NOMINAL_B_STEER = 0.961538  # rad/(s^2 V)
NOMINAL_A_STEER = 0.0480769  # 1/s

PORTS: tuple[Port, ...] = (
    *(p for p in MOTOR_PORTS if p.causality == "input"),
    Port(
        "u_drive",
        "output",
        "V",
        "drive motor voltage Kp e + Ki integral(e), e = Omega_ref - Omega, clipped",
        depends_on=("v_ref", "alpha", "omega_drive"),
    ),
    Port(
        "u_steer",
        "output",
        "V",
        "steering motor voltage Kp e + Ki integral(e) on eq. (10)'s reference, clipped",
        depends_on=("alpha_ref", "alpha", "omega_steer", "omega_steer_ref"),
    ),
    *(p for p in MOTOR_PORTS if p.causality == "output" and p.name not in ("u_drive", "u_steer")),
    Port(
        "kv", "parameter", "1/s", "closed-loop bandwidth of the velocity loops (as eq. (8))", 30.0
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
    *(p for p in MOTOR_PORTS if p.name in ("gear_drive", "gear_steer", "r", "voltage_limit")),
    *(p for p in MOTOR_PORTS if p.name == "steer_mode"),
    Port(
        "gain_mode",
        "parameter",
        "",
        "0 = Kp, Ki by pole-zero cancellation on the nominal motors (bandwidth kv); "
        "1 = kp_drive, ki_drive, kp_steer, ki_steer as given",
        0,
        min=0,
        max=1,
        integer=True,
    ),
    Port("b_drive", "parameter", "rad/(s2.V)", "nominal drive motor b = kt/(R J)", NOMINAL_B_DRIVE),
    Port(
        "a_drive",
        "parameter",
        "1/s",
        "nominal drive motor a = (kt ke/R + b_visc)/J",
        NOMINAL_A_DRIVE,
        min=0.0,
    ),
    Port("b_steer", "parameter", "rad/(s2.V)", "nominal steering motor b", NOMINAL_B_STEER),
    Port("a_steer", "parameter", "1/s", "nominal steering motor a", NOMINAL_A_STEER, min=0.0),
    # defaults of gain_mode 1: the loop gains of eq. (7) with ka = 300 V s/rad, kv = 30 1/s
    Port("kp_drive", "parameter", "V.s/rad", "Kp of the drive loop (gain_mode 1)", 300.0),
    Port("ki_drive", "parameter", "V/rad", "Ki of the drive loop (gain_mode 1)", 9000.0),
    Port("kp_steer", "parameter", "V.s/rad", "Kp of the steering loop (gain_mode 1)", 300.0),
    Port("ki_steer", "parameter", "V/rad", "Ki of the steering loop (gain_mode 1)", 9000.0),
)
PORTS = with_nominals(PORTS)  # nominal magnitudes of the signals (component_core)

_POSITIVE = ("kv", "kp", "gear_drive", "gear_steer", "r", "voltage_limit")


class PIMotorControl(ComponentSlave):
    """PI velocity loops for drive and steering motors, steering-angle loop (eq. (10))."""

    PORTS = PORTS
    MODEL_DESCRIPTION = (
        "PI velocity loops (no acceleration feedback) for the drive and steering motors of "
        "Petrov's (IECON'91) tricycle, steering-angle loop eq. (10), reference models (8), (9); "
        "MotorControl's ports"
    )
    DEFAULT_STOP_TIME = 1.0
    DEFAULT_STEP = 1e-3

    def _check_tunable(self) -> None:
        # re-read every step: kp, the gears, r and the voltage limit (kv and the PI gains are
        # turned into the loops' gains here once, so they are fixed)
        self._require_positive("kp", "gear_drive", "gear_steer", "r", "voltage_limit")

    def _setup(self) -> None:
        self._require_positive(*_POSITIVE)
        self._require_choice("steer_mode")
        if self.gain_mode == 0:
            self._require_positive("b_drive", "b_steer")
            self._require_nonnegative("a_drive", "a_steer")
            self._gains_drive = model.PIGains.cancellation(self.kv, self.b_drive, self.a_drive)
            self._gains_steer = model.PIGains.cancellation(self.kv, self.b_steer, self.a_steer)
        elif self.gain_mode == 1:
            self._require_nonnegative("kp_drive", "ki_drive", "kp_steer", "ki_steer")
            self._gains_drive = model.PIGains(self.kp_drive, self.ki_drive)
            self._gains_steer = model.PIGains(self.kp_steer, self.ki_steer)
        else:
            raise ValueError(
                f"PIMotorControl: parameter gain_mode = {self.gain_mode!r}: must be 0 or 1"
            )
        self._drive = model.PIVelocityLoop()
        self._steer = model.PIVelocityLoop()
        self._started = False  # the reference models start from the measurements then
        self._omega_drive_model = 0.0
        self._omega_steer_model = 0.0
        self._alpha_model = 0.0

    # the same speed targets as eq. (7)'s loop (eqs. (8)-(10)) from the same ports
    _targets = MotorControl._targets

    def _compute_outputs(self) -> dict[str, float]:
        drive_target, steer_target = self._targets()
        u_drive = self._drive.voltage(drive_target, self.omega_drive, self._gains_drive)
        u_steer = self._steer.voltage(steer_target, self.omega_steer, self._gains_steer)
        if self._started:
            models = (self._omega_steer_model, self._omega_drive_model, self._alpha_model)
        else:
            models = (self.omega_steer, self.omega_drive, self.alpha)
        return {
            "u_drive": mc.clip(u_drive, self.voltage_limit),
            "u_steer": mc.clip(u_steer, self.voltage_limit),
            "omega_steer_model": models[0],
            "omega_drive_model": models[1],
            "alpha_model": models[2],
            "omega_steer_target": steer_target,
            "omega_drive_target": drive_target,
        }

    def _step(self, current_time: float, step_size: float) -> None:
        if not self._started:
            self._omega_drive_model = self.omega_drive
            self._omega_steer_model = self.omega_steer
            self._alpha_model = self.alpha
            self._started = True
        drive_target, steer_target = self._targets()
        h, kv, u_max = step_size, self.kv, self.voltage_limit
        self._drive.update(drive_target, self.omega_drive, self._gains_drive, u_max, h)
        self._steer.update(steer_target, self.omega_steer, self._gains_steer, u_max, h)
        self._omega_drive_model = mc.first_order_step(self._omega_drive_model, drive_target, kv, h)
        self._omega_steer_model = mc.first_order_step(self._omega_steer_model, steer_target, kv, h)
        alpha_cmd = self.alpha_ref if self.steer_mode == 0 else self._alpha_model
        self._alpha_model = mc.first_order_step(self._alpha_model, alpha_cmd, self.kp, h)

    def _internal_state(self) -> dict[str, Any]:
        return {
            "drive": asdict(self._drive),
            "steer": asdict(self._steer),
            "started": self._started,
            "models": [self._omega_drive_model, self._omega_steer_model, self._alpha_model],
        }

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        self._setup()
        self._drive = model.PIVelocityLoop(**state["drive"])
        self._steer = model.PIVelocityLoop(**state["steer"])
        self._started = bool(state["started"])
        self._omega_drive_model, self._omega_steer_model, self._alpha_model = state["models"]
