"""Reading FMUs: model descriptions (checked, cached per process) and their variables."""

from __future__ import annotations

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


def storage(mv: Any) -> str:
    """Which FMI get/set family a variable uses (an Enumeration is set as an Integer)."""
    return "Integer" if mv.type == "Enumeration" else mv.type


def other_platform_binary(name: str) -> bool:
    """An FMU entry the run never loads: a binary for another platform (not extracted)."""
    import fmpy  # here: importing fmpy costs start-up time that a CLI command may not need

    parts = name.split("/")
    return len(parts) > 2 and parts[0] == "binaries" and parts[1] != fmpy.platform


def unused_at_run_time(name: str) -> bool:
    """An FMU entry a run never reads: another platform's binary, the sources, documentation.

    Not extracting them saves writing and removing them for every run (a source FMU's
    ``sources/`` holds the FMI headers too).
    """
    top = name.split("/", 1)[0]
    return top in ("sources", "documentation") or other_platform_binary(name)


def read_model_description(path: Path, instance: str) -> Any:
    """The model description of the FMU of ``instance``, checked and cached per process.

    Args:
        path: the FMU file.
        instance: the instance name, for messages.

    Raises:
        FMULoadError: missing or unreadable, an unsafe archive, not FMI 2.0 co-simulation,
            or no binary for this platform.
    """
    if not path.is_file():
        raise FMULoadError(f"FMU of instance '{instance}' not found", path=path)
    import fmpy

    stat = path.stat()
    # Keyed by modification time too: an FMU rebuilt between two runs is read again.
    key = (path.resolve(), stat.st_mtime_ns, stat.st_size)
    if key in MODEL_DESCRIPTIONS:
        return MODEL_DESCRIPTIONS[key]
    try:
        # untrusted archive: refuse escaping entries, links and zip bombs before reading it
        names = {info.filename for info in check_archive(path)}
        md = fmpy.read_model_description(str(path), validate=False)
    except UnsafeArchiveError as exc:
        raise FMULoadError(exc.reason, path=path) from exc
    except ArchiveError as exc:
        raise FMULoadError(f"cannot read the FMU: {exc.reason}", path=path) from exc
    except Exception as exc:
        raise FMULoadError(f"cannot read the FMU: {exc}", path=path) from exc
    if md.fmiVersion != "2.0":
        raise FMULoadError(
            f"FMI version {md.fmiVersion} is not supported; the master runs FMI 2.0 only",
            path=path,
        )
    if md.coSimulation is None:
        raise FMULoadError(
            "the FMU has no CoSimulation interface (model exchange only?)", path=path
        )
    binary = (
        f"binaries/{fmpy.platform}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    )
    if binary not in names:
        platforms = ", ".join(fmpy.supported_platforms(str(path))) or "none"
        raise FMULoadError(
            f"no binary for this platform ({binary} missing; the FMU supports: {platforms})",
            path=path,
        )
    if len(MODEL_DESCRIPTIONS) >= _CACHE_SIZE:
        MODEL_DESCRIPTIONS.pop(next(iter(MODEL_DESCRIPTIONS)))
    MODEL_DESCRIPTIONS[key] = md
    return md
