"""Scenario files in TOML: parsing and checking every field (``docs/scenarios.md``).

Loading checks every field (unknown fields, wrong types, impossible values) and raises
:class:`~wmr_cosim.errors.ScenarioError` naming the file and the field; nothing is half-loaded.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from wmr_cosim.engine.options import (
    ALGORITHMS,
    ESTIMATORS,
    FIXED_STEP_ALGORITHMS,
    LOOP_FAILURE,
    LOOP_SOLVERS,
    MULTIRATE,
    AdaptiveSettings,
    LoopSettings,
)
from wmr_cosim.engine.sources import source_from_dict
from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario.interface import parse_interface, parse_solver
from wmr_cosim.scenario.model import (
    COMPONENT_NAMES,
    EDITIONS,
    FMI_VERSIONS,
    InstanceConfig,
    Scenario,
)

_SCENARIO_KEYS = {
    "name": str,
    "description": str,
    "start_time": float,
    "stop_time": float,
    "base_step": float,
    "algorithm": str,
    "record_interval": float,
    "adaptive": dict,  # [scenario.adaptive], checked by parse_adaptive
    "loops": dict,  # [scenario.loops], checked by parse_loops
}
_INSTANCE_KEYS = {
    "fmu": str,
    "step_multiple": int,
    "parameters": dict,
    "ports": dict,
    "edition": str,
    "fmi_version": str,
    "interface": str,
    "solver": dict,
}
_TOP_KEYS = {"scenario", "instances", "connections", "sources", "record", "plots"}
_RECORD_KEYS = {"variables": list}
PLOT_KINDS = ("trajectory", "cross_track", "steering", "velocity_loop", "speed")


def _where(path: Path | None, key: str) -> str:
    return f"{path}: {key}" if path else key


def _check_type(value: Any, expected: type, where: str) -> Any:
    if expected is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(f"{where}: expected a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:  # tomllib reads integers of any size
            raise ScenarioError(f"{where}: expected a finite number, got a huge integer") from None
        if not math.isfinite(value):
            raise ScenarioError(f"{where}: expected a finite number, got {value!r}")
        return value
    if expected is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ScenarioError(f"{where}: expected an integer, got {value!r}")
    if not isinstance(value, expected):
        raise ScenarioError(f"{where}: expected {expected.__name__}, got {value!r}")
    return value


def _check_keys(table: dict, allowed, where: str) -> None:
    for key in table:
        if key not in allowed:
            raise ScenarioError(
                f"{where}: unknown field {key!r}; expected one of {sorted(allowed)}"
            )


def _parse_connection(item: Any, where: str) -> tuple[str, str]:
    if isinstance(item, str):
        src, arrow, dst = item.partition("->")
        if not arrow:
            raise ScenarioError(
                f"{where}: expected 'instance.output -> instance.input', got {item!r}"
            )
    elif isinstance(item, dict):
        _check_keys(item, {"from", "to"}, where)
        if "from" not in item or "to" not in item:
            raise ScenarioError(f"{where}: a connection table needs 'from' and 'to'")
        src, dst = item["from"], item["to"]
        if not isinstance(src, str) or not isinstance(dst, str):
            raise ScenarioError(f"{where}: 'from' and 'to' must be strings")
    else:
        raise ScenarioError(f"{where}: expected a string 'a.y -> b.u' or a table {{from, to}}")
    src, dst = src.strip(), dst.strip()
    for end in (src, dst):
        inst, dot, var = end.partition(".")
        if not (inst and dot and var):
            raise ScenarioError(f"{where}: {end!r} is not of the form instance.variable")
    return src, dst


def _parse_ports(table: Any, where: str) -> dict[str, str]:
    """``ports = { scenario_name = "fmu_variable_name" }``: each FMU variable used once."""
    _check_type(table, dict, where)
    ports: dict[str, str] = {}
    used: dict[str, str] = {}
    for key, value in table.items():
        if not isinstance(value, str) or not value.strip():
            raise ScenarioError(
                f"{where}.{key}: expected the FMU's variable name as a string, got {value!r}"
            )
        value = value.strip()
        if value in used:
            raise ScenarioError(
                f"{where}.{key}: FMU variable {value!r} is already mapped from {used[value]!r}; "
                "each FMU variable can stand for one scenario name only"
            )
        used[value] = key
        ports[key] = value
    return ports


def _file_parameter(table: dict, path: Path | None, where: str) -> str:
    """``{ file = "name" }`` as a String parameter: the file's absolute path.

    A relative name is relative to the scenario file's folder (as FMU paths and source tables
    are), so that the FMU, which runs elsewhere, finds the file.
    """
    if set(table) != {"file"} or not isinstance(table["file"], str) or not table["file"]:
        raise ScenarioError(
            f"{where}: expected a number, boolean, string or {{ file = 'name' }}, got {table!r}"
        )
    name = Path(table["file"]).expanduser()
    if not name.is_absolute() and path is not None:
        name = path.parent / name
    if not name.is_file():
        raise ScenarioError(f"{where}: file {str(name)!r} not found")
    return str(name.resolve())


def parse_scenario(data: dict[str, Any], path: Path | None = None) -> Scenario:
    """Check a scenario given as a dict (as read from TOML) and return a :class:`Scenario`."""
    _check_keys(data, _TOP_KEYS, _where(path, "top level"))
    head = data.get("scenario", {})
    _check_type(head, dict, _where(path, "[scenario]"))
    _check_keys(head, _SCENARIO_KEYS, _where(path, "[scenario]"))
    values = {
        k: _check_type(v, _SCENARIO_KEYS[k], _where(path, f"scenario.{k}")) for k, v in head.items()
    }
    for key in ("stop_time", "base_step"):
        if key not in values:
            raise ScenarioError(f"{_where(path, 'scenario')}: missing field {key!r}")
    start = values.get("start_time", 0.0)
    if values["base_step"] <= 0.0:
        raise ScenarioError(f"{_where(path, 'scenario.base_step')}: must be > 0 s")
    if values["stop_time"] <= start:
        raise ScenarioError(
            f"{_where(path, 'scenario.stop_time')}: {values['stop_time']} must be after "
            f"start_time {start}"
        )
    if "record_interval" in values and values["record_interval"] <= 0.0:
        raise ScenarioError(f"{_where(path, 'scenario.record_interval')}: must be > 0 s")
    algorithm = values.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        raise ScenarioError(f"{_where(path, 'scenario.algorithm')}: expected one of {ALGORITHMS}")
    adaptive = None
    if "adaptive" in values:
        adaptive = parse_adaptive(values["adaptive"], _where(path, "scenario.adaptive"))
    loops = None
    if "loops" in values:
        loops = parse_loops(values["loops"], _where(path, "scenario.loops"))
        if loops.active and algorithm == "adaptive":
            raise ScenarioError(
                f"{_where(path, 'scenario.loops.solver')}: loops are solved within a fixed-step "
                "algorithm ('gauss-seidel' or 'jacobi'), not with algorithm = 'adaptive'"
            )

    raw_instances = data.get("instances")
    if not isinstance(raw_instances, dict) or not raw_instances:
        raise ScenarioError(f"{_where(path, '[instances]')}: at least one instance is needed")
    instances = {}
    for name, table in raw_instances.items():
        where = _where(path, f"instances.{name}")
        _check_type(table, dict, where)
        _check_keys(table, _INSTANCE_KEYS, where)
        if "fmu" not in table:
            raise ScenarioError(f"{where}: missing field 'fmu' (a component name or a path)")
        fmu = _check_type(table["fmu"], str, f"{where}.fmu")
        if fmu not in COMPONENT_NAMES and not fmu.endswith(".fmu"):
            raise ScenarioError(
                f"{where}.fmu: {fmu!r} is neither one of {COMPONENT_NAMES} nor a path to a .fmu"
            )
        multiple = _check_type(table.get("step_multiple", 1), int, f"{where}.step_multiple")
        if multiple < 1:
            raise ScenarioError(f"{where}.step_multiple: must be an integer >= 1")
        params = _check_type(table.get("parameters", {}), dict, f"{where}.parameters")
        for key, value in params.items():
            if isinstance(value, dict):  # { file = "name" }: a file next to the scenario
                params[key] = value = _file_parameter(value, path, f"{where}.parameters.{key}")
            if isinstance(value, float) and not math.isfinite(value):
                raise ScenarioError(f"{where}.parameters.{key}: expected a finite number")
            if isinstance(value, int) and not -(2**63) <= value < 2**63:
                raise ScenarioError(f"{where}.parameters.{key}: integer out of TOML's 64-bit range")
            if isinstance(value, list) and all(
                isinstance(v, int | float) and math.isfinite(v) for v in value
            ):
                continue  # an FMI 3.0 array parameter (row-major), checked against the FMU
            if not isinstance(value, int | float | str | bool):
                raise ScenarioError(
                    f"{where}.parameters.{key}: expected a number, boolean, string or a list "
                    "of numbers (an FMI 3.0 array)"
                )
        ports = _parse_ports(table.get("ports", {}), f"{where}.ports")
        edition = _check_type(table.get("edition", "python"), str, f"{where}.edition")
        fmi_version = _check_type(table.get("fmi_version", "2.0"), str, f"{where}.fmi_version")
        if edition not in EDITIONS:
            raise ScenarioError(f"{where}.edition: {edition!r} is not one of {EDITIONS}")
        if fmi_version not in FMI_VERSIONS:
            raise ScenarioError(
                f"{where}.fmi_version: {fmi_version!r} is not one of {FMI_VERSIONS}"
            )
        if fmu not in COMPONENT_NAMES and ("edition" in table or "fmi_version" in table):
            raise ScenarioError(
                f"{where}: 'edition' and 'fmi_version' choose a build of one of our components "
                f"({', '.join(COMPONENT_NAMES)}); {fmu!r} is a path to an FMU file"
            )
        interface = parse_interface(table.get("interface"), where)
        solver = parse_solver(table.get("solver"), interface, where)
        instances[name] = InstanceConfig(
            name, fmu, multiple, dict(params), ports, edition, fmi_version, interface, solver
        )

    # a table "instance.input" = "instance.output" (each input fed once by construction), or a
    # top-level list of "a.y -> b.u" strings / {from, to} tables
    raw_conn = data.get("connections", {})
    if isinstance(raw_conn, dict):
        items = []
        for target, source in raw_conn.items():
            if not isinstance(source, str):
                raise ScenarioError(
                    f"{_where(path, f'connections.{target!r}')}: expected the source as a string "
                    "'instance.output'"
                )
            items.append({"from": source, "to": target})
        raw_conn = items
    _check_type(raw_conn, list, _where(path, "connections"))
    connections = [
        _parse_connection(item, _where(path, f"connections[{i}]"))
        for i, item in enumerate(raw_conn)
    ]
    for i, (src, dst) in enumerate(connections):
        for end in (src, dst):
            if end.partition(".")[0] not in instances:
                raise ScenarioError(
                    f"{_where(path, f'connections[{i}]')}: unknown instance in {end!r}; "
                    f"instances are {sorted(instances)}"
                )

    raw_sources = data.get("sources", {})
    _check_type(raw_sources, dict, _where(path, "[sources]"))
    sources = {}
    for target, spec in raw_sources.items():
        where = _where(path, f"sources.{target!r}")
        inst = target.partition(".")[0]
        if inst not in instances or "." not in target:
            raise ScenarioError(
                f"{where}: expected instance.input with an instance of {sorted(instances)}"
            )
        _check_type(spec, dict, where)
        sources[target] = source_from_dict(spec, where, base_dir=path.parent if path else None)

    record_table = data.get("record", {})
    _check_type(record_table, dict, _where(path, "[record]"))
    _check_keys(record_table, _RECORD_KEYS, _where(path, "[record]"))
    record = record_table.get("variables")
    if record is not None:
        _check_type(record, list, _where(path, "record.variables"))
        for i, name in enumerate(record):
            if not isinstance(name, str) or name.partition(".")[0] not in instances:
                raise ScenarioError(
                    f"{_where(path, f'record.variables[{i}]')}: expected instance.variable, "
                    f"got {name!r}"
                )

    plots_table = data.get("plots", {})
    _check_type(plots_table, dict, _where(path, "[plots]"))
    _check_keys(plots_table, {"kinds"}, _where(path, "[plots]"))
    plots = _check_type(plots_table.get("kinds", []), list, _where(path, "plots.kinds"))
    for kind in plots:
        if kind not in PLOT_KINDS:
            raise ScenarioError(
                f"{_where(path, 'plots.kinds')}: unknown plot {kind!r}; expected {PLOT_KINDS}"
            )

    return Scenario(
        path=path,
        name=values.get("name", path.stem if path else "scenario"),
        description=values.get("description", ""),
        instances=instances,
        connections=connections,
        sources=sources,
        start_time=start,
        stop_time=values["stop_time"],
        base_step=values["base_step"],
        algorithm=algorithm,
        record_interval=values.get("record_interval"),
        record=record,
        plots=list(plots),
        adaptive=adaptive,
        loops=loops,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a TOML scenario file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read scenario file ({err.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: TOML syntax error: {err}") from None
    return parse_scenario(data, path)


def parse_override(text: str) -> tuple[str, float | int | bool | str]:
    """Parse ``instance.variable=value`` from ``--set`` (value: number, true/false or text)."""
    key, eq, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not eq or "." not in key or not raw:
        raise ScenarioError(f"--set {text!r}: expected instance.variable=value")
    if raw.lower() in ("true", "false"):
        return key, raw.lower() == "true"
    try:
        return key, int(raw)
    except ValueError:
        pass
    try:
        value = float(raw)
    except ValueError:
        return key, raw
    if not math.isfinite(value):
        raise ScenarioError(f"--set {text!r}: value must be finite")
    return key, value


_NUMBER_FIELDS = ("tolerance", "rtol", "min_step", "max_step", "initial_step", "step_quantum")
_CHOICES = {
    "base_algorithm": FIXED_STEP_ALGORITHMS,
    "estimator": ESTIMATORS,
    "multirate": MULTIRATE,
}


def parse_adaptive(table: Any, where: str = "scenario.adaptive") -> AdaptiveSettings:
    """Check a ``[scenario.adaptive]`` table (as read from TOML) and return the settings.

    Args:
        table: the table: field name -> value (fields of :class:`AdaptiveSettings`).
        where: where the table came from (file and table), for messages.

    Raises:
        ScenarioError: an unknown field, a wrong type or an impossible value, naming it.
    """
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where}: expected a table, got {table!r}")
    known = {f.name for f in fields(AdaptiveSettings)}
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key not in known:
            raise ScenarioError(f"{where}: unknown field {key!r}; expected one of {sorted(known)}")
        if key in _NUMBER_FIELDS or key == "safety":
            values[key] = _positive(value, f"{where}.{key}", zero_ok=key == "rtol")
        elif key in _CHOICES:
            if value not in _CHOICES[key]:
                raise ScenarioError(
                    f"{where}.{key}: expected one of {_CHOICES[key]}, got {value!r}"
                )
            values[key] = value
        else:  # nominal
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{where}.nominal: expected a table 'instance.variable' = x")
            nominal = {}
            for name, x in value.items():
                if "." not in name:
                    raise ScenarioError(
                        f"{where}.nominal: expected 'instance.variable' names, got {name!r}"
                    )
                nominal[name] = _positive(x, f"{where}.nominal.{name!r}")
            values[key] = nominal
    settings = AdaptiveSettings(**values)
    if not settings.safety < 1.0:
        raise ScenarioError(f"{where}.safety: must be below 1, got {settings.safety!r}")
    return settings


def _positive(value: Any, where: str, zero_ok: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise ScenarioError(f"{where}: expected a finite number, got a huge integer") from None
    if not (math.isfinite(value) and (value > 0.0 or zero_ok and value == 0.0)):
        bound = ">= 0" if zero_ok else "> 0"
        raise ScenarioError(f"{where}: expected a finite number {bound}, got {value!r}")
    return value


def parse_loops(table: Any, where: str = "scenario.loops") -> LoopSettings:
    """Check a ``[scenario.loops]`` table (as read from TOML) and return the settings.

    Args:
        table: the table: field name -> value (fields of :class:`LoopSettings`).
        where: where the table came from (file and table), for messages.

    Raises:
        ScenarioError: an unknown field, a wrong type or an impossible value, naming it.
    """
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where}: expected a table, got {table!r}")
    known = {f.name for f in fields(LoopSettings)}
    values: dict[str, Any] = {}
    for key, value in table.items():
        here = f"{where}.{key}"
        if key not in known:
            raise ScenarioError(f"{where}: unknown field {key!r}; expected one of {sorted(known)}")
        if key == "solver":
            if value not in LOOP_SOLVERS:
                raise ScenarioError(f"{here}: expected one of {LOOP_SOLVERS}, got {value!r}")
            values[key] = value
        elif key == "on_failure":
            if value not in LOOP_FAILURE:
                raise ScenarioError(f"{here}: expected one of {LOOP_FAILURE}, got {value!r}")
            values[key] = value
        elif key in ("tolerance", "relaxation"):
            values[key] = _positive(value, here)
        elif key == "max_iterations":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ScenarioError(f"{here}: expected an integer >= 1, got {value!r}")
            values[key] = value
        elif key in ("aitken", "iterate"):
            if not isinstance(value, bool):
                raise ScenarioError(f"{here}: expected true or false, got {value!r}")
            values[key] = value
        else:  # nominal
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{here}: expected a table 'instance.variable' = x")
            nominal = {}
            for name, x in value.items():
                if "." not in name:
                    raise ScenarioError(f"{here}: expected 'instance.variable' names, got {name!r}")
                nominal[name] = _positive(x, f"{here}.{name!r}")
            values[key] = nominal
    settings = LoopSettings(**values)
    if settings.iterate and not settings.active:
        raise ScenarioError(
            f"{where}.iterate: iterating needs a solver; set solver = 'fixed-point' or 'newton'"
        )
    return settings
