"""Output folders of the commands: made safely, resolved early, locked while in use.

- :func:`prepare` makes the folder (and its parents) and returns its absolute path, so that an
  FMU that changes the working directory cannot send the results elsewhere; a path that is
  an existing file, too long for the file system, or not writable is a clear
  :class:`OutputFolderError` naming it.
- :class:`FolderLock` holds an exclusive lock (``fcntl.flock`` on ``.wmr-cosim.lock`` in the
  folder) for the whole command, so that two runs or two sweeps into one folder do not mix
  their rows; the second is refused at once with the process id of the first. The lock goes
  with the process (a killed run frees it).
- :func:`set_aside_stale` moves results of an earlier run (``results.csv`` and the files
  written beside it) to ``previous/`` when a new run starts, so that a run killed before it
  finished never leaves an older ``results.csv`` that looks current.
"""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path
from typing import Any

from wmr_cosim.errors import WmrCosimError

__all__ = ["FolderLock", "OutputFolderError", "prepare", "set_aside_stale"]

LOCK_NAME = ".wmr-cosim.lock"
PREVIOUS = "previous"


class OutputFolderError(WmrCosimError):
    """An output folder that cannot be made, used or locked."""


def _why(err: OSError) -> str:
    if err.errno == errno.ENAMETOOLONG:
        return "the path is longer than the file system allows (use a shorter name or --out)"
    if err.errno == errno.ENOSPC:
        return "no space left on the device"
    return err.strerror or str(err)


def prepare(path: str | Path, what: str = "output folder") -> Path:
    """Make ``path`` a folder (with parents) and return it absolute."""
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputFolderError(f"{what} {folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:  # a parent is a file
        raise OutputFolderError(f"{what} {folder}: a part of the path is a file") from None
    except OSError as err:
        raise OutputFolderError(f"{what} {folder}: cannot make it: {_why(err)}") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputFolderError(f"{what} {folder}: not writable")
    return folder.absolute()


class FolderLock:
    """An exclusive lock on an output folder for the life of a command (a context manager)."""

    def __init__(self, folder: Path, command: str):
        self.folder = Path(folder)
        self.command = command
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        import fcntl

        path = self.folder / LOCK_NAME
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as err:
            raise OutputFolderError(f"{path}: cannot make the lock file: {_why(err)}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise OutputFolderError(
                f"output folder {self.folder} is in use by another wmr-cosim command "
                f"({holder}); wait for it to end or choose another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{self.command}, pid {os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            os.close(self._fd)  # closing releases the flock
            self._fd = None


def set_aside_stale(folder: Path, names: list[str]) -> list[Path]:
    """Move the files ``names`` of an earlier run in ``folder`` to ``folder/previous/``.

    Returns where they went. Links are moved as links (never followed).
    """
    moved = []
    previous = folder / PREVIOUS
    for name in names:
        path = folder / name
        if not os.path.lexists(path):
            continue
        previous.mkdir(exist_ok=True)
        target = previous / name
        os.replace(path, target)
        moved.append(target)
    return moved
