"""Simulation results: a NumPy structured array, its CSV form, and the incremental writer.

A :class:`Result` has a field ``"time"`` followed by one float64 field per recorded
``"instance.variable"`` (Integer, Boolean and Enumeration values are held as floats, which
represent every 32-bit integer exactly). Its CSV form has the header
``time,instance.variable,...`` and writes each Real with ``repr``, the shortest text that reads
back to the same float64, so a CSV round trip is exact; Integer, Boolean (0/1) and Enumeration
columns (``Result.integer_names``) are written as integers (``97``, not ``97.0``).

Units do not go into the CSV (a second header line is not CSV convention): they go into a
sidecar ``<stem>.units.json`` next to it (``results.units.json`` for ``results.csv``), one JSON
object ``{"time": "s", "plant.x": "m", "stair.counter": null, ...}`` with ``null`` for a
variable without a unit (see :func:`units_path`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wmr_cosim.errors import ResultsFileError, WmrCosimError

__all__ = [
    "Recorder",
    "Result",
    "ResultsWriteError",
    "RowWriter",
    "partial_path",
    "units_path",
    "write_units",
]


_FIRST_ROWS = 4096  # rows a Recorder holds before it first grows


def _dtype(names: Sequence[str]) -> np.dtype:
    return np.dtype([(name, np.float64) for name in names])


class Result:
    """Recorded time series: ``result["plant.x"]`` is a float64 array aligned with
    ``result.time``.

    ``len(result)`` is the number of rows, ``"plant.x" in result`` tests for a column, and
    an unknown name raises a KeyError that lists the recorded ones.

    Args:
        data: NumPy structured array whose first field is ``"time"``, then one float64 field
            per recorded ``"instance.variable"``.
        units: column name -> unit (None: no unit), e.g. from the FMUs' model descriptions;
            :meth:`to_csv` writes it to the sidecar ``<stem>.units.json``.
        integer_names: the columns that hold Integer, Boolean or Enumeration values;
            :meth:`to_csv` writes them as integers.
        termination: when an FMU asked to end the run early, a
            :class:`~wmr_cosim.engine.master.Termination` saying who and when (None: the run
            went to its stop time).
    """

    def __init__(
        self,
        data: np.ndarray,
        *,
        units: dict[str, str | None] | None = None,
        integer_names: Sequence[str] = (),
        termination: Any = None,
    ):
        if data.dtype.names is None or data.dtype.names[:1] != ("time",):
            raise ValueError("a Result needs a structured array whose first field is 'time'")
        self._data = data
        self.units: dict[str, str | None] = dict(units or {})
        self.integer_names: frozenset[str] = frozenset(integer_names)
        self.termination = termination

    @classmethod
    def from_columns(cls, columns: dict[str, Sequence[float] | np.ndarray]) -> Result:
        """Build from a mapping name -> values; it must contain ``"time"``.

        Args:
            columns: ``"time"`` and ``"instance.variable"`` names -> sequences of equal
                length (``"time"`` becomes the first field whatever its position).
        """
        names = ["time"] + [n for n in columns if n != "time"]
        data = np.empty(len(columns["time"]), dtype=_dtype(names))
        for name in names:
            data[name] = columns[name]
        return cls(data)

    @property
    def data(self) -> np.ndarray:
        """The structured array (field ``"time"`` first)."""
        return self._data

    @property
    def names(self) -> list[str]:
        """All column names: ``"time"`` first, then the recorded ``instance.variable`` names."""
        return list(self._data.dtype.names)

    @property
    def variables(self) -> list[str]:
        """The recorded ``instance.variable`` names (``names`` without ``"time"``)."""
        return list(self._data.dtype.names[1:])

    @property
    def time(self) -> np.ndarray:
        """The time column [s] (``result["time"]``)."""
        return self._data["time"]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self._data[name]
        except (KeyError, ValueError):
            raise KeyError(
                f"no recorded variable {name!r}; recorded: {', '.join(self.variables)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._data.dtype.names

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        if len(self) == 0:
            return f"Result(0 rows, {len(self.variables)} variables)"
        return (
            f"Result({len(self)} rows, t={self.time[0]!r}..{self.time[-1]!r}, "
            f"{len(self.variables)} variables)"
        )

    def to_csv(self, path: str | Path) -> Path:
        """Write ``time,instance.variable,...`` with exact (repr) floats; returns the path.

        Integer columns (:attr:`integer_names`) are written as integers; with :attr:`units`
        the sidecar :func:`units_path` is written too.

        Args:
            path: the CSV file to write (replaced if it exists; its folder must exist).
        """
        path = Path(path)
        names = self._data.dtype.names
        with path.open("w", newline="") as fh:
            fh.write(_header(names))
            width = len(names)
            flat = self._data.view(np.float64).reshape(len(self._data), width)
            fh.write(_format_rows(flat, _integer_columns(names, self.integer_names)))
        if self.units:
            write_units(path, {name: self.units.get(name) for name in names})
        return path

    @classmethod
    def from_csv(cls, path: str | Path) -> Result:
        """Read a CSV written by :meth:`to_csv` or by the master's ``output_csv``.

        Args:
            path: the CSV file; its header must start with ``time``.

        Raises:
            ResultsFileError: the file cannot be read or is not such a CSV (names the line).
        """
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ResultsFileError(
                f"cannot read results: {exc.strerror or exc}", file=path
            ) from exc
        lines = text.splitlines()
        if not lines:
            raise ResultsFileError("empty file, expected a header 'time,...'", file=path)
        names = next(csv.reader([lines[0]]))
        if not names or names[0] != "time":
            raise ResultsFileError("the header must start with 'time'", file=path)
        body = [line for line in lines[1:] if line.strip()]
        data = np.empty(len(body), dtype=_dtype(names))
        flat = data.view(np.float64).reshape(len(body), len(names))
        integral = [True] * len(names)  # columns whose every cell is written as an integer
        for i, line in enumerate(body):
            cells = line.split(",")
            if len(cells) != len(names):
                raise ResultsFileError(
                    f"line {i + 2}: {len(cells)} values for {len(names)} columns", file=path
                )
            try:
                flat[i] = [float(c) for c in cells]
            except ValueError as exc:
                raise ResultsFileError(f"line {i + 2}: {exc}", file=path) from exc
            for j, cell in enumerate(cells):
                if integral[j] and not cell.strip().lstrip("+-").isdigit():
                    integral[j] = False
        units = None
        sidecar = units_path(path)
        if sidecar.is_file():
            try:
                units = json.loads(sidecar.read_text())
            except (OSError, ValueError) as exc:
                raise ResultsFileError(f"cannot read the units: {exc}", file=sidecar) from exc
            if not isinstance(units, dict):
                raise ResultsFileError("expected a JSON object name -> unit", file=sidecar)
        integer_names = [n for n, whole in zip(names[1:], integral[1:], strict=True) if whole]
        return cls(data, units=units, integer_names=integer_names if body else ())

    def to_pandas(self) -> Any:
        """A pandas DataFrame indexed by time (needs pandas, which is not a dependency).

        Raises:
            WmrCosimError: pandas is not installed (the message says how to install it).
        """
        try:
            import pandas as pd
        except ImportError as exc:
            raise WmrCosimError(
                "Result.to_pandas() needs pandas, which is not installed; "
                "install it with 'pip install pandas' or use Result.data (a NumPy array)"
            ) from exc
        frame = pd.DataFrame({name: self._data[name] for name in self._data.dtype.names})
        return frame.set_index("time")


def _header(names: Sequence[str]) -> str:
    buf = io.StringIO()
    # csv quotes names that contain a comma, e.g. array elements such as "a.x[1,2]".
    csv.writer(buf, lineterminator="\n").writerow(names)
    return buf.getvalue()


_WRITE_ROWS = 1000  # rows formatted at a time by RowWriter.write


def _integer_columns(names: Sequence[str], integer_names: frozenset[str]) -> tuple[int, ...]:
    return tuple(j for j, name in enumerate(names) if name in integer_names)


def _format_rows(rows: np.ndarray, integer_columns: Sequence[int] = ()) -> str:
    # tolist() yields Python floats whose repr is the shortest exact form ('0.1', 'nan').
    if not integer_columns:
        return "".join(",".join(map(repr, row)) + "\n" for row in rows.tolist())
    lines = []
    for row in rows.tolist():
        for j in integer_columns:
            value = row[j]
            if value == value:  # NaN (a row never filled) stays 'nan'
                row[j] = int(value)
        lines.append(",".join(map(repr, row)) + "\n")
    return "".join(lines)


def units_path(csv_path: str | Path) -> Path:
    """The units sidecar of a results CSV: ``results.csv`` -> ``results.units.json``."""
    csv_path = Path(csv_path)
    return csv_path.with_name(csv_path.stem + ".units.json")


def write_units(csv_path: str | Path, units: dict[str, str | None]) -> Path:
    """Write the units sidecar of ``csv_path`` (column -> unit or None); returns its path."""
    target = units_path(csv_path)
    tmp = target.with_name(target.name + ".partial")
    tmp.write_text(json.dumps(units, indent=1) + "\n")
    os.replace(tmp, target)
    return target


def partial_path(path: Path) -> Path:
    """Where :class:`RowWriter` writes while a run is going on: ``FILE.partial``."""
    return path.with_name(path.name + ".partial")


#: Rows of a run that would take more than this (in bytes) are recorded into a memory-mapped
#: file rather than into memory (:class:`Recorder`).
IN_MEMORY_ROWS_BYTES = 256 * 1024**2


class Recorder:
    """The rows the master records, in a float64 array that grows as the rows come.

    ``rows`` is a 2-D float64 view of ``data``, so the master writes one row with a single
    ``numpy.take`` or ``memmove``. The array starts at :data:`_FIRST_ROWS` rows (or fewer) and
    doubles when full (:meth:`grow`), up to the ``n_rows`` the run can record: memory follows
    the rows computed, not the length of the run (a preallocated ``stop_time = 20000`` run at
    1 ms needed 492 MB before its first step). Once the rows outgrow
    :data:`IN_MEMORY_ROWS_BYTES`, they move to a memory-mapped temporary file (removed from the
    file system at once, gone with the last view of it) that keeps doubling: the operating
    system keeps only the pages in use in memory and writes the rest to disk, so the run
    length no longer sets the memory.
    """

    def __init__(
        self,
        names: Sequence[str],
        n_rows: int,
        *,
        units: dict[str, str | None] | None = None,
        integer_names: Sequence[str] = (),
    ):
        self.names = ["time", *names]
        self.max_rows = n_rows
        self._allocate(min(n_rows, _FIRST_ROWS))
        self.count = 0
        self.units = units
        self.integer_names = tuple(integer_names)

    def _allocate(self, capacity: int) -> None:
        dtype = _dtype(self.names)
        old = getattr(self, "data", None)
        if capacity * dtype.itemsize > IN_MEMORY_ROWS_BYTES:
            # in a file the kernel pages in and out (unlinked at once); not filled with NaN,
            # which would touch every page: rows past ``count`` are never shown
            with tempfile.TemporaryFile(prefix="wmr_cosim_rows_") as backing:
                data = np.memmap(backing, dtype=dtype, mode="w+", shape=(capacity,))
        else:
            data = np.full(capacity, np.nan, dtype=dtype)
        if old is not None:
            data[: self.count] = old[: self.count]
        self.data = data
        self.rows = data.view(np.float64).reshape(capacity, len(self.names))

    def grow(self) -> np.ndarray:
        """Double the capacity (at most ``n_rows``); returns the new ``rows``."""
        capacity = min(self.max_rows, 2 * len(self.data))
        if capacity <= len(self.data):
            raise RuntimeError(f"internal error: more than {self.max_rows} rows recorded")
        self._allocate(capacity)
        return self.rows

    def result(self) -> Result:
        """The rows recorded so far (a copy when the run stopped early)."""
        meta: dict[str, Any] = {"units": self.units, "integer_names": self.integer_names}
        if self.count == len(self.data):
            return Result(self.data, **meta)
        if isinstance(self.data, np.memmap):  # a run too long for memory: a view, no copy
            return Result(self.data[: self.count], **meta)
        return Result(self.data[: self.count].copy(), **meta)


class ResultsWriteError(WmrCosimError):
    """The results file could not be written (full disk, file size limit, I/O error)."""


class RowWriter:
    """Appends rows to ``FILE.partial`` as a run goes and renames it to ``FILE`` at the end.

    ``FILE`` therefore appears (or is replaced) only when :meth:`close` is called. The master
    closes after a failure as well, so the rows computed before it are kept in ``FILE``, and
    says so in its error message. The path is made absolute at once (an FMU may change the
    working directory), and neither file is ever followed if it is a symbolic link: a stale
    ``FILE.partial`` is removed and created anew exclusively, and the rename replaces a link
    at ``FILE`` rather than its target. A failed write (full disk, ``ulimit -f``) raises
    :class:`ResultsWriteError`; :meth:`salvage` then keeps the complete rows written.
    """

    def __init__(
        self,
        path: str | Path,
        names: Sequence[str],
        *,
        units: dict[str, str | None] | None = None,
        integer_names: Sequence[str] = (),
    ):
        self.path = Path(path).absolute()
        self.partial = partial_path(self.path)
        self.rows_written = 0
        self.failed = False
        self.units = units  # written to units_path(path) when the CSV appears (close)
        self._integer_columns = _integer_columns(["time", *names], frozenset(integer_names))
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if os.path.lexists(self.partial):  # a killed run's rows, or a planted link
                os.unlink(self.partial)
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
            self._fh = os.fdopen(os.open(self.partial, flags, 0o644), "w", newline="")
            self._fh.write(_header(["time", *names]))
        except OSError as exc:
            raise ResultsWriteError(
                f"cannot write results to {self.partial}: {exc.strerror or exc}"
            ) from exc

    def _failed(self, exc: OSError) -> ResultsWriteError:
        self.failed = True
        return ResultsWriteError(f"cannot write results to {self.partial}: {exc.strerror or exc}")

    def write(self, rows: np.ndarray) -> None:
        """Append rows (a 2-D float array, time first)."""
        # in slices: formatting goes through Python floats and strings, about 80 bytes per
        # value, so a whole flush period of a fast run at once would cost tens of MB
        try:
            for start in range(0, len(rows), _WRITE_ROWS):
                chunk = rows[start : start + _WRITE_ROWS]
                self._fh.write(_format_rows(chunk, self._integer_columns))
        except OSError as exc:
            raise self._failed(exc) from exc
        self.rows_written += len(rows)

    def flush(self) -> None:
        """Push written rows to the operating system (they survive a crash of this process)."""
        try:
            self._fh.flush()
        except OSError as exc:
            raise self._failed(exc) from exc

    def close(self) -> Path:
        """Close and rename ``FILE.partial`` to ``FILE``; returns ``FILE``."""
        if not self._fh.closed:
            try:
                self._fh.close()
            except OSError as exc:
                raise self._failed(exc) from exc
            os.replace(self.partial, self.path)
            if self.units is not None:
                write_units(self.path, self.units)
        return self.path

    def salvage(self) -> tuple[Path | None, int]:
        """After a failed write: keep the complete rows that reached the file.

        Cuts ``FILE.partial`` after its last complete line and renames it to ``FILE``;
        returns (``FILE``, data rows), or (None, 0) if not one row reached the disk (an older
        ``FILE`` is then left as it was).
        """
        with contextlib.suppress(OSError):  # the buffer that did not fit is lost
            self._fh.close()
        try:
            size, lines, last_newline = 0, 0, -1
            with open(self.partial, "rb") as fh:
                while chunk := fh.read(1 << 20):
                    lines += chunk.count(b"\n")
                    at = chunk.rfind(b"\n")
                    if at >= 0:
                        last_newline = size + at
                    size += len(chunk)
            if lines < 2:  # the header alone, or not even that
                os.unlink(self.partial)
                return None, 0
            os.truncate(self.partial, last_newline + 1)
            os.replace(self.partial, self.path)
        except OSError:
            return None, 0
        return self.path, lines - 1

    def discard(self) -> None:
        """Close and delete ``FILE.partial``, leaving ``FILE`` as it was."""
        if not self._fh.closed:
            with contextlib.suppress(OSError):
                self._fh.close()
        self.partial.unlink(missing_ok=True)

    def __enter__(self) -> RowWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()
