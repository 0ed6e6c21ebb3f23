"""Paths an FMU is extracted to: never named after user input, and checked before the FMU runs.

The master passes an extracted FMU its folder as a ``file:`` URI (``fmuResourceLocation``).
pythonfmu 0.7's ``fmi2Instantiate`` crashes the process (segmentation fault, no message) when
that URI needs percent-encoding; plain fmpy does the same with such an FMU. Measured here
(fmpy 0.3.32, pythonfmu 0.7.0): a folder name with a non-ASCII letter or one of
``% # ? ; \\ " ' [ & + = @ ! $ , ( : * < | { ^ `` ` `` or a tab crashes it; letters, digits,
``/ . _ - ~`` and spaces work. So the master names its extraction folders after a counter only
(never after an instance or SSP component name), and refuses a temporary folder whose own path
has other characters before any FMU is called.
"""

from __future__ import annotations

import re
from pathlib import Path

from wmr_cosim.errors import WmrCosimError

__all__ = ["UnsafeHostPathError", "check_host_path", "extraction_folder", "unsafe_characters"]

# What measured safe in an extraction path of a pythonfmu FMU (see the module docstring).
_SAFE = re.compile(r"[A-Za-z0-9/._~ -]")


class UnsafeHostPathError(WmrCosimError):
    """The folder the FMUs would be extracted to has a path the FMU cannot take."""


def unsafe_characters(path: str | Path) -> list[str]:
    """The characters of ``path`` outside the measured safe set, each once, in order."""
    found: list[str] = []
    for char in str(path):
        if not _SAFE.fullmatch(char) and char not in found:
            found.append(char)
    return found


def check_host_path(folder: Path, what: str = "the temporary folder") -> None:
    """Raise :class:`UnsafeHostPathError` if ``folder`` cannot hold an FMU that gets called."""
    bad = unsafe_characters(folder)
    if bad:
        shown = ", ".join(repr(c) for c in bad)
        raise UnsafeHostPathError(
            f"{what} {str(folder)!r} has the characters {shown} in its path; pythonfmu FMUs "
            "crash the process (segmentation fault) when extracted to such a path, so none is "
            "called; set TMPDIR to a folder whose path has only ASCII letters, digits, spaces "
            "and / . _ - ~ (docs/reliability.md)"
        )


def extraction_folder(root: Path, index: int) -> Path:
    """The folder for the ``index``-th FMU of a run: a counter, never user input."""
    return root / str(index)
