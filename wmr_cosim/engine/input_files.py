"""Reading the user's text input files (scenarios, sweeps, table sources) without surprises.

One place for what every reader must refuse with a clear :class:`ScenarioError` naming the
file, instead of a traceback or a hang: a path that is not a regular file (a FIFO would block
the reader for ever, a device could stream without end), a file larger than any scenario
(:data:`MAX_TEXT_BYTES`), bytes that are not UTF-8 text, and TOML nested so deeply that the
parser runs out of stack (``tomllib`` recurses per level).
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from wmr_cosim.errors import ScenarioError

__all__ = ["MAX_TEXT_BYTES", "check_regular_file", "read_text", "read_toml"]

MAX_TEXT_BYTES = 64 * 1024 * 1024  # a scenario, sweep or table file larger than this is refused


def check_regular_file(path: Path, what: str) -> None:
    """Refuse a path that is missing or not a regular file (FIFO, device, socket, folder)."""
    try:
        mode = os.stat(path).st_mode
    except OSError as err:
        raise ScenarioError(f"cannot read {what} ({err.strerror or err})", file=path) from None
    if not stat.S_ISREG(mode):
        kind = (
            "a folder"
            if stat.S_ISDIR(mode)
            else "a FIFO"
            if stat.S_ISFIFO(mode)
            else "a device or socket"
        )
        raise ScenarioError(
            f"{what} is {kind}, not a regular file (reading it could block for ever)", file=path
        )


def read_text(path: str | Path, what: str) -> str:
    """The UTF-8 text of a regular file, or a ScenarioError naming the file."""
    path = Path(path)
    check_regular_file(path, what)
    try:
        # O_NONBLOCK: should the file be swapped for a FIFO after the check, do not block
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ScenarioError(f"{what} is not a regular file", file=path)
            data = fh.read(MAX_TEXT_BYTES + 1)
    except OSError as err:
        raise ScenarioError(f"cannot read {what} ({err.strerror or err})", file=path) from None
    if len(data) > MAX_TEXT_BYTES:
        raise ScenarioError(f"{what} is larger than {MAX_TEXT_BYTES} bytes", file=path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(
            f"{what} is not UTF-8 text (byte {err.start} is 0x{data[err.start]:02x}); "
            "is it a binary file?",
            file=path,
        ) from None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; every failure is a ScenarioError naming the file."""
    path = Path(path)
    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"TOML syntax error: {err}", file=path) from None
    except RecursionError:
        raise ScenarioError(
            "TOML nested too deeply to read (arrays or tables inside each other)", file=path
        ) from None
