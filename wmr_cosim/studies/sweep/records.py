"""Records of finished runs (``runs.jsonl``) and the table (``sweep.csv``)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    pass
from wmr_cosim.studies.sweep.spec import ERROR_CHARS, RunSpec, Sweep


class RunStore:
    """``OUT/runs.jsonl``: one JSON line per finished run, appended and flushed as it comes."""

    def __init__(self, path: Path):
        self.path = path
        self.records, self.bad_lines = self.read(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.torn = self._cut_torn_line(path)
        self._fh = path.open("a", encoding="utf-8")

    @staticmethod
    def _cut_torn_line(path: Path) -> bool:
        """Cut a last line without its newline (a crash mid-write) before appending.

        Appending to it would glue the next record onto it and lose both; cut, only the torn
        line is lost (its run runs again). Returns whether a line was cut.
        """
        try:
            with path.open("rb+") as fh:
                size = fh.seek(0, os.SEEK_END)
                if size == 0:
                    return False
                fh.seek(size - 1)
                if fh.read(1) == b"\n":
                    return False
                keep, step = 0, 1 << 16
                position = size
                while position > 0:  # find the last newline, reading backwards
                    start = max(0, position - step)
                    fh.seek(start)
                    at = fh.read(position - start).rfind(b"\n")
                    if at >= 0:
                        keep = start + at + 1
                        break
                    position = start
                fh.truncate(keep)
                return True
        except FileNotFoundError:
            return False

    @staticmethod
    def read(path: Path) -> tuple[dict[str, dict[str, Any]], int]:
        """Run id -> its last record, and the number of unreadable lines (none: no file)."""
        records: dict[str, dict[str, Any]] = {}
        bad = 0
        if path.is_file():
            for line in path.read_text(encoding="utf-8").splitlines():
                if not line.strip():
                    continue
                try:
                    record = json.loads(line)
                    records[record["run_id"]] = record  # the last line of an id wins
                except (ValueError, KeyError, TypeError):
                    bad += 1  # cut short by a crash of the parent: that run runs again
        return records, bad

    def add(self, record: dict[str, Any]) -> None:
        self.records[record["run_id"]] = record
        self._fh.write(json.dumps(record, allow_nan=True) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def one_line(text: str | None) -> str | None:
    if text is None:
        return None
    text = " | ".join(line.strip() for line in str(text).splitlines() if line.strip())
    return text if len(text) <= ERROR_CHARS else text[: ERROR_CHARS - 3] + "..."


def _columns(sweep: Sweep) -> list[str]:
    head = ["run", "run_id"] + (["sample"] if sweep.mode == "random" else []) + ["status"]
    return [*head, *sweep.keys, *sweep.metrics, "t_end", "wall_time", "error"]


def write_table(sweep: Sweep, runs: Sequence[RunSpec], store: RunStore, path: Path) -> int:
    """Write the table of the runs of the plan that have a record; returns the rows written."""
    import csv

    rows = 0
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(_columns(sweep))
        for run in runs:
            record = store.records.get(run.run_id)
            if record is None:
                continue
            metrics = record.get("metrics") or {}
            cells = [run.index, run.run_id] + ([run.sample] if sweep.mode == "random" else [])
            cells.append(record["status"])
            cells += [format_cell(run.values.get(k)) for k in sweep.keys]
            cells += [format_cell(metrics.get(m, math.nan)) for m in sweep.metrics]
            cells += [format_cell(record.get("t_end")), format_cell(record.get("wall_time"))]
            cells.append(record.get("error") or "")
            writer.writerow(cells)
            rows += 1
    os.replace(tmp, path)
    return rows


def value_label(value: Any) -> str:
    """How a value is shown: an FMU choice by its label, an FMU path by its file name."""
    if isinstance(value, dict):
        return value["label"]
    text = str(value)
    return Path(text).name if text.endswith(".fmu") else text


def format_cell(value: Any) -> Any:
    """A parameter value as the table and ``--dry-run`` show it (floats exact)."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # exact, as the results CSV
    if isinstance(value, str | dict):
        return value_label(value)
    return value
