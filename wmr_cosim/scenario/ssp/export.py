"""SSP export: a scenario as an SSP 1.0 archive (``wmr-cosim export-ssp``).

What other importers read (measured with fmpy 0.3.32 and libcosimpy 0.0.6): no String
connector unless connected (fmpy's ``simulate_ssp`` refuses them), Enumeration connectors
with their type and ``ssv:Enumeration`` values (or, for libcosim, which aborts on any
Enumeration, none and ``ssv:Integer``: ``enumerations="integers"``), files named by String
parameters bundled under ``resources/files/``, an ``ElementGeometry`` for each component, and
``[scenario.adaptive]`` and ``[scenario.loops]`` in our annotation. Every component's
parameter set has the same name (``PARAMETER_SET_NAME``), so that Ecos, which applies bindings
only through one named set per ``init``, and libcosim, which merges sets by name, see one set
for the whole system.
"""

from __future__ import annotations

import datetime
import json
import os
import re
import zipfile
from collections.abc import Iterable
from dataclasses import fields
from pathlib import Path
from typing import Any

from lxml import etree

from wmr_cosim.engine.model_description import unit_of
from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario.interface import solver_table
from wmr_cosim.scenario.model import Scenario
from wmr_cosim.scenario.ssp.schema import (
    BASE_UNITS,
    FMU_TYPE,
    NS,
    OSP_ANNOTATION,
    OSP_NS,
    PARAMETER_SET_NAME,
    PARAMETER_SET_TYPE,
    SSD_NAME,
    WMR_ANNOTATION,
    WMR_NS,
    log,
    qname,
    schema_errors,
)
from wmr_cosim.scenario.ssp.types import INTERFACE_IMPLEMENTATION, is_array, ssp_type


def _float_text(value: float) -> str:
    return repr(float(value))


def _connector_type(parent: etree._Element, mv: Any) -> None:
    """The ssc type element of a connector.

    An Enumeration names its type, defined in the SSD's ``ssd:Enumerations`` (libcosim refuses
    a whole file with an Enumeration connector without a type element).
    """
    kind = ssp_type(mv)  # FMI 3.0 Float64/Float32 are Real, its integer types Integer
    if kind == "Real":
        attrib = {"unit": unit_of(mv)} if unit_of(mv) else {}
        etree.SubElement(parent, qname("ssc", "Real"), attrib)
    elif kind in ("Integer", "Boolean", "String"):
        etree.SubElement(parent, qname("ssc", kind))
    elif mv.type == "Enumeration" and mv.declaredType is not None:
        etree.SubElement(parent, qname("ssc", "Enumeration"), {"name": mv.declaredType.name})


def _writes_connector(mv: Any, connected: bool, enumerations: str) -> bool:
    """Whether a variable becomes a connector that importers understand.

    String variables are left out unless connected (fmpy's simulate_ssp refuses String
    connectors: "Unsupported type: String"), and so is an Enumeration without a declared type
    (there is no type to name), or any Enumeration with ``enumerations="integers"`` (libcosim
    0.0.6 aborts on every Enumeration connector); their values can still be bound by name.
    """
    if mv.type == "String":
        return connected
    if mv.type == "Enumeration":
        return mv.declaredType is not None and (enumerations == "items" or connected)
    return ssp_type(mv) in ("Real", "Integer", "Boolean")


def _enumeration_item(mv: Any, value: Any, where: str) -> str:
    """The item name of Enumeration value ``value`` (an int or an item name)."""
    items = {int(i.value): i.name for i in (mv.declaredType.items or [])}
    if isinstance(value, str) and value in items.values():
        return value
    try:
        return items[int(value)]
    except (KeyError, TypeError, ValueError):
        raise ScenarioError(
            f"{value!r} is not an item of {mv.declaredType.name} "
            f"({', '.join(f'{k}={n}' for k, n in sorted(items.items()))})",
            field=where,
        ) from None


