"""``design --write``: a copy of a scenario with the designed gains."""

from __future__ import annotations

import copy
import json
import re
import tomllib
from pathlib import Path
from typing import Any

from wmr_cosim.robot.design.gains import DesignError
from wmr_cosim.scenario import Scenario, load_scenario


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        return text if any(ch in text for ch in ".en") else text + ".0"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
        )
    raise TypeError(f"cannot write {value!r} as TOML")


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _toml_document(data: dict[str, Any]) -> str:
    """A TOML text for the scenario format's nesting (tables of tables, inline sources)."""
    lines: list[str] = []

    def table(prefix: list[str], body: dict[str, Any]) -> None:
        # the values of [sources] are inline tables; every other dict is a table of its own
        inline = prefix == ["sources"]
        scalars = {k: v for k, v in body.items() if inline or not isinstance(v, dict)}
        subtables = {k: v for k, v in body.items() if k not in scalars}
        if prefix and (scalars or not subtables):
            lines.append("")
            lines.append("[" + ".".join(_toml_key(p) for p in prefix) + "]")
        for k, v in scalars.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in subtables.items():
            table([*prefix, k], v)

    top = {k: v for k, v in data.items() if not isinstance(v, dict)}
    for k, v in top.items():  # only "connections" as a list can be here
        lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    table([], {k: v for k, v in data.items() if isinstance(v, dict)})
    return "\n".join(lines).lstrip("\n") + "\n"


_HEADER = re.compile(r"^\s*\[\s*([^\[\]]+?)\s*\]\s*(#.*)?$")


_ASSIGN = re.compile(r"^(\s*)([A-Za-z0-9_-]+)(\s*=\s*)([^#]*?)(\s*#.*)?$")


def _edit_parameters(text: str, changes: dict[str, dict[str, Any]]) -> str:
    """Set ``[instances.NAME.parameters]`` values in the text, keeping layout and comments."""
    lines = text.splitlines()
    for inst, values in changes.items():
        header = f"instances.{inst}.parameters"
        start = None
        for k, line in enumerate(lines):
            m = _HEADER.match(line)
            if m and re.sub(r"\s", "", m.group(1)) == header:
                start = k
                break
        pending = dict(values)
        if start is None:
            # no parameter table yet: append one after the instance's table (or at the end)
            lines += ["", f"[{header}]"] + [f"{k} = {_toml_value(v)}" for k, v in pending.items()]
            continue
        end = len(lines)
        for k in range(start + 1, len(lines)):
            if _HEADER.match(lines[k]) or lines[k].lstrip().startswith("[["):
                end = k
                break
        for k in range(start + 1, end):
            m = _ASSIGN.match(lines[k])
            if m and m.group(2) in pending:
                value = _toml_value(pending.pop(m.group(2)))
                lines[k] = f"{m.group(1)}{m.group(2)}{m.group(3)}{value}{m.group(5) or ''}"
        # keys not present yet go right after the last assignment of the table
        last = start
        for k in range(start + 1, end):
            if _ASSIGN.match(lines[k]):
                last = k
        lines[last + 1 : last + 1] = [f"{k} = {_toml_value(v)}" for k, v in pending.items()]
    return "\n".join(lines) + "\n"


def _apply_changes(data: dict[str, Any], changes: dict[str, dict[str, Any]]) -> dict[str, Any]:
    out = copy.deepcopy(data)
    for inst, values in changes.items():
        out["instances"][inst].setdefault("parameters", {}).update(values)
    return out


def _file_tables(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The tables that may name a file relative to the scenario: sources, file parameters."""
    tables = [t for t in data.get("sources", {}).values() if isinstance(t, dict)]
    for inst in data.get("instances", {}).values():
        tables += [v for v in inst.get("parameters", {}).values() if isinstance(v, dict)]
    return tables


def write_scenario(
    scenario: Scenario, changes: dict[str, dict[str, Any]], out: Path, note: str = ""
) -> Path:
    """Write a copy of ``scenario``'s file with parameters changed; it loads and runs as is.

    The original text is edited where it can be (comments and layout stay); if the edit does
    not read back as exactly the intended data, or the copy goes to another folder and the
    scenario names files relative to its own (FMUs, table sources), the file is regenerated
    from the data instead, with those paths made absolute.

    Args:
        scenario: the loaded scenario (it must have been read from a file).
        changes: instance name -> {parameter: value} to set.
        out: the file to write.
        note: a comment line put at the top (none if empty).
    """
    if scenario.path is None:
        raise DesignError("--write needs a scenario read from a file")
    text = scenario.path.read_text(encoding="utf-8")
    data = tomllib.loads(text)
    wanted = _apply_changes(data, changes)
    relocated = out.resolve().parent != scenario.path.resolve().parent
    has_relative = any(
        inst.get("fmu", "").endswith(".fmu") and not Path(inst["fmu"]).is_absolute()
        for inst in data.get("instances", {}).values()
    ) or any(
        isinstance(src, dict) and "file" in src and not Path(src["file"]).is_absolute()
        for src in _file_tables(data)
    )
    edited = (f"# {note}\n" if note else "") + _edit_parameters(text, changes)
    try:
        same = tomllib.loads(edited) == wanted
    except tomllib.TOMLDecodeError:
        same = False
    if not same or (relocated and has_relative):
        base = scenario.path.resolve().parent
        for inst in wanted.get("instances", {}).values():
            fmu = inst.get("fmu", "")
            if fmu.endswith(".fmu") and not Path(fmu).is_absolute():
                inst["fmu"] = str(base / fmu)
        for src in _file_tables(wanted):
            if "file" in src and not Path(src["file"]).is_absolute():
                src["file"] = str(base / src["file"])
        edited = (f"# {note}\n" if note else "") + _toml_document(wanted)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(edited, encoding="utf-8")
    load_scenario(out)  # the copy must load; a ScenarioError here is a bug worth seeing
    return out
