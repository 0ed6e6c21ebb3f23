"""SSP 1.0 (System Structure and Parameterization): export a scenario, import any SSP system.

Export (:func:`export_ssp`, ``wmr-cosim export-ssp SCENARIO -o FILE.ssp``) writes an SSP
archive::

    SystemStructure.ssd     components, connectors with types and units, connections,
                            parameter bindings (inline parameter sets, or .ssv files),
                            unit definitions, the default experiment
    resources/NAME.fmu      the FMUs of the scenario (ours are built first if stale)
    resources/INSTANCE.ssv  parameter values, with ``parameter_files=True``

The ``.ssd`` validates against the SSP 1.0 schema (fmpy ships it; every export is checked).
What SSP 1.0 cannot say is kept in annotations:

- ``com.opensimulationplatform``: the base step (``osp:FixedStepAlgorithm baseStepSize``) and
  each multi-rate instance's step (``osp:StepSizeHint``), which libcosim reads;
- ``org.wmr-cosim.scenario``: the algorithm, step multiples, recording, plots and signal
  sources of the scenario, so that an export re-imports to the same scenario. Constant sources
  are also written as start values of their inputs, which every importer applies; other
  sources exist only in this annotation (other tools keep such an input at its start value).

Connectors are written for every output and parameter and for the inputs that are connected
(fmpy's ``simulate_ssp`` sets every input connector each step, to 0 when nothing feeds it, so
an unconnected input must not be a connector there).

Import (:func:`load_ssp`; ``wmr-cosim run FILE.ssp``) reads any SSP 1.0 system of
co-simulation FMUs into a :class:`~wmr_cosim.scenario.Scenario`: nested systems are
flattened (instance ``sub_comp`` for component ``comp`` in system ``sub``, connections traced
through the system connectors), parameter bindings are applied at component and system level
(inline, ``.ssv``, ``prefix``, parameter mappings with linear transformations, unit
conversion of parameter values, higher levels taking precedence as the standard says), the
default experiment gives start and stop time. The base step comes from our annotation, else
from the OSP annotation, else from the smallest FMU default step size. Not supported (a
:class:`~wmr_cosim.errors.ScenarioError` says so): signal dictionaries, components that are
SSDs or SSPs, model-exchange implementations, connections that transform values or convert
units.

An SSP archive is untrusted input: an archive with an entry that would be written outside the
extraction folder (absolute path, ``..``, a drive letter, a symbolic link) is rejected whole;
XML entities are not expanded and nothing is fetched over the network; only the FMUs the
system references are extracted.
"""

from __future__ import annotations

import argparse
import atexit
import datetime
import json
import logging
import math
import os
import posixpath
import re
import shutil
import stat
import tempfile
import urllib.parse
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from lxml import etree

from .errors import FMULoadError, ScenarioError, WmrCosimError
from .scenario import Scenario, load_scenario, parse_override, parse_scenario, safe_file_name

__all__ = [
    "SSD_NAME",
    "add_subcommand",
    "export_ssp",
    "load_ssp",
    "schema_errors",
    "validate_ssd",
]

log = logging.getLogger(__name__)

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
WMR_NS = "urn:wmr-cosim:ssp-annotation:1"
OSP_ANNOTATION = "com.opensimulationplatform"
WMR_ANNOTATION = "org.wmr-cosim.scenario"

SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
PARAMETER_MAPPING_TYPE = "application/x-ssp-parameter-mapping"
# an archive that unpacks to more than this is refused (a zip bomb, or not an SSP of FMUs)
MAX_UNPACKED_BYTES = 4 * 1024**3
_GRID_TOL = 1e-9
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


# --------------------------------------------------------------------------------------------
# Schema validation


def _schema_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "ssp" / "schema"


_SCHEMAS: dict[str, etree.XMLSchema] = {}


def _schema(name: str) -> etree.XMLSchema:
    if name not in _SCHEMAS:
        path = _schema_dir() / name
        _SCHEMAS[name] = etree.XMLSchema(etree.parse(str(path)))
    return _SCHEMAS[name]


def schema_errors(root: etree._Element) -> list[str]:
    """SSP 1.0 schema violations of a parsed SSD, SSV or SSM document (empty: valid).

    Parameter sets and mappings embedded in an SSD are validated against their own schemas
    too: the SSD schema admits them without checking (``processContents="lax"``).
    """
    kind = etree.QName(root).localname
    schema_file = {
        "SystemStructureDescription": "SystemStructureDescription.xsd",
        "ParameterSet": "SystemStructureParameterValues.xsd",
        "ParameterMapping": "SystemStructureParameterMapping.xsd",
    }.get(kind)
    if schema_file is None or etree.QName(root).namespace not in NS.values():
        return [f"root element {root.tag} is not an SSP 1.0 SSD, SSV or SSM document"]
    schema = _schema(schema_file)
    errors = []
    if not schema.validate(root):
        errors += [f"line {e.line}: {e.message}" for e in schema.error_log]
    if kind == "SystemStructureDescription":
        for path in (
            "//ssd:ParameterValues/ssv:ParameterSet",
            "//ssd:ParameterMapping/ssm:ParameterMapping",
        ):
            for inline in root.xpath(path, namespaces=NS):
                errors += schema_errors(etree.fromstring(etree.tostring(inline)))
    return errors


def validate_ssd(source: str | Path | bytes) -> list[str]:
    """Schema errors of the SSD in an ``.ssp`` archive, in an ``.ssd`` file, or given as bytes."""
    if isinstance(source, bytes):
        data = source
    else:
        path = Path(source)
        if path.suffix.lower() == ".ssp":
            with zipfile.ZipFile(path) as zf:
                data = zf.read(SSD_NAME)
        else:
            data = path.read_bytes()
    return schema_errors(_parse_xml(data, "SystemStructure.ssd"))


