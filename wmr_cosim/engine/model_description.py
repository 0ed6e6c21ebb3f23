"""Reading FMUs: model descriptions (checked, cached per process) and their variables."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from wmr_cosim.engine.archive import ArchiveError, UnsafeArchiveError, check_archive
from wmr_cosim.errors import FMULoadError

# Model descriptions read in this process, keyed by (path, mtime, size), oldest first: a
# sweep's runs or repeated runs in one session parse each FMU's XML once.
MODEL_DESCRIPTIONS: dict[tuple[Path, int, int], Any] = {}
_CACHE_SIZE = 64


def unit_of(mv: Any) -> str | None:
    """The unit of a model variable, its own or its declared type's (None: none)."""
    if mv.unit:
        return mv.unit
    if mv.declaredType is not None and mv.declaredType.unit:
        return mv.declaredType.unit
    return None


def nominal_of(mv: Any) -> float:
    """The nominal size of a model variable, its own or its declared type's (else 1).

    Args:
        mv: an fmpy model variable.
    """
    for text in (getattr(mv, "nominal", None), getattr(mv.declaredType, "nominal", None)):
        try:
            value = abs(float(text))
        except (TypeError, ValueError):
            continue
        if math.isfinite(value) and value > 0:
            return value
    return 1.0


# FMI 3.0 types the master exchanges through its value array (one float64 slot per element).
FLOAT_TYPES = frozenset({"Real", "Float64", "Float32"})
INTEGER_TYPES = frozenset(
    {
        "Integer",
        "Enumeration",
        "Int8",
        "UInt8",
        "Int16",
        "UInt16",
        "Int32",
        "UInt32",
        "Int64",
        "UInt64",
    }
)

# The interfaces an instance can run through (the scenario field ``interface``).
INTERFACES = ("co-simulation", "model-exchange")


def is_fmi3(md: Any) -> bool:
    """An FMI 3.0 model description."""
    return str(md.fmiVersion).startswith("3.")


def storage(mv: Any, fmi3: bool = False) -> str:
    """Which FMI get/set family a variable uses.

    FMI 2.0: ``"Real"``, ``"Integer"`` (an Enumeration too), ``"Boolean"``, ``"String"``.
    FMI 3.0: ``"Real"`` for Float64 (the same C double as FMI 2.0's Real, so both share the
    master's fast path), an Enumeration as ``"Int64"``, every other type by its own name.
    """
    if mv.type == "Float64":
        return "Real"
    if mv.type == "Enumeration":
        # FMI 2.0 sets enumerations with fmi2SetInteger, FMI 3.0 with fmi3SetInt64
        return "Int64" if fmi3 else "Integer"
    return mv.type


def value_family(mv: Any) -> str:
    """``"float"``, ``"integer"``, ``"Boolean"``, ``"String"`` (or the type): what may connect.

    An FMI 2.0 Real output may feed an FMI 3.0 Float64 input and the other way round; the
    value array holds every number as a float64.
    """
    if mv.type in FLOAT_TYPES:
        return "float"
    if mv.type in INTEGER_TYPES:
        return "integer"
    return mv.type


def element_count(mv: Any) -> int:
    """Scalar values a variable holds (1, or the product of an FMI 3.0 array's shape)."""
    count = 1
    for extent in getattr(mv, "shape", None) or ():
        count *= int(extent)
    return count


def element_names(mv: Any) -> list[str]:
    """The recorded names of a variable's elements: ``var``, or ``var[1]``, ``var[1,2]``, ...

    Indices start at 1 and run row-major, as in the FMI structured naming convention.
    """
    shape = tuple(getattr(mv, "shape", None) or ())
    if not shape:
        return [mv.name]
    import itertools

    return [
        f"{mv.name}[{','.join(str(i + 1) for i in index)}]"
        for index in itertools.product(*(range(int(n)) for n in shape))
    ]


