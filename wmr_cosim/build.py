"""Build the component FMUs with pythonfmu, and finish their model descriptions.

Each FMU bundles its component under a package name unique to that FMU
(``wmr_fmu_<component>``), because pythonfmu imports bundled modules by plain name and all
FMUs of a process share one interpreter (two FMUs bundling ``model.py`` would collide).

pythonfmu cannot write units, min/max, output dependencies or initial unknowns; the build
rewrites ``modelDescription.xml`` from the components' ``Port`` tables so that importing
tools see them. A stamp with the hash of every bundled source is stored inside the FMU
(``resources/wmr_build_info.json``): an FMU is rebuilt only when that hash changes.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

import wmr_components

COMPONENTS_DIR = Path(wmr_components.__file__).resolve().parent

# FMU model name -> component sub-package and slave class
COMPONENTS: dict[str, tuple[str, str]] = {
    "TricyclePlant": ("tricycle_plant", "TricyclePlant"),
    "MotorControl": ("motor_control", "MotorControl"),
    "PathController": ("path_controller", "PathController"),
    "PurePursuit": ("pure_pursuit", "PurePursuit"),
    "Stanley": ("stanley", "Stanley"),
    "PIMotorControl": ("pi_motor_control", "PIMotorControl"),
}

# Other component sub-packages an FMU imports (relatively) and therefore bundles, inside its
# own unique bundle package: the path followers share the path geometry and parameters of
# path_controller, the PI loops the speed references of motor_control.
SHARED_PACKAGES: dict[str, tuple[str, ...]] = {
    "PurePursuit": ("path_controller",),
    "Stanley": ("path_controller",),
    "PIMotorControl": ("motor_control",),
}

BUILD_INFO = "resources/wmr_build_info.json"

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


def default_fmu_dir() -> Path:
    """Where built FMUs go: $WMR_COSIM_FMU_DIR, else ``fmus/`` of the source checkout."""
    env = os.environ.get("WMR_COSIM_FMU_DIR")
    if env:
        return Path(env)
    repo = COMPONENTS_DIR.parent
    if (repo / "pyproject.toml").is_file() and (repo / "fmus").is_dir():
        return repo / "fmus"
    return Path.home() / ".cache" / "wmr-cosim" / "fmus"


def fmu_path(model_name: str, dest: Path | None = None) -> Path:
    """Path of a component's FMU (built or not)."""
    return (dest or default_fmu_dir()) / f"{model_name}.fmu"


def _sources(model_name: str) -> list[Path]:
    package = COMPONENTS[model_name][0]
    files = [COMPONENTS_DIR / "__init__.py", COMPONENTS_DIR / "fmi_support.py"]
    for sub in (package, *SHARED_PACKAGES.get(model_name, ())):
        files += sorted((COMPONENTS_DIR / sub).glob("*.py"))
    return files