def _parse_xml(data: bytes, what: str, file: Path | None = None) -> etree._Element:
    # untrusted input: no entity expansion, no DTD or network access
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False
    )
    try:
        return etree.fromstring(data, parser)
    except etree.XMLSyntaxError as err:
        raise ScenarioError(f"{what} is not well-formed XML: {err}", file=file) from None


# --------------------------------------------------------------------------------------------
# Export


def _float_text(value: float) -> str:
    return repr(float(value))


def _unit_of(mv: Any) -> str | None:
    if mv.unit:
        return mv.unit
    if mv.declaredType is not None and mv.declaredType.unit:
        return mv.declaredType.unit
    return None


def _connector_type(parent: etree._Element, mv: Any) -> None:
    """The ssc type element of a connector (none for Enumeration/Binary: left to the FMU)."""
    if mv.type == "Real":
        attrib = {"unit": _unit_of(mv)} if _unit_of(mv) else {}
        etree.SubElement(parent, _q("ssc", "Real"), attrib)
    elif mv.type in ("Integer", "Boolean", "String"):
        etree.SubElement(parent, _q("ssc", mv.type))


def _parameter_value(parent: etree._Element, mv: Any, value: Any, where: str) -> None:
    if mv.type == "Real":
        attrib = {"value": _float_text(value)}
        if _unit_of(mv):
            attrib["unit"] = _unit_of(mv)
        etree.SubElement(parent, _q("ssv", "Real"), attrib)
    elif mv.type in ("Integer", "Enumeration"):
        etree.SubElement(parent, _q("ssv", "Integer"), {"value": str(int(value))})
    elif mv.type == "Boolean":
        etree.SubElement(parent, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
    elif mv.type == "String":
        etree.SubElement(parent, _q("ssv", "String"), {"value": str(value)})
    else:
        raise ScenarioError(f"cannot write a {mv.type} value to SSP", field=where)


def _unit_element(parent: etree._Element, name: str, base: Any) -> None:
    unit = etree.SubElement(parent, _q("ssc", "Unit"), {"name": name})
    attrib = {}
    if base is not None:
        for key in _BASE_UNITS:
            if getattr(base, key, 0):
                attrib[key] = str(int(getattr(base, key)))
        if getattr(base, "factor", 1.0) != 1.0:
            attrib["factor"] = _float_text(base.factor)
        if getattr(base, "offset", 0.0) != 0.0:
            attrib["offset"] = _float_text(base.offset)
    etree.SubElement(unit, _q("ssc", "BaseUnit"), attrib)


def _parameter_set(name: str, entries: list[tuple[Any, Any]], units: dict[str, Any], where: str):
    pset = etree.Element(
        _q("ssv", "ParameterSet"),
        {"version": "1.0", "name": name},
        nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
    )
    params = etree.SubElement(pset, _q("ssv", "Parameters"))
    used_units = []
    for mv, value in entries:
        p = etree.SubElement(params, _q("ssv", "Parameter"), {"name": mv.name})
        _parameter_value(p, mv, value, f"{where}.{mv.name}")
        if mv.type == "Real" and _unit_of(mv) and _unit_of(mv) not in used_units:
            used_units.append(_unit_of(mv))
    if used_units:
        unit_defs = etree.SubElement(pset, _q("ssv", "Units"))
        for u in sorted(used_units):
            _unit_element(unit_defs, u, units.get(u))
    return pset


def _source_to_dict(source: Any) -> dict[str, Any] | None:
    """A wmr_cosim.sources source as its scenario-file table, or None if it is not one."""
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

    from . import __version__ as version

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
        _q("ssd", "SystemStructureDescription"),
        {
            "version": "1.0",
            "name": scenario.name,
            "generationTool": f"wmr-cosim {version}",
            "generationDateAndTime": now.replace("+00:00", "Z"),
        },
        nsmap=nsmap,
    )
    system = etree.SubElement(root, _q("ssd", "System"), {"name": scenario.name})
    if scenario.description:
        system.set("description", scenario.description)
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    extra_files: dict[str, bytes] = {}
    for spec in sim.instances:
        md = mds[spec.name]
        comp = etree.SubElement(
            elements,
            _q("ssd", "Component"),
            {
                "name": spec.name,
                "type": FMU_TYPE,
                "source": resources[spec.fmu.resolve()],
                "implementation": "CoSimulation",
            },
        )
        connectors = etree.SubElement(comp, _q("ssd", "Connectors"))
        for mv in md.modelVariables:
            kind = mv.causality
            if kind not in ("input", "output", "parameter", "calculatedParameter"):
                continue
            if kind == "input" and f"{spec.name}.{mv.name}" not in connected_inputs:
                continue
            conn = etree.SubElement(
                connectors, _q("ssd", "Connector"), {"name": mv.name, "kind": kind}
            )
            _connector_type(conn, mv)
            if mv.type == "Real" and _unit_of(mv):
                used_units.add(_unit_of(mv))
        entries = [
            (variables[spec.name][name], value) for name, value in start_values[spec.name].items()
        ]
        if entries:
            where = f"instances.{spec.name}.parameters"
            pset = _parameter_set(spec.name, entries, units, where)
            bindings = etree.SubElement(comp, _q("ssd", "ParameterBindings"))
            if parameter_files:
                name = f"resources/{spec.name}.ssv"
                extra_files[name] = etree.tostring(
                    pset, xml_declaration=True, encoding="UTF-8", pretty_print=True
                )
                etree.SubElement(
                    bindings,
                    _q("ssd", "ParameterBinding"),
                    {"type": PARAMETER_SET_TYPE, "source": name},
                )
            else:
                binding = etree.SubElement(
                    bindings, _q("ssd", "ParameterBinding"), {"type": PARAMETER_SET_TYPE}
                )
                etree.SubElement(binding, _q("ssd", "ParameterValues")).append(pset)
        if spec.step_multiple != 1:
            annotations = etree.SubElement(comp, _q("ssd", "Annotations"))
            ann = etree.SubElement(annotations, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
            etree.SubElement(
                ann,
                f"{{{OSP_NS}}}StepSizeHint",
                {"value": _float_text(spec.step_multiple * sim.base_step)},
            )
    if sim.connections:
        connections = etree.SubElement(system, _q("ssd", "Connections"))
        for c in sim.connections:
            src_inst, _, src_var = c.source.partition(".")
            dst_inst, _, dst_var = c.target.partition(".")
            etree.SubElement(
                connections,
                _q("ssd", "Connection"),
                {
                    "startElement": src_inst,
                    "startConnector": src_var,
                    "endElement": dst_inst,
                    "endConnector": dst_var,
                },
            )
    if used_units:
        unit_defs = etree.SubElement(root, _q("ssd", "Units"))
        for u in sorted(used_units):
            _unit_element(unit_defs, u, units.get(u))

    experiment = etree.SubElement(
        root,
        _q("ssd", "DefaultExperiment"),
        {"startTime": _float_text(sim.start_time), "stopTime": _float_text(sim.stop_time)},
    )
    ann = etree.SubElement(
        etree.SubElement(experiment, _q("ssd", "Annotations")),
        _q("ssc", "Annotation"),
        {"type": OSP_ANNOTATION},
    )
    algorithm = etree.SubElement(ann, f"{{{OSP_NS}}}Algorithm")
    etree.SubElement(
        algorithm, f"{{{OSP_NS}}}FixedStepAlgorithm", {"baseStepSize": _float_text(sim.base_step)}
    )

    ann = etree.SubElement(
        etree.SubElement(root, _q("ssd", "Annotations")),
        _q("ssc", "Annotation"),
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
        etree.SubElement(wmr, f"{{{WMR_NS}}}Instance", attrib)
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


# --------------------------------------------------------------------------------------------
# Import: archive safety


def _unsafe_reason(name: str, info: zipfile.ZipInfo | None = None) -> str | None:
    """Why a member name could escape the extraction folder (None: safe)."""
    if not name or "\x00" in name:
        return "empty name or NUL byte"
    normalized = name.replace("\\", "/")
    if normalized.startswith("/"):
        return "absolute path"
    first = normalized.split("/", 1)[0]
    if re.fullmatch(r"[A-Za-z]:.*", first):
        return "drive letter"
    if any(part == ".." for part in normalized.split("/")):
        return "'..' in the path"
    if info is not None and stat.S_ISLNK(info.external_attr >> 16):
        return "symbolic link"
    return None


class _Package:
    """Where the SSD and the files it references come from: an archive or a folder."""

    def __init__(self, path: Path):
        self.path = path
        self.zip: zipfile.ZipFile | None = None
        if path.suffix.lower() == ".ssd":
            self.root = path.parent
            self.ssd_name = path.name
            return
        try:
            self.zip = zipfile.ZipFile(path)
        except (OSError, zipfile.BadZipFile) as err:
            raise ScenarioError(f"cannot open the SSP archive: {err}", file=path) from None
        total = 0
        for info in self.zip.infolist():
            reason = _unsafe_reason(info.filename, info)
            if reason:
                raise ScenarioError(
                    f"unsafe archive entry {info.filename!r} ({reason}): it would be written "
                    "outside the extraction folder; the archive is refused",
                    file=path,
                )
            total += info.file_size
        if total > MAX_UNPACKED_BYTES:
            raise ScenarioError(
                f"the archive unpacks to {total} bytes, more than the limit of "
                f"{MAX_UNPACKED_BYTES}",
                file=path,
            )
        self.members = {
            posixpath.normpath(info.filename.replace("\\", "/")): info
            for info in self.zip.infolist()
        }
        self.ssd_name = SSD_NAME

    def close(self) -> None:
        if self.zip is not None:
            self.zip.close()

    def resolve(self, uri: str, where: str) -> str:
        """A relative URI of the SSD as a normalized member path (checked)."""
        parsed = urllib.parse.urlsplit(uri)
        if parsed.scheme or parsed.netloc:
            raise ScenarioError(
                f"{uri!r}: only relative references inside the SSP are supported",
                file=self.path,
                field=where,
            )
        if parsed.fragment or not parsed.path:
            raise ScenarioError(
                f"{uri!r}: references to SSD fragments are not supported",
                file=self.path,
                field=where,
            )
        name = urllib.parse.unquote(parsed.path)
        reason = _unsafe_reason(name)
        normalized = posixpath.normpath(name.replace("\\", "/"))
        if reason or normalized.startswith("../") or normalized == "..":
            raise ScenarioError(
                f"{uri!r} points outside the SSP ({reason or 'escapes the folder'})",
                file=self.path,
                field=where,
            )
        if not self.exists(normalized):
            raise ScenarioError(f"{uri!r}: no such file in the SSP", file=self.path, field=where)
        return normalized

    def exists(self, name: str) -> bool:
        if self.zip is not None:
            return name in self.members
        return (self.root / name).is_file()

    def read(self, name: str) -> bytes:
        if self.zip is not None:
            return self.zip.read(self.members[name])
        return (self.root / name).read_bytes()

    def extract(self, name: str, dest: Path) -> Path:
        """The file ``name`` as a path on disk (copied out of an archive into ``dest``)."""
        if self.zip is None:
            return (self.root / name).resolve()
        target = (dest / name).resolve()
        if not target.is_relative_to(dest.resolve()):  # already excluded; belt and braces
            raise ScenarioError(f"unsafe archive entry {name!r}", file=self.path)
        if not target.exists():
            info = self.members[name]
            target.parent.mkdir(parents=True, exist_ok=True)
            written = 0
            with self.zip.open(info) as src, open(target, "wb") as out:
                # never more than the size the archive declares (checked against the limit)
                while chunk := src.read(1 << 20):
                    written += len(chunk)
                    if written > info.file_size:
                        out.close()
                        target.unlink()
                        raise ScenarioError(
                            f"archive entry {name!r} is larger than it declares", file=self.path
                        )
                    out.write(chunk)
        return target


_EXTRACTED: list[Path] = []


@atexit.register
def _remove_extracted() -> None:
    while _EXTRACTED:
        shutil.rmtree(_EXTRACTED.pop(), ignore_errors=True)


# --------------------------------------------------------------------------------------------
# Import: reading the system


@dataclass
class _Component:
    instance: str  # flattened, unique instance name
    element: etree._Element
    fmu: Path
    md: Any
    variables: dict[str, Any]
    connectors: dict[str, tuple[str, etree._Element]]  # name -> (kind, element)
    step_hint: float | None = None


@dataclass
class _SystemNode:
    path: tuple[str, ...]  # element names from the root system (root: ())
    element: etree._Element
    components: dict[str, _Component] = field(default_factory=dict)  # by element name
    systems: dict[str, _SystemNode] = field(default_factory=dict)
    connectors: dict[str, str] = field(default_factory=dict)  # name -> kind


# a port: ("comp", instance, variable) or ("sys", system path, connector name)
_Port = tuple[str, Any, str]


@dataclass
class _Value:
    value: Any
    type: str
    unit: str | None
    units: dict[str, tuple]  # unit definitions visible to the parameter set


class _Loader:
    def __init__(self, path: Path, dest: Path, validate: bool):
        self.path = path
        self.dest = dest
        self.validate = validate
        self.package = _Package(path)
        self.instances: dict[str, _Component] = {}
        self.ssd_units: dict[str, tuple] = {}
        # (instance, variable) -> (priority, value)
        self.values: dict[tuple[str, str], tuple[tuple[int, int], _Value]] = {}
        self.port_values: dict[_Port, tuple[tuple[int, int], _Value]] = {}
        self.sequence = 0
        self.edges: dict[_Port, _Port] = {}  # sink -> source
        self.sources_of: dict[_Port, str] = {}  # sink -> description, for messages

    def error(self, message: str, where: str | None = None) -> ScenarioError:
        return ScenarioError(message, file=self.path, field=where)

    # -- top level --------------------------------------------------------------------------

    def load(self) -> Scenario:
        try:
            name = self.package.ssd_name
            if not self.package.exists(name):
                raise self.error(f"no {SSD_NAME} in the SSP")
            root = _parse_xml(self.package.read(name), name, self.path)
            if etree.QName(root).namespace != NS["ssd"] or etree.QName(root).localname != (
                "SystemStructureDescription"
            ):
                raise self.error(f"{name} is not an SSP 1.0 system structure description")
            version = root.get("version", "")
            if not version.startswith("1."):
                raise self.error(f"SSP version {version!r} is not supported (1.x only)")
            if self.validate:
                errors = schema_errors(root)
                if errors:
                    raise self.error(
                        f"{name} does not validate against the SSP 1.0 schema: "
                        + "; ".join(errors[:5])
                        + (f" (and {len(errors) - 5} more)" if len(errors) > 5 else "")
                    )
            self.ssd_units = self._units(root.find("ssd:Units", NS))
            system = root.find("ssd:System", NS)
            top = self._read_system(system, ())
            self._read_connections(top)
            self._bind_parameters(top, depth=0)
            self._propagate_port_values()
            connections = self._trace_connections()
            return self._scenario(root, top, connections)
        finally:
            self.package.close()

    # -- structure ---------------------------------------------------------------------------

    def _where(self, path: tuple[str, ...], name: str | None = None) -> str:
        parts = ["System", *path] + ([name] if name else [])
        return "/".join(parts)

    def _read_system(self, element: etree._Element, path: tuple[str, ...]) -> _SystemNode:
        node = _SystemNode(path, element)
        for c in element.findall("ssd:Connectors/ssd:Connector", NS):
            node.connectors[c.get("name")] = c.get("kind")
        elements = element.find("ssd:Elements", NS)
        for child in [] if elements is None else list(elements):
            if not isinstance(child.tag, str):
                continue
            tag = etree.QName(child).localname
            name = child.get("name")
            where = self._where(path, name)
            if name in node.components or name in node.systems:
                raise self.error(f"two elements are named {name!r}", where)
            if tag == "System":
                node.systems[name] = self._read_system(child, (*path, name))
            elif tag == "Component":
                node.components[name] = self._read_component(child, path, where)
            elif tag == "SignalDictionaryReference":
                raise self.error("signal dictionaries are not supported", where)
        return node

    def _read_component(
        self, element: etree._Element, path: tuple[str, ...], where: str
    ) -> _Component:
        import fmpy

        name = element.get("name")
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise self.error(
                f"component type {kind!r} is not supported (only FMUs, {FMU_TYPE}; nested "
                "SSDs and SSPs are not)",
                where,
            )
        if element.get("implementation", "any") == "ModelExchange":
            raise self.error(
                "implementation ModelExchange: the master runs co-simulation FMUs only", where
            )
        member = self.package.resolve(element.get("source", ""), f"{where}.source")
        fmu = self.package.extract(member, self.dest)
        try:
            md = fmpy.read_model_description(str(fmu), validate=False)
        except Exception as exc:
            raise FMULoadError(
                f"component {where}: cannot read the FMU's model description: {exc}", path=fmu
            ) from exc
        variables = {v.name: v for v in md.modelVariables}
        instance = "_".join((*path, name)).replace(".", "_")
        if instance in self.instances:
            raise self.error(
                f"the flattened instance name {instance!r} is used twice; rename an element", where
            )
        comp = _Component(instance, element, fmu, md, variables, {})
        for c in element.findall("ssd:Connectors/ssd:Connector", NS):
            self._check_connector(comp, c, where)
        for ann in element.findall("ssd:Annotations/ssc:Annotation", NS):
            if ann.get("type") == OSP_ANNOTATION:
                hint = ann.find(f"{{{OSP_NS}}}StepSizeHint")
                if hint is not None and hint.get("value"):
                    comp.step_hint = self._number(hint.get("value"), f"{where} StepSizeHint")
        self.instances[instance] = comp
        return comp

    def _check_connector(self, comp: _Component, c: etree._Element, where: str) -> None:
        name, kind = c.get("name"), c.get("kind")
        here = f"{where}/Connector {name!r}"
        mv = comp.variables.get(name)
        if mv is None:
            raise self.error(
                f"the FMU {comp.fmu.name} has no variable {name!r} (SSP connectors of a "
                "component must match the FMU's variables by name)",
                here,
            )
        if kind != mv.causality:
            raise self.error(
                f"connector kind {kind!r} does not match the FMU variable's causality "
                f"{mv.causality!r}",
                here,
            )
        typed = [e for e in c if isinstance(e.tag, str) and etree.QName(e).localname in _TYPES]
        if typed:
            declared = etree.QName(typed[0]).localname
            fmu_type = mv.type
            if declared != fmu_type:
                raise self.error(
                    f"connector type {declared} differs from the FMU variable's type {fmu_type}",
                    here,
                )
            unit = typed[0].get("unit")
            fmu_unit = _unit_of(mv)
            if unit and fmu_unit and unit != fmu_unit and not self._same_unit(unit, fmu_unit, comp):
                raise self.error(
                    f"connector unit {unit!r} differs from the FMU variable's unit {fmu_unit!r}; "
                    "the master does not convert units",
                    here,
                )
        comp.connectors[name] = (kind, c)

    # -- units -------------------------------------------------------------------------------

    def _units(self, element: etree._Element | None) -> dict[str, tuple]:
        units: dict[str, tuple] = {}
        if element is None:
            return units
        for u in element.findall("ssc:Unit", NS):
            base = u.find("ssc:BaseUnit", NS)
            attrib = {} if base is None else base.attrib
            exps = tuple(int(attrib.get(k, 0)) for k in _BASE_UNITS)
            units[u.get("name")] = (
                exps,
                float(attrib.get("factor", 1.0)),
                float(attrib.get("offset", 0.0)),
            )
        return units

    @staticmethod
    def _fmu_units(md: Any) -> dict[str, tuple]:
        units = {}
        for u in md.unitDefinitions:
            b = u.baseUnit
            if b is None:
                units[u.name] = ((0,) * len(_BASE_UNITS), 1.0, 0.0)
            else:
                units[u.name] = (
                    tuple(int(getattr(b, k)) for k in _BASE_UNITS),
                    float(b.factor),
                    float(b.offset),
                )
        return units

    def _same_unit(self, a: str, b: str, comp: _Component, extra: Mapping | None = None) -> bool:
        defs = {**self._fmu_units(comp.md), **self.ssd_units, **(extra or {})}
        return a in defs and b in defs and defs[a] == defs[b]

    def _convert(self, value: _Value, mv: Any, comp: _Component, where: str) -> float:
        fmu_unit = _unit_of(mv)
        if not value.unit or not fmu_unit or value.unit == fmu_unit:
            return float(value.value)
        defs = {**self._fmu_units(comp.md), **self.ssd_units, **value.units}
        if value.unit not in defs or fmu_unit not in defs:
            raise self.error(
                f"value in unit {value.unit!r} for a variable in {fmu_unit!r}, and no unit "
                "definitions to convert between them",
                where,
            )
        (exp_a, fa, oa), (exp_b, fb, ob) = defs[value.unit], defs[fmu_unit]
        if exp_a != exp_b:
            raise self.error(
                f"unit {value.unit!r} cannot be converted to the variable's unit {fmu_unit!r} "
                "(different dimensions)",
                where,
            )
        return ((fa * float(value.value) + oa) - ob) / fb

    # -- parameters --------------------------------------------------------------------------

    def _bindings(self, element: etree._Element, where: str):
        """(parameter name, _Value) pairs of an element's bindings, in order, mappings applied."""
        for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            here = f"{where}/ParameterBinding"
            kind = b.get("type", PARAMETER_SET_TYPE)
            if kind != PARAMETER_SET_TYPE:
                raise self.error(f"parameter binding type {kind!r} is not supported", here)
            prefix = b.get("prefix", "")
            if b.get("source"):
                name = self.package.resolve(b.get("source"), f"{here}.source")
                pset = _parse_xml(self.package.read(name), name, self.path)
                if self.validate:
                    errors = schema_errors(pset)
                    if errors:
                        raise self.error(f"{name}: " + "; ".join(errors[:5]), here)
            else:
                pset = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                if pset is None:
                    continue
            if etree.QName(pset).localname != "ParameterSet":
                raise self.error("expected an ssv:ParameterSet", here)
            mapping = self._mapping(b, here)
            units = self._units(pset.find("ssv:Units", NS))
            for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
                pname = p.get("name")
                value = self._parameter_value(p, units, f"{here}/Parameter {pname!r}")
                if value is None:
                    continue
                if pname in mapping:
                    pname, transform = mapping[pname]
                    if transform is not None:
                        if value.type not in ("Real", "Integer"):
                            raise self.error(
                                f"a linear transformation of the {value.type} parameter {pname!r}",
                                here,
                            )
                        factor, offset = transform
                        value = _Value(
                            factor * float(value.value) + offset, "Real", value.unit, value.units
                        )
                yield prefix + pname, value

    def _mapping(self, binding: etree._Element, where: str) -> dict[str, tuple[str, Any]]:
        element = binding.find("ssd:ParameterMapping", NS)
        if element is None:
            return {}
        if element.get("type", PARAMETER_MAPPING_TYPE) != PARAMETER_MAPPING_TYPE:
            raise self.error(f"parameter mapping type {element.get('type')!r}", where)
        if element.get("source"):
            name = self.package.resolve(element.get("source"), f"{where}/ParameterMapping")
            mapping = _parse_xml(self.package.read(name), name, self.path)
            if self.validate:
                errors = schema_errors(mapping)
                if errors:
                    raise self.error(f"{name}: " + "; ".join(errors[:5]), where)
        else:
            mapping = element.find("ssm:ParameterMapping", NS)
            if mapping is None:
                return {}
        out: dict[str, tuple[str, Any]] = {}
        for entry in mapping.findall("ssm:MappingEntry", NS):
            transform = None
            for t in entry:
                if not isinstance(t.tag, str):
                    continue
                local = etree.QName(t).localname
                if local == "LinearTransformation":
                    transform = (
                        float(t.get("factor", 1.0)),
                        float(t.get("offset", 0.0)),
                    )
                elif local.endswith("MappingTransformation"):
                    raise self.error(f"{local} in a parameter mapping is not supported", where)
            out[entry.get("source")] = (entry.get("target"), transform)
        return out

    def _parameter_value(
        self, p: etree._Element, units: dict[str, tuple], where: str
    ) -> _Value | None:
        for child in p:
            if not isinstance(child.tag, str):
                continue
            kind = etree.QName(child).localname
            if kind not in _TYPES:
                continue
            text = child.get("value")
            if kind == "Real":
                return _Value(self._number(text, where), "Real", child.get("unit"), units)
            if kind == "Integer":
                try:
                    return _Value(int(text), "Integer", None, units)
                except (TypeError, ValueError):
                    raise self.error(f"expected an integer, got {text!r}", where) from None
            if kind == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise self.error(f"expected true or false, got {text!r}", where)
                return _Value(text in ("true", "1"), "Boolean", None, units)
            if kind == "String":
                return _Value(text or "", "String", None, units)
            if kind == "Enumeration":
                return _Value(text, "Enumeration", None, units)
            raise self.error(f"{kind} parameter values are not supported", where)
        return None

    def _number(self, text: str | None, where: str) -> float:
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise self.error(f"expected a number, got {text!r}", where) from None
        if not math.isfinite(value):
            raise self.error(f"expected a finite number, got {text!r}", where)
        return value

    def _store(self, key: tuple[str, str], value: _Value, depth: int) -> None:
        # higher levels of the hierarchy win; at one level the later binding wins
        self.sequence += 1
        priority = (-depth, self.sequence)
        old = self.values.get(key)
        if old is None or priority > old[0]:
            self.values[key] = (priority, value)

    def _bind_parameters(self, node: _SystemNode, depth: int) -> None:
        for comp in node.components.values():
            where = self._where(node.path, comp.element.get("name"))
            for name, value in self._bindings(comp.element, where):
                self._store((comp.instance, name), value, depth + 1)
        for sub in node.systems.values():
            self._bind_parameters(sub, depth + 1)
        where = self._where(node.path)
        for name, value in self._bindings(node.element, where):
            self._resolve_system_parameter(node, name, value, depth, where)

    def _resolve_system_parameter(
        self, node: _SystemNode, name: str, value: _Value, depth: int, where: str
    ) -> None:
        head, dot, rest = name.partition(".")
        if dot and head in node.systems:
            self._resolve_system_parameter(node.systems[head], rest, value, depth, where)
        elif dot and head in node.components:
            self._store((node.components[head].instance, rest), value, depth)
        elif name in node.connectors:
            self.sequence += 1
            port = ("sys", node.path, name)
            old = self.port_values.get(port)
            priority = (-depth, self.sequence)
            if old is None or priority > old[0]:
                self.port_values[port] = (priority, value)
        else:
            log.warning("%s: %s: parameter %r matches no element; ignored", self.path, where, name)

    # -- connections -------------------------------------------------------------------------

    def _role(self, node: _SystemNode, element: str | None, connector: str, where: str):
        """(port, 'source' | 'sink') of a connection end seen from system ``node``."""
        if element is None:
            kind = node.connectors.get(connector)
            if kind is None:
                raise self.error(f"the system has no connector {connector!r}", where)
            port: _Port = ("sys", node.path, connector)
            # seen from inside, a system input feeds its elements
            return port, "sink" if kind == "output" else "source"
        if element in node.components:
            comp = node.components[element]
            if connector not in comp.connectors:
                raise self.error(f"component {element!r} has no connector {connector!r}", where)
            kind = comp.connectors[connector][0]
            port = ("comp", comp.instance, connector)
            return port, "source" if kind in ("output", "calculatedParameter") else "sink"
        if element in node.systems:
            sub = node.systems[element]
            kind = sub.connectors.get(connector)
            if kind is None:
                raise self.error(f"system {element!r} has no connector {connector!r}", where)
            return ("sys", sub.path, connector), "source" if kind == "output" else "sink"
        raise self.error(f"no element named {element!r}", where)

    def _read_connections(self, node: _SystemNode) -> None:
        for c in node.element.findall("ssd:Connections/ssd:Connection", NS):
            where = (
                f"{self._where(node.path)}/Connection {c.get('startElement') or ''}."
                f"{c.get('startConnector')} -> {c.get('endElement') or ''}.{c.get('endConnector')}"
            )
            for t in c:
                if not isinstance(t.tag, str):
                    continue
                local = etree.QName(t).localname
                if local == "LinearTransformation":
                    if float(t.get("factor", 1.0)) != 1.0 or float(t.get("offset", 0.0)) != 0.0:
                        raise self.error(
                            "connections with a linear transformation are not supported "
                            "(the master passes values unchanged)",
                            where,
                        )
                elif local.endswith("MappingTransformation"):
                    raise self.error(f"connections with {local} are not supported", where)
            a, role_a = self._role(node, c.get("startElement"), c.get("startConnector"), where)
            b, role_b = self._role(node, c.get("endElement"), c.get("endConnector"), where)
            if role_a == role_b:
                raise self.error(f"both ends of the connection are {role_a}s of data", where)
            source, sink = (a, b) if role_a == "source" else (b, a)
            if sink in self.edges:
                raise self.error(
                    f"{self._port_text(sink)} is fed twice (also by {self.sources_of[sink]})",
                    where,
                )
            self.edges[sink] = source
            self.sources_of[sink] = where
        for sub in node.systems.values():
            self._read_connections(sub)

    @staticmethod
    def _port_text(port: _Port) -> str:
        kind, owner, name = port
        if kind == "comp":
            return f"{owner}.{name}"
        return "/".join(("System", *owner, name))

    def _trace(self, sink: _Port) -> _Port | None:
        seen = {sink}
        source = self.edges.get(sink)
        while source is not None and source[0] == "sys":
            if source in seen:
                raise self.error(f"connections form a loop through {self._port_text(source)}")
            seen.add(source)
            if source in self.port_values:
                return source  # a parameterised system connector
            source = self.edges.get(source)
        return source

    def _trace_connections(self) -> list[tuple[str, str]]:
        out = []
        for sink in self.edges:
            if sink[0] != "comp":
                continue
            source = self._trace(sink)
            if source is None or source[0] == "sys":
                continue  # fed from an unconnected or parameterised system connector
            out.append((f"{source[1]}.{source[2]}", f"{sink[1]}.{sink[2]}"))
        return out

    def _propagate_port_values(self) -> None:
        """Values bound to system connectors reach the component inputs/parameters they feed."""
        for sink in list(self.edges):
            if sink[0] != "comp":
                continue
            source = self._trace(sink)
            if source is not None and source in self.port_values:
                priority, value = self.port_values[source]
                key = (sink[1], sink[2])
                old = self.values.get(key)
                if old is None or priority > old[0]:
                    self.values[key] = (priority, value)

    # -- the scenario -------------------------------------------------------------------------

    def _parameters(self, comp: _Component) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for (instance, name), (_priority, value) in self.values.items():
            if instance != comp.instance:
                continue
            where = f"parameter {instance}.{name}"
            mv = comp.variables.get(name)
            if mv is None:
                log.warning(
                    "%s: %s: the FMU has no such variable; ignored (SSP ignores parameters "
                    "that match no variable)",
                    self.path,
                    where,
                )
                continue
            settable = mv.variability != "constant" and (
                mv.causality in ("parameter", "input") or mv.initial in ("exact", "approx")
            )
            if not settable or mv.causality in ("calculatedParameter", "independent"):
                log.warning("%s: %s cannot be set (causality %s); ignored", self.path, where,
                            mv.causality)  # fmt: skip
                continue
            out[name] = self._typed(value, mv, comp, where)
        return out

    def _typed(self, value: _Value, mv: Any, comp: _Component, where: str) -> Any:
        kind = mv.type
        if kind == "Real":
            if value.type not in ("Real", "Integer"):
                raise self.error(f"{value.type} value for a Real variable", where)
            return self._convert(value, mv, comp, where)
        if kind in ("Integer", "Enumeration"):
            if value.type == "Enumeration" and kind == "Enumeration":
                items = {i.name: int(i.value) for i in (mv.declaredType.items or [])}
                if value.value not in items:
                    raise self.error(f"no enumeration item {value.value!r}", where)
                return items[value.value]
            if value.type == "Integer" or (
                value.type == "Real" and float(value.value).is_integer()
            ):
                return int(value.value)
            raise self.error(f"{value.type} value {value.value!r} for an {kind} variable", where)
        if kind == "Boolean":
            if value.type != "Boolean":
                raise self.error(f"{value.type} value for a Boolean variable", where)
            return bool(value.value)
        if kind == "String":
            return str(value.value)
        raise self.error(f"cannot set a {kind} variable", where)

    def _wmr_annotation(self, root: etree._Element) -> etree._Element | None:
        for ann in root.findall("ssd:Annotations/ssc:Annotation", NS):
            if ann.get("type") == WMR_ANNOTATION:
                return ann.find(f"{{{WMR_NS}}}Scenario")
        return None

    def _osp_base_step(self, root: etree._Element) -> float | None:
        for ann in root.findall("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NS):
            if ann.get("type") == OSP_ANNOTATION:
                fixed = ann.find(f"{{{OSP_NS}}}Algorithm/{{{OSP_NS}}}FixedStepAlgorithm")
                if fixed is not None:
                    return self._number(fixed.get("baseStepSize"), "OSP FixedStepAlgorithm")
        return None

    def _scenario(
        self, root: etree._Element, top: _SystemNode, connections: list[tuple[str, str]]
    ) -> Scenario:
        wmr = self._wmr_annotation(root)
        experiment = root.find("ssd:DefaultExperiment", NS)
        start = stop = None
        if experiment is not None:
            if experiment.get("startTime") is not None:
                start = self._number(experiment.get("startTime"), "DefaultExperiment.startTime")
            if experiment.get("stopTime") is not None:
                stop = self._number(experiment.get("stopTime"), "DefaultExperiment.stopTime")
        fmu_defaults = [c.md.defaultExperiment for c in self.instances.values()]
        fmu_defaults = [d for d in fmu_defaults if d is not None]
        if stop is None:
            stops = [float(d.stopTime) for d in fmu_defaults if d.stopTime is not None]
            if not stops:
                raise self.error(
                    "no stop time: neither the SSD's DefaultExperiment nor any FMU gives one"
                )
            stop = max(stops)
            log.info("%s: no stop time in the SSD; using the FMUs' largest, %g s", self.path, stop)

        base_step = None
        if wmr is not None and wmr.get("baseStep"):
            base_step = self._number(wmr.get("baseStep"), "wmr-cosim annotation baseStep")
        if base_step is None:
            base_step = self._osp_base_step(root)
        if base_step is None:
            steps = [float(d.stepSize) for d in fmu_defaults if d.stepSize is not None]
            if not steps:
                raise self.error(
                    "no communication step: the SSD has no step size annotation "
                    f"({OSP_ANNOTATION} FixedStepAlgorithm) and no FMU has a default step size"
                )
            base_step = min(steps)
            log.info("%s: base step %g s from the FMUs' default experiments", self.path, base_step)

        multiples = {}
        if wmr is not None:
            for inst in wmr.findall(f"{{{WMR_NS}}}Instance", NS):
                try:
                    multiples[inst.get("name")] = int(inst.get("stepMultiple", "1"))
                except ValueError:
                    raise self.error(
                        f"stepMultiple {inst.get('stepMultiple')!r} is not an integer",
                        f"wmr-cosim annotation, instance {inst.get('name')}",
                    ) from None
        instances = {}
        for comp in self.instances.values():
            multiple = multiples.get(comp.instance)
            if multiple is None and comp.step_hint:
                ratio = comp.step_hint / base_step
                multiple = round(ratio)
                if multiple < 1 or abs(ratio - multiple) > _GRID_TOL * max(1.0, ratio):
                    raise self.error(
                        f"step size hint {comp.step_hint} s is not an integer multiple of the "
                        f"base step {base_step} s",
                        f"component {comp.instance}",
                    )
            instances[comp.instance] = {
                "fmu": str(comp.fmu),
                "step_multiple": multiple or 1,
                "parameters": self._parameters(comp),
            }

        name = (wmr.get("name") if wmr is not None else None) or root.get("name") or "ssp"
        head: dict[str, Any] = {
            # the name becomes an output folder: keep it a plain file name
            "name": safe_file_name(name, "ssp"),
            "description": (wmr.get("description") if wmr is not None else None)
            or top.element.get("description")
            or "",
            "stop_time": stop,
            "base_step": base_step,
        }
        if start is not None:
            head["start_time"] = start
        data: dict[str, Any] = {
            "scenario": head,
            "instances": instances,
            "connections": [{"from": s, "to": t} for s, t in connections],
        }
        if wmr is not None:
            if wmr.get("algorithm"):
                head["algorithm"] = wmr.get("algorithm")
            if wmr.get("recordInterval"):
                head["record_interval"] = self._number(
                    wmr.get("recordInterval"), "wmr-cosim annotation recordInterval"
                )
            record = [r.get("variable") for r in wmr.findall(f"{{{WMR_NS}}}Record")]
            if record:
                data["record"] = {"variables": record}
            plots = [p.get("kind") for p in wmr.findall(f"{{{WMR_NS}}}Plot")]
            if plots:
                data["plots"] = {"kinds": plots}
            sources = {}
            for s in wmr.findall(f"{{{WMR_NS}}}Source"):
                where = f"wmr-cosim annotation, source for {s.get('target')}"
                try:
                    table = json.loads(s.text or "")
                except ValueError as err:
                    raise self.error(f"not a JSON table: {err}", where) from None
                if not isinstance(table, dict) or "file" in table:
                    raise self.error("expected a source table with inline values", where)
                sources[s.get("target")] = table
            if sources:
                data["sources"] = sources
        return parse_scenario(data, self.path)


def load_ssp(
    path: str | Path, *, extract_dir: str | Path | None = None, validate: bool = True
) -> Scenario:
    """Read an SSP 1.0 archive (``.ssp``) or an unpacked ``.ssd`` into a runnable Scenario.

    The FMUs the system uses are copied out of the archive into ``extract_dir`` (default: a
    temporary folder removed when the process exits) and the scenario points at them.
    ``validate`` checks the SSD (and any ``.ssv``/``.ssm`` files) against the SSP 1.0 schema.
    Raises :class:`~wmr_cosim.errors.ScenarioError` (naming the file and the element) for what
    is malformed, unsafe or unsupported, and :class:`~wmr_cosim.errors.FMULoadError` for an
    unreadable FMU.
    """
    path = Path(path)
    if not path.is_file():
        raise ScenarioError("no such SSP file", file=path)
    if extract_dir is None:
        dest = Path(tempfile.mkdtemp(prefix="wmr_ssp_"))
        _EXTRACTED.append(dest)
    else:
        dest = Path(extract_dir)
        dest.mkdir(parents=True, exist_ok=True)
    try:
        scenario = _Loader(path, dest, validate).load()
    except BaseException:
        if extract_dir is None:
            shutil.rmtree(dest, ignore_errors=True)
            _EXTRACTED.remove(dest)
        raise
    return scenario


# --------------------------------------------------------------------------------------------
# Command line


def _cmd_export(args: argparse.Namespace) -> int:
    from .cli import default_scenario

    scenario = load_scenario(args.scenario or default_scenario())
    scenario = scenario.with_overrides(dict(parse_override(s) for s in args.set))
    out = Path(args.output or f"{scenario.name}.ssp")
    if out.suffix.lower() != ".ssp":
        raise WmrCosimError(f"{out}: the output file must end in .ssp")
    export_ssp(scenario, out, parameter_files=args.ssv)
    print(
        f"{out}: SSP 1.0 with {len(scenario.instances)} components "
        f"({', '.join(f'{i.name}: {Path(i.fmu).name}' for i in scenario.instances.values())}), "
        f"{len(scenario.connections)} connections, "
        f"parameters {'in .ssv files' if args.ssv else 'inline'}"
    )
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim export-ssp`` (``wmr-cosim run FILE.ssp`` imports)."""
    p = subparsers.add_parser(
        "export-ssp",
        help="write a scenario as an SSP 1.0 archive (SystemStructure.ssd + FMUs)",
        description="Write a scenario as an SSP 1.0 archive: SystemStructure.ssd (components, "
        "connectors with units, connections, parameter values, default experiment) and the "
        "FMUs under resources/. `wmr-cosim run FILE.ssp` runs it again.",
    )
    p.add_argument("scenario", nargs="?", type=Path, help="scenario TOML file (default: Fig. 4)")
    p.add_argument("-o", "--output", type=Path, help="the .ssp file (default: NAME.ssp)")
    p.add_argument(
        "--ssv",
        action="store_true",
        help="parameter values in resources/INSTANCE.ssv files instead of inline",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="INSTANCE.VARIABLE=VALUE",
        help="override a parameter or start value before exporting (repeatable)",
    )
    p.set_defaults(func=_cmd_export)
