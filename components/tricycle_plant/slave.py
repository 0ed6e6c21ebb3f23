"""FMU slave class of the tricycle plant: maps FMI variables to ``model.py``."""

from __future__ import annotations

import math
from dataclasses import fields, replace
from typing import Any

from ..fmi_support import ComponentSlave, Port, with_nominals
from . import model

_PARAMETER_DOCS: dict[str, tuple[str, str, float | None, float | None]] = {
    # name: (unit, description, min, max)
    "wheelbase": ("m", "wheelbase l: guide point R to the steering axis", 0.0, None),
    "wheel_radius": ("m", "wheel radius r (all wheels)", 0.0, None),
    "rear_half_track": ("m", "lateral distance from R to each rear wheel", 0.0, None),
    "com_offset": ("m", "platform centre of mass ahead of R", 0.0, None),
    "mass_platform": ("kg", "platform mass incl. rear wheels", 0.0, None),
    "inertia_platform": ("kg.m2", "platform yaw inertia about its centre of mass", 0.0, None),
    "mass_front": ("kg", "front steering-and-drive mechanism mass", 0.0, None),
    "inertia_front": ("kg.m2", "front mechanism yaw inertia about the steering axis", 0.0, None),
    "inertia_wheel_front": ("kg.m2", "front wheel spin inertia", 0.0, None),
    "inertia_wheel_rear": ("kg.m2", "spin inertia of each rear wheel", 0.0, None),
    "gear_drive": ("1", "drive gear ratio n_d (motor turns per wheel turn)", 0.0, None),
    "resistance_drive": ("Ohm", "drive motor armature resistance", 0.0, None),
    "inductance_drive": ("H", "drive motor armature inductance", 0.0, None),
    "torque_constant_drive": ("N.m/A", "drive motor torque = back-EMF constant", 0.0, None),
    "inertia_rotor_drive": ("kg.m2", "drive motor rotor inertia", 0.0, None),
    "viscous_drive": ("N.m.s/rad", "viscous friction at the drive motor shaft", 0.0, None),
    "coulomb_drive": ("N.m", "Coulomb friction at the drive motor shaft", 0.0, None),
    "gear_steer": ("1", "steering gear ratio n_s (alpha_dot = omega_steer / n_s)", 0.0, None),
    "resistance_steer": ("Ohm", "steering motor armature resistance", 0.0, None),
    "inductance_steer": ("H", "steering motor armature inductance", 0.0, None),
    "torque_constant_steer": ("N.m/A", "steering motor torque = back-EMF constant", 0.0, None),
    "inertia_rotor_steer": ("kg.m2", "steering motor rotor inertia", 0.0, None),
    "viscous_steer": ("N.m.s/rad", "viscous friction at the steering motor shaft", 0.0, None),
    "coulomb_steer": ("N.m", "Coulomb friction at the steering motor shaft", 0.0, None),
    "rolling_resistance": ("1", "rolling-resistance coefficient of every wheel", 0.0, None),
    "voltage_limit": ("V", "armature voltages are saturated at +-this", 0.0, None),
    "steer_limit": ("rad", "steering end stops at +-this", 0.0, 1.4),
    "stop_stiffness": ("N.m/rad", "end-stop spring stiffness", 0.0, None),
    "stop_damping": ("N.m.s/rad", "end-stop damping (in contact only)", 0.0, None),
    "friction_smoothing": ("rad/s", "tanh ramp width replacing sign() at the shafts", 0.0, None),
    "rolling_smoothing": (
        "m/s",
        "tanh ramp width replacing sign() in rolling resistance",
        0.0,
        None,
    ),
}

_DEFAULTS = model.PlantParameters()

# Most integrator substeps one communication step may take (520 s of simulated time at the
# default 1.3 ms substep, some 10 s of wall time): a longer step (or a parameter set whose
# fastest mode needs absurdly small substeps) is refused with an error instead of running
# for hours.
MAX_SUBSTEPS = 400_000

