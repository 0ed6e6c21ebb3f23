"""The native editions: a component as a C FMU (FMI 2.0 or 3.0) that needs no Python on the host.

Sources: the component's equations in ``components/<name>/native/<name>.c`` (mirroring its
``model.py``), its FMI mapping in ``<name>_slave.c`` (mirroring ``slave.py``) and the FMI
plumbing written once in ``components/native/`` (``wmr_core.c`` plus ``wmr_fmi2.c`` or
``wmr_fmi3.c``). Generated here, from the same ``Port`` table the Python edition registers
its variables from (so the editions cannot drift):

- ``<name>_vars.h``: the value references (``VR_<name>``, numbered as the Python editions
  number them: the ports in the order of the table from 0, then ``time``, then for Model
  Exchange the derivatives and the event indicators of the slave's ``CONTINUOUS_STATES`` and
  ``EVENT_INDICATORS``) and the variable table with start values;
- ``modelDescription.xml`` (FMI 2.0 or 3.0): the Python editions' variables, units, min/max,
  start values, descriptions and output dependencies; for Model Exchange (the plant) the
  dependencies of derivatives, event indicators and outputs on the states, probed from the
  Python slave by the FMI 3.0 edition's own function.

The FMU carries its ``sources/`` (with FMI 2.0's ``SourceFiles`` listing, FMI 3.0's
``sources/buildDescription.xml``, and the FMI headers of the installed fmpy package), so an
importer on another platform compiles it itself. The binary for this machine is compiled with
the system C compiler (``$CC``, else ``cc``/``gcc``) with ``-Wall -Wextra -Werror``. Without a
C compiler the builder logs one line and builds nothing (the Python editions still build).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from wmr_cosim.build.catalog import (
    BUILD_INFO,
    COMPONENTS,
    COMPONENTS_DIR,
    BuildReport,
    build_each,
    built_hash,
    fmu_path,
    source_hash,
)
from wmr_cosim.build.model_description import UNITS
from wmr_cosim.errors import BuildError

NATIVE_DIR = COMPONENTS_DIR / "native"
CORE_SOURCES = ("wmr_core.h", "wmr_core.c")
FMI_SOURCES = {"2.0": "wmr_fmi2.c", "3.0": "wmr_fmi3.c"}
FMI_HEADERS = {
    "2.0": ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    "3.0": ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
# -ffp-contract=off: no fused multiply-add, so that the sums are rounded as in the Python
# model on every target (gcc contracts by default where the CPU has FMA, e.g. aarch64)
CFLAGS = (
    "-std=c99",
    "-O2",
    "-fPIC",
    "-fvisibility=hidden",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-ffp-contract=off",
)
GENERATION_TOOL = "wmr-cosim native builder (wmr_cosim.build.native)"
LOG_CATEGORIES = (
    ("logStatusWarning", "Log messages with fmi2Warning status."),
    ("logStatusDiscard", "Log messages with fmi2Discard status."),
    ("logStatusError", "Log messages with fmi2Error status."),
    ("logStatusFatal", "Log messages with fmi2Fatal status."),
    ("logAll", "Log all messages."),
)


# the components that have a native edition (their C sources: components/<package>/native/)
NATIVE_COMPONENTS: tuple[str, ...] = ("TricyclePlant", "MotorControl", "PathController")


@dataclass(frozen=True)
class NativeSpec:
    """What Model Exchange adds to a component's Port table, read from its slave class (the
    same tables as the Python FMI 3.0 edition's): ``states``, the output ports that are
    continuous states (``CONTINUOUS_STATES``, the order of the C state vector), and
    ``event_indicators`` (``EVENT_INDICATORS``, Ports of causality "local")."""

    states: tuple[str, ...] = ()
    event_indicators: tuple = ()


def native_spec(model_name: str) -> NativeSpec:
    """The Model Exchange additions of a component (none for co-simulation only).

    Args:
        model_name: a key of :data:`NATIVE_SPECS`.
    """
    cls = _slave_class(model_name)
    return NativeSpec(tuple(cls.CONTINUOUS_STATES), tuple(cls.EVENT_INDICATORS))


# model name -> its native edition's Model Exchange additions
NATIVE_SPECS: dict[str, Callable[[], NativeSpec]] = {
    name: functools.partial(native_spec, name) for name in NATIVE_COMPONENTS
}


@dataclass(frozen=True)
class Variable:
    """One variable of a native FMU: a port, or a Model Exchange derivative / event indicator.

    ``kind``: "Real", "Integer" or "String"; ``causality``: the port's, or "local";
    ``derivative_of``: for a derivative, the name of its state.
    """

    vr: int
    name: str
    kind: str
    causality: str
    unit: str
    description: str
    start: float | str
    min: float | None
    max: float | None
    depends_on: tuple[str, ...] = ()
    derivative_of: str | None = None
    nominal: float | None = None  # the port's (inputs and outputs; component_core)


def _slave_class(model_name: str) -> type:
    package, class_name = COMPONENTS[model_name]
    return getattr(importlib.import_module(f"wmr_components.{package}.slave"), class_name)


def variables(model_name: str) -> list[Variable]:
    """The variables of the native FMUs in value-reference order, as the Python editions
    number them: the ports from 0 (pythonfmu's order), then the independent variable
    ``time``, then for Model Exchange the derivatives and the event indicators (pythonfmu3's
    order). The same table serves FMI 2.0 and 3.0.

    Args:
        model_name: a key of :data:`NATIVE_SPECS`.
    """
    from wmr_components.fmi3_support import derivative_unit

    ports = _slave_class(model_name).PORTS
    spec = NATIVE_SPECS[model_name]()
    out = []
    for vr, p in enumerate(ports):
        kind = "String" if p.string else ("Integer" if p.integer else "Real")
        out.append(
            Variable(vr, p.name, kind, p.causality, p.unit, p.description, p.start, p.min,
                     p.max, tuple(p.depends_on), nominal=p.nominal)
        )  # fmt: skip
    # then as the Python FMI 3.0 edition numbers them: time, the derivatives, the indicators
    out.append(
        Variable(len(out), "time", "Real", "independent", "s", "simulation time", 0.0, None,
                 None)
    )  # fmt: skip
    by_name = {p.name: p for p in ports}
    for state in spec.states:
        out.append(
            Variable(len(out), f"der({state})", "Real", "local",
                     derivative_unit(by_name[state].unit), f"time derivative of {state}", 0.0,
                     None, None, derivative_of=state)
        )  # fmt: skip
    for port in spec.event_indicators:
        out.append(
            Variable(len(out), port.name, "Real", "local", port.unit, port.description, 0.0,
                     None, None)
        )  # fmt: skip
    return out


def model_exchange_dependencies(model_name: str) -> dict[str, tuple[str, ...]] | None:
    """What each derivative, event indicator and output depends on (states, inputs), probed
    from the Python slave exactly as the Python FMI 3.0 edition's build does; None without
    Model Exchange.

    Args:
        model_name: a key of :data:`NATIVE_SPECS`.
    """
    if not NATIVE_SPECS[model_name]().states:
        return None
    from wmr_cosim.build.python_fmi3 import model_exchange_dependencies as probe

    return probe(_slave_class(model_name))


# -- generated C ---------------------------------------------------------------------------------
def _c_string(text: str) -> str:
    return json.dumps(text)  # a C string literal for the ASCII text of our ports


def variables_header(model_name: str, token: str) -> str:
    """The generated ``<name>_vars.h``: value references and the variable table.

    Args:
        model_name: a key of :data:`NATIVE_SPECS`.
        token: the FMI 2.0 guid / FMI 3.0 instantiation token.
    """
    package = COMPONENTS[model_name][0]
    guard = f"{package.upper()}_VARS_H"
    kinds = {"Real": "WMR_REAL", "Integer": "WMR_INTEGER", "String": "WMR_STRING"}
    causalities = {
        "input": "WMR_INPUT",
        "output": "WMR_OUTPUT",
        "parameter": "WMR_PARAMETER",
        "local": "WMR_LOCAL",
        "independent": "WMR_INDEPENDENT",
    }
    vs = variables(model_name)
    lines = [
        f"/* {model_name}: value references and variables, generated by wmr_cosim/build/native.py",
        f"   from the Port table of components/{package}/slave.py. Do not edit. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        '#include "wmr_core.h"',
        "",
        f"#define WMR_TOKEN {_c_string(token)}",
        f"#define WMR_N_VARS {len(vs)}",
    ]
    for v in vs:
        lines.append(f"#define VR_{_c_name(v.name)} {v.vr}u")
    lines += ["", "static const wmr_variable WMR_VARIABLES[WMR_N_VARS] = {"]
    for v in vs:
        if v.kind == "String":
            start, text = "0.0", _c_string(str(v.start))
        else:
            start, text = repr(float(v.start)), "0"
        lines.append(
            f"    {{{_c_string(v.name)}, {kinds[v.kind]}, {causalities[v.causality]}, "
            f"{start}, {text}}},"
        )
    lines += ["};", "", "#endif", ""]
    return "\n".join(lines)


def _c_name(name: str) -> str:
    """der(x) -> der_x: the C identifier of a variable name."""
    return name.replace("der(", "der_").replace(")", "")


# -- model descriptions ----------------------------------------------------------------------------
def _number(value: float, integer: bool) -> str:
    return str(int(value)) if integer else repr(float(value))


def _unit_definitions(vs: list[Variable]) -> ET.Element:
    defs = ET.Element("UnitDefinitions")
    for unit in sorted({v.unit for v in vs if v.kind == "Real" and v.unit}):
        u = ET.SubElement(defs, "Unit", {"name": unit})
        ET.SubElement(u, "BaseUnit", {k: str(e) for k, e in UNITS[unit].items()})
    return defs


def _log_categories() -> ET.Element:
    cats = ET.Element("LogCategories")
    for name, description in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": name, "description": description})
    return cats


def _header(model_name: str, fmi_version: str, token: str) -> ET.Element:
    cls = _slave_class(model_name)
    attrib = {
        "fmiVersion": fmi_version,
        "modelName": model_name,
        "guid" if fmi_version == "2.0" else "instantiationToken": token,
        "description": cls.MODEL_DESCRIPTION,
        "author": "wmr-cosim",
        "license": "MIT",
        "generationTool": GENERATION_TOOL,
        "variableNamingConvention": "structured",
    }
    return ET.Element("fmiModelDescription", attrib)


def _default_experiment(model_name: str) -> ET.Element:
    cls = _slave_class(model_name)
    return ET.Element(
        "DefaultExperiment",
        {
            "startTime": "0.0",
            "stopTime": repr(float(cls.DEFAULT_STOP_TIME)),
            "stepSize": repr(float(cls.DEFAULT_STEP)),
        },
    )


def _variability(v: Variable) -> str:
    if v.causality == "parameter":
        # the C core refuses every parameter set after initialization (wmr_core.c), so no
        # parameter is tunable here, unlike the Python editions' Port.tunable ones
        return "fixed"
    return "discrete" if v.kind in ("Integer", "String") else "continuous"


def _initial(v: Variable) -> str | None:
    if v.causality == "parameter":
        return "exact"
    if v.causality in ("output", "local"):
        return "calculated"
    # inputs (a start value, no initial attribute: FMI 2.0 section 2.2.7) and time
    return None


def model_description_fmi2(model_name: str, token: str, sources: Iterable[str]) -> bytes:
    """modelDescription.xml of the FMI 2.0 native edition.

    Args:
        model_name: a key of :data:`NATIVE_SPECS`.
        token: the guid.
        sources: the C files an importer compiles (listed in ``SourceFiles``).
    """
    vs = variables(model_name)
    spec = NATIVE_SPECS[model_name]()
    root = _header(model_name, "2.0", token)
    if spec.states:  # FMI 2.0 counts them on the root (importers size their arrays from it)
        root.set("numberOfEventIndicators", str(len(spec.event_indicators)))
    sources = list(sources)
    flags = {
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "canNotUseMemoryManagementFunctions": "true",
    }
    if spec.states:
        me = ET.SubElement(
            root,
            "ModelExchange",
            {"modelIdentifier": model_name, "completedIntegratorStepNotNeeded": "true", **flags},
        )
        _source_files(me, sources)
    cs = ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model_name,
            "needsExecutionTool": "false",
            "canHandleVariableCommunicationStepSize": "true",
            "canInterpolateInputs": "false",
            "canBeInstantiatedOnlyOncePerProcess": "false",
            **flags,
        },
    )
    _source_files(cs, sources)
    root.append(_unit_definitions(vs))
    root.append(_log_categories())
    root.append(_default_experiment(model_name))
    mv = ET.SubElement(root, "ModelVariables")
    index = {v.name: v.vr + 1 for v in vs}  # 1-based position in ModelVariables
    for v in vs:
        attrib = {
            "name": v.name,
            "valueReference": str(v.vr),
            "description": v.description,
            "causality": v.causality,
            "variability": _variability(v),
        }
        initial = _initial(v)
        if initial:
            attrib["initial"] = initial
        sv = ET.SubElement(mv, "ScalarVariable", attrib)
        typed: dict[str, str] = {}
        if v.derivative_of:
            typed["derivative"] = str(index[v.derivative_of])
        if v.causality in ("input", "parameter"):
            typed["start"] = (
                str(v.start) if v.kind == "String" else _number(v.start, v.kind == "Integer")
            )
        if v.kind == "Real" and v.unit:
            typed["unit"] = v.unit
        if v.kind == "Real" and v.nominal is not None:
            typed["nominal"] = repr(float(v.nominal))
        for bound in ("min", "max"):
            value = getattr(v, bound)
            if value is not None:
                typed[bound] = _number(value, v.kind == "Integer")
        ET.SubElement(sv, v.kind, typed)
    # Model Exchange: the outputs depend on the states too (knowns of ME; a co-simulation
    # importer reads only the inputs among them, which are the Port table's)
    probed = model_exchange_dependencies(model_name)
    ms = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(ms, "Outputs")
    for v in vs:
        if v.causality == "output":
            ET.SubElement(outputs, "Unknown", _dependencies(v, index, probed=probed))
    if spec.states:
        derivatives = ET.SubElement(ms, "Derivatives")
        for v in vs:
            if v.derivative_of:
                ET.SubElement(derivatives, "Unknown", _dependencies(v, index, probed=probed))
    initial = ET.SubElement(ms, "InitialUnknowns")
    for v in vs:
        if v.causality == "output" or v.derivative_of:
            ET.SubElement(initial, "Unknown", {"index": str(index[v.name])})
    return _pretty(root)


def _dependencies(
    v: Variable,
    index: dict[str, int],
    key: str = "index",
    probed: dict[str, tuple[str, ...]] | None = None,
) -> dict[str, str]:
    """The ``ModelStructure`` attributes of one unknown: the Port table's ``depends_on``, or
    what the Model Exchange probe found (``probed``: states and inputs), sorted by index."""
    names = probed[v.name] if probed is not None and v.name in probed else v.depends_on
    refs = sorted(index[d] for d in names)
    attrib = {key: str(index[v.name]), "dependencies": " ".join(str(r) for r in refs)}
    if refs:
        attrib["dependenciesKind"] = " ".join("dependent" for _ in refs)
    return attrib


def _source_files(parent: ET.Element, sources: list[str]) -> None:
    files = ET.SubElement(parent, "SourceFiles")
    for name in sources:
        ET.SubElement(files, "File", {"name": name})


def model_description_fmi3(model_name: str, token: str) -> bytes:
    """modelDescription.xml of the FMI 3.0 native edition (Real -> Float64, Integer -> Int32).

    Args:
        model_name: a key of :data:`NATIVE_SPECS`.
        token: the instantiation token.
    """
    vs = variables(model_name)
    spec = NATIVE_SPECS[model_name]()
    root = _header(model_name, "3.0", token)
    flags = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true"}
    if spec.states:
        ET.SubElement(
            root,
            "ModelExchange",
            {"modelIdentifier": model_name, "needsCompletedIntegratorStep": "false", **flags},
        )
    ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": model_name,
            "canHandleVariableCommunicationStepSize": "true",
            "hasEventMode": "false",
            "providesIntermediateUpdate": "false",
            **flags,
        },
    )
    root.append(_unit_definitions(vs))
    root.append(_log_categories())
    root.append(_default_experiment(model_name))
    mv = ET.SubElement(root, "ModelVariables")
    vr_of = {v.name: v.vr for v in vs}
    tags = {"Real": "Float64", "Integer": "Int32", "String": "String"}
    for v in vs:
        attrib = {
            "name": v.name,
            "valueReference": str(v.vr),
            "description": v.description,
            "causality": v.causality,
            "variability": _variability(v),
        }
        initial = _initial(v)
        if initial:
            attrib["initial"] = initial
        if v.derivative_of:
            attrib["derivative"] = str(vr_of[v.derivative_of])
        if v.kind == "Real" and v.unit:
            attrib["unit"] = v.unit
        if v.kind == "Real" and v.nominal is not None:
            attrib["nominal"] = repr(float(v.nominal))
        for bound in ("min", "max"):
            value = getattr(v, bound)
            if value is not None:
                attrib[bound] = _number(value, v.kind == "Integer")
        if v.causality in ("input", "parameter") and v.kind != "String":
            attrib["start"] = _number(v.start, v.kind == "Integer")
        element = ET.SubElement(mv, tags[v.kind], attrib)
        if v.kind == "String":
            ET.SubElement(element, "Start", {"value": str(v.start)})
    # Model Exchange: outputs, derivatives and event indicators depend on the states too
    probed = model_exchange_dependencies(model_name)
    ms = ET.SubElement(root, "ModelStructure")
    key = "valueReference"
    for v in vs:
        if v.causality == "output":
            ET.SubElement(ms, "Output", _dependencies(v, vr_of, key, probed))
    for v in vs:
        if v.derivative_of:
            ET.SubElement(ms, "ContinuousStateDerivative", _dependencies(v, vr_of, key, probed))
    for v in vs:
        if v.causality == "output" or v.derivative_of:
            ET.SubElement(ms, "InitialUnknown", {key: str(v.vr)})
    indicators = {port.name for port in spec.event_indicators}
    for v in vs:
        if v.name in indicators:
            ET.SubElement(ms, "EventIndicator", _dependencies(v, vr_of, key, probed))
    return _pretty(root)


def build_description_fmi3(model_name: str, sources: Iterable[str]) -> bytes:
    """``sources/buildDescription.xml`` of the FMI 3.0 edition."""
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    config = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": model_name})
    files = ET.SubElement(config, "SourceFileSet", {"language": "C99"})
    for name in sources:
        ET.SubElement(files, "SourceFile", {"name": name})
    return _pretty(root)


def _pretty(root: ET.Element) -> bytes:
    return parseString(ET.tostring(root, encoding="utf-8")).toprettyxml(
        indent="  ", encoding="UTF-8"
    )


# -- the build -------------------------------------------------------------------------------------
def native_sources(model_name: str) -> list[Path]:
    """The hand-written C files of a component's native edition (its own and the core's)."""
    package = COMPONENTS[model_name][0]
    own = sorted((COMPONENTS_DIR / package / "native").glob("*.[ch]"))
    return [*own, *(NATIVE_DIR / f for f in CORE_SOURCES)]


def fmi_header_dir() -> Path:
    """The FMI headers shipped by the installed fmpy package (``fmpy/c-code``)."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if set, else ``cc`` or ``gcc`` on PATH; None if there is none."""
    env = os.environ.get("CC")
    if env:
        return shutil.which(env)
    return shutil.which("cc") or shutil.which("gcc")


