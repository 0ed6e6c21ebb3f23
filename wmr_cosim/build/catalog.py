"""What the build knows: the components, their editions, where their FMUs go, when to rebuild.

Each FMU carries a stamp with the hash of every source that went into it
(``resources/wmr_build_info.json``): it is rebuilt only when that hash changes.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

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
    # the plant with quasi-static armatures (same package, another slave class)
    "TricyclePlantQuasiStatic": ("tricycle_plant", "TricyclePlantQuasiStatic"),
    "CurrentLimiter": ("current_limiter", "CurrentLimiter"),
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


def default_fmu_dir() -> Path:
    """Where built FMUs go: $WMR_COSIM_FMU_DIR, else ``fmus/`` of the source checkout."""
    env = os.environ.get("WMR_COSIM_FMU_DIR")
    if env:
        return Path(env)
    repo = COMPONENTS_DIR.parent
    if (repo / "pyproject.toml").is_file() and (repo / "fmus").is_dir():
        return repo / "fmus"
    return Path.home() / ".cache" / "wmr-cosim" / "fmus"


# (edition, FMI version) -> folder below the FMU folder; "python" is pythonfmu/pythonfmu3,
# "native" the C edition
EDITION_DIRS: dict[tuple[str, str], str] = {
    ("python", "2.0"): "",
    ("python", "3.0"): "fmi3",
    ("native", "2.0"): "native/fmi2",
    ("native", "3.0"): "native/fmi3",
}
EDITION_NAMES = ("python", "native")
FMI_VERSIONS = ("2.0", "3.0")
PRIMARY_EDITION = ("python", "2.0")


def fmu_path(
    model_name: str,
    dest: Path | None = None,
    edition: str = "python",
    fmi_version: str = "2.0",
) -> Path:
    """Path of a component's FMU in one edition (built or not).

    Args:
        model_name: a key of :data:`COMPONENTS`.
        dest: the FMU folder (None: :func:`default_fmu_dir`).
        edition: ``"python"`` (pythonfmu / pythonfmu3) or ``"native"`` (C).
        fmi_version: ``"2.0"`` or ``"3.0"``.
    """
    sub = EDITION_DIRS[(edition, fmi_version)]
    base = Path(dest or default_fmu_dir())
    return (base / sub if sub else base) / f"{model_name}.fmu"


def component_sources(model_name: str) -> list[Path]:
    """The Python files bundled into a component's FMU (its package and what it shares)."""
    package = COMPONENTS[model_name][0]
    files = [COMPONENTS_DIR / n for n in ("__init__.py", "component_core.py", "fmi_support.py")]
    for sub in (package, *SHARED_PACKAGES.get(model_name, ())):
        files += sorted((COMPONENTS_DIR / sub).glob("*.py"))
    return files


def source_hash(model_name: str, extra: Iterable[Path] = ()) -> str:
    """Hash of everything that goes into the primary FMU: sources, builder, pythonfmu version.

    Args:
        model_name: a key of :data:`COMPONENTS`.
        extra: more files an edition's builder adds (its own sources and builder).
    """
    import pythonfmu

    digest = hashlib.sha256()
    digest.update(pythonfmu.__version__.encode())
    here = Path(__file__).resolve().parent
    builders = [
        here / n for n in ("catalog.py", "python_fmi2.py", "model_description.py", "bundle.py")
    ]
    for path in [*component_sources(model_name), *builders, *extra]:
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


def build_each(
    names: Iterable[str],
    path_of: Callable[[str], Path],
    up_to_date: Callable[[str], bool],
    build_one: Callable[[str], object],
    force: bool,
    log: Callable[[str], None] | None,
) -> list[BuildReport]:
    """The builders' loop: each FMU built unless up to date (``force``: always), each said
    in ``log`` as ``PATH: up to date`` or ``PATH: built``.

    Args:
        names: the components to build.
        path_of: the FMU file of a component.
        up_to_date: whether a component's FMU is current.
        build_one: builds one component (raises BuildError on failure).
        force: build even what is up to date.
        log: where to say what was done (None: nowhere).
    """
    reports = []
    for name in names:
        path = path_of(name)
        rebuilt = force or not up_to_date(name)
        if rebuilt:
            build_one(name)
        if log:
            log(f"{path}: {'built' if rebuilt else 'up to date'}")
        reports.append(BuildReport(name, path, rebuilt))
    return reports