PORTS: tuple[Port, ...] = (
    Port("u_drive", "input", "V", "drive motor armature voltage (saturated at voltage_limit)"),
    Port("u_steer", "input", "V", "steering motor armature voltage (saturated at voltage_limit)"),
    Port(
        "load_force",
        "input",
        "N",
        "external resistive force at R along the heading, opposing the motion (>= 0 resists)",
    ),
    Port("x", "output", "m", "x position of the guide point R (rear-axle mid-point)"),
    Port("y", "output", "m", "y position of the guide point R"),
    Port("theta", "output", "rad", "heading of the platform"),
    Port("alpha", "output", "rad", "front-wheel steering angle"),
    Port("v", "output", "m/s", "speed of R along the heading"),
    Port("alpha_dot", "output", "rad/s", "steering rate"),
    Port("yaw_rate", "output", "rad/s", "platform yaw rate theta' = v tan(alpha)/l"),
    Port("omega_drive", "output", "rad/s", "drive motor shaft speed", display_unit="rpm"),
    Port("omega_steer", "output", "rad/s", "steering motor shaft speed", display_unit="rpm"),
    Port("i_drive", "output", "A", "drive motor armature current"),
    Port("i_steer", "output", "A", "steering motor armature current"),
    Port("beta_1", "output", "rad", "rotation angle of the left rear wheel"),
    Port("beta_2", "output", "rad", "rotation angle of the right rear wheel"),
    Port("beta_3", "output", "rad", "rotation angle of the front wheel"),
    Port("x0", "parameter", "m", "initial x of R"),
    Port("y0", "parameter", "m", "initial y of R"),
    Port("theta0", "parameter", "rad", "initial heading"),
    Port("alpha0", "parameter", "rad", "initial steering angle", min=-1.4, max=1.4),
    Port("v0", "parameter", "m/s", "initial speed of R"),
    *(
        Port(
            f.name,
            "parameter",
            _PARAMETER_DOCS[f.name][0],
            _PARAMETER_DOCS[f.name][1],
            start=getattr(_DEFAULTS, f.name),
            min=_PARAMETER_DOCS[f.name][2],
            max=_PARAMETER_DOCS[f.name][3],
        )
        for f in fields(model.PlantParameters)
    ),
)
PORTS = with_nominals(PORTS)  # nominal magnitudes of the signals (component_core)


# Model Exchange (the FMI 3.0 edition): the event indicators of the end stops
EVENT_INDICATORS: tuple[Port, ...] = (
    Port("stop_gap_upper", "local", "rad", "steer_limit - alpha: crosses 0 at the upper stop"),
    Port("stop_gap_lower", "local", "rad", "alpha + steer_limit: crosses 0 at the lower stop"),
)


class TricyclePlant(ComponentSlave):
    """Nonholonomic tricycle with drive and steering DC motors; armature voltages in.

    Co-simulation integrates ``model.derivatives`` with ``model.advance``; Model Exchange
    (FMI 3.0 edition) hands the same ``model.derivatives`` to the importer's solver, with the
    end-stop contact held as a mode between the events its indicators locate.
    """

    PORTS = PORTS
    # the continuous states of Model Exchange: output ports, in the order of model.STATE_NAMES
    CONTINUOUS_STATES = model.STATE_NAMES
    EVENT_INDICATORS = EVENT_INDICATORS
    MODEL_DESCRIPTION = (
        "Petrov (IECON'91) tricycle mobile robot: Kane/Boltzmann-Hamel dynamics in (v, "
        "alpha_dot) with two DC motors, friction, rolling resistance and steering end stops"
    )
    DEFAULT_STOP_TIME = 2.0
    DEFAULT_STEP = 1e-3

    def _params(self) -> model.PlantParameters:
        return model.PlantParameters(
            **{f.name: float(getattr(self, f.name)) for f in fields(model.PlantParameters)}
        )

    def _setup(self) -> None:
        params = self._params()
        try:
            params.check()
        except ValueError as err:
            raise ValueError(f"TricyclePlant: parameter {err}") from None
        if abs(self.alpha0) >= 1.4:
            raise ValueError(f"TricyclePlant: parameter alpha0 = {self.alpha0!r}: |alpha0| < 1.4")
        self._p = params
        self._c = model.derived_constants(params)
        self._h_sub = model.max_stable_substep(params, self._c)
        self._state = model.initial_state(
            params, self.x0, self.y0, self.theta0, self.alpha0, self.v0
        )
        self._contact = model.stop_contact(self._state[model.IALPHA], 0.0, params)

    def _compute_outputs(self) -> dict[str, float]:
        return model.outputs(self._state, self._p)

    def _step(self, current_time: float, step_size: float) -> None:
        substeps = step_size / self._h_sub  # advance() takes ceil() of this
        if not substeps <= MAX_SUBSTEPS:
            raise ValueError(
                f"TricyclePlant: communication step size {step_size!r} s needs "
                f"{math.ceil(substeps) if math.isfinite(substeps) else substeps:.3g} integrator "
                f"substeps of {self._h_sub:.3g} s (set by the fastest mode of the "
                f"parameters), more than the {MAX_SUBSTEPS} allowed; use a smaller step"
            )
        self._state = model.advance(
            self._state,
            self.u_drive,
            self.u_steer,
            step_size,
            self._p,
            self._c,
            self._h_sub,
            self.load_force,
        )

    # -- Model Exchange hooks (used by the FMI 3.0 edition's ModelExchange support) ----------
    def _continuous_states(self) -> list[float]:
        return list(self._state)

    def _set_continuous_states(self, values: list[float]) -> None:
        self._state = [float(v) for v in values]

    def _state_derivatives(self) -> list[float]:
        return model.derivatives(
            self._state,
            self.u_drive,
            self.u_steer,
            self._p,
            self._c,
            self.load_force,
            self._contact,
        )

    def _event_indicators(self) -> list[float]:
        return list(model.stop_event_indicators(self._state[model.IALPHA], self._p))

    def _update_discrete_states(self) -> None:
        """At an event: the contact mode from the located state."""
        s = self._state
        self._contact = model.stop_contact(s[model.IALPHA], s[model.IALPHA_DOT], self._p)

    def _internal_state(self) -> dict[str, Any]:
        return {"state": list(self._state), "contact": self._contact}

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        # parameters were restored first, so the derived constants follow them
        self._p = self._params()
        self._c = model.derived_constants(self._p)
        self._h_sub = model.max_stable_substep(self._p, self._c)
        self._state = [float(s) for s in state["state"]]
        self._contact = int(state["contact"])