def native_hash(model_name: str, fmi_version: str) -> str:
    """Hash of everything that goes into a native FMU (the stamp in the FMU)."""
    extra = [*native_sources(model_name), NATIVE_DIR / FMI_SOURCES[fmi_version]]
    extra += [fmi_header_dir() / h for h in FMI_HEADERS[fmi_version]]
    # the model descriptions also use the FMI 3.0 edition's derivative units and its probe of
    # the Model Exchange dependencies
    here = Path(__file__).resolve().parent
    extra += [COMPONENTS_DIR / "fmi3_support.py", here / "python_fmi3.py", Path(__file__).resolve()]
    digest = hashlib.sha256(source_hash(model_name, extra).encode())
    digest.update(fmi_version.encode())
    digest.update(" ".join(CFLAGS).encode())
    return digest.hexdigest()


def token_of(stamp: str) -> str:
    """A guid / instantiation token that changes exactly when the sources do."""
    return "{" + str(uuid.UUID(stamp[:32])) + "}"


def binary_dir(fmi_version: str) -> str:
    """``binaries/<platform>`` of this machine, as fmpy names it for the FMI version."""
    import fmpy

    return fmpy.platform if fmi_version == "2.0" else fmpy.platform_tuple


def stage_sources(model_name: str, fmi_version: str, token: str, into: Path) -> list[str]:
    """Write the FMU's ``sources/`` into ``into``; returns the C files to compile (names)."""
    package = COMPONENTS[model_name][0]
    into.mkdir(parents=True, exist_ok=True)
    for src in [*native_sources(model_name), NATIVE_DIR / FMI_SOURCES[fmi_version]]:
        shutil.copy2(src, into / src.name)
    for header in FMI_HEADERS[fmi_version]:
        shutil.copy2(fmi_header_dir() / header, into / header)
    (into / f"{package}_vars.h").write_text(variables_header(model_name, token))
    return sorted(p.name for p in into.glob("*.c"))