def _parameter_value(
    parent: etree._Element, mv: Any, value: Any, where: str, enumerations: str = "items"
) -> None:
    kind = ssp_type(mv)
    if is_array(mv):
        raise ScenarioError(
            f"{mv.name} is an FMI 3.0 array; SSP 1.0 parameter values are scalar", field=where
        )
    if kind == "Real":
        attrib = {"value": _float_text(value)}
        if unit_of(mv):
            attrib["unit"] = unit_of(mv)
        etree.SubElement(parent, qname("ssv", "Real"), attrib)
    elif mv.type == "Enumeration" and mv.declaredType is not None and enumerations == "items":
        etree.SubElement(
            parent,
            qname("ssv", "Enumeration"),
            {"value": _enumeration_item(mv, value, where), "name": mv.declaredType.name},
        )
    elif kind in ("Integer", "Enumeration"):
        etree.SubElement(parent, qname("ssv", "Integer"), {"value": str(int(value))})
    elif kind == "Boolean":
        etree.SubElement(parent, qname("ssv", "Boolean"), {"value": "true" if value else "false"})
    elif kind == "String":
        etree.SubElement(parent, qname("ssv", "String"), {"value": str(value)})
    else:
        raise ScenarioError(f"cannot write a {mv.type} value to SSP", field=where)


def _unit_element(parent: etree._Element, name: str, base: Any) -> None:
    unit = etree.SubElement(parent, qname("ssc", "Unit"), {"name": name})
    attrib = {}
    if base is not None:
        for key in BASE_UNITS:
            if getattr(base, key, 0):
                attrib[key] = str(int(getattr(base, key)))
        if getattr(base, "factor", 1.0) != 1.0:
            attrib["factor"] = _float_text(base.factor)
        if getattr(base, "offset", 0.0) != 0.0:
            attrib["offset"] = _float_text(base.offset)
    etree.SubElement(unit, qname("ssc", "BaseUnit"), attrib)


def _parameter_set(
    name: str,
    entries: list[tuple[Any, Any]],
    units: dict[str, Any],
    where: str,
    enumerations: str = "items",
):
    pset = etree.Element(
        qname("ssv", "ParameterSet"),
        {"version": "1.0", "name": name},
        nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
    )
    params = etree.SubElement(pset, qname("ssv", "Parameters"))
    used_units = []
    for mv, value in entries:
        p = etree.SubElement(params, qname("ssv", "Parameter"), {"name": mv.name})
        _parameter_value(p, mv, value, f"{where}.{mv.name}", enumerations)
        if ssp_type(mv) == "Real" and unit_of(mv) and unit_of(mv) not in used_units:
            used_units.append(unit_of(mv))
    if used_units:
        unit_defs = etree.SubElement(pset, qname("ssv", "Units"))
        for u in sorted(used_units):
            _unit_element(unit_defs, u, units.get(u))
    return pset


def _source_to_dict(source: Any) -> dict[str, Any] | None:
    """A wmr_cosim.engine.sources source as its scenario-file table, or None if it is not one."""
    type_name = getattr(source, "type_name", "")
    if not type_name:
        return None
    out: dict[str, Any] = {"type": type_name}
    for f in fields(source):
        if not f.init:
            continue
        value = getattr(source, f.name)
        if value is None:
            continue
        out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def _resource_names(paths: Iterable[Path]) -> dict[Path, str]:
    """One ``resources/NAME.fmu`` entry per distinct FMU file, names made unique."""
    names: dict[Path, str] = {}
    taken: set[str] = set()
    for path in paths:
        key = path.resolve()
        if key in names:
            continue
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.stem) or "fmu"
        candidate, k = f"{stem}.fmu", 2
        while candidate.lower() in taken:
            candidate, k = f"{stem}_{k}.fmu", k + 1
        taken.add(candidate.lower())
        names[key] = f"resources/{candidate}"
    return names


def _bundle_files(
    instances: Iterable[Any],
    variables: dict[str, dict[str, Any]],
    start_values: dict[str, dict[str, Any]],
) -> tuple[dict[str, str], dict[str, Path]]:
    """Move files named by String parameters into the archive: ``resources/files/NAME``.

    A String parameter whose value is the absolute path of an existing file (what a scenario's
    ``{ file = "..." }`` becomes) is exported as the relative reference
    ``resources/files/NAME`` (relative to the SSP's root), the file itself is written there,
    and ``start_values`` is changed accordingly. Returns ``"instance.variable"`` -> entry and
    entry -> file. :func:`~wmr_cosim.scenario.ssp.load_ssp` turns the reference back into the
    extracted file's path.
    """
    bundled: dict[str, str] = {}
    by_file: dict[Path, str] = {}
    taken: set[str] = set()
    for spec in instances:
        for name, value in list(start_values[spec.name].items()):
            mv = variables[spec.name].get(name)
            if mv is None or mv.type != "String" or not isinstance(value, str):
                continue
            path = Path(value)
            if not path.is_absolute() or not path.is_file():
                continue
            key = path.resolve()
            if key not in by_file:
                stem = re.sub(r"[^A-Za-z0-9_.-]", "_", path.name) or "file"
                candidate, k = stem, 2
                while candidate.lower() in taken:
                    candidate, k = f"{k}_{stem}", k + 1
                taken.add(candidate.lower())
                by_file[key] = f"resources/files/{candidate}"
            start_values[spec.name][name] = by_file[key]
            bundled[f"{spec.name}.{name}"] = by_file[key]
    return bundled, {entry: path for path, entry in by_file.items()}


