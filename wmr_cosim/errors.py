"""User-facing errors of wmr-cosim.

Every error a user can cause (a bad scenario, a wrong connection, an FMU that fails) is a
:class:`WmrCosimError`; the CLI prints its message and exits non-zero without a traceback, so
each message has to say on its own what went wrong and where.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = [
    "AlgebraicLoopError",
    "BuildError",
    "ConnectionSpecError",
    "FMUError",
    "FMULoadError",
    "IsolatedRunError",
    "LoopConvergenceError",
    "NonFiniteValueError",
    "ResultsFileError",
    "ScenarioError",
    "SetupError",
    "WmrCosimError",
]


class WmrCosimError(Exception):
    """Base of all user-facing errors.

    ``result`` holds the results computed before a failed run stopped (``None`` when the
    error happened before anything was computed).
    """

    # a wmr_cosim.engine.results.Result (typed Any: this module is below the engine)
    result: Any = None

    def append_detail(self, text: str) -> None:
        """Add a sentence to the message (``str(err)``), e.g. where partial results went.

        Args:
            text: the sentence, appended after ``"; "``.
        """
        self.args = (f"{self.args[0] if self.args else ''}; {text}",) + self.args[1:]


class ScenarioError(WmrCosimError):
    """A bad scenario file or field: the message names the file (if any) and the field.

    Args:
        message: what is wrong and what was expected.
        file: the scenario (or data) file, kept as ``err.file`` and put first in the message.
        field: the field or keyword, kept as ``err.field`` and put before the message.
    """

    def __init__(self, message: str, *, file: str | Path | None = None, field: str | None = None):
        self.file = Path(file) if file is not None else None
        self.field = field
        prefix = ""
        if file is not None:
            prefix += f"{file}: "
        if field is not None:
            prefix += f"{field}: "
        super().__init__(prefix + message)


class SetupError(ScenarioError):
    """An invalid argument of the engine (times, algorithm, instance settings), by keyword.

    Raised by :class:`~wmr_cosim.engine.CoSimulation` for what a caller passed in code; the
    scenario layer reports the same mistakes in a file as :class:`ScenarioError` with the file
    name. A subclass of ScenarioError, so one ``except`` catches both.
    """


class ResultsFileError(WmrCosimError):
    """A results file (CSV) that cannot be read: the message names the file and the line.

    Args:
        message: what is wrong.
        file: the results file (``err.file``), put first in the message.
    """

    def __init__(self, message: str, *, file: str | Path):
        self.file = Path(file)
        super().__init__(f"{file}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild_results_error, (self.args[0], self.file))


def _rebuild_results_error(message: str, file: Path) -> ResultsFileError:
    err = ResultsFileError("", file=file)
    err.args = (message,)
    return err


class BuildError(WmrCosimError):
    """A component FMU could not be built (unknown component or edition, a failing builder)."""


class ConnectionSpecError(WmrCosimError):
    """An invalid connection, source target or recorded variable.

    Unknown instance or variable, wrong causality, type or unit mismatch, an input fed twice.
    """


class AlgebraicLoopError(ConnectionSpecError):
    """Connections that close a loop through direct feedthrough only.

    ``loop`` lists the ``instance.variable`` names on the cycle in order.

    Args:
        message: the loop and how to break it.
        loop: the ``instance.variable`` names on the cycle, in order (``err.loop``).
    """

    def __init__(self, message: str, loop: list[str] | None = None):
        self.loop = list(loop or [])
        super().__init__(message)


class FMUError(WmrCosimError):
    """An FMU returned discard, error or fatal (or the master refused to pass it a value).

    Attributes name the instance, the simulation time, the FMI call, the status label and the
    FMU's last log messages; the message contains all of them.

    Args:
        message: the full message (instance, time, call, status and log included).
        instance: name of the instance that failed (``err.instance``).
        time: simulation time of the failing call [s] (``err.time``).
        call: the FMI function, e.g. ``"fmi2DoStep"`` (``err.call``).
        status: ``"discard"``, ``"error"``, ``"fatal"`` or ``"refused"`` (``err.status``).
        log: the FMU's last log messages (``err.log``).
    """

    def __init__(
        self,
        message: str,
        *,
        instance: str,
        time: float,
        call: str,
        status: str = "error",
        log: list[str] | None = None,
    ):
        self.instance = instance
        self.time = time
        self.call = call
        self.status = status
        self.log = list(log or [])
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        # Keyword-only constructor arguments need help to survive pickling (e.g. Dask workers).
        return (
            _rebuild_fmu_error,
            (type(self), self.args[0], self.instance, self.time, self.call, self.status, self.log),
        )


class NonFiniteValueError(FMUError):
    """A NaN or infinite value was about to be set as an FMU input (it is never passed on)."""


def _rebuild_fmu_error(cls: type[FMUError], message: str, *fields: Any) -> FMUError:
    instance, time, call, status, log = fields
    return cls(message, instance=instance, time=time, call=call, status=status, log=log)


class LoopConvergenceError(WmrCosimError):
    """A loop solver did not converge at a communication point (``[scenario.loops]``).

    Args:
        message: the full message (loop, time, residual, iterations).
        loop: the loop's label, e.g. ``"loop 1 (amp, plant)"`` (``err.loop``).
        time: the communication point [s] (``err.time``).
        residual: the largest scaled coupling residual reached (``err.residual``).
        iterations: the iterations made (``err.iterations``).
    """

    def __init__(self, message: str, *, loop: str, time: float, residual: float, iterations: int):
        self.loop = loop
        self.time = time
        self.residual = residual
        self.iterations = iterations
        super().__init__(message)

    def __reduce__(self) -> tuple[Any, ...]:
        # keyword-only arguments: rebuilt by a function, so the error survives pickling
        return (
            _rebuild_loop_error,
            (self.args[0], self.loop, self.time, self.residual, self.iterations),
        )


def _rebuild_loop_error(
    message: str, loop: str, time: float, residual: float, iterations: int
) -> LoopConvergenceError:
    return LoopConvergenceError(
        message, loop=loop, time=time, residual=residual, iterations=iterations
    )


class FMULoadError(WmrCosimError):
    """A missing or unreadable FMU, or one that is not FMI 2.0 co-simulation.

    The message starts with the path.

    Args:
        message: what is wrong with the FMU.
        path: the FMU file (``err.path``), put first in the message.
    """

    def __init__(self, message: str, *, path: str | Path):
        self.path = Path(path)
        super().__init__(f"{path}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild_load_error, (self.args[0], self.path))


def _rebuild_load_error(message: str, path: Path) -> FMULoadError:
    err = FMULoadError("", path=path)
    err.args = (message,)
    return err


class IsolatedRunError(WmrCosimError):
    """The child process running the co-simulation crashed, exited or timed out.

    ``returncode`` is the child's exit status (negative: killed by that signal),
    ``timed_out`` whether the caller stopped it, ``stack`` the innermost Python frames it was
    in (may be empty), ``result`` the rows saved before (or None), ``csv`` where they are.

    Args:
        message: what happened, with the rows kept and where.
        returncode: the child's exit status (``err.returncode``).
        timed_out: whether the caller stopped the child (``err.timed_out``).
        stack: the innermost Python frames the child was in (``err.stack``).
        csv: the file with the rows saved before the failure (``err.csv``).
    """

    def __init__(
        self,
        message: str,
        *,
        returncode: int | None = None,
        timed_out: bool = False,
        stack: list[str] | None = None,
        csv: Path | None = None,
    ):
        self.returncode = returncode
        self.timed_out = timed_out
        self.stack = list(stack or [])
        self.csv = csv
        super().__init__(message)
