"""SSP import, part 2: reading a system (any SSP 1.0 of co-simulation FMUs) into a Scenario."""

from __future__ import annotations

import json
import math
import re
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from wmr_cosim.engine.plan import grid_count
from wmr_cosim.errors import FMULoadError, ScenarioError
from wmr_cosim.scenario.model import Scenario
from wmr_cosim.scenario.ssp.archive import EXTRACTED_FOLDERS, Package
from wmr_cosim.scenario.ssp.export import unit_of
from wmr_cosim.scenario.ssp.schema import (
    BASE_UNITS,
    FMU_TYPE,
    NS,
    OSP_ANNOTATION,
    OSP_NS,
    PARAMETER_MAPPING_TYPE,
    PARAMETER_SET_TYPE,
    SSD_NAME,
    TYPES,
    WMR_ANNOTATION,
    WMR_NS,
    log,
    parse_xml,
    schema_errors,
)
from wmr_cosim.scenario.ssp.types import IMPLEMENTATIONS, ssp_type
from wmr_cosim.scenario.toml import parse_scenario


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
        self.package = Package(path)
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
            root = parse_xml(self.package.read(name), name, self.path)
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
        implementation = element.get("implementation", "any")
        if implementation not in ("any", *IMPLEMENTATIONS):
            raise self.error(
                f"implementation {implementation!r} is not supported (any, CoSimulation or "
                "ModelExchange)",
                where,
            )
        member = self.package.resolve(element.get("source", ""), f"{where}.source")
        fmu = self.package.extract(member, self.dest)
        try:
            md = fmpy.read_model_description(str(fmu), validate=False)
        except Exception as exc:
            raise FMULoadError(
                f"component {where}: cannot read the FMU's model description: {exc}", path=fmu
            ) from exc
        interface = IMPLEMENTATIONS.get(implementation)
        if interface == "model-exchange" and md.modelExchange is None:
            raise self.error(
                f"implementation ModelExchange, but the FMU {fmu.name} has no ModelExchange "
                "interface",
                where,
            )
        if interface == "co-simulation" and md.coSimulation is None:
            raise self.error(
                f"implementation CoSimulation, but the FMU {fmu.name} has no CoSimulation "
                "interface",
                where,
            )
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
        typed = [e for e in c if isinstance(e.tag, str) and etree.QName(e).localname in TYPES]
        if typed:
            declared = etree.QName(typed[0]).localname
            fmu_type = ssp_type(mv)
            if declared != fmu_type:
                raise self.error(
                    f"connector type {declared} differs from the FMU variable's type {fmu_type}",
                    here,
                )
            unit = typed[0].get("unit")
            fmu_unit = unit_of(mv)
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
            exps = tuple(int(attrib.get(k, 0)) for k in BASE_UNITS)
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
                units[u.name] = ((0,) * len(BASE_UNITS), 1.0, 0.0)
            else:
                units[u.name] = (
                    tuple(int(getattr(b, k)) for k in BASE_UNITS),
                    float(b.factor),
                    float(b.offset),
                )
        return units

    def _same_unit(self, a: str, b: str, comp: _Component, extra: Mapping | None = None) -> bool:
        defs = {**self._fmu_units(comp.md), **self.ssd_units, **(extra or {})}
        return a in defs and b in defs and defs[a] == defs[b]

    def _convert(self, value: _Value, mv: Any, comp: _Component, where: str) -> float:
        fmu_unit = unit_of(mv)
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
                pset = parse_xml(self.package.read(name), name, self.path)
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
            mapping = parse_xml(self.package.read(name), name, self.path)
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
            if kind not in TYPES:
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
        kind = ssp_type(mv)
        if kind == "Integer" and mv.type == "Enumeration":
            kind = "Enumeration"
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
        solvers: dict[str, Any] = {}
        if wmr is not None:
            for inst in wmr.findall(f"{{{WMR_NS}}}Instance", NS):
                if inst.get("solver"):
                    where = f"wmr-cosim annotation, instance {inst.get('name')} solver"
                    try:
                        solvers[inst.get("name")] = json.loads(inst.get("solver"))
                    except ValueError as err:
                        raise self.error(f"not a JSON table: {err}", where) from None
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
                multiple = grid_count(comp.step_hint, base_step)
                if multiple is None:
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
            interface = IMPLEMENTATIONS.get(comp.element.get("implementation", "any"))
            if interface is not None:
                instances[comp.instance]["interface"] = interface
            if comp.instance in solvers:
                instances[comp.instance]["solver"] = solvers[comp.instance]

        name = (wmr.get("name") if wmr is not None else None) or root.get("name") or "ssp"
        head: dict[str, Any] = {
            # the name becomes an output folder: keep it a plain file name
            "name": re.sub(r"[^A-Za-z0-9_.-]", "_", name).lstrip(".") or "ssp",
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
            adaptive = wmr.find(f"{{{WMR_NS}}}Adaptive")
            if adaptive is not None:
                try:
                    head["adaptive"] = json.loads(adaptive.text or "")
                except ValueError as err:
                    raise self.error(
                        f"not a JSON table: {err}", "wmr-cosim annotation, Adaptive"
                    ) from None
            loops = wmr.find(f"{{{WMR_NS}}}Loops")
            if loops is not None:
                try:
                    head["loops"] = json.loads(loops.text or "")
                except ValueError as err:
                    raise self.error(
                        f"not a JSON table: {err}", "wmr-cosim annotation, Loops"
                    ) from None
            for f in wmr.findall(f"{{{WMR_NS}}}File"):
                inst, _, var = (f.get("parameter") or "").partition(".")
                entry = f.get("source") or ""
                where = f"wmr-cosim annotation, file for {f.get('parameter')}"
                if inst not in instances or not var:
                    raise self.error("no such instance parameter", where)
                if not entry.startswith("resources/") or not self.package.exists(entry):
                    raise self.error(f"{entry!r} is not a file in the archive", where)
                instances[inst]["parameters"][var] = str(self.package.extract(entry, self.dest))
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
        EXTRACTED_FOLDERS.append(dest)
    else:
        dest = Path(extract_dir)
        dest.mkdir(parents=True, exist_ok=True)
    try:
        scenario = _Loader(path, dest, validate).load()
    except BaseException:
        if extract_dir is None:
            shutil.rmtree(dest, ignore_errors=True)
            EXTRACTED_FOLDERS.remove(dest)
        raise
    return scenario
