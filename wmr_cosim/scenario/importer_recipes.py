"""Helpers for running our exports in other importers (docs/importing.md uses them).

- :func:`fmpy_parameter_set`: fmpy's ``simulate_ssp`` parses an SSP's parameter bindings but
  does not apply them; it applies a ``parameter_set`` whose names are
  ``component.variable``. This builds that set from the SSD's bindings, with the values
  converted to what fmpy's setter expects (it calls ``float``/``int`` on the text and tests a
  Boolean with ``value != 0.0``, so ``"false"`` would come out true, and an Enumeration item
  name would not convert at all).
- :func:`write_host_config`: the configuration file of the minimal C host of
  ``tests/c_host/cosim_host.c`` (the FMUs unzipped into a folder), so that the C-host recipe
  runs the same system, with the same calls in the same order, as our master.
"""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path
from typing import Any

__all__ = ["fmpy_parameter_set", "write_host_config"]

log = logging.getLogger(__name__)


def _ssd_enumerations(ssp: Path) -> dict[str, dict[str, int]]:
    """Enumeration type name -> item name -> value, from the SSD's ``ssd:Enumerations``."""
    from lxml import etree

    from wmr_cosim.scenario.ssp import NS, SSD_NAME

    if zipfile.is_zipfile(ssp):
        with zipfile.ZipFile(ssp) as zf:
            data = zf.read(SSD_NAME)
    else:
        data = Path(ssp).read_bytes()
    root = etree.fromstring(data, etree.XMLParser(resolve_entities=False, no_network=True))
    return {
        e.get("name"): {i.get("name"): int(i.get("value")) for i in e.findall("ssc:Item", NS)}
        for e in root.findall("ssd:Enumerations/ssc:Enumeration", NS)
    }


def fmpy_parameter_set(ssp: str | Path) -> Any:
    """The SSP's parameter bindings as the ``parameter_set`` fmpy's ``simulate_ssp`` applies.

    Example::

        from fmpy.ssp.simulation import simulate_ssp
        from wmr_cosim.importer_recipes import fmpy_parameter_set

        rows = simulate_ssp("fig4.ssp", stop_time=3.0, step_size=1e-3,
                            parameter_set=fmpy_parameter_set("fig4.ssp"))

    Args:
        ssp: an SSP archive (or ``.ssd`` file) with inline or ``.ssv`` parameter bindings at
            component level (what :func:`wmr_cosim.scenario.ssp.export_ssp` writes).

    Returns:
        An ``fmpy.ssp.ssd.ParameterSet`` named ``"bindings"`` with ``component.variable``
        names. String parameters are left out (with a log message): fmpy's setter refuses
        the String type.
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet, find_components, read_ssd

    ssp = Path(ssp)
    enumerations = _ssd_enumerations(ssp)
    ssd = read_ssd(str(ssp), validate=True)
    parameters = ParameterSet(name="bindings")
    for component in find_components(ssd.system):
        for binding in component.parameterBindings:
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    name = f"{component.name}.{p.name}"
                    if p.type == "String":
                        log.info("%s: String parameter left out (fmpy cannot set it)", name)
                        continue
                    parameters.parameters.append(
                        Parameter(name=name, type=p.type, value=_fmpy_value(p, enumerations))
                    )
    return parameters


def _fmpy_value(p: Any, enumerations: dict[str, dict[str, int]]) -> Any:
    if p.type == "Real":
        return float(p.value)
    if p.type == "Integer":
        return int(p.value)
    if p.type == "Boolean":
        return 1.0 if str(p.value).strip().lower() in ("true", "1") else 0.0
    if p.type == "Enumeration":
        for items in enumerations.values():
            if p.value in items:
                return items[p.value]
        raise ValueError(f"{p.name}: enumeration item {p.value!r} is not defined in the SSD")
    return p.value


def write_host_config(scenario: Any, folder: str | Path) -> tuple[Path, list[str]]:
    """Unzip a scenario's FMUs into ``folder`` and write the C host's ``host.cfg`` there.

    The format is described at the top of ``tests/c_host/cosim_host.c``. Parameters must be
    Real, Integer or Boolean and sources constant or steps (what the C host knows).

    Args:
        scenario: a :class:`~wmr_cosim.scenario.Scenario` (its FMUs are built if needed).
        folder: where the FMUs are unzipped and ``host.cfg`` is written (created).

    Returns:
        The configuration file and the recorded names: every Real output of every instance.

    Raises:
        ScenarioError: a parameter or source the C host cannot take.
    """
    import fmpy

    from wmr_cosim.engine.sources import Constant, Step
    from wmr_cosim.errors import ScenarioError

    folder = Path(folder).resolve()  # the C host needs absolute paths and file:// URIs
    folder.mkdir(parents=True, exist_ok=True)
    sim = scenario.cosimulation()
    n_steps = round((sim.stop_time - sim.start_time) / sim.base_step)
    every = round((sim.record_interval or sim.base_step) / sim.base_step)
    lines = [
        f"t0 {sim.start_time!r}",
        f"step {sim.base_step!r}",
        f"steps {n_steps}",
        f"algorithm {sim.algorithm}",
        f"record_every {every}",
    ]
    index = {spec.name: i for i, spec in enumerate(sim.instances)}
    slots: dict[str, int] = {}
    refs: dict[str, dict[str, Any]] = {}
    kinds = {"Real": "R", "Integer": "I", "Boolean": "B", "Enumeration": "I"}
    for i, spec in enumerate(sim.instances):
        md = fmpy.read_model_description(str(spec.fmu))
        unzipdir = Path(fmpy.extract(str(spec.fmu), unzipdir=str(folder / spec.name)))
        resources = (unzipdir / "resources").as_uri()
        lines.append(
            f"instance {spec.name} {spec.step_multiple} {md.guid} "
            f"{md.coSimulation.modelIdentifier} {unzipdir} {resources}"
        )
        refs[spec.name] = {v.name: v for v in md.modelVariables}
        for name, value in spec.parameters.items():
            v = refs[spec.name][name]
            if v.type not in kinds:
                raise ScenarioError(
                    f"the C host sets Real, Integer and Boolean values only; {v.type}",
                    field=f"parameter {spec.name}.{name}",
                )
            lines.append(f"param {i} {kinds[v.type]} {v.valueReference} {float(value)!r}")
        for v in md.modelVariables:
            if v.causality == "output" and v.type == "Real":
                slots[f"{spec.name}.{v.name}"] = len(slots) + 1
                lines.append(f"read {i} {v.valueReference} {slots[f'{spec.name}.{v.name}']}")
    for c in sim.connections:  # connections first, then sources, as the master orders them
        inst, var = c.target.split(".", 1)
        lines.append(f"feed {index[inst]} {refs[inst][var].valueReference} {slots[c.source]}")
    for target, source in sim.sources.items():
        if not isinstance(source, Constant | Step):
            raise ScenarioError(
                f"the C host knows constant and step sources only, got {source!r}",
                field=f"sources.{target}",
            )
        inst, var = target.split(".", 1)
        vr = refs[inst][var].valueReference
        if isinstance(source, Step):
            lines.append(
                f"stepsource {index[inst]} {vr} {source.time!r} {source.before!r} {source.after!r}"
            )
        else:
            lines.append(f"const {index[inst]} {vr} {source.value!r}")
    lines.append(f"slots {len(slots) + 1}")
    lines.append("order " + " ".join(str(index[n]) for n in sim.execution_order()))
    lines += [f"record {slot} {name}" for name, slot in slots.items()]
    config = folder / "host.cfg"
    config.write_text("\n".join(lines) + "\n")
    return config, list(slots)