# The quasi-static variant: the same ports without the inductances, and the currents depend
# directly on the voltages. A separate FMU rather than a parameter of TricyclePlant, because
# a model description's dependencies are fixed: declaring u -> i feedthrough on the
# inductive plant would be false for it and would reorder every existing scenario
# (the plant would have to step after the motor control), while not declaring it on the
# quasi-static one would hide a real algebraic loop from the master.
_QS_DROPPED = ("inductance_drive", "inductance_steer")
QUASI_STATIC_PORTS: tuple[Port, ...] = tuple(
    replace(
        port,
        description=port.description + " (quasi-static: (u - ke omega) / R)",
        depends_on=("u_drive",) if port.name == "i_drive" else ("u_steer",),
    )
    if port.name in ("i_drive", "i_steer")
    else port
    for port in PORTS
    if port.name not in _QS_DROPPED
)


class TricyclePlantQuasiStatic(TricyclePlant):
    """The tricycle with quasi-static armatures (inductance 0): i = (u - ke omega) / R."""

    PORTS = QUASI_STATIC_PORTS
    MODEL_DESCRIPTION = (
        "Petrov (IECON'91) tricycle mobile robot with quasi-static armatures (inductance "
        "neglected): the motor currents follow the voltages directly, i = (u - ke omega) / R"
    )

    def _params(self) -> model.PlantParameters:
        # the inductances are not ports here; the model's defaults stand in (unused)
        return model.PlantParameters(
            **{
                f.name: float(getattr(self, f.name, getattr(_DEFAULTS, f.name)))
                for f in fields(model.PlantParameters)
            }
        )

    def _setup(self) -> None:
        super()._setup()
        self._h_sub = model.max_stable_substep_quasi_static(self._p, self._c)

    def _compute_outputs(self) -> dict[str, float]:
        state = model.with_quasi_static_currents(self._state, self.u_drive, self.u_steer, self._p)
        return model.outputs(state, self._p)

    def _step(self, current_time: float, step_size: float) -> None:
        substeps = step_size / self._h_sub
        if not substeps <= MAX_SUBSTEPS:
            raise ValueError(
                f"TricyclePlantQuasiStatic: communication step size {step_size!r} s needs "
                f"more than {MAX_SUBSTEPS} integrator substeps of {self._h_sub:.3g} s; use a "
                "smaller step"
            )
        self._state = model.advance_quasi_static(
            self._state,
            self.u_drive,
            self.u_steer,
            step_size,
            self._p,
            self._c,
            self._h_sub,
            self.load_force,
        )

    def _state_derivatives(self) -> list[float]:
        return model.derivatives_quasi_static(
            self._state,
            self.u_drive,
            self.u_steer,
            self._p,
            self._c,
            self.load_force,
            self._contact,
        )

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        super()._restore_internal_state(state)
        self._h_sub = model.max_stable_substep_quasi_static(self._p, self._c)
