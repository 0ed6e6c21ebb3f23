"""Checked extraction of untrusted ZIP archives (FMUs, SSP files).

An FMU or SSP file from another tool is untrusted input. :func:`safe_extract` reads the
archive's central directory and refuses it, **before anything is written**, if any entry

- escapes the extraction folder: an absolute path (``/x``, ``C:x``), a ``..`` component, a
  backslash (a Windows separator: ``..\\x`` would escape there) or a colon (a drive or an NTFS
  stream), a NUL character, or an empty name;
- is a symbolic link, a device, a FIFO or a socket (Unix file type in the external
  attributes); only regular files and folders are extracted;
- is encrypted, or appears twice;

or if the archive as a whole is absurd: more than ``max_entries`` entries, more than
``max_total_size`` bytes uncompressed, or an entry larger than ``ratio_min_size`` that claims
to expand more than ``max_ratio`` times (a zip bomb). While extracting, each entry is copied
with a byte count and stopped if it produces more than its header declared (zipfile would
also fail on the CRC), files are created exclusively (an existing file or link is never
followed or overwritten), and a failure removes everything written.

:func:`check_archive` does the same checks without extracting (used when a scenario is
checked, so ``wmr-cosim info`` already refuses a bad archive).
"""

from __future__ import annotations

import os
import posixpath
import shutil
import stat
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from wmr_cosim.errors import WmrCosimError

__all__ = [
    "DEFAULT_LIMITS",
    "ArchiveError",
    "ArchiveLimits",
    "UnsafeArchiveError",
    "check_archive",
    "safe_extract",
]

_CHUNK = 1 << 20
_UNIX = 3  # ZipInfo.create_system of archives made on Unix


@dataclass(frozen=True)
class ArchiveLimits:
    """Limits beyond which an archive is refused as absurd.

    ``max_total_size``: uncompressed bytes of all entries together. ``max_entries``: number of
    entries. ``max_ratio``: uncompressed / compressed size of one entry, checked for entries
    larger than ``ratio_min_size`` bytes (small files of zeros compress well and are harmless).
    """

    max_total_size: int = 4 * 1024**3
    max_entries: int = 100_000
    max_ratio: float = 1000.0
    ratio_min_size: int = 1024**2


DEFAULT_LIMITS = ArchiveLimits()


class ArchiveError(WmrCosimError):
    """An archive that cannot be read or extracted; the message starts with its path."""

    def __init__(self, message: str, *, path: str | Path, entry: str | None = None):
        self.path = Path(path)
        self.entry = entry
        self.reason = message  # the message without the path
        super().__init__(f"{path}: {message}")

    def __reduce__(self) -> tuple[object, ...]:
        return (_rebuild, (type(self), self.args[0], self.path, self.entry))


class UnsafeArchiveError(ArchiveError):
    """An archive refused by the safety checks (path escape, link, absurd size, ...)."""


def _rebuild(cls: type[ArchiveError], message: str, path: Path, entry: str | None) -> ArchiveError:
    err = cls("", path=path, entry=entry)
    err.args = (message,)
    err.reason = message.removeprefix(f"{path}: ")
    return err


def _entry_problem(name: str) -> str | None:
    """Why the entry name is unsafe, or None."""
    if not name:
        return "has an empty name"
    if "\x00" in name:
        return "has a NUL character in its name"
    if "\\" in name:
        return "contains a backslash (entry names must use forward slashes)"
    if ":" in name:
        return "contains a colon (a drive letter or an alternate data stream)"
    if name.startswith("/"):
        return "is an absolute path"
    if ".." in name.split("/"):
        return "has a '..' component and would be written outside the extraction folder"
    return None


def _file_type_problem(info: zipfile.ZipInfo) -> str | None:
    mode = info.external_attr >> 16
    if not mode:  # no Unix mode recorded (e.g. made on Windows): a file or a folder
        return None
    kind = stat.S_IFMT(mode)
    if kind in (0, stat.S_IFREG, stat.S_IFDIR):
        return None
    if kind == stat.S_IFLNK:
        return "is a symbolic link"
    if info.create_system != _UNIX:  # mode bits from another system: not meaningful
        return None
    return f"is a special file (mode {oct(mode)}), not a regular file or folder"


