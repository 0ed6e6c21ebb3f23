"""Complete the model description of any pythonfmu FMU (``wmr-cosim finish-fmu``).

pythonfmu writes no units, no output dependencies and no ``InitialUnknowns``, and gives
Integer/Boolean variables the variability ``continuous``; ``fmpy validate`` then rejects the
FMU ("InitialUnknowns does not contain the expected set of variables"), and importers cannot
tell which outputs have direct feedthrough (the master orders instances by it). Our own build
completes its FMUs from the components' ``Port`` tables (:mod:`wmr_cosim.build.model_description`);
this does the same for a user's FMU from what the user states on the command line::

    wmr-cosim finish-fmu MyPathController.fmu --unit x=m --unit theta=rad \\
        --depends alpha_ref=x,y,theta --depends e_y=x,y --depends v_ref=

It writes:

- ``unit`` on the Real variables named (and ``UnitDefinitions``: SI base units of the units
  :data:`~wmr_cosim.build.model_description.UNITS` knows; other units without a base unit);
- ``ModelStructure/Outputs`` with ``dependencies`` for each output named by ``--depends``
  (an empty list: no direct feedthrough; an output not named keeps "depends on all
  inputs"), and ``InitialUnknowns`` for every output whose ``initial`` is calculated, with
  the same dependencies;
- ``variability="discrete"`` for Integer, Boolean and String variables left ``continuous``.

Nothing else changes (the binaries, the resources, value references, names).
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from wmr_cosim.errors import ScenarioError, WmrCosimError

__all__ = ["finish_fmu"]


def finish_fmu(
    src: str | Path,
    dst: str | Path | None = None,
    *,
    units: Mapping[str, str] | None = None,
    dependencies: Mapping[str, Sequence[str]] | None = None,
) -> Path:
    """Complete the model description of the pythonfmu FMU ``src``; returns the FMU written.

    Args:
        src: the FMU.
        dst: where to write (None: replace ``src``).
        units: variable name -> unit (Real variables only).
        dependencies: output name -> the inputs it depends on directly (``[]``: none).

    Raises:
        ScenarioError: a name that is not a variable of the FMU, or of the wrong kind.
        WmrCosimError: the file is not a readable FMU.
    """
    from wmr_cosim.build.model_description import UNITS

    src = Path(src)
    dst = Path(dst) if dst is not None else src
    units = dict(units or {})
    dependencies = {k: list(v) for k, v in (dependencies or {}).items()}
    try:
        with zipfile.ZipFile(src) as zf:
            entries = {info.filename: zf.read(info) for info in zf.infolist()}
    except (OSError, zipfile.BadZipFile) as exc:
        raise WmrCosimError(f"{src}: not a readable FMU ({exc})") from exc
    if "modelDescription.xml" not in entries:
        raise WmrCosimError(f"{src}: no modelDescription.xml")
    root = ET.fromstring(entries["modelDescription.xml"])
    variables = root.find("ModelVariables")
    svs = [] if variables is None else variables.findall("ScalarVariable")
    index = {sv.get("name"): k for k, sv in enumerate(svs, start=1)}
    by_name = {sv.get("name"): sv for sv in svs}

    def variable(name: str, what: str) -> Any:
        if name not in by_name:
            raise ScenarioError(
                f"{src.name} has no variable {name!r} ({what}); it has {', '.join(by_name)}"
            )
        return by_name[name]

    used_units = set()
    for name, unit in units.items():
        typed = variable(name, "--unit")[0]
        if typed.tag != "Real":
            raise ScenarioError(f"--unit {name}={unit}: {name} is {typed.tag}; units are for Real")
        typed.set("unit", unit)
    for sv in svs:
        typed = sv[0]
        if typed.tag == "Real" and typed.get("unit"):
            used_units.add(typed.get("unit"))
        if typed.tag in ("Integer", "Boolean", "String") and sv.get("variability") in (
            None,
            "continuous",
        ):
            sv.set("variability", "discrete")
    outputs = [sv for sv in svs if sv.get("causality") == "output"]
    for name, deps in dependencies.items():
        if variable(name, "--depends").get("causality") != "output":
            raise ScenarioError(f"--depends {name}=...: {name} is not an output")
        for dep in deps:
            if variable(dep, f"--depends {name}").get("causality") != "input":
                raise ScenarioError(f"--depends {name}={','.join(deps)}: {dep} is not an input")

    if used_units:
        old = root.find("UnitDefinitions")
        if old is not None:
            root.remove(old)
        unit_defs = ET.Element("UnitDefinitions")
        for unit in sorted(used_units):
            u = ET.SubElement(unit_defs, "Unit", {"name": unit})
            if unit in UNITS:
                ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
        cosim = root.find("CoSimulation")
        after = list(root).index(cosim) + 1 if cosim is not None else 0
        root.insert(after, unit_defs)

    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    for child in list(structure):
        if child.tag in ("Outputs", "InitialUnknowns"):
            structure.remove(child)
    out_el = ET.Element("Outputs")
    init_el = ET.Element("InitialUnknowns")
    for sv in outputs:
        name = sv.get("name")
        attrib = {"index": str(index[name])}
        if name in dependencies:
            attrib["dependencies"] = " ".join(str(index[d]) for d in dependencies[name])
        ET.SubElement(out_el, "Unknown", attrib)
        if sv.get("initial") in (None, "calculated", "approx"):
            ET.SubElement(init_el, "Unknown", dict(attrib))
    structure.insert(0, out_el)
    if len(init_el):
        structure.insert(2 if structure.find("Derivatives") is not None else 1, init_el)

    text = parseString(ET.tostring(root, encoding="utf-8")).toprettyxml(indent="  ")
    entries["modelDescription.xml"] = "\n".join(
        line for line in text.splitlines() if line.strip()
    ).encode("utf-8")
    partial = dst.with_name(dst.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zout:
        for name, data in entries.items():
            zout.writestr(name, data)
    os.replace(partial, dst)
    return dst
