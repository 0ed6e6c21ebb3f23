"""The scenario's loop, resolved for the design tool: roles, parameters, the master's order."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
from wmr_components.path_controller import model as path_model
from wmr_components.path_controller.slave import PORTS as PATH_PORTS
from wmr_components.tricycle_plant import model as plant_model
from wmr_components.tricycle_plant.slave import PORTS as PLANT_PORTS
from wmr_cosim.engine import graph
from wmr_cosim.errors import ScenarioError
from wmr_cosim.robot.design.gains import GS_ORDER, DesignError, Gains
from wmr_cosim.robot.roles import paper_roles, port_defaults
from wmr_cosim.scenario import Scenario


@dataclass(frozen=True)
class LoopSetup:
    """The standard plant-motor-path loop of a scenario with every parameter resolved."""

    plant: plant_model.PlantParameters
    motor: dict[str, float]  # MotorControl parameters (defaults filled in)
    path: dict[str, float]  # PathController parameters (defaults filled in)
    names: dict[str, str]  # role ("plant", "motor", "path") -> instance name
    multiples: dict[str, int]  # role -> step_multiple
    base_step: float  # s
    algorithm: str
    order: tuple[str, ...] = GS_ORDER  # roles in the master's Gauss-Seidel order

    @property
    def gains(self) -> Gains:
        """The gains in use (path: triple pole or explicit, by ``gain_mode``)."""
        if int(self.path["gain_mode"]) == 0:
            pg = path_model.PathGains.triple_pole(self.path["k"])
            k: float | None = self.path["k"]
        else:
            pg = path_model.PathGains(self.path["kp"], self.path["k1"], self.path["k0"])
            k = None
        return Gains(pg.kp, pg.k1, pg.k0, self.motor["kv"], self.motor["ka"], k)

    def path_gains(self) -> path_model.PathGains:
        """The gains of eq. (12) the path controller uses."""
        g = self.gains
        return path_model.PathGains(g.kp, g.k1, g.k0)

    def with_gains(self, gains: Gains) -> LoopSetup:
        """A copy with the motor's ka, kv, kp and the path's gains set from ``gains``.

        Args:
            gains: the gains to use.
        """
        motor = {**self.motor, "ka": gains.ka, "kv": gains.kv, "kp": gains.kp}
        path = dict(self.path)
        if gains.k is not None and int(path["gain_mode"]) == 0:
            path["k"] = gains.k
        else:
            path.update(gain_mode=1, kp=gains.kp, k1=gains.k1, k0=gains.k0)
        return replace(self, motor=motor, path=path)

    def parameter_changes(self, gains: Gains) -> dict[str, dict[str, float | int]]:
        """Instance name -> parameters to set in the scenario so that it uses ``gains``.

        Args:
            gains: the gains to write.
        """
        motor = {"ka": gains.ka, "kv": gains.kv, "kp": gains.kp}
        if gains.k is not None and int(self.path["gain_mode"]) == 0:
            path: dict[str, float | int] = {"k": gains.k}
        else:
            path = {"gain_mode": 1, "kp": gains.kp, "k1": gains.k1, "k0": gains.k0}
        return {self.names["motor"]: motor, self.names["path"]: path}


# the path controller's parameters the straight-line analysis reads
_PATH_NUMBERS = (
    "k",
    "l",
    "v_cruise",
    "gain_mode",
    "kp",
    "k1",
    "k0",
    "v_min",
    "alpha_max",
    "approach_angle",
)


def scenario_roles(scenario: Scenario) -> dict[str, str]:
    return paper_roles(scenario, who=f"scenario {scenario.name}", error=DesignError)


def plant_parameters(scenario: Scenario) -> plant_model.PlantParameters:
    """The plant parameters of a scenario's TricyclePlant instance (defaults filled in).

    Args:
        scenario: a loaded scenario with one TricyclePlant instance.
    """
    roles = scenario_roles(scenario)
    if "plant" not in roles:
        raise DesignError(f"scenario {scenario.name}: no TricyclePlant instance")
    names = [f.name for f in fields(plant_model.PlantParameters)]
    pp = _numbers(
        {**port_defaults(PLANT_PORTS), **scenario.instances[roles["plant"]].parameters},
        roles["plant"],
        names,
    )
    p = plant_model.PlantParameters(
        **{f.name: pp[f.name] for f in fields(plant_model.PlantParameters)}
    )
    try:
        p.check()
    except ValueError as err:
        raise ScenarioError(f"scenario {scenario.name}: plant parameter {err}") from None
    return p


def _numbers(
    values: dict[str, Any], instance: str, required: Sequence[str] = ()
) -> dict[str, float]:
    """The numeric parameters as floats (text parameters such as file names are left out).

    A name in ``required`` whose value is not a number is the scenario's error.
    """
    out = {}
    for key, value in values.items():
        if isinstance(value, int | float):
            out[key] = float(value)
        elif key in required:
            raise ScenarioError(
                f"instances.{instance}.parameters.{key}: expected a number, got {value!r}"
            )
    return out


def _gs_order(scenario: Scenario, roles: dict[str, str]) -> tuple[str, ...]:
    """The master's Gauss-Seidel order, as roles, from the components' declared feedthrough.

    The same rule and the same dependency tables as the master (which reads them from the
    model descriptions the build writes from these ``Port`` tables), without needing FMUs.
    """
    ports = {"plant": PLANT_PORTS, "motor": MOTOR_PORTS, "path": PATH_PORTS}
    role_of = {name: role for role, name in roles.items()}
    feedthrough = {
        name: {p.name: frozenset(p.depends_on) for p in ports[role] if p.causality == "output"}
        for role, name in roles.items()
    }
    edges = []
    for src, dst in scenario.connections:
        si, _, sv = src.partition(".")
        di, _, dv = dst.partition(".")
        edges.append((si, sv, di, dv))
    order = graph.execution_order(list(scenario.instances), edges, feedthrough)
    return tuple(role_of[name] for name in order)


def loop_setup(scenario: Scenario) -> LoopSetup:
    """Resolve a scenario's standard closed loop (plant, motor control, path control).

    Raises :class:`DesignError` unless the scenario is that loop with the standard wiring and
    the steering-angle loop on (``steer_mode = 0``).

    Args:
        scenario: a loaded scenario.
    """
    roles = scenario_roles(scenario)
    missing = {"plant", "motor", "path"} - set(roles)
    if missing:
        raise DesignError(
            f"scenario {scenario.name}: the closed-loop check needs a TricyclePlant, a "
            f"MotorControl and a PathController; missing {', '.join(sorted(missing))}"
        )
    motor = {**port_defaults(MOTOR_PORTS), **scenario.instances[roles["motor"]].parameters}
    path = {**port_defaults(PATH_PORTS), **scenario.instances[roles["path"]].parameters}
    if int(motor["steer_mode"]) != 0:
        raise DesignError(
            f"scenario {scenario.name}: motor steer_mode = {motor['steer_mode']!r}; the "
            "closed loop needs the steering-angle loop (steer_mode = 0)"
        )
    if int(path.get("path_type", 0)) != 0:
        raise DesignError(
            f"scenario {scenario.name}: path path_type = {path['path_type']!r}; the design "
            "tool linearizes about straight-line motion (path_type = 0)"
        )
    if not float(path["v_cruise"]) > 0.0:
        raise DesignError(
            f"scenario {scenario.name}: path v_cruise = {path['v_cruise']!r}; the "
            "linearization is about forward motion (v_cruise > 0)"
        )
    return LoopSetup(
        plant=plant_parameters(scenario),
        motor=_numbers(motor, roles["motor"], list(port_defaults(MOTOR_PORTS))),
        path=_numbers(path, roles["path"], _PATH_NUMBERS),
        names=roles,
        multiples={role: scenario.instances[name].step_multiple for role, name in roles.items()},
        base_step=scenario.base_step,
        algorithm=scenario.algorithm,
        order=_gs_order(scenario, roles),
    )
