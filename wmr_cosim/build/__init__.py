"""Build the component FMUs: every edition of every component, only what changed.

A component's equations live once, in ``components/<name>/model.py``; each *edition* wraps
them for one kind of FMU (:data:`EDITIONS`). The primary edition is the pythonfmu FMI 2.0
co-simulation FMU (:mod:`wmr_cosim.build.python_fmi2`); the FMI 3.0 edition (pythonfmu3,
co-simulation and for the plant Model Exchange) is :mod:`wmr_cosim.build.python_fmi3`. What
the build knows about the
components and their files is in :mod:`wmr_cosim.build.catalog`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable
from pathlib import Path

from wmr_cosim.build.catalog import (
    BUILD_INFO,
    COMPONENTS,
    COMPONENTS_DIR,
    EDITION_DIRS,
    EDITION_NAMES,
    FMI_VERSIONS,
    PRIMARY_EDITION,
    SHARED_PACKAGES,
    BuildReport,
    built_hash,
    component_sources,
    default_fmu_dir,
    fmu_path,
    is_stale,
    source_hash,
)
from wmr_cosim.errors import BuildError

__all__ = [
    "BUILD_INFO",
    "COMPONENTS",
    "COMPONENTS_DIR",
    "EDITIONS",
    "EDITION_DIRS",
    "EDITION_NAMES",
    "FMI_VERSIONS",
    "PRIMARY_EDITION",
    "SHARED_PACKAGES",
    "BuildError",
    "BuildReport",
    "build",
    "built_hash",
    "component_sources",
    "default_fmu_dir",
    "fmu_path",
    "is_stale",
    "source_hash",
]


def _check_names(names: Iterable[str] | None) -> list[str]:
    names = list(names or COMPONENTS)
    for name in names:
        if name not in COMPONENTS:
            raise BuildError(f"unknown component {name!r}; expected one of {sorted(COMPONENTS)}")
    return names


# The builders of the editions: (edition, FMI version) -> "module:function" of a builder
# ``f(names, dest, force, log) -> list[BuildReport]``, imported only when that edition is
# built. A builder that cannot run here (no C compiler) logs one line and returns [].
EDITIONS: dict[tuple[str, str], str] = {
    PRIMARY_EDITION: "wmr_cosim.build.python_fmi2:build_all",
    ("python", "3.0"): "wmr_cosim.build.python_fmi3:build_all",
    ("native", "2.0"): "wmr_cosim.build.native:build_fmi2",
    ("native", "3.0"): "wmr_cosim.build.native:build_fmi3",
}


def _builder(key: tuple[str, str]) -> Callable[..., list[BuildReport]]:
    target = EDITIONS.get(key)
    if target is None:
        raise BuildError(f"unknown edition {key!r}; expected one of {sorted(EDITIONS)}")
    module, _, function = target.partition(":")
    return getattr(importlib.import_module(module), function)


def build(
    names: Iterable[str] | None = None,
    dest: Path | None = None,
    force: bool = False,
    log: Callable[[str], None] | None = None,
    editions: Iterable[tuple[str, str]] | None = None,
) -> list[BuildReport]:
    """Build the named component FMUs (default: all) into ``dest`` if stale (or ``force``).

    Args:
        names: keys of :data:`COMPONENTS` (None: all).
        dest: the FMU folder (None: :func:`default_fmu_dir`).
        force: rebuild even if up to date.
        log: callable for one line per FMU, or None for silence.
        editions: ``(edition, fmi_version)`` pairs to build (None: every edition).

    Raises:
        BuildError: an unknown name or edition, or a builder that failed.
    """
    names = _check_names(names)
    dest = Path(dest or default_fmu_dir())
    dest.mkdir(parents=True, exist_ok=True)
    reports: list[BuildReport] = []
    for key in editions or list(EDITIONS):
        reports += _builder(tuple(key))(names, dest, force, log)
    return reports
