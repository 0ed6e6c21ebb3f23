"""Signal sources that drive FMU inputs not fed by a connection.

Each source is a small frozen dataclass, callable as ``source(t) -> float`` with ``t`` in
seconds, and built from a scenario-file table by :func:`source_from_dict`::

    {"type": "step", "time": 1.0, "after": 0.5}            # 0 before t = 1 s, 0.5 from then on
    {"type": "ramp", "start_time": 0.0, "slope": 2.0, "stop_time": 3.0}
    {"type": "sine", "amplitude": 1.0, "frequency": 0.5}   # frequency in Hz, phase in rad
    {"type": "table", "times": [0, 1, 2], "values": [0, 1, 0], "interpolation": "hold"}
    {"type": "table", "file": "profile.csv", "column": "v"}  # CSV with a header, time first

The master samples a source at the start of each communication step of the instance it feeds
and holds that value over the step.
"""

from __future__ import annotations

import bisect
import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

from wmr_cosim.errors import ScenarioError

__all__ = [
    "Constant",
    "Ramp",
    "SOURCE_TYPES",
    "Sine",
    "Source",
    "Step",
    "Table",
    "source_from_dict",
]


def _number(value: Any, where: str, *, optional: bool = False) -> float | None:
    """Return ``value`` as a finite float or raise a ScenarioError naming ``where``."""
    if value is None and optional:
        return None
    # bool is an int subclass, but true/false for a time or amplitude is a mistake.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"expected a number, got {value!r}", field=where)
    try:
        value = float(value)
    except OverflowError:  # an integer beyond the float range (tomllib reads any size)
        raise ScenarioError("expected a finite number, got a huge integer", field=where) from None
    if not math.isfinite(value):
        raise ScenarioError(f"expected a finite number, got {value!r}", field=where)
    return value


def _numbers(value: Any, where: str) -> tuple[float, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ScenarioError(f"expected a list of numbers, got {value!r}", field=where)
    return tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))


class Source:
    """Base of the signal sources: a callable ``t -> float`` (``t`` in s)."""

    type_name: ClassVar[str] = ""

    def __call__(self, t: float) -> float:
        raise NotImplementedError

    def _validate(self, where: str) -> None:
        """Check and normalise the fields (numbers to float); raise ScenarioError."""
        for f in fields(self):  # type: ignore[arg-type]
            optional = f.default is None
            object.__setattr__(
                self, f.name, _number(getattr(self, f.name), f"{where}.{f.name}", optional=optional)
            )

    def __post_init__(self) -> None:
        self._validate(self.type_name)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "source") -> Source:
        """Build the source from a scenario table (a ``"type"`` key, if present, is ignored).

        Missing or unknown fields raise :class:`ScenarioError` naming ``where`` and the field.

        Args:
            d: the table, field name -> value (e.g. ``{"time": 1.0, "after": 0.5}``).
            where: where the table came from, e.g. ``"sources.'motor.v_ref'"``, for messages.
        """
        kwargs = _check_fields(cls, d, where)
        return _relabel(lambda: cls(**kwargs), where)

    @classmethod
    def field_summary(cls) -> str:
        """The fields as written in a scenario file, e.g. ``time, after, before=0.0``."""
        parts = []
        for f in fields(cls):  # type: ignore[arg-type]
            parts.append(f.name if f.default is MISSING else f"{f.name}={f.default!r}")
        return ", ".join(parts)


def _check_fields(cls: type[Source], d: Mapping[str, Any], where: str) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise ScenarioError(f"expected a table with a 'type' key, got {d!r}", field=where)
    kwargs = {k: v for k, v in d.items() if k != "type"}
    names = [f.name for f in fields(cls) if f.init]  # type: ignore[arg-type]
    expected = f"a {cls.type_name} source has fields {cls.field_summary()}"
    for key in kwargs:
        if key not in names:
            raise ScenarioError(f"unknown field '{key}'; {expected}", field=where)
    for f in fields(cls):  # type: ignore[arg-type]
        if f.init and f.default is MISSING and f.default_factory is MISSING and f.name not in d:
            raise ScenarioError(f"missing field '{f.name}'; {expected}", field=where)
    return kwargs


@dataclass(frozen=True)
class Constant(Source):
    """``value`` at all times."""

    type_name: ClassVar[str] = "constant"
    value: float

    def __call__(self, t: float) -> float:
        return self.value


