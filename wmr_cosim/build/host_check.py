"""``wmr-cosim host-env --check``: does this machine meet what the FMUs need?

What a pythonfmu FMU needs of its host (measured, see ``/work/shared/notes/fmi-facts.md`` and
docs/importing.md): Python >= 3.10 built as a shared library (``libpython3.X.so``), NumPy
importable by that Python, and on Linux the C library and C++ runtime symbol versions that
pythonfmu's prebuilt ``binaries/linux64/*.so`` was linked against (glibc >= 2.32, libstdc++
with GLIBCXX_3.4.30 for pythonfmu 0.7). The symbol versions are read from the FMU binaries
themselves (the ELF ``.gnu.version_r`` section, what ``objdump -T`` shows) and compared with
what this machine's ``libc.so.6`` and ``libstdc++.so.6`` define (their ``.gnu.version_d``).

:func:`check_host` returns the findings; each says what was checked, whether it passed and
what to do if not.
"""

from __future__ import annotations

import ctypes.util
import os
import re
import struct
import subprocess
import sys
import sysconfig
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "MIN_PYTHON",
    "Finding",
    "check_host",
    "elf_defined_versions",
    "elf_needed_versions",
    "format_findings",
]

MIN_PYTHON = (3, 10)  # 3.9 fails at the plant's first step: zip(strict=True) (measured)

_SHT_GNU_VERDEF = 0x6FFFFFFD
_SHT_GNU_VERNEED = 0x6FFFFFFE


@dataclass(frozen=True)
class Finding:
    """One check: what, whether it passed, and the detail (what was found or what to do)."""

    what: str
    ok: bool
    detail: str


# --- ELF symbol versions -----------------------------------------------------------------------


def _sections(data: bytes) -> tuple[str, list[tuple[int, int, int, int, int]]]:
    """(endian, [(type, offset, size, link, info)]) of a 64- or 32-bit ELF file."""
    if data[:4] != b"\x7fELF":
        raise ValueError("not an ELF file")
    is64 = data[4] == 2
    e = "<" if data[5] == 1 else ">"
    if is64:
        (shoff,) = struct.unpack_from(e + "Q", data, 0x28)
        shentsize, shnum = struct.unpack_from(e + "HH", data, 0x3A)
        fmt, fields = e + "IIQQQQIIQQ", (1, 4, 5, 6, 7)
    else:
        (shoff,) = struct.unpack_from(e + "I", data, 0x20)
        shentsize, shnum = struct.unpack_from(e + "HH", data, 0x2E)
        fmt, fields = e + "IIIIIIIIII", (1, 4, 5, 6, 7)
    out = []
    for k in range(shnum):
        raw = struct.unpack_from(fmt, data, shoff + k * shentsize)
        out.append(tuple(raw[i] for i in fields))
    return e, out  # type: ignore[return-value]


def _string(data: bytes, offset: int) -> str:
    end = data.index(b"\0", offset)
    return data[offset:end].decode("ascii", "replace")


def elf_needed_versions(data: bytes) -> dict[str, set[str]]:
    """Library file -> symbol versions an ELF binary needs (``GLIBC_2.32``, ``GLIBCXX_3.4.30``).

    Args:
        data: the binary's bytes.
    """
    e, sections = _sections(data)
    needed: dict[str, set[str]] = {}
    for kind, offset, _size, link, info in sections:
        if kind != _SHT_GNU_VERNEED:
            continue
        strtab = sections[link][1]
        entry = offset
        for _ in range(info):
            _version, count, file_off, aux, nxt = struct.unpack_from(e + "HHIII", data, entry)
            names = needed.setdefault(_string(data, strtab + file_off), set())
            a = entry + aux
            for _ in range(count):
                _hash, _flags, _other, name_off, anext = struct.unpack_from(e + "IHHII", data, a)
                names.add(_string(data, strtab + name_off))
                a += anext
            if not nxt:
                break
            entry += nxt
    return needed


def elf_defined_versions(data: bytes) -> set[str]:
    """The symbol versions an ELF shared library defines (its ``.gnu.version_d``)."""
    e, sections = _sections(data)
    defined: set[str] = set()
    for kind, offset, _size, link, info in sections:
        if kind != _SHT_GNU_VERDEF:
            continue
        strtab = sections[link][1]
        entry = offset
        for _ in range(info):
            _v, _flags, _ndx, count, _hash, aux, nxt = struct.unpack_from(
                e + "HHHHIII", data, entry
            )
            if count:
                name_off, _anext = struct.unpack_from(e + "II", data, entry + aux)
                defined.add(_string(data, strtab + name_off))
            if not nxt:
                break
            entry += nxt
    return defined


def _version_key(name: str) -> tuple[int, ...]:
    return tuple(int(x) for x in re.findall(r"\d+", name))


def _highest(names: Iterable[str], prefix: str) -> str | None:
    matching = [n for n in names if re.fullmatch(re.escape(prefix) + r"[\d.]+", n)]
    return max(matching, key=_version_key) if matching else None