def resolve_interface(md: Any, requested: str | None, instance: str, path: Path) -> str:
    """The interface an instance runs through: the requested one, or co-simulation if the FMU
    has it, else model exchange.

    Raises:
        FMULoadError: the FMU lacks the requested interface, or has neither.
    """
    has = {
        "co-simulation": md.coSimulation is not None,
        "model-exchange": md.modelExchange is not None,
    }
    if requested is None:
        if has["co-simulation"]:
            return "co-simulation"
        if has["model-exchange"]:
            return "model-exchange"
        extra = (
            " (scheduled execution only, which the master does not run)"
            if getattr(md, "scheduledExecution", None)
            else ""
        )
        raise FMULoadError(
            f"instance '{instance}': the FMU has neither a CoSimulation nor a ModelExchange "
            f"interface{extra}",
            path=path,
        )
    if requested not in INTERFACES:
        raise FMULoadError(
            f"instance '{instance}': interface must be one of {', '.join(INTERFACES)}, got "
            f"{requested!r}",
            path=path,
        )
    if not has[requested]:
        offered = [name for name, yes in has.items() if yes] or ["none"]
        raise FMULoadError(
            f"instance '{instance}' asks for interface {requested!r}, but the FMU offers only "
            f"{', '.join(offered)}",
            path=path,
        )
    return requested


def interface_type(md: Any, interface: str) -> Any:
    """fmpy's CoSimulation or ModelExchange element of ``md`` for ``interface``."""
    return md.coSimulation if interface == "co-simulation" else md.modelExchange


def binary_name(md: Any, interface: str) -> str:
    """The archive entry of the shared library an instance of ``interface`` loads here."""
    import fmpy

    platform = fmpy.platform_tuple if is_fmi3(md) else fmpy.platform
    identifier = interface_type(md, interface).modelIdentifier
    return f"binaries/{platform}/{identifier}{fmpy.sharedLibraryExtension}"


def other_platform_binary(name: str) -> bool:
    """An FMU entry the run never loads: a binary for another platform (not extracted)."""
    import fmpy  # here: importing fmpy costs start-up time that a CLI command may not need

    parts = name.split("/")
    return (
        len(parts) > 2
        and parts[0] == "binaries"
        and parts[1] not in (fmpy.platform, fmpy.platform_tuple)
    )


def unused_at_run_time(name: str) -> bool:
    """An FMU entry a run never reads: another platform's binary, the sources, documentation.

    Not extracting them saves writing and removing them for every run (a source FMU's
    ``sources/`` holds the FMI headers too).
    """
    top = name.split("/", 1)[0]
    return top in ("sources", "documentation") or other_platform_binary(name)


def read_model_description(path: Path, instance: str, interface: str | None = None) -> Any:
    """The model description of the FMU of ``instance``, checked and cached per process.

    Args:
        path: the FMU file.
        instance: the instance name, for messages.
        interface: ``"co-simulation"``, ``"model-exchange"`` or None (the default of
            :func:`resolve_interface`); its binary must be in the archive.

    Raises:
        FMULoadError: missing or unreadable, an unsafe archive, not FMI 2.0 or 3.0, without
            the interface, or no binary for this platform.
    """
    if not path.is_file():
        raise FMULoadError(f"FMU of instance '{instance}' not found", path=path)
    import fmpy

    stat = path.stat()
    # Keyed by modification time too: an FMU rebuilt between two runs is read again.
    key = (path.resolve(), stat.st_mtime_ns, stat.st_size)
    if key in MODEL_DESCRIPTIONS:
        md, names = MODEL_DESCRIPTIONS[key]
    else:
        try:
            # untrusted archive: refuse escaping entries, links and zip bombs before reading it
            names = frozenset(info.filename for info in check_archive(path))
            md = fmpy.read_model_description(str(path), validate=False)
        except UnsafeArchiveError as exc:
            raise FMULoadError(exc.reason, path=path) from exc
        except ArchiveError as exc:
            raise FMULoadError(f"cannot read the FMU: {exc.reason}", path=path) from exc
        except Exception as exc:
            raise FMULoadError(f"cannot read the FMU: {exc}", path=path) from exc
        if md.fmiVersion != "2.0" and not is_fmi3(md):
            raise FMULoadError(
                f"FMI version {md.fmiVersion} is not supported; the master runs FMI 2.0 and 3.0",
                path=path,
            )
        if len(MODEL_DESCRIPTIONS) >= _CACHE_SIZE:
            MODEL_DESCRIPTIONS.pop(next(iter(MODEL_DESCRIPTIONS)))
        MODEL_DESCRIPTIONS[key] = (md, names)
    chosen = resolve_interface(md, interface, instance, path)
    binary = binary_name(md, chosen)
    if binary not in names:
        platforms = ", ".join(fmpy.supported_platforms(str(path))) or "none"
        raise FMULoadError(
            f"no binary for this platform ({binary} missing; the FMU supports: {platforms})",
            path=path,
        )
    return md
