"""Stage a component's sources as one uniquely named package (shared by the python builders).

Module names are global per process: two FMUs whose bundled modules share a name cannot both
load in one process, so every FMU (and every edition of it) gets its own package name, and
the component sources inside only use relative imports.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from wmr_cosim.build.catalog import COMPONENTS, COMPONENTS_DIR, SHARED_PACKAGES

# the FMI-version-neutral plumbing every bundle carries
CORE_FILES = ("__init__.py", "component_core.py")


def stage_bundle(model_name: str, stage: Path, bundle: str, support: dict[str, str | Path]) -> Path:
    """Copy a component's package (and the packages it shares) into ``stage/bundle``.

    Args:
        model_name: a key of :data:`wmr_cosim.build.COMPONENTS`.
        stage: an empty folder.
        bundle: the package name, unique per FMU and edition.
        support: file name in the bundle -> source file (a Path) or its text (a str): the
            edition's FMI binding (``fmi_support.py`` and what it imports).

    Returns:
        The bundle folder.
    """
    package = COMPONENTS[model_name][0]
    pkg = stage / bundle
    (pkg / package).mkdir(parents=True)
    for name in CORE_FILES:
        shutil.copy2(COMPONENTS_DIR / name, pkg / name)
    for name, source in support.items():
        if isinstance(source, Path):
            shutil.copy2(source, pkg / name)
        else:
            (pkg / name).write_text(source)
    for sub in (package, *SHARED_PACKAGES.get(model_name, ())):
        (pkg / sub).mkdir(exist_ok=True)
        for src in sorted((COMPONENTS_DIR / sub).glob("*.py")):
            shutil.copy2(src, pkg / sub / src.name)
    return pkg
