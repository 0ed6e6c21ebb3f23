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

import csv
import io
import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wmr_cosim.errors import ResultsFileError, WmrCosimError

__all__ = ["Recorder", "Result", "RowWriter", "partial_path", "units_path", "write_units"]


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


class Recorder:
    """A preallocated structured array that the master fills row by row.

    ``rows`` is a 2-D float64 view of the same memory, so the master can write one row with a
    single ``numpy.take`` and nothing is allocated per step.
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
        self.data = np.full(n_rows, np.nan, dtype=_dtype(self.names))
        self.rows = self.data.view(np.float64).reshape(n_rows, len(self.names))
        self.count = 0
        self.units = units
        self.integer_names = tuple(integer_names)

    def result(self) -> Result:
        """The rows recorded so far (a copy when the run stopped early)."""
        meta: dict[str, Any] = {"units": self.units, "integer_names": self.integer_names}
        if self.count == len(self.data):
            return Result(self.data, **meta)
        return Result(self.data[: self.count].copy(), **meta)


class RowWriter:
    """Appends rows to ``FILE.partial`` as a run goes and renames it to ``FILE`` at the end.

    ``FILE`` therefore appears (or is replaced) only when :meth:`close` is called. The master
    closes after a failure as well, so the rows computed before it are kept in ``FILE``, and
    says so in its error message.
    """

    def __init__(
        self,
        path: str | Path,
        names: Sequence[str],
        *,
        units: dict[str, str | None] | None = None,
        integer_names: Sequence[str] = (),
    ):
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.rows_written = 0
        self.units = units  # written to units_path(path) when the CSV appears (close)
        self._integer_columns = _integer_columns(["time", *names], frozenset(integer_names))
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.partial.open("w", newline="")
        except OSError as exc:
            raise WmrCosimError(
                f"cannot write results to {self.partial}: {exc.strerror or exc}"
            ) from exc
        self._fh.write(_header(["time", *names]))

    def write(self, rows: np.ndarray) -> None:
        """Append rows (a 2-D float array, time first)."""
        # in slices: formatting goes through Python floats and strings, about 80 bytes per
        # value, so a whole flush period of a fast run at once would cost tens of MB
        for start in range(0, len(rows), _WRITE_ROWS):
            self._fh.write(_format_rows(rows[start : start + _WRITE_ROWS], self._integer_columns))
        self.rows_written += len(rows)

    def flush(self) -> None:
        """Push written rows to the operating system (they survive a crash of this process)."""
        self._fh.flush()

    def close(self) -> Path:
        """Close and rename ``FILE.partial`` to ``FILE``; returns ``FILE``."""
        if not self._fh.closed:
            self._fh.close()
            os.replace(self.partial, self.path)
            if self.units is not None:
                write_units(self.path, self.units)
        return self.path

    def discard(self) -> None:
        """Close and delete ``FILE.partial``, leaving ``FILE`` as it was."""
        if not self._fh.closed:
            self._fh.close()
        self.partial.unlink(missing_ok=True)

    def __enter__(self) -> RowWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()