@dataclass(frozen=True, kw_only=True)
class Step(Source):
    """``before`` for ``t < time``, ``after`` from ``t >= time`` on (keyword arguments only)."""

    type_name: ClassVar[str] = "step"
    time: float
    after: float
    before: float = 0.0

    def __call__(self, t: float) -> float:
        return self.after if t >= self.time else self.before

    @classmethod
    def field_summary(cls) -> str:
        """The fields as written in a scenario file: ``time, after, before=0.0``."""
        return "time, after, before=0.0"


@dataclass(frozen=True)
class Ramp(Source):
    """``offset`` until ``start_time``, then rising with ``slope`` [1/s]; held after ``stop_time``.

    ``stop_time=None`` ramps forever.
    """

    type_name: ClassVar[str] = "ramp"
    start_time: float
    slope: float
    offset: float = 0.0
    stop_time: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.stop_time is not None and self.stop_time < self.start_time:
            raise ScenarioError(
                f"stop_time {self.stop_time} is before start_time {self.start_time}",
                field="ramp.stop_time",
            )

    def __call__(self, t: float) -> float:
        if t <= self.start_time:
            return self.offset
        if self.stop_time is not None and t > self.stop_time:
            t = self.stop_time
        return self.offset + self.slope * (t - self.start_time)


@dataclass(frozen=True)
class Sine(Source):
    """``offset + amplitude * sin(2*pi*frequency*t + phase)``; frequency in Hz, phase in rad."""

    type_name: ClassVar[str] = "sine"
    amplitude: float
    frequency: float
    phase: float = 0.0
    offset: float = 0.0

    def __call__(self, t: float) -> float:
        return self.offset + self.amplitude * math.sin(
            2.0 * math.pi * self.frequency * t + self.phase
        )


@dataclass(frozen=True)
class Table(Source):
    """A tabulated signal: ``times`` [s] (non-decreasing) and ``values`` of the same length.

    ``interpolation="linear"`` interpolates between points, ``"hold"`` keeps the value of the
    last point at or before ``t``. Before the first point the first value holds, after the last
    point the last one. A time listed twice makes a jump; at the jump the later value applies.
    """

    type_name: ClassVar[str] = "table"
    times: tuple[float, ...]
    values: tuple[float, ...]
    interpolation: str = "linear"
    _hold: bool = field(init=False, repr=False, compare=False, default=False)

    INTERPOLATIONS: ClassVar[tuple[str, ...]] = ("linear", "hold")

    def _validate(self, where: str) -> None:
        times = _numbers(self.times, f"{where}.times")
        values = _numbers(self.values, f"{where}.values")
        if not times:
            raise ScenarioError("needs at least one point", field=f"{where}.times")
        if len(times) != len(values):
            raise ScenarioError(
                f"{len(times)} times but {len(values)} values; they must pair up",
                field=f"{where}.values",
            )
        for i in range(1, len(times)):
            if times[i] < times[i - 1]:
                raise ScenarioError(
                    f"times must not decrease, but {times[i]} follows {times[i - 1]}",
                    field=f"{where}.times[{i}]",
                )
        if self.interpolation not in self.INTERPOLATIONS:
            raise ScenarioError(
                f"expected one of {', '.join(self.INTERPOLATIONS)}, got {self.interpolation!r}",
                field=f"{where}.interpolation",
            )
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "_hold", self.interpolation == "hold")

    def __call__(self, t: float) -> float:
        times = self.times
        i = bisect.bisect_right(times, t)
        if i == 0:
            return self.values[0]
        if i == len(times) or self._hold:
            return self.values[i - 1]
        t0 = times[i - 1]
        v0 = self.values[i - 1]
        return v0 + (self.values[i] - v0) * ((t - t0) / (times[i] - t0))

    @classmethod
    def from_csv(cls, path: str | Path, column: str | int, interpolation: str = "linear") -> Table:
        """Read a table from a CSV file with a header row whose first column is time [s].

        Args:
            path: the CSV file.
            column: a header name, or an integer index into the columns (1 = first after
                time).
            interpolation: ``"linear"`` or ``"hold"``.
        """
        from wmr_cosim.engine.input_files import check_regular_file

        path = Path(path)
        where = f"{path}"
        check_regular_file(path, "table file")  # a FIFO would block the reader for ever
        try:
            with path.open(newline="") as fh:
                rows = [row for row in csv.reader(fh) if row and any(c.strip() for c in row)]
        except OSError as exc:
            raise ScenarioError(
                f"cannot read table file: {exc.strerror or exc}", file=path
            ) from exc
        except (UnicodeDecodeError, csv.Error) as exc:  # a binary file, a NUL byte
            raise ScenarioError(f"not a CSV text file: {exc}", file=path) from exc
        if len(rows) < 2:
            raise ScenarioError("expected a header row and at least one data row", file=path)
        header = [h.strip() for h in rows[0]]
        if isinstance(column, bool) or not isinstance(column, str | int):
            raise ScenarioError(f"column must be a name or an index, got {column!r}", file=path)
        if isinstance(column, int):
            index = column
            if not 1 <= index < len(header):
                raise ScenarioError(
                    f"column index {index} out of range 1..{len(header) - 1}", file=path
                )
        else:
            if column not in header[1:]:
                raise ScenarioError(
                    f"no column '{column}'; columns: {', '.join(header[1:])}", file=path
                )
            index = header.index(column, 1)
        times, values = [], []
        for lineno, row in enumerate(rows[1:], start=2):
            try:
                times.append(float(row[0]))
                values.append(float(row[index]))
            except (ValueError, IndexError) as exc:
                raise ScenarioError(
                    f"line {lineno}: expected numbers in columns 1 and {index + 1}", file=path
                ) from exc
        try:
            return cls(tuple(times), tuple(values), interpolation)
        except ScenarioError as exc:
            raise ScenarioError(str(exc), file=where) from exc

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], where: str = "source", base_dir: str | Path | None = None
    ) -> Table:
        """Build from ``times``/``values`` or from ``file``/``column`` (path relative to
        ``base_dir``), each with an optional ``interpolation``.

        Args:
            d: the table, field name -> value.
            where: where the table came from, for messages.
            base_dir: folder a relative ``file`` is relative to (None: the current folder).
        """
        if isinstance(d, Mapping) and "file" in d:
            allowed = {"type", "file", "column", "interpolation"}
            for key in d:
                if key not in allowed:
                    raise ScenarioError(
                        f"unknown field '{key}'; a table from a file has fields "
                        "file, column, interpolation='linear'",
                        field=where,
                    )
            if "column" not in d:
                raise ScenarioError("missing field 'column' (name of the CSV column)", field=where)
            if not isinstance(d["file"], str | Path):
                raise ScenarioError(f"expected a path, got {d['file']!r}", field=f"{where}.file")
            path = Path(d["file"])
            if base_dir is not None and not path.is_absolute():
                path = Path(base_dir) / path
            interpolation = d.get("interpolation", "linear")
            try:
                return cls.from_csv(path, d["column"], interpolation)
            except ScenarioError as exc:
                raise ScenarioError(str(exc), field=where) from exc
        kwargs = _check_fields(cls, d, where)
        return _relabel(lambda: cls(**kwargs), where)

    @classmethod
    def field_summary(cls) -> str:
        """The fields as written in a scenario file (two forms: inline or from a CSV file)."""
        return "times, values, interpolation='linear' (or file, column, interpolation)"