def source_hash(model_name: str) -> str:
    """Hash of everything that goes into an FMU: sources, this builder, pythonfmu version."""
    import pythonfmu

    digest = hashlib.sha256()
    digest.update(pythonfmu.__version__.encode())
    for path in [*_sources(model_name), Path(__file__).resolve()]:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def built_hash(path: Path) -> str | None:
    """The source hash stamped into a built FMU, or None."""
    try:
        with zipfile.ZipFile(path) as zf:
            return json.loads(zf.read(BUILD_INFO))["source_hash"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def is_stale(model_name: str, dest: Path | None = None) -> bool:
    """True if the FMU is missing or was built from other sources."""
    path = fmu_path(model_name, dest)
    return built_hash(path) != source_hash(model_name)


@dataclass
class BuildReport:
    """What the build did for one FMU."""

    model_name: str
    path: Path
    rebuilt: bool


def build(
    names: list[str] | None = None,
    dest: Path | None = None,
    force: bool = False,
    log=print,
) -> list[BuildReport]:
    """Build the named component FMUs (default: all) into ``dest`` if stale (or ``force``)."""
    dest = Path(dest or default_fmu_dir())
    dest.mkdir(parents=True, exist_ok=True)
    reports = []
    for name in names or list(COMPONENTS):
        if name not in COMPONENTS:
            raise ValueError(f"unknown component {name!r}; expected one of {sorted(COMPONENTS)}")
        path = fmu_path(name, dest)
        if not force and not is_stale(name, dest):
            if log:
                log(f"{path}: up to date")
            reports.append(BuildReport(name, path, False))
            continue
        # a fresh interpreter per FMU: the slave modules are imported during the build and
        # must not linger in the caller's process, where the FMU itself may be loaded later
        proc = subprocess.run(
            [sys.executable, "-m", "wmr_cosim.build", "--one", name, "--dest", str(dest)],
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"building {name} failed:\n{proc.stderr.strip()}")
        if log:
            log(f"{path}: built")
        reports.append(BuildReport(name, path, True))
    return reports


def _build_one(model_name: str, dest: Path) -> Path:
    """Stage the bundle, run pythonfmu, then finish the model description (in this process)."""
    from pythonfmu.builder import FmuBuilder

    package, class_name = COMPONENTS[model_name]
    bundle = f"wmr_fmu_{package}"
    with tempfile.TemporaryDirectory(prefix="wmr_build_") as tmp:
        stage = Path(tmp)
        pkg = stage / bundle
        (pkg / package).mkdir(parents=True)
        shutil.copy2(COMPONENTS_DIR / "__init__.py", pkg / "__init__.py")
        shutil.copy2(COMPONENTS_DIR / "fmi_support.py", pkg / "fmi_support.py")
        for sub in (package, *SHARED_PACKAGES.get(model_name, ())):
            (pkg / sub).mkdir(exist_ok=True)
            for src in sorted((COMPONENTS_DIR / sub).glob("*.py")):
                shutil.copy2(src, pkg / sub / src.name)
        script = stage / f"{model_name}.py"
        script.write_text(
            f'"""pythonfmu entry point of {model_name} (generated by wmr_cosim.build)."""\n'
            "import ctypes as _ctypes\n\n"
            f"from {bundle}.{package}.slave import {class_name}\n\n"
            "# pythonfmu 0.7 releases a borrowed reference to this dict at every instantiation;\n"
            "# the slave's __init__ gives one back, this one lasts until the first __init__.\n"
            "_ctypes.pythonapi.Py_IncRef(_ctypes.py_object(globals()))\n\n"
            f'__all__ = ["{class_name}"]\n'
        )
        out_dir = stage / "out"
        built = FmuBuilder.build_FMU(
            script,
            dest=out_dir,
            project_files=[pkg],
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
        slave_cls = getattr(importlib.import_module(f"{bundle}.{package}.slave"), class_name)
        final = fmu_path(model_name, dest)
        _finish(Path(built), final, slave_cls.PORTS, source_hash(model_name))
    return final


def _finish(src: Path, dst: Path, ports, stamp: str) -> None:
    """Copy the FMU with a completed modelDescription.xml and the build stamp (atomic)."""
    with zipfile.ZipFile(src) as zin:
        entries = {info.filename: zin.read(info) for info in zin.infolist()}
    entries["modelDescription.xml"] = finish_model_description(
        entries["modelDescription.xml"], ports
    )
    entries[BUILD_INFO] = json.dumps({"source_hash": stamp}).encode()
    partial = dst.with_suffix(".fmu.partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zout:
        for name, data in entries.items():
            zout.writestr(name, data)
    os.replace(partial, dst)


def finish_model_description(xml: bytes, ports) -> bytes:
    """Add units, min/max, output dependencies and initial unknowns to pythonfmu's XML."""
    root = ET.fromstring(xml)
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
        for bound in ("min", "max"):
            value = getattr(port, bound)
            if value is not None:
                typed.set(bound, str(int(value)) if port.integer else repr(float(value)))

    # UnitDefinitions go right after CoSimulation (FMI 2.0 element order)
    unit_defs = ET.Element("UnitDefinitions")
    for unit in sorted(used_units):
        u = ET.SubElement(unit_defs, "Unit", {"name": unit})
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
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


def main(argv: list[str] | None = None) -> int:
    """``python build.py`` / ``wmr-cosim build``."""
    parser = argparse.ArgumentParser(prog="wmr-cosim build", description=__doc__.splitlines()[0])
    parser.add_argument(
        "names", nargs="*", help=f"components to build (default: all of {list(COMPONENTS)})"
    )
    parser.add_argument("--dest", type=Path, default=None, help="output folder (default: fmus/)")
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument("--one", help=argparse.SUPPRESS)  # internal: build one in this process
    args = parser.parse_args(argv)
    if args.one:
        _build_one(args.one, Path(args.dest or default_fmu_dir()))
        return 0
    try:
        build(args.names or None, args.dest, args.force)
    except (ValueError, RuntimeError) as err:
        print(f"wmr-cosim build: error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
