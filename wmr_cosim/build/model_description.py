"""Model descriptions from the components' ``Port`` tables (units, bounds, dependencies).

pythonfmu cannot write units, min/max, output dependencies or initial unknowns; the build
completes its ``modelDescription.xml`` from the same ``Port`` table the slave registers its
variables from, so the two cannot drift. It also writes what importers show: display units
(``deg`` for angles, ``deg/s`` or ``rpm`` for angular speeds), ``nominal`` values, ``tunable``
parameters, start values in their shortest exact form (pythonfmu writes ``%.16g``, so
``0.07`` becomes ``0.07000000000000001``), and the wmr-cosim version in ``generationTool``.
"""

from __future__ import annotations

import math
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

# SI base-unit exponents of every unit the components use (FMI 2.0 BaseUnit attributes)
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "s": {"s": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "rad/(s2.V)": {"rad": 1, "kg": -1, "m": -2, "s": 1, "A": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "A/s": {"A": 1, "s": -1},
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
}

# display units of a unit: name -> factor (display value = factor * value, FMI 2.0 2.2.2)
DISPLAY_UNITS: dict[str, dict[str, float]] = {
    "rad": {"deg": 180.0 / math.pi},
    "rad/s": {"deg/s": 180.0 / math.pi, "rpm": 60.0 / (2.0 * math.pi)},
}
# the display unit of a variable whose Port does not name one
DEFAULT_DISPLAY_UNIT = {"rad": "deg", "rad/s": "deg/s"}


def _start_text(pythonfmu_text: str, port_start) -> str:
    """The start value in its shortest form that reads back to the same float64.

    The Port's own start is the value the slave uses; pythonfmu's text is ``%.16g`` of it.
    """
    if isinstance(port_start, int | float) and not isinstance(port_start, bool):
        value = float(port_start)
        if math.isclose(float(pythonfmu_text), value, rel_tol=1e-15, abs_tol=1e-300):
            return repr(value)
    return repr(float(pythonfmu_text))


def finish_model_description(xml: bytes, ports, tool: str | None = None) -> bytes:
    """Add units, min/max, output dependencies and initial unknowns to pythonfmu's XML.

    Args:
        xml: pythonfmu's modelDescription.xml.
        ports: the component's ``Port`` table.
        tool: ``generationTool`` to write (None: ``wmr-cosim VERSION (PythonFMU ...)``).
    """
    root = ET.fromstring(xml)
    if tool is None:
        from wmr_cosim.version import __version__

        tool = f"wmr-cosim {__version__} ({root.get('generationTool') or 'pythonfmu'})"
    root.set("generationTool", tool)
    by_name = {p.name: p for p in ports}
    variables = root.find("ModelVariables")
    index = {}  # name -> 1-based index in ModelVariables
    used_units = set()
    for i, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        index[name] = i
        port = by_name[name]
        typed = sv[0]
        if port.causality == "output":
            # outputs are calculated from the state: no start value, listed as initial unknowns
            sv.set("initial", "calculated")
            typed.attrib.pop("start", None)
        elif port.causality == "input":
            # FMI 2.0 (section 2.2.7, case D): an input has a start value but no "initial"
            # attribute; some importers (MapleSim) reject the FMU if it is there
            sv.attrib.pop("initial", None)
        if typed.tag == "Real" and port.unit:
            typed.set("unit", port.unit)
            used_units.add(port.unit)
            display = getattr(port, "display_unit", "") or DEFAULT_DISPLAY_UNIT.get(port.unit)
            if display:
                if display not in DISPLAY_UNITS.get(port.unit, {}):
                    raise ValueError(f"{name}: no display unit {display!r} for {port.unit!r}")
                typed.set("displayUnit", display)
        if typed.tag == "Real" and getattr(port, "nominal", None) is not None:
            typed.set("nominal", repr(float(port.nominal)))
        if typed.tag == "Real" and typed.get("start") is not None:
            typed.set("start", _start_text(typed.get("start"), port.start))
        if getattr(port, "tunable", False) and port.causality == "parameter":
            sv.set("variability", "tunable")
        for bound in ("min", "max"):
            value = getattr(port, bound)
            if value is not None:
                typed.set(bound, str(int(value)) if port.integer else repr(float(value)))

    # UnitDefinitions go right after CoSimulation (FMI 2.0 element order)
    unit_defs = ET.Element("UnitDefinitions")
    for unit in sorted(used_units):
        u = ET.SubElement(unit_defs, "Unit", {"name": unit})
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
        for display, factor in DISPLAY_UNITS.get(unit, {}).items():
            ET.SubElement(u, "DisplayUnit", {"name": display, "factor": repr(factor)})
    cosim_at = list(root).index(root.find("CoSimulation"))
    root.insert(cosim_at + 1, unit_defs)

    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for port in ports:
        if port.causality != "output":
            continue
        deps = " ".join(str(index[d]) for d in port.depends_on)
        attrib = {"index": str(index[port.name]), "dependencies": deps}
        if deps:
            attrib["dependenciesKind"] = " ".join("dependent" for _ in port.depends_on)
        ET.SubElement(outputs, "Unknown", attrib)
        ET.SubElement(initial, "Unknown", {"index": str(index[port.name])})
    text = ET.tostring(root, encoding="utf-8")
    return parseString(text).toprettyxml(indent="  ", encoding="UTF-8")
