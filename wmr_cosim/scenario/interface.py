"""The scenario fields that choose how an instance runs: ``interface`` and its ``solver``.

``interface = "co-simulation" | "model-exchange"`` (absent: co-simulation where the FMU has
it, else model exchange, decided when the FMU is read) and ``[instances.NAME.solver]`` with
``method``, ``rtol``, ``max_step`` and ``max_num_steps`` (docs/scenarios.md),
checked here for every format (TOML; SSP carries the same fields as annotations).
"""

from __future__ import annotations

from typing import Any

from wmr_cosim.engine.model_description import INTERFACES
from wmr_cosim.engine.solver_options import SolverSettings
from wmr_cosim.errors import ScenarioError

SOLVER_KEYS = ("method", "rtol", "max_step", "max_num_steps")


def parse_interface(value: Any, where: str) -> str | None:
    """The ``interface`` field (None when absent); ScenarioError naming ``where`` if bad."""
    if value is None:
        return None
    if value not in INTERFACES:
        raise ScenarioError(
            f"{where}.interface: expected one of {', '.join(INTERFACES)}, got {value!r}"
        )
    return str(value)


def parse_solver(table: Any, interface: str | None, where: str) -> SolverSettings | None:
    """The ``[instances.NAME.solver]`` table (None when absent), checked field by field."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise ScenarioError(f"{where}.solver: expected a table, got {table!r}")
    if interface == "co-simulation":
        raise ScenarioError(
            f'{where}.solver: solver settings apply to interface = "model-exchange"; this '
            "instance runs as co-simulation (the FMU integrates itself)"
        )
    for key in table:
        if key not in SOLVER_KEYS:
            raise ScenarioError(
                f"{where}.solver: unknown field {key!r}; expected one of {', '.join(SOLVER_KEYS)}"
            )
    values = dict(table)
    for key in ("rtol", "max_step"):
        if isinstance(values.get(key), int) and not isinstance(values.get(key), bool):
            values[key] = float(values[key])
    settings = SolverSettings(**values)
    for name, problem in settings.problems():
        raise ScenarioError(f"{where}.solver.{name}: {problem}")
    return settings


def solver_table(settings: SolverSettings | None) -> dict[str, Any]:
    """The fields of a solver table that differ from the defaults (for writing scenarios)."""
    if settings is None:
        return {}
    default = SolverSettings()
    return {
        key: getattr(settings, key)
        for key in SOLVER_KEYS
        if getattr(settings, key) != getattr(default, key) and getattr(settings, key) is not None
    }
