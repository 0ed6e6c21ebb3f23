"""SSP export: a scenario as an SSP 1.0 archive (``wmr-cosim export-ssp``)."""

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

from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario.model import Scenario
from wmr_cosim.scenario.ssp.schema import (
    BASE_UNITS,
    FMU_TYPE,
    NS,
    OSP_ANNOTATION,
    OSP_NS,
    PARAMETER_SET_TYPE,
    SSD_NAME,
    WMR_ANNOTATION,
    WMR_NS,
    log,
    qname,
    schema_errors,
)


def _float_text(value: float) -> str:
    return repr(float(value))


def unit_of(mv: Any) -> str | None:
    if mv.unit:
        return mv.unit
    if mv.declaredType is not None and mv.declaredType.unit:
        return mv.declaredType.unit
    return None


def _connector_type(parent: etree._Element, mv: Any) -> None:
    """The ssc type element of a connector (none for Enumeration/Binary: left to the FMU)."""
    if mv.type == "Real":
        attrib = {"unit": unit_of(mv)} if unit_of(mv) else {}
        etree.SubElement(parent, qname("ssc", "Real"), attrib)
    elif mv.type in ("Integer", "Boolean", "String"):
        etree.SubElement(parent, qname("ssc", mv.type))


def _parameter_value(parent: etree._Element, mv: Any, value: Any, where: str) -> None:
    if mv.type == "Real":
        attrib = {"value": _float_text(value)}
        if unit_of(mv):
            attrib["unit"] = unit_of(mv)
        etree.SubElement(parent, qname("ssv", "Real"), attrib)
    elif mv.type in ("Integer", "Enumeration"):
        etree.SubElement(parent, qname("ssv", "Integer"), {"value": str(int(value))})
    elif mv.type == "Boolean":
        etree.SubElement(parent, qname("ssv", "Boolean"), {"value": "true" if value else "false"})
    elif mv.type == "String":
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


def _parameter_set(name: str, entries: list[tuple[Any, Any]], units: dict[str, Any], where: str):
    pset = etree.Element(
        qname("ssv", "ParameterSet"),
        {"version": "1.0", "name": name},
        nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
    )
    params = etree.SubElement(pset, qname("ssv", "Parameters"))
    used_units = []
    for mv, value in entries:
        p = etree.SubElement(params, qname("ssv", "Parameter"), {"name": mv.name})
        _parameter_value(p, mv, value, f"{where}.{mv.name}")
        if mv.type == "Real" and unit_of(mv) and unit_of(mv) not in used_units:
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


def export_ssp(
    scenario: Scenario,
    path: str | Path,
    *,
    parameter_files: bool = False,
    fmu_dir: Path | None = None,
    rebuild: bool = True,
) -> Path:
    """Write ``scenario`` as an SSP 1.0 archive at ``path`` and return the path.

    The scenario is checked by the master first (FMUs, parameters, connections, units), so
    only a runnable system is exported. ``parameter_files=True`` writes each instance's
    parameter values to ``resources/INSTANCE.ssv`` instead of inline parameter sets.
    Variables renamed through a ``ports`` table are written with the FMU's own names.
    """
    import fmpy

    from wmr_cosim.version import __version__ as version

    path = Path(path)
    sim = scenario.cosimulation(fmu_dir=fmu_dir, rebuild=rebuild)
    sim.check()  # raises a WmrCosimError for anything the master would refuse
    mds = {spec.name: fmpy.read_model_description(str(spec.fmu), validate=False)
           for spec in sim.instances}  # fmt: skip
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}
    resources = _resource_names(spec.fmu for spec in sim.instances)
    units: dict[str, Any] = {}
    for md in mds.values():
        for unit in md.unitDefinitions:
            units.setdefault(unit.name, unit.baseUnit)

    connected_inputs = {c.target for c in sim.connections}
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
    for spec in sim.instances:
        md = mds[spec.name]
        comp = etree.SubElement(
            elements,
            qname("ssd", "Component"),
            {
                "name": spec.name,
                "type": FMU_TYPE,
                "source": resources[spec.fmu.resolve()],
                "implementation": "CoSimulation",
            },
        )
        connectors = etree.SubElement(comp, qname("ssd", "Connectors"))
        for mv in md.modelVariables:
            kind = mv.causality
            if kind not in ("input", "output", "parameter", "calculatedParameter"):
                continue
            if kind == "input" and f"{spec.name}.{mv.name}" not in connected_inputs:
                continue
            conn = etree.SubElement(
                connectors, qname("ssd", "Connector"), {"name": mv.name, "kind": kind}
            )
            _connector_type(conn, mv)
            if mv.type == "Real" and unit_of(mv):
                used_units.add(unit_of(mv))
        entries = [
            (variables[spec.name][name], value) for name, value in start_values[spec.name].items()
        ]
        if entries:
            where = f"instances.{spec.name}.parameters"
            pset = _parameter_set(spec.name, entries, units, where)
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
            for name, data in extra_files.items():
                zf.writestr(name, data)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)
    return path
