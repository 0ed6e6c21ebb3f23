"""FMI 3.0 model descriptions from the components' ``Port`` tables (pythonfmu3's XML, completed).

pythonfmu3 0.3.4 writes units on the variables but no UnitDefinitions, no min/max, no
output dependencies, start values rounded to 16 significant digits, and a
``canHandleVariableCommunicationStepSize`` flag copied from another option
(``fmi3slave.py``, ``to_xml``: it uses the last common option's value). This
completes its ``modelDescription.xml`` from the same ``Port`` tables the slave registers its
variables from (as :mod:`wmr_cosim.build.model_description` does for FMI 2.0), with the
dependencies of Model Exchange's derivatives and event indicators passed in by the builder.
"""

from __future__ import annotations

from collections.abc import Mapping
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from wmr_cosim.build.model_description import UNITS

# FMI 3.0 (section 2.4.1): the order of the model description's elements
_ORDER = (
    "ModelExchange",
    "CoSimulation",
    "ScheduledExecution",
    "UnitDefinitions",
    "TypeDefinitions",
    "LogCategories",
    "DefaultExperiment",
    "ModelVariables",
    "ModelStructure",
)

# capability flags of the FMI 2.0 editions, in FMI 3.0 spelling; pythonfmu3's defaults for
# the rest (needsExecutionTool="true": the FMU needs a Python interpreter)
CAPABILITIES = {
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "canHandleVariableCommunicationStepSize": "true",  # CoSimulation only
}


def finish_model_description3(
    xml: bytes,
    ports,
    dependencies: Mapping[str, tuple[str, ...]] | None = None,
) -> bytes:
    """Add UnitDefinitions, min/max, dependencies and the right flags to pythonfmu3's XML.

    Args:
        xml: pythonfmu3's modelDescription.xml.
        ports: the component's ``PORTS`` (and ``EVENT_INDICATORS``).
        dependencies: variable name -> names of the variables it depends on, for the
            ``ModelStructure`` entries that are not outputs' direct feedthrough from the Port
            table (Model Exchange: state derivatives, event indicators, and the outputs'
            dependence on the continuous states). None: outputs get their ports'
            ``depends_on`` only.
    """
    root = ET.fromstring(xml)
    for element in root.iter():  # drop pythonfmu3's own indentation before re-indenting
        if element.text is not None and not element.text.strip():
            element.text = None
        element.tail = None
    by_name = {p.name: p for p in ports}
    variables = root.find("ModelVariables")
    vr_of: dict[str, str] = {}
    used_units = set()
    for var in variables:
        name = var.get("name")
        vr_of[name] = var.get("valueReference")
        unit = var.get("unit")
        if unit:
            used_units.add(unit)
        port = by_name.get(name)
        if port is None:
            continue
        if var.get("start") is not None and not port.string:
            # pythonfmu3 writes 16 significant digits; 17 (repr) give the value back exactly
            var.set("start", str(int(port.start)) if port.integer else repr(float(port.start)))
        for bound in ("min", "max"):
            value = getattr(port, bound)
            if value is not None:
                var.set(bound, str(int(value)) if port.integer else repr(float(value)))
        if var.tag == "Float64" and getattr(port, "nominal", None) is not None:
            var.set("nominal", repr(float(port.nominal)))
        if getattr(port, "tunable", False) and port.causality == "parameter":
            var.set("variability", "tunable")

    for kind in ("ModelExchange", "CoSimulation"):
        element = root.find(kind)
        if element is None:
            continue
        for flag, value in CAPABILITIES.items():
            if kind == "CoSimulation" or flag != "canHandleVariableCommunicationStepSize":
                element.set(flag, value)

    if used_units:
        unit_defs = ET.Element("UnitDefinitions")
        for unit in sorted(used_units):
            u = ET.SubElement(unit_defs, "Unit", {"name": unit})
            ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
        old = root.find("UnitDefinitions")
        if old is not None:
            root.remove(old)
        root.append(unit_defs)
    # restore the standard's element order
    children = sorted(list(root), key=lambda e: _ORDER.index(e.tag))
    for child in list(root):
        root.remove(child)
    root.extend(children)

    name_of = {vr: name for name, vr in vr_of.items()}
    structure = root.find("ModelStructure")
    for entry in structure:
        name = name_of[entry.get("valueReference")]
        deps: tuple[str, ...] | None = None
        if dependencies is not None and name in dependencies:
            deps = dependencies[name]
        elif entry.tag == "Output":
            deps = by_name[name].depends_on
        if deps is None or entry.tag == "InitialUnknown":
            continue  # initial unknowns: may depend on every parameter (attribute omitted)
        entry.set("dependencies", " ".join(vr_of[d] for d in deps))
        if deps:
            entry.set("dependenciesKind", " ".join("dependent" for _ in deps))
    text = ET.tostring(root, encoding="utf-8")
    return parseString(text).toprettyxml(indent="  ", encoding="UTF-8")