def _relabel(build: Callable[[], Source], where: str) -> Source:
    """Build a source, replacing the generic type name in error messages with ``where``."""
    try:
        return build()
    except ScenarioError as exc:
        message = str(exc)
        for name in SOURCE_TYPES:
            if message.startswith(name + "."):
                message = where + message[len(name) :]
                break
        raise ScenarioError(message) from exc


SOURCE_TYPES: dict[str, type[Source]] = {
    "constant": Constant,
    "step": Step,
    "ramp": Ramp,
    "sine": Sine,
    "table": Table,
}


def source_from_dict(
    d: Mapping[str, Any], where: str, *, base_dir: str | Path | None = None
) -> Source:
    """Build a source from a scenario table with ``d["type"]`` in :data:`SOURCE_TYPES`.

    Args:
        d: the table, e.g. ``{"type": "step", "time": 1.0, "after": 0.5}``.
        where: starts every error message, e.g. ``"scenario.toml: sources.plant.v_ref"``.
        base_dir: folder that a table's relative ``file`` is relative to.

    Raises:
        ScenarioError: an unknown type, or missing, extra or ill-typed fields.
    """
    if not isinstance(d, Mapping):
        raise ScenarioError(f"expected a table with a 'type' key, got {d!r}", field=where)
    if "type" not in d:
        raise ScenarioError(
            f"missing field 'type'; expected one of {', '.join(SOURCE_TYPES)}", field=where
        )
    kind = d["type"]
    cls = SOURCE_TYPES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ScenarioError(
            f"unknown source type {kind!r}; expected one of {', '.join(SOURCE_TYPES)}",
            field=f"{where}.type",
        )
    if cls is Table:
        return Table.from_dict(d, where, base_dir=base_dir)
    kwargs = _check_fields(cls, d, where)
    return _relabel(lambda: cls(**kwargs), where)