def _find_library(name: str) -> Path | None:
    """The machine's shared library ``name`` (``c``, ``stdc++``), resolved to its file."""
    found = ctypes.util.find_library(name)
    if not found:
        return None
    if os.path.isabs(found) and os.path.exists(found):
        return Path(found).resolve()
    try:  # find_library gives a soname: ask the loader's cache where it is
        out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True, timeout=30)
        for line in out.stdout.splitlines():
            head, arrow, target = line.strip().partition(" => ")
            if arrow and head.split(" ", 1)[0] == found and "x86-64" in head:
                return Path(target).resolve()
    except (OSError, subprocess.SubprocessError):
        pass
    for folder in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64", "/usr/lib64"):
        candidate = Path(folder) / found
        if candidate.exists():
            return candidate.resolve()
    return None


# --- the checks ---------------------------------------------------------------------------------


def _fmu_binaries(fmus: Iterable[Path]) -> dict[str, bytes]:
    """``FMU.fmu:binaries/linux64/x.so`` -> bytes, for the Linux binaries of the FMUs."""
    out = {}
    for fmu in fmus:
        with zipfile.ZipFile(fmu) as zf:
            for name in zf.namelist():
                if name.startswith("binaries/linux64/") and name.endswith(".so"):
                    out[f"{fmu.name}:{name}"] = zf.read(name)
    return out


def _python_findings() -> list[Finding]:
    from .hostenv import libpython

    version = sys.version_info[:2]
    found = [
        Finding(
            f"Python >= {MIN_PYTHON[0]}.{MIN_PYTHON[1]}",
            version >= MIN_PYTHON,
            f"{sys.executable} is {sys.version.split()[0]}"
            + ("" if version >= MIN_PYTHON else "; the FMUs fail at their first step on it"),
        )
    ]
    lib = libpython()
    found.append(
        Finding(
            "Python as a shared library",
            lib is not None,
            str(lib)
            if lib is not None
            else f"no libpython{sysconfig.get_python_version()}.so next to {sys.executable}; "
            "non-Python hosts need a Python built with --enable-shared",
        )
    )
    probe = subprocess.run(
        [sys.executable, "-c", "import numpy; print(numpy.__version__)"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    found.append(
        Finding(
            "NumPy importable by that Python",
            probe.returncode == 0,
            f"numpy {probe.stdout.strip()}"
            if probe.returncode == 0
            else (probe.stderr.strip().splitlines() or ["import failed"])[-1],
        )
    )
    return found


def _symbol_findings(fmus: list[Path]) -> list[Finding]:
    binaries = _fmu_binaries(fmus)
    if not binaries:
        return [Finding("FMU binaries for linux64", False, "none of the FMUs has one")]
    needs: dict[str, set[str]] = {}
    for data in binaries.values():
        for library, versions in elf_needed_versions(data).items():
            needs.setdefault(library, set()).update(versions)
    found = []
    for library, soname, prefix in (("c", "libc.so.6", "GLIBC_"), ("stdc++", "libstdc++.so.6",
                                                                  "GLIBCXX_")):  # fmt: skip
        wanted = _highest(needs.get(soname, ()), prefix)
        if wanted is None:
            continue
        path = _find_library(library)
        if path is None:
            found.append(Finding(f"{soname} with {wanted}", False, f"no {soname} on this machine"))
            continue
        have = elf_defined_versions(path.read_bytes())
        best = _highest(have, prefix)
        ok = wanted in have
        found.append(
            Finding(
                f"{soname} with {wanted} (needed by the FMU binaries)",
                ok,
                f"{path} provides up to {best}"
                + ("" if ok else f"; the FMUs need a newer {soname} (a newer distribution)"),
            )
        )
    return found


def check_host(fmus: Iterable[str | Path] | None = None) -> list[Finding]:
    """Check this machine against what the FMUs need (the project's FMUs by default).

    Args:
        fmus: FMU files whose Linux binaries are inspected (None: the project's FMUs, built
            into the FMU folder if needed).
    """
    import platform

    if fmus is None:
        from wmr_cosim import build

        build.build(log=None)
        fmus = [build.fmu_path(name) for name in build.COMPONENTS]
    paths = [Path(p) for p in fmus]
    system = platform.system()
    findings = []
    if system == "Darwin":
        return [Finding("a binary for macOS", False, "pythonfmu FMUs contain none (linux64, "
                        "win64 only): no host on macOS can run them")]  # fmt: skip
    findings += _python_findings()
    if system == "Linux":
        findings += _symbol_findings(paths)
    return findings


def format_findings(findings: list[Finding]) -> str:
    """One line per finding: ``ok`` or ``PROBLEM``, what, detail."""
    return "\n".join(f"{'ok     ' if f.ok else 'PROBLEM'}  {f.what}: {f.detail}" for f in findings)
