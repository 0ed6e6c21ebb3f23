"""SIGINT and SIGTERM, handled the same way everywhere: stop, clean up, keep rows, 130/143.

Python turns SIGINT into :class:`KeyboardInterrupt` wherever the main thread is, and a
pythonfmu FMU runs its Python code in the master's interpreter: a Ctrl-C that landed in the
FMU's ``do_step`` made the FMU return fmi2Fatal ("fmi2DoStep returned fatal", exit 2), and
SIGTERM killed the process without removing its extraction folder. So:

- :func:`install` (the CLI and every child process call it first) makes SIGINT and SIGTERM
  raise :class:`Interrupted` (a ``KeyboardInterrupt``) carrying the signal;
- while the master steps FMUs in this process (:func:`deferred`), the handler only notes the
  signal, and the master raises :class:`Interrupted` between two macro steps
  (:func:`raise_pending`), never inside an FMU; a second signal raises at once (an FMU that
  hangs in ``do_step`` does not reach the next step);
- the exit status of an interrupted command is ``128 + signal`` (130 for SIGINT, 143 for
  SIGTERM); parents forward the signal to their children (``forward_to``).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

__all__ = ["PENDING", "Interrupted", "deferred", "exit_status", "install", "raise_pending"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)

# the signal numbers received while deferred; the master checks it after each macro step
PENDING: list[int] = []
_DEFERRING = [0]  # depth of deferred() in this process


class Interrupted(KeyboardInterrupt):
    """The command was stopped by a signal (``signum``); exit status ``128 + signum``."""

    def __init__(self, signum: int = signal.SIGINT):
        self.signum = int(signum)
        super().__init__(f"interrupted by {signal.Signals(self.signum).name}")


def exit_status(exc: BaseException) -> int:
    """130 for Ctrl-C (or a plain KeyboardInterrupt), 128 + N for signal N."""
    return 128 + getattr(exc, "signum", signal.SIGINT)


def _handler(signum: int, frame: Any) -> None:
    if _DEFERRING[0] and not PENDING:
        PENDING.append(signum)  # the master stops at the end of this macro step
        return
    PENDING.clear()
    raise Interrupted(signum)


def install() -> None:
    """Make SIGINT and SIGTERM raise :class:`Interrupted` in this process (main thread).

    From another thread (Python allows handlers in the main thread only) nothing changes.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        return
    for signum in SIGNALS:
        signal.signal(signum, _handler)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """While FMUs are being stepped here: a signal is noted and raised between steps."""
    _DEFERRING[0] += 1
    try:
        yield
    finally:
        _DEFERRING[0] -= 1
    if not _DEFERRING[0]:
        raise_pending()  # a signal in the last step or the shutdown: stop now


def raise_pending() -> None:
    """Raise :class:`Interrupted` for a signal noted while deferred (none: return)."""
    if PENDING:
        signum = PENDING.pop()
        PENDING.clear()
        raise Interrupted(signum)
