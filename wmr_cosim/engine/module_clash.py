"""One process, one code per pythonfmu module name: detect FMUs that would run another's code.

A pythonfmu FMU's library imports the FMU's script (``resources/slavemodule.txt``) and the
modules bundled beside it by their plain names into the interpreter of the host process, and
Python imports a name once per process. Two builds of one script (same module and class name,
different code) in one process therefore silently run the first build's code for the second
(measured with pythonfmu 0.7: a swapped variant byte-identical to its base).

:func:`fmu_modules` reads, from the archive (nothing extracted), which top-level modules a
pythonfmu FMU brings and a digest of their code. :func:`clashes_in_process` compares them with
what this process has already imported through :func:`remember` (called before each
``fmi2Instantiate``) or otherwise; :func:`clashes_between` finds two FMUs of one co-simulation
that bring different code under one name. The bundled ``pythonfmu`` package itself is not
compared: the host's import of it is shared by every FMU anyway.
"""

from __future__ import annotations

import hashlib
import sys
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from wmr_cosim.errors import FMULoadError

__all__ = [
    "ModuleClashError",
    "clashes_between",
    "clashes_in_process",
    "fmu_modules",
    "remember",
]

_RESOURCES = "resources/"
_NOT_COMPARED = {"pythonfmu", "pythonfmu3"}  # the runtime packages bundled into every FMU

# module name -> (digest of its code, the FMU it was loaded from), for this process
_LOADED: dict[str, tuple[str, Path]] = {}


class ModuleClashError(FMULoadError):
    """An FMU would run code that another FMU loaded under the same module name."""

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild, (self.args[0], self.path))


def _rebuild(message: str, path: Path) -> ModuleClashError:
    err = ModuleClashError("", path=path)
    err.args = (message,)
    return err


def fmu_modules(path: str | Path, generation_tool: str | None) -> dict[str, str]:
    """Top-level module name -> digest of its code, for a pythonfmu FMU (else empty).

    A module is a ``resources/NAME.py`` file or a ``resources/NAME/`` package (the digest covers
    all files of the package, names included).
    """
    if not str(generation_tool or "").startswith("PythonFMU"):
        return {}
    hashes: dict[str, hashlib._Hash] = {}
    with zipfile.ZipFile(path) as zf:
        for info in sorted(zf.infolist(), key=lambda i: i.filename):
            name = info.filename
            if not name.startswith(_RESOURCES) or info.is_dir():
                continue
            rest = name[len(_RESOURCES) :]
            top, sep, inner = rest.partition("/")
            if sep:
                module = top
            elif top.endswith(".py"):
                module = top[: -len(".py")]
            else:
                continue  # data files are read from the instance's own folder
            if module in _NOT_COMPARED or "__pycache__" in inner:
                continue
            digest = hashes.setdefault(module, hashlib.sha256())
            digest.update(inner.encode() + b"\0")
            digest.update(zf.read(info))
    return {module: h.hexdigest() for module, h in hashes.items()}


def _digest_of_imported(module: str) -> str | None:
    """Digest (as :func:`fmu_modules` computes it) of a module imported some other way."""
    mod = sys.modules.get(module)
    file = getattr(mod, "__file__", None)
    if not file:
        return None
    path = Path(file)
    try:
        digest = hashlib.sha256()
        if path.name == "__init__.py":  # a package: every file under it
            for child in sorted(p for p in path.parent.rglob("*") if p.is_file()):
                rel = child.relative_to(path.parent).as_posix()
                if "__pycache__" in rel:
                    continue
                digest.update(rel.encode() + b"\0" + child.read_bytes())
        else:
            digest.update(b"\0" + path.read_bytes())
    except OSError:
        return None
    return digest.hexdigest()


def _advice(module: str) -> str:
    return (
        f"pythonfmu imports a module by its name once per process, so this FMU would silently "
        f"run the other code; run it in its own process (wmr-cosim run --isolate, or the Python "
        f"API, which does so by itself), or give the FMU's module a name of its own (module "
        f"'{module}')"
    )


def clashes_in_process(instance: str, fmu: Path, modules: Mapping[str, str]) -> list[str]:
    """Why ``fmu`` (of ``instance``) cannot run in this process: one line per clashing module."""
    found = []
    for module, digest in modules.items():
        if module in _LOADED:
            loaded, origin = _LOADED[module]
            if loaded != digest:
                found.append(
                    f"instance '{instance}': module '{module}' is already loaded in this "
                    f"process from different code (from {origin}); {_advice(module)}"
                )
        elif module in sys.modules:
            other = _digest_of_imported(module)
            if other == digest:
                continue
            origin = getattr(sys.modules[module], "__file__", None) or "a built-in module"
            how = "different code" if other else "code that cannot be read to compare"
            found.append(
                f"instance '{instance}': module '{module}' is already imported in this "
                f"process from {how} ({origin}); {_advice(module)}"
            )
    return found


def clashes_between(fmus: Iterable[tuple[str, Path, Mapping[str, str]]]) -> list[tuple[Path, str]]:
    """FMUs of one co-simulation that bring different code under one module name.

    Returns (FMU path, why) pairs.
    """
    first: dict[str, tuple[str, str, Path]] = {}
    found = []
    for instance, fmu, modules in fmus:
        for module, digest in modules.items():
            seen = first.setdefault(module, (digest, instance, fmu))
            if seen[0] != digest:
                found.append(
                    (
                        fmu,
                        f"instance '{instance}' and instance '{seen[1]}' ({seen[2]}) both bring "
                        f"a module '{module}' with different code, and one process holds only "
                        f"one of them (pythonfmu imports modules by name); give one FMU's "
                        f"module a name of its own",
                    )
                )
    return found


def remember(fmu: Path, modules: Mapping[str, str]) -> None:
    """Record that ``fmu``'s modules are (about to be) imported into this process."""
    for module, digest in modules.items():
        _LOADED.setdefault(module, (digest, fmu))