def _adaptive_table(settings: Any) -> dict[str, Any]:
    """``[scenario.adaptive]`` as a table (fields left at None omitted), for the annotation."""
    table: dict[str, Any] = {}
    for f in fields(settings):
        value = getattr(settings, f.name)
        if value is None or (f.name == "nominal" and not value):
            continue
        table[f.name] = dict(value) if f.name == "nominal" else value
    return table


def export_ssp(
    scenario: Scenario,
    path: str | Path,
    *,
    parameter_files: bool = False,
    fmu_dir: Path | None = None,
    rebuild: bool = True,
    enumerations: str = "items",
) -> Path:
    """Write ``scenario`` as an SSP 1.0 archive at ``path`` and return the path.

    The scenario is checked by the master first (FMUs, parameters, connections, units), so
    only a runnable system is exported. ``parameter_files=True`` writes each instance's
    parameter values to ``resources/INSTANCE.ssv`` instead of inline parameter sets.
    Variables renamed through a ``ports`` table are written with the FMU's own names.

    Enumerations: with ``enumerations="items"`` (default, what SSP intends) Enumeration
    connectors name their type, defined in ``ssd:Enumerations``, and parameter values are
    ``ssv:Enumeration`` item names. libcosim 0.0.6 aborts the process on both ("Don't know how
    to handle Enumeration type!", measured): ``enumerations="integers"`` leaves Enumeration
    connectors out (unless connected) and writes values as ``ssv:Integer``, which libcosim,
    fmpy and our importer all read (libcosim then runs the system but leaves Enumeration
    variables at their start values: it cannot set them).

    Files: a String parameter that names an existing file (``{ file = ... }`` in a scenario)
    is bundled as ``resources/files/NAME`` and referenced by that path, relative to the
    SSP's root (:func:`~wmr_cosim.scenario.ssp.load_ssp` resolves it).
    """
    if enumerations not in ("items", "integers"):
        raise ScenarioError(
            f"expected 'items' or 'integers', got {enumerations!r}", field="enumerations"
        )
    import fmpy

    from wmr_cosim.version import __version__ as version

    path = Path(path)
    sim = scenario.cosimulation(fmu_dir=fmu_dir, rebuild=rebuild)
    sim.check()  # raises a WmrCosimError for anything the master would refuse
    kinds = sim.instance_kinds()  # name -> (FMI version, interface the run uses)
    mds = {spec.name: fmpy.read_model_description(str(spec.fmu), validate=False)
           for spec in sim.instances}  # fmt: skip
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}
    resources = _resource_names(spec.fmu for spec in sim.instances)
    units: dict[str, Any] = {}
    for md in mds.values():
        for unit in md.unitDefinitions:
            units.setdefault(unit.name, unit.baseUnit)

    connected_inputs = {c.target for c in sim.connections}
    connected_outputs = {c.source for c in sim.connections}
    start_values: dict[str, dict[str, Any]] = {
        spec.name: dict(spec.parameters) for spec in sim.instances
    }
    sources_annotation = []
    for target, source in sim.sources.items():
        table = _source_to_dict(source)
        inst, _, var = target.partition(".")
        if table is None:
            raise ScenarioError(
                f"source {source!r} is not one of the scenario source types; it cannot be "
                "written to an SSP file",
                field=f"sources.{target}",
            )
        if table["type"] == "constant":
            start_values[inst].setdefault(var, table["value"])
        else:
            log.warning(
                "%s: the %s source is kept in the wmr-cosim annotation only; other importers "
                "leave this input at its start value",
                target,
                table["type"],
            )
        sources_annotation.append((target, table))

    # all prefixes on the root: libcosim's parser sees an xmlns attribute on an annotation
    # element as a child ("Unknown algorithm: <xmlattr>") and matches the prefixes literally
    nsmap = {"ssd": NS["ssd"], "ssc": NS["ssc"], "ssv": NS["ssv"], "osp": OSP_NS, "wmr": WMR_NS}
    now = datetime.datetime.now(datetime.UTC).replace(microsecond=0).isoformat()
    root = etree.Element(
        qname("ssd", "SystemStructureDescription"),
        {
            "version": "1.0",
            "name": scenario.name,
            "generationTool": f"wmr-cosim {version}",
            "generationDateAndTime": now.replace("+00:00", "Z"),
        },
        nsmap=nsmap,
    )
    system = etree.SubElement(root, qname("ssd", "System"), {"name": scenario.name})
    if scenario.description:
        system.set("description", scenario.description)
    elements = etree.SubElement(system, qname("ssd", "Elements"))
    used_units: set[str] = set()
    extra_files: dict[str, bytes] = {}
    enumerations_used: dict[str, Any] = {}  # declared type name -> fmpy SimpleType
    bundled, bundled_files = _bundle_files(sim.instances, variables, start_values)
    for k, spec in enumerate(sim.instances):
        md = mds[spec.name]
        comp = etree.SubElement(
            elements,
            qname("ssd", "Component"),
            {
                "name": spec.name,
                "type": FMU_TYPE,
                "source": resources[spec.fmu.resolve()],
                "implementation": INTERFACE_IMPLEMENTATION[kinds[spec.name][1]],
            },
        )
        connectors = etree.SubElement(comp, qname("ssd", "Connectors"))
        for mv in md.modelVariables:
            kind = mv.causality
            if kind not in ("input", "output", "parameter", "calculatedParameter"):
                continue
            name = f"{spec.name}.{mv.name}"
            if kind == "input" and name not in connected_inputs:
                continue
            connected = name in connected_inputs or name in connected_outputs
            if is_array(mv):
                if connected:
                    raise ScenarioError(
                        f"{name} is an FMI 3.0 array; SSP 1.0 connectors are scalar, so its "
                        "connection cannot be exported",
                        field="connections",
                    )
                continue  # no SSP 1.0 connector for an array
            if not _writes_connector(mv, connected, enumerations):
                continue
            conn = etree.SubElement(
                connectors, qname("ssd", "Connector"), {"name": mv.name, "kind": kind}
            )
            _connector_type(conn, mv)
            if ssp_type(mv) == "Real" and unit_of(mv):
                used_units.add(unit_of(mv))
            if mv.type == "Enumeration" and mv.declaredType is not None:
                enumerations_used.setdefault(mv.declaredType.name, mv.declaredType)
        # where an SSP editor draws it: a row of boxes (SSP 1.0 ElementGeometry)
        etree.SubElement(
            comp,
            qname("ssd", "ElementGeometry"),
            {"x1": _float_text(30.0 * k), "y1": "0.0", "x2": _float_text(30.0 * k + 20.0),
             "y2": "20.0"},
        )  # fmt: skip
        entries = [
            (variables[spec.name][name], value) for name, value in start_values[spec.name].items()
        ]
        if entries:
            where = f"instances.{spec.name}.parameters"
            # one name for every component's set: one named set for the whole system
            pset = _parameter_set(PARAMETER_SET_NAME, entries, units, where, enumerations)
            if enumerations == "items":  # ssv:Enumeration values name a type defined here
                for mv, _value in entries:
                    if mv.type == "Enumeration" and mv.declaredType is not None:
                        enumerations_used.setdefault(mv.declaredType.name, mv.declaredType)
            bindings = etree.SubElement(comp, qname("ssd", "ParameterBindings"))
            if parameter_files:
                name = f"resources/{spec.name}.ssv"
                extra_files[name] = etree.tostring(
                    pset, xml_declaration=True, encoding="UTF-8", pretty_print=True
                )
                etree.SubElement(
                    bindings,
                    qname("ssd", "ParameterBinding"),
                    {"type": PARAMETER_SET_TYPE, "source": name},
                )
            else:
                binding = etree.SubElement(
                    bindings, qname("ssd", "ParameterBinding"), {"type": PARAMETER_SET_TYPE}
                )
                etree.SubElement(binding, qname("ssd", "ParameterValues")).append(pset)
        if spec.step_multiple != 1:
            annotations = etree.SubElement(comp, qname("ssd", "Annotations"))
            ann = etree.SubElement(
                annotations, qname("ssc", "Annotation"), {"type": OSP_ANNOTATION}
            )
            etree.SubElement(
                ann,
                f"{{{OSP_NS}}}StepSizeHint",
                {"value": _float_text(spec.step_multiple * sim.base_step)},
            )
    if sim.connections:
        connections = etree.SubElement(system, qname("ssd", "Connections"))
        for c in sim.connections:
            src_inst, _, src_var = c.source.partition(".")
            dst_inst, _, dst_var = c.target.partition(".")
            etree.SubElement(
                connections,
                qname("ssd", "Connection"),
                {
                    "startElement": src_inst,
                    "startConnector": src_var,
                    "endElement": dst_inst,
                    "endConnector": dst_var,
                },
            )
    if enumerations_used:
        enum_defs = etree.SubElement(root, qname("ssd", "Enumerations"))
        for type_name in sorted(enumerations_used):
            enum = etree.SubElement(enum_defs, qname("ssc", "Enumeration"), {"name": type_name})
            for item in enumerations_used[type_name].items:
                etree.SubElement(
                    enum, qname("ssc", "Item"), {"name": item.name, "value": str(int(item.value))}
                )
    if used_units:
        unit_defs = etree.SubElement(root, qname("ssd", "Units"))
        for u in sorted(used_units):
            _unit_element(unit_defs, u, units.get(u))

    experiment = etree.SubElement(
        root,
        qname("ssd", "DefaultExperiment"),
        {"startTime": _float_text(sim.start_time), "stopTime": _float_text(sim.stop_time)},
    )
    ann = etree.SubElement(
        etree.SubElement(experiment, qname("ssd", "Annotations")),
        qname("ssc", "Annotation"),
        {"type": OSP_ANNOTATION},
    )
    algorithm = etree.SubElement(ann, f"{{{OSP_NS}}}Algorithm")
    etree.SubElement(
        algorithm, f"{{{OSP_NS}}}FixedStepAlgorithm", {"baseStepSize": _float_text(sim.base_step)}
    )

    ann = etree.SubElement(
        etree.SubElement(root, qname("ssd", "Annotations")),
        qname("ssc", "Annotation"),
        {"type": WMR_ANNOTATION},
    )
    wmr = etree.SubElement(
        ann,
        f"{{{WMR_NS}}}Scenario",
        {
            "name": scenario.name,
            "description": scenario.description,
            "algorithm": sim.algorithm,
            "baseStep": _float_text(sim.base_step),
        },
    )
    if sim.record_interval is not None:
        wmr.set("recordInterval", _float_text(sim.record_interval))
    for spec in sim.instances:
        attrib = {"name": spec.name, "stepMultiple": str(spec.step_multiple)}
        component = scenario.instances[spec.name].component
        if component:
            attrib["component"] = component
        if spec.solver is not None:
            attrib["solver"] = json.dumps(solver_table(spec.solver))
        element = etree.SubElement(wmr, f"{{{WMR_NS}}}Instance", attrib)
        for name in spec.unconnected_inputs:  # fed by nothing on purpose (FMU names)
            etree.SubElement(element, f"{{{WMR_NS}}}Unconnected", {"input": name})
    for name in sim.record or []:
        etree.SubElement(wmr, f"{{{WMR_NS}}}Record", {"variable": name})
    for kind in scenario.plots:
        etree.SubElement(wmr, f"{{{WMR_NS}}}Plot", {"kind": kind})
    for target, table in sources_annotation:
        src = etree.SubElement(wmr, f"{{{WMR_NS}}}Source", {"target": target})
        src.text = json.dumps(table)
    if scenario.adaptive is not None:
        adaptive = etree.SubElement(wmr, f"{{{WMR_NS}}}Adaptive")
        adaptive.text = json.dumps(_adaptive_table(scenario.adaptive))
    if scenario.loops is not None:  # [scenario.loops], every field (all JSON values)
        loops = etree.SubElement(wmr, f"{{{WMR_NS}}}Loops")
        loops.text = json.dumps(
            {f.name: getattr(scenario.loops, f.name) for f in fields(scenario.loops)}
            | {"nominal": dict(scenario.loops.nominal)}
        )
    for target, entry in bundled.items():
        etree.SubElement(wmr, f"{{{WMR_NS}}}File", {"parameter": target, "source": entry})

    errors = schema_errors(root)
    for name, data in extra_files.items():
        errors += [f"{name}: {e}" for e in schema_errors(etree.fromstring(data))]
    if errors:  # a bug here, not a user error
        raise RuntimeError("the exported SSD does not validate:\n" + "\n".join(errors))

    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr(
                SSD_NAME,
                etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True),
            )
            for fmu, name in resources.items():
                zf.write(fmu, name)
            for name, source_file in sorted(bundled_files.items()):
                zf.write(source_file, name)
            for name, data in extra_files.items():
                zf.writestr(name, data)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path
