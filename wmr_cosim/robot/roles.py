"""The paper's three-instance loop: which instance plays which part, and its standard wiring.

The one place that answers "which instance is the plant, the motor control, the path
controller": :func:`loop_roles` for the tools that read results (plots, summaries, metrics of
compare and sweep), which accept any scenario and use what they find; :func:`paper_roles` for
the tools that know the robot's equations beyond the FMUs (the monolithic reference, the
design tool), which accept a scenario only if its instances are our components, at most one of
each, connected port by name as in the paper's scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from wmr_cosim.errors import ScenarioError, WmrCosimError
from wmr_cosim.scenario import Scenario

#: our component -> the part it plays in the loop
ROLE_OF_COMPONENT = {
    "TricyclePlant": "plant",
    "TricyclePlantQuasiStatic": "plant",
    "MotorControl": "motor",
    "PathController": "path",
    "CurrentLimiter": "amplifier",
}

#: role -> the instance name the paper's scenarios use (a swapped-in FMU keeps it)
CONVENTIONAL_NAMES = {"plant": "plant", "motor": "motor", "path": "path", "amplifier": "amp"}

#: (source role, output, target role, input) of the paper's loop
STANDARD_WIRING = frozenset(
    {
        ("plant", "x", "path", "x"),
        ("plant", "y", "path", "y"),
        ("plant", "theta", "path", "theta"),
        ("plant", "v", "path", "v"),
        ("path", "alpha_ref", "motor", "alpha_ref"),
        ("path", "v_ref", "motor", "v_ref"),
        ("plant", "alpha", "motor", "alpha"),
        ("plant", "omega_steer", "motor", "omega_steer"),
        ("plant", "omega_drive", "motor", "omega_drive"),
        ("motor", "u_drive", "plant", "u_drive"),
        ("motor", "u_steer", "plant", "u_steer"),
    }
)


#: with a current-limiting amplifier between the motor control and the plant: these
#: connections replace the motor control's voltages to the plant (scenarios/current_limit.toml)
AMPLIFIER_WIRING = frozenset(
    {
        ("motor", "u_drive", "amplifier", "u_drive_cmd"),
        ("motor", "u_steer", "amplifier", "u_steer_cmd"),
        ("amplifier", "u_drive", "plant", "u_drive"),
        ("amplifier", "u_steer", "plant", "u_steer"),
        ("plant", "i_drive", "amplifier", "i_drive"),
        ("plant", "i_steer", "amplifier", "i_steer"),
    }
)
_DIRECT_VOLTAGES = frozenset(
    {("motor", "u_drive", "plant", "u_drive"), ("motor", "u_steer", "plant", "u_steer")}
)


@dataclass(frozen=True)
class Roles:
    """Instance names of the path controller, the motor control and the plant."""

    path: str = "path"
    motor: str = "motor"
    plant: str = "plant"


#: the roles under the paper's instance names
PAPER_NAMES = Roles()


def loop_roles(scenario: Scenario) -> Roles:
    """Which instance plays which part, for reading results; no check of the wiring.

    The plant and the path controller are the instances of our components (by FMU, also a
    path to one of our FMU files), else the instances with the paper's names; the motor
    control is whatever feeds the plant's drive voltage (so a swapped-in motor loop counts),
    else our MotorControl, else the paper's name. A part that no instance plays gets the
    paper's name, which then names no instance.

    Args:
        scenario: the scenario to read.
    """
    by_kind = {}
    for inst in scenario.instances.values():
        role = ROLE_OF_COMPONENT.get(inst.kind or "")
        if role is not None:
            by_kind.setdefault(role, inst.name)
    plant = by_kind.get("plant", CONVENTIONAL_NAMES["plant"])
    feeds = {dst: src for src, dst in scenario.connections}
    fed_by = feeds.get(f"{plant}.u_drive")
    feeder = scenario.instances.get(fed_by.partition(".")[0]) if fed_by else None
    if feeder is not None and ROLE_OF_COMPONENT.get(feeder.kind or "") == "amplifier":
        fed_by = feeds.get(f"{feeder.name}.u_drive_cmd")  # the motor control is behind it
    motor = (
        fed_by.partition(".")[0] if fed_by else by_kind.get("motor", CONVENTIONAL_NAMES["motor"])
    )
    return Roles(path=by_kind.get("path", CONVENTIONAL_NAMES["path"]), motor=motor, plant=plant)


def port_defaults(ports: Any) -> dict[str, Any]:
    """Start values of a component's parameters and inputs, from its ``Port`` table.

    Args:
        ports: a component slave's ``PORTS`` table.
    """
    return {p.name: p.start for p in ports if p.causality in ("parameter", "input")}


def paper_roles(
    scenario: Scenario, *, who: str, error: type[WmrCosimError] = ScenarioError
) -> dict[str, str]:
    """Role ("plant", "motor", "path") -> instance name, checking the wiring.

    Args:
        scenario: the scenario to read.
        who: how messages start (the tool's name), e.g. ``"monolithic reference"``.
        error: the exception raised when the scenario is not the paper's loop.
    """
    roles: dict[str, str] = {}
    for inst in scenario.instances.values():
        role = ROLE_OF_COMPONENT.get(inst.kind or "")
        if role is None:
            raise error(
                f"{who}: instance {inst.name!r} ({inst.fmu}) is not one of "
                f"{', '.join(ROLE_OF_COMPONENT)}; only the paper's loop of those is supported"
            )
        if role in roles:
            raise error(f"{who}: two {inst.kind} instances")
        roles[role] = inst.name
    name_to_role = {v: k for k, v in roles.items()}
    wiring = set()
    for src, dst in scenario.connections:
        si, _, sv = src.partition(".")
        di, _, dv = dst.partition(".")
        wiring.add((name_to_role[si], sv, name_to_role[di], dv))
    standard = STANDARD_WIRING
    if "amplifier" in roles:
        standard = (STANDARD_WIRING - _DIRECT_VOLTAGES) | AMPLIFIER_WIRING
    expected = {w for w in standard if w[0] in roles and w[2] in roles}
    if wiring != expected:
        raise error(
            f"{who}: only the standard wiring is supported; it differs in "
            f"{sorted(wiring ^ expected)}"
        )
    return roles