def _check(zf: zipfile.ZipFile, path: Path, limits: ArchiveLimits) -> list[zipfile.ZipInfo]:
    infos = zf.infolist()
    if len(infos) > limits.max_entries:
        raise UnsafeArchiveError(
            f"refused: {len(infos)} entries, more than the limit of {limits.max_entries}",
            path=path,
        )
    seen: set[str] = set()
    total = 0
    for info in infos:
        name = info.filename
        problem = _entry_problem(name) or _file_type_problem(info)
        if problem is None and info.flag_bits & 0x1:
            problem = "is encrypted"
        key = posixpath.normpath(name)  # "./a" and "a" are one file: a later copy would win
        if problem is None and key in seen:
            problem = "appears twice"
        if problem is not None:
            raise UnsafeArchiveError(f"refused: entry {name!r} {problem}", path=path, entry=name)
        seen.add(key)
        size = info.file_size
        if size > limits.ratio_min_size and size > limits.max_ratio * max(info.compress_size, 1):
            raise UnsafeArchiveError(
                f"refused: entry {name!r} claims {size} bytes from {info.compress_size} "
                f"compressed (ratio above {limits.max_ratio:g}; a zip bomb?)",
                path=path,
                entry=name,
            )
        total += size
        if total > limits.max_total_size:
            raise UnsafeArchiveError(
                f"refused: more than {limits.max_total_size} bytes uncompressed "
                f"(limit of ArchiveLimits.max_total_size; reached at entry {name!r})",
                path=path,
                entry=name,
            )
    return infos


def _open(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except FileNotFoundError:
        raise ArchiveError("no such file", path=path) from None
    except zipfile.BadZipFile as exc:
        raise ArchiveError(f"not a ZIP archive ({exc})", path=path) from exc
    except (OSError, ValueError) as exc:
        raise ArchiveError(f"cannot read the archive ({exc})", path=path) from exc


def check_archive(
    path: str | Path, *, limits: ArchiveLimits = DEFAULT_LIMITS
) -> list[zipfile.ZipInfo]:
    """Check a ZIP archive without extracting it; return its entries.

    Raises :class:`UnsafeArchiveError` (see the module docstring for what is refused) or
    :class:`ArchiveError` if the file is missing or not a ZIP archive.
    """
    path = Path(path)
    with _open(path) as zf:
        return _check(zf, path, limits)


def safe_extract(
    path: str | Path,
    dest: str | Path,
    *,
    limits: ArchiveLimits = DEFAULT_LIMITS,
    skip: Callable[[str], bool] | None = None,
) -> Path:
    """Extract a ZIP archive into ``dest`` after checking every entry; return ``dest``.

    ``skip(name)`` true: the entry is checked like all others but not written (an FMU's
    binaries for other platforms, say). ``dest`` must not exist yet or be an empty folder.
    Nothing is written if the checks fail; if extraction fails half-way (a corrupt entry, a
    full disk, an entry that expands beyond its declared size), everything written is removed
    and :class:`ArchiveError` is raised.
    """
    path, dest = Path(path), Path(dest)
    with _open(path) as zf:
        infos = _check(zf, path, limits)
        if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
            raise ArchiveError(
                f"cannot extract into {dest}: it exists and is not an empty folder", path=path
            )
        created = not dest.exists()
        try:
            dest.mkdir(parents=True, exist_ok=True)
            root = dest.resolve()
            for info in infos:
                if skip is None or not skip(info.filename):
                    _extract_one(zf, info, root, path)
        except BaseException as exc:
            if created:
                shutil.rmtree(dest, ignore_errors=True)
            else:
                for child in dest.iterdir():
                    if child.is_dir() and not child.is_symlink():
                        shutil.rmtree(child, ignore_errors=True)
                    else:
                        child.unlink(missing_ok=True)
            if isinstance(exc, ArchiveError) or not isinstance(exc, Exception):
                raise
            raise ArchiveError(f"cannot extract the archive: {exc}", path=path) from exc
    return dest


def _extract_one(zf: zipfile.ZipFile, info: zipfile.ZipInfo, root: Path, path: Path) -> None:
    parts = [p for p in info.filename.split("/") if p not in ("", ".")]
    target = root.joinpath(*parts) if parts else root
    # Belt and braces: the checked name cannot leave root, and no link was created in it.
    if not os.path.realpath(target).startswith(str(root) + os.sep) and target != root:
        raise UnsafeArchiveError(
            f"refused: entry {info.filename!r} resolves outside the extraction folder",
            path=path,
            entry=info.filename,
        )
    if info.is_dir():
        target.mkdir(parents=True, exist_ok=True)
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    written = 0
    with zf.open(info) as src, open(target, "xb") as dst:
        while chunk := src.read(_CHUNK):
            written += len(chunk)
            if written > info.file_size:
                raise UnsafeArchiveError(
                    f"refused: entry {info.filename!r} expands beyond the {info.file_size} "
                    "bytes its header declares",
                    path=path,
                    entry=info.filename,
                )
            dst.write(chunk)
    mode = info.external_attr >> 16
    if mode & 0o111:  # keep the executable bit (binaries), nothing else
        target.chmod(0o755)