def compile_binary(compiler: str, source_dir: Path, sources: list[str], out: Path,
                   extra_flags: Iterable[str] = ()) -> None:  # fmt: skip
    """Compile the shared library of an FMU with -Wall -Wextra -Werror.

    Raises:
        BuildError: the compiler failed (its messages are in the error).
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [compiler, *CFLAGS, *extra_flags, "-shared", f"-I{source_dir}", "-o", str(out)]
    cmd += [str(source_dir / s) for s in sources] + ["-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"compiling {out.name} failed:\n{' '.join(cmd)}\n{proc.stderr.strip()}")


def build_one(model_name: str, fmi_version: str, dest: Path, compiler: str) -> Path:
    """Build one native FMU into its place below ``dest``; returns its path."""
    import fmpy

    stamp = native_hash(model_name, fmi_version)
    token = token_of(stamp)
    final = fmu_path(model_name, dest, "native", fmi_version)
    final.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="wmr_native_") as tmp:
        root = Path(tmp)
        sources = stage_sources(model_name, fmi_version, token, root / "sources")
        if fmi_version == "2.0":
            md = model_description_fmi2(model_name, token, sources)
        else:
            md = model_description_fmi3(model_name, token)
            (root / "sources" / "buildDescription.xml").write_bytes(
                build_description_fmi3(model_name, sources)
            )
        (root / "modelDescription.xml").write_bytes(md)
        binary = root / "binaries" / binary_dir(fmi_version)
        binary /= model_name + fmpy.sharedLibraryExtension
        compile_binary(compiler, root / "sources", sources, binary)
        (root / BUILD_INFO).parent.mkdir(parents=True, exist_ok=True)
        (root / BUILD_INFO).write_text(json.dumps({"source_hash": stamp}))
        partial = final.with_suffix(".fmu.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(root.rglob("*")):
                if path.is_file():
                    zf.write(path, path.relative_to(root).as_posix())
        os.replace(partial, final)
    return final


_REPORTED_NO_COMPILER: set[Path] = set()


def _builder(fmi_version: str) -> Callable[..., list[BuildReport]]:
    def build_all(
        names: list[str], dest: Path, force: bool, log: Callable[[str], None] | None
    ) -> list[BuildReport]:
        wanted = [n for n in names if n in NATIVE_SPECS]
        if not wanted:
            return []
        compiler = find_compiler()
        if compiler is None:
            # one line per destination, for both FMI versions
            if log and Path(dest) not in _REPORTED_NO_COMPILER:
                log(
                    "native editions: no C compiler found (cc, gcc or $CC); "
                    "building the Python editions only"
                )
            _REPORTED_NO_COMPILER.add(Path(dest))
            return []

        def path_of(name: str) -> Path:
            return fmu_path(name, dest, "native", fmi_version)

        return build_each(
            wanted,
            path_of,
            lambda n: built_hash(path_of(n)) == native_hash(n, fmi_version),
            lambda n: build_one(n, fmi_version, dest, compiler),
            force,
            log,
        )

    build_all.__doc__ = f"Build the native FMI {fmi_version} edition of ``names`` (registry)."
    return build_all


build_fmi2 = _builder("2.0")
build_fmi3 = _builder("3.0")
