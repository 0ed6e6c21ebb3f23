"""A scenario as one FMU (``wmr-cosim export-fmu SCENARIO -o Loop.fmu``), for tools that take one.

The FMU is made with fmpy's container FMU support (``fmpy.container_fmu``: its prebuilt
container binary for Linux, Windows and macOS loads the nested FMUs from ``resources/`` and
steps them); nothing of the container is written here by hand. What it contains:

- every instance's FMU, connected as in the scenario;
- as the container's variables: every Real, Integer and Boolean output of every instance
  (``instance.variable``), every parameter the scenario sets (start value: the scenario's
  value), and every input that no connection feeds (start value: the scenario's constant
  source, if it has one);
- the scenario's times as the default experiment and its base step as the container's fixed
  internal step.

What it cannot carry, and says so (a warning): step multiples (the container steps every
FMU at the base step, so a 10 ms path controller runs at 1 ms), sources that are not
constant (the input becomes a container input that the importing tool must drive),
Enumeration and String variables (the container's configuration knows neither type for FMI
2.0 FMUs; String parameters keep the scenario's value only through the nested FMU's own
default). The container binary's coupling scheme is fmpy's, not our master's: measured on
Fig. 4 single-rate over 1 s it agrees with ``wmr-cosim run`` (Gauss-Seidel) to about 1e-6 m
(``tests/test_container_fmu.py``).
"""

from __future__ import annotations

import copy
import logging
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any

from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario.model import Scenario

__all__ = ["export_fmu"]

log = logging.getLogger(__name__)

_CONTAINER_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _start_text(value: Any, kind: str) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    if kind == "Integer":
        return str(int(value))
    return repr(float(value))


def export_fmu(
    scenario: Scenario,
    path: str | Path,
    *,
    fmu_dir: Path | None = None,
    rebuild: bool = True,
) -> Path:
    """Write ``scenario`` as one FMI 2.0 co-simulation FMU at ``path``; returns the path.

    Args:
        scenario: the scenario (checked by the master first: only a runnable system is
            exported).
        path: the ``.fmu`` file to write (replaced if it exists).
        fmu_dir: folder of the component FMUs (None: the default).
        rebuild: build stale component FMUs first.

    Raises:
        ScenarioError: the path does not end in ``.fmu``, or the scenario cannot be run.
    """
    import fmpy
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (
        CoSimulation,
        DefaultExperiment,
        ModelDescription,
        ModelVariable,
        Unknown,
    )

    from wmr_cosim.engine.sources import Constant

    path = Path(path)
    if path.suffix.lower() != ".fmu":
        raise ScenarioError(f"{path}: the output file must end in .fmu", field="output")
    sim = scenario.cosimulation(fmu_dir=fmu_dir, rebuild=rebuild)
    sim.check()  # raises a WmrCosimError for anything the master would refuse
    slow = [s.name for s in sim.instances if s.step_multiple != 1]
    if slow:
        log.warning(
            "the container steps every FMU at the base step %g s; %s run there instead of "
            "their step multiples",
            sim.base_step,
            ", ".join(slow),
        )
    mds = {s.name: fmpy.read_model_description(str(s.fmu)) for s in sim.instances}
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in mds.items()}
    components = {
        s.name: Component(name=s.name, filename=Path(s.fmu), modelDescription=mds[s.name])
        for s in sim.instances
    }
    connected = {c.target for c in sim.connections}

    container: list[Any] = [
        ModelVariable(type="Real", variability="continuous", causality="independent", name="time")
    ]
    mappings: dict[Any, list[tuple[Any, Any]]] = {}

    def expose(inst: str, v: Any, causality: str, start: Any = None) -> None:
        if v.type not in _CONTAINER_TYPES:
            log.warning("%s.%s: %s variables cannot be in the container; left out", inst,
                        v.name, v.type)  # fmt: skip
            return
        attrib: dict[str, Any] = {"type": v.type, "causality": causality,
                                  "name": f"{inst}.{v.name}", "unit": v.unit,
                                  "description": v.description}  # fmt: skip
        if causality == "output":
            attrib.update(variability=v.variability or "continuous", initial="calculated")
        elif causality == "parameter":
            attrib.update(variability="fixed", initial="exact")
        else:
            attrib.update(variability=v.variability or "continuous")
        if causality != "output":
            value = start if start is not None else v.start
            if value is not None:
                attrib["start"] = _start_text(
                    value if not isinstance(value, str) else _parse(value, v.type), v.type
                )
        cv = ModelVariable(**attrib)
        container.append(cv)
        mappings[cv] = [(components[inst], v)]

    for spec in sim.instances:
        md = mds[spec.name]
        for name, value in spec.parameters.items():
            v = variables[spec.name][name]
            if v.causality == "input":
                continue  # a start value of an input: given with the input below
            expose(spec.name, v, "parameter", value)
        for v in md.modelVariables:
            if v.causality == "output":
                expose(spec.name, v, "output")
            elif v.causality == "input" and f"{spec.name}.{v.name}" not in connected:
                source = sim.sources.get(f"{spec.name}.{v.name}")
                start = spec.parameters.get(v.name)
                if isinstance(source, Constant):
                    start = source.value
                elif source is not None:
                    log.warning(
                        "%s.%s: the %r source cannot be in the container; it is a container "
                        "input that the importing tool must drive",
                        spec.name,
                        v.name,
                        source,
                    )
                expose(spec.name, v, "input", start)

    connections = []
    for c in sim.connections:
        src_inst, src_var = c.source.split(".", 1)
        dst_inst, dst_var = c.target.split(".", 1)
        src = copy.copy(variables[src_inst][src_var])
        dst = copy.copy(variables[dst_inst][dst_var])
        # fmpy 0.3.32 writes a connection's type as the FMI 2.0 name ("Real"), which its own
        # container binary refuses ("unknown variant `Real`"): give it the container's name
        src.type = dst.type = _CONTAINER_TYPES[src.type]
        connections.append(Connection(components[src_inst], [src], components[dst_inst], [dst]))

    outputs = [v for v in container if v.causality == "output"]
    units: dict[str, Any] = {}  # the nested FMUs' definitions of the units used
    for nested in mds.values():
        for unit in nested.unitDefinitions:
            units.setdefault(unit.name, unit)
    used = sorted({v.unit for v in container if v.unit})
    md = ModelDescription(
        fmiVersion="2.0",
        modelName=scenario.name,
        description=scenario.description or f"the scenario {scenario.name} as one FMU",
        instantiationToken="{" + str(uuid.uuid4()) + "}",
        generationTool="wmr-cosim export-fmu (fmpy container FMU)",
        coSimulation=CoSimulation(fixedInternalStepSize=sim.base_step),
        defaultExperiment=DefaultExperiment(
            startTime=repr(sim.start_time),
            stopTime=repr(sim.stop_time),
            stepSize=repr(sim.base_step),
        ),
        unitDefinitions=[units[u] for u in used if u in units],
        modelVariables=container,
    )
    md.outputs = [Unknown(variable=v) for v in outputs]
    md.initialUnknowns = [Unknown(variable=v) for v in outputs]
    config = Configuration(
        parallelDoStep=False,
        modelDescription=md,
        components=[components[name] for name in sim.execution_order()],
        connections=connections,
        variableMappings=mappings,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="wmr_container_"))
    try:
        partial = path.with_name(path.name + ".partial")
        create_container_fmu(config, work, partial)
        partial.replace(path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return path


def _parse(text: str, kind: str) -> Any:
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1")
    return float(text) if kind == "Real" else int(text)
