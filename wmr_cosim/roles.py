"""The paper's three-instance loop: which instance plays which part, and its standard wiring.

Shared by the tools that know the robot's equations beyond the FMUs (the monolithic
reference, the design tool): they accept a scenario only if its instances are our
components, at most one of each, connected port by name as in the paper's scenarios.
"""

from __future__ import annotations

from typing import Any

from .errors import ScenarioError, WmrCosimError
from .scenario import Scenario

#: our component -> the part it plays in the loop
ROLE_OF_COMPONENT = {"TricyclePlant": "plant", "MotorControl": "motor", "PathController": "path"}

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
                f"{who}: instance {inst.name!r} ({inst.fmu}) is not a TricyclePlant, "
                "MotorControl or PathController; only the paper's loop of those is supported"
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
    expected = {w for w in STANDARD_WIRING if w[0] in roles and w[2] in roles}
    if wiring != expected:
        raise error(
            f"{who}: only the standard wiring is supported; it differs in "
            f"{sorted(wiring ^ expected)}"
        )
    return roles
