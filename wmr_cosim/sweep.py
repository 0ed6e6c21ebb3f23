"""Parameter sweeps: one base scenario run many times, in parallel, locally or on Dask.

A sweep file (TOML, documented field by field in ``docs/sweeps.md``) names a base scenario
and the variations: a full-factorial ``[grid]``, seeded random draws (``[random]``), or both
crossed (every grid point runs the same draws). ``wmr-cosim sweep FILE`` (or
:func:`run_sweep`) then:

1. builds the component FMUs once, here (no worker ever builds), resolves every instance to
   an FMU file and checks each distinct combination of FMUs once with the master, so that a
   misspelt name fails the sweep at once instead of every run;
2. plans the runs; each gets a stable id: a hash of its values, the base scenario file, the
   sweep's fixed settings and the FMUs' contents (a re-run recognizes finished runs by it);
3. runs what ``OUT/runs.jsonl`` does not hold yet, on ``workers`` local worker processes
   or on the workers of a Dask cluster (``scheduler``), and appends one JSON line per
   finished run as it arrives;
4. writes ``OUT/sweep.csv`` (one row per run: values, status, the metrics of
   ``wmr-cosim compare`` (:data:`wmr_cosim.compare.COLUMNS`), error), ``OUT/sweep.json``,
   the summary plots, and the full results of the runs asked for (``OUT/results/``).

A swapped FMU (``"instances.NAME.fmu"``) does not get the base scenario's values of
variables it lacks, as in ``wmr-cosim compare``; the sweep notes it once.

Where runs execute. A run executes in a *run server*: a Python process started with this
interpreter (``python -c "...sweep._serve()"``) that imports the master once and then runs
co-simulations one after the other, sent to it over a pipe. A crashing FMU takes down only
its server (the run is recorded as ``crashed``, a new server starts for the next run); a run
that exceeds ``timeout`` seconds of wall time is stopped by killing its server (recorded as
``timeout``); an FMU error is recorded as ``error`` and the server goes on (the master never
calls an instance again after a failing call, see :mod:`wmr_cosim.master`). Locally, one
thread per worker drives one server; on Dask, every Dask worker thread drives its own server,
so a crash or a hang never kills a Dask worker and the cluster needs no special settings.
Module names of FMUs must be unique per process (``../shared/notes/fmi-facts.md``): FMUs
that cannot share an interpreter cannot be mixed in one sweep.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import itertools
import json
import logging
import math
import os
import pickle
import re
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from .errors import ScenarioError, WmrCosimError

if TYPE_CHECKING:
    from .scenario import Scenario

__all__ = [
    "DISTRIBUTIONS",
    "GridAxis",
    "RandomSpec",
    "RunSpec",
    "Sweep",
    "SweepOutcome",
    "add_subcommand",
    "default_out_dir",
    "load_sweep",
    "plan_runs",
    "plot_sweep",
    "run_sweep",
]

log = logging.getLogger(__name__)

MODES = ("grid", "random")
#: distribution -> (required fields, optional fields)
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "lognormal": (("median", "sigma"), ()),
    "choice": (("values",), ("weights",)),
}
STATUSES = ("ok", "error", "timeout", "crashed")
MAX_RUNS = 1_000_000  # runs one sweep may plan (grid points x samples)
#: [scenario] fields a sweep may set or vary -> keyword of wmr_cosim.api.configure
SCENARIO_FIELDS = {
    "start_time": "start_time",
    "stop_time": "stop_time",
    "base_step": "step_size",
    "record_interval": "output_interval",
    "algorithm": "algorithm",
}
_TOP_KEYS = {"base", "sweep", "scenario", "parameters", "grid", "random", "metrics", "output"}
_SWEEP_KEYS = {
    "name": str,
    "description": str,
    "mode": str,
    "samples": int,
    "seed": int,
    "timeout": float,
}
_METRICS_KEYS = {"names", "path", "motor", "plant"}
_OUTPUT_KEYS = {"keep_results", "keep_worst", "plots"}
_MAX_REDRAWS = 10_000  # draws of a truncated normal before giving up (bounds far in a tail)
_SERVER_START_TIMEOUT = 120.0  # s for a run server to import the master and say it is ready
_STACK_DUMP_WAIT = 0.5  # s a timed-out server gets to dump its Python stack before the kill
_LOG_LIMIT = 1_000_000  # bytes: a run server's log is emptied before a run beyond this size
_ERROR_CHARS = 2000  # of an error message kept in the table and the run records


# --------------------------------------------------------------------------------------------
# The sweep file.


@dataclass(frozen=True)
class GridAxis:
    """One ``[grid]`` entry: the values of one varied quantity, each tried with all others.

    ``relative``: the values are factors on the base value (the base scenario's value, or the
    FMU's start value when the scenario does not set it).
    """

    values: tuple[Any, ...]
    relative: bool = False


@dataclass(frozen=True)
class RandomSpec:
    """One ``[random]`` entry: a distribution (:data:`DISTRIBUTIONS`) and its fields."""

    distribution: str
    args: Mapping[str, Any]
    relative: bool = False

    def draw(self, rng: Any) -> Any:
        """One value of the distribution (ValueError if none can be drawn).

        Args:
            rng: a NumPy ``Generator``.
        """
        a = self.args
        if self.distribution == "uniform":
            return float(rng.uniform(a["low"], a["high"]))
        if self.distribution == "normal":
            low, high = a.get("low", -math.inf), a.get("high", math.inf)
            for _ in range(_MAX_REDRAWS):  # truncation by rejection keeps the shape inside
                value = float(rng.normal(a["mean"], a["std"]))
                if low <= value <= high:
                    return value
            raise ValueError(f"no draw fell inside [{low}, {high}] in {_MAX_REDRAWS} tries")
        if self.distribution == "lognormal":
            return float(a["median"] * math.exp(a["sigma"] * rng.standard_normal()))
        values = a["values"]
        weights = a.get("weights")
        p = None if weights is None else [w / sum(weights) for w in weights]
        return values[int(rng.choice(len(values), p=p))]


@dataclass(frozen=True)
class RunSpec:
    """One planned run: its number, its stable id and its values.

    ``values`` maps each varied key to the value applied (absolute, after a relative factor);
    ``sample`` is the random draw's number (None in grid mode). ``scenario`` is the run's
    scenario, or None if it could not be made (then ``error`` says why, and the run is
    recorded as failed without being sent anywhere); ``fmus`` the FMU file of each instance;
    ``notes`` what a swap changed (parameters the swapped-in FMU does not have).
    """

    index: int
    run_id: str
    sample: int | None
    values: dict[str, Any]
    scenario: Scenario | None = field(default=None, repr=False, compare=False)
    error: str | None = None
    fmus: dict[str, Path] = field(default_factory=dict, repr=False, compare=False)
    notes: tuple[str, ...] = ()


@dataclass
class Sweep:
    """A loaded and checked sweep file (see ``docs/sweeps.md``).

    ``base`` is the base scenario with the sweep's ``[scenario]`` and ``[parameters]`` applied;
    ``grid`` and ``random`` map variation keys (``"instance.variable"``,
    ``"instances.NAME.fmu"``, ``"scenario.FIELD"``) to :class:`GridAxis` / :class:`RandomSpec`;
    ``keep_results`` are run numbers whose full results are written, ``keep_worst`` is
    ``(count, metric)`` or None; ``metrics`` the metric columns of the table; ``roles`` the
    keyword arguments of :func:`wmr_cosim.metrics.path_metrics`.
    """

    path: Path
    name: str
    description: str
    base_path: Path
    base: Scenario
    mode: str
    grid: dict[str, GridAxis]
    random: dict[str, RandomSpec]
    samples: int | None = None
    seed: int | None = None
    timeout: float | None = None
    settings: dict[str, Any] = field(default_factory=dict)  # [scenario] and [parameters] as read
    metrics: list[str] = field(default_factory=list)
    roles: dict[str, Any] = field(default_factory=dict)
    keep_results: list[int] = field(default_factory=list)
    keep_worst: tuple[int, str] | None = None
    plots: bool = True

    @property
    def keys(self) -> list[str]:
        """The varied keys in table order: grid axes, then random ones."""
        return [*self.grid, *(k for k in self.random if k not in self.grid)]

    @property
    def n_runs(self) -> int:
        """How many runs the sweep has."""
        n_grid = math.prod(len(a.values) for a in self.grid.values())
        return n_grid * (self.samples or 1) if self.mode == "random" else n_grid


def _where(table: str, key: str) -> str:
    return f"{table}.{json.dumps(key)}"  # as TOML writes a dotted key: random."plant.mass"


def _number(value: Any, file: Path, where: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"expected a finite number, got {value!r}", file=file, field=where)
    if positive and value <= 0:
        raise ScenarioError(f"must be > 0, got {value!r}", file=file, field=where)
    return float(value)


def _table(data: dict[str, Any], name: str, allowed: Iterable[str] | None, file: Path) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise ScenarioError(f"expected a table, got {table!r}", file=file, field=f"[{name}]")
    if allowed is not None:
        for key in table:
            if key not in allowed:
                raise ScenarioError(
                    f"unknown field {key!r}; expected one of {sorted(allowed)}",
                    file=file,
                    field=f"[{name}]",
                )
    return table


def _classify(key: str, base: Scenario, file: Path, where: str) -> tuple[str, str]:
    """(kind, target) of a variation key: ("fmu", instance), ("scenario", field) or
    ("parameter", "instance.variable")."""
    head, _, rest = key.partition(".")
    if head == "instances" and key.endswith(".fmu") and "instances" not in base.instances:
        inst = rest[: -len(".fmu")]
        if inst in base.instances:
            return "fmu", inst
        raise ScenarioError(
            f"unknown instance {inst!r}; instances are {sorted(base.instances)}",
            file=file,
            field=where,
        )
    if head == "scenario" and "scenario" not in base.instances:
        if rest in SCENARIO_FIELDS:
            return "scenario", rest
        raise ScenarioError(
            f"scenario.{rest} cannot be varied; expected one of "
            f"{['scenario.' + k for k in SCENARIO_FIELDS]}",
            file=file,
            field=where,
        )
    if rest and head in base.instances:
        return "parameter", key
    raise ScenarioError(
        f"expected 'instance.variable' with an instance of {sorted(base.instances)}, "
        "'instances.NAME.fmu' or 'scenario.FIELD'",
        file=file,
        field=where,
    )


def _check_value(kind: str, target: str, value: Any, relative: bool, file: Path, where: str):
    """A checked value of a variation (an FMU given as a path is made absolute)."""
    from .scenario import ALGORITHMS

    if relative:
        return _number(value, file, where)
    if kind == "fmu":
        return _check_fmu_choice(value, file, where)
    if kind == "scenario":
        if target == "algorithm":
            if value not in ALGORITHMS:
                raise ScenarioError(f"expected one of {ALGORITHMS}", file=file, field=where)
            return value
        return _number(value, file, where, positive=target != "start_time")
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError("expected a finite number", file=file, field=where)
    if not isinstance(value, int | float | str | bool):
        raise ScenarioError(
            f"expected a number, boolean or string, got {value!r}", file=file, field=where
        )
    return value


def _fmu_file(value: Any, file: Path, where: str) -> str:
    """A component name, or the absolute path of an FMU given relative to the sweep file."""
    from .scenario import COMPONENT_NAMES

    if isinstance(value, str) and value in COMPONENT_NAMES:
        return value
    if not isinstance(value, str) or not value.endswith(".fmu"):
        raise ScenarioError(
            f"expected one of {COMPONENT_NAMES}, a path to a .fmu or a table "
            f"{{fmu = ..., parameters = {{...}}, unset = [...]}}, got {value!r}",
            file=file,
            field=where,
        )
    path = Path(value).expanduser()
    path = path if path.is_absolute() else (file.parent / path)
    if not path.is_file():
        raise ScenarioError(f"FMU file {path} not found", file=file, field=where)
    return str(path.resolve())


def _check_fmu_choice(value: Any, file: Path, where: str) -> str | dict[str, Any]:
    """An FMU choice: a name or path, or a table that also sets and removes parameters."""
    if not isinstance(value, dict):
        return _fmu_file(value, file, where)
    allowed = {"fmu", "label", "parameters", "unset"}
    for key in value:
        if key not in allowed:
            raise ScenarioError(
                f"unknown field {key!r}; expected {sorted(allowed)}", file=file, field=where
            )
    if "fmu" not in value:
        raise ScenarioError("an FMU choice table needs 'fmu'", file=file, field=where)
    fmu = _fmu_file(value["fmu"], file, f"{where}.fmu")
    label = value.get("label", Path(fmu).name if fmu.endswith(".fmu") else fmu)
    if not isinstance(label, str) or not label:
        raise ScenarioError("expected a non-empty string", file=file, field=f"{where}.label")
    params = value.get("parameters", {})
    if not isinstance(params, dict):
        raise ScenarioError(
            "expected a table variable = value", file=file, field=f"{where}.parameters"
        )
    for var, v in params.items():
        _check_value("parameter", var, v, False, file, f"{where}.parameters.{var}")
    unset = value.get("unset", [])
    if not isinstance(unset, list) or not all(isinstance(u, str) for u in unset):
        raise ScenarioError("expected a list of variable names", file=file, field=f"{where}.unset")
    return {"fmu": fmu, "label": label, "parameters": dict(params), "unset": sorted(unset)}


def _parse_grid(raw: dict, base: Scenario, file: Path) -> dict[str, GridAxis]:
    grid = {}
    for key, spec in raw.items():
        where = _where("grid", key)
        kind, target = _classify(key, base, file, where)
        relative = False
        if isinstance(spec, dict):
            for sub in spec:
                if sub not in ("values", "relative"):
                    raise ScenarioError(
                        f"unknown field {sub!r}; expected 'values' and 'relative'",
                        file=file,
                        field=where,
                    )
            relative = spec.get("relative", False)
            if not isinstance(relative, bool):
                raise ScenarioError("expected true or false", file=file, field=f"{where}.relative")
            spec = spec.get("values")
        if not isinstance(spec, list) or not spec:
            raise ScenarioError(
                "expected a non-empty list of values (or a table {values = [...], relative})",
                file=file,
                field=where,
            )
        _check_relative(kind, target, relative, file, where)
        values = tuple(
            _check_value(kind, target, v, relative, file, f"{where}[{i}]")
            for i, v in enumerate(spec)
        )
        if any(a == b for i, a in enumerate(values) for b in values[i + 1 :]):  # the same run
            raise ScenarioError(
                f"a value is listed twice in {list(values)}", file=file, field=where
            )
        grid[key] = GridAxis(values, relative)
    return grid


def _check_relative(kind: str, target: str, relative: bool, file: Path, where: str) -> None:
    if relative and (kind == "fmu" or target == "algorithm"):
        raise ScenarioError("relative = true needs a numeric quantity", file=file, field=where)


def _check_draw_range(dist: str, args: Mapping[str, float], file: Path, where: str) -> None:
    """Refuse a distribution whose draws overflow the float range (NumPy would raise)."""
    try:
        if dist == "uniform":
            span = args["high"] - args["low"]
        elif dist == "normal":
            span = abs(args["mean"]) + 40.0 * args["std"]
        else:  # lognormal: median e^(sigma z), |z| < 40 for any practical draw
            span = args["median"] * math.exp(40.0 * args["sigma"])
    except OverflowError:
        span = math.inf
    if not math.isfinite(span):
        raise ScenarioError(
            f"the {dist} distribution's draws would overflow the float range ({dict(args)}); "
            "use bounds of a physical size",
            file=file,
            field=where,
        )


def _parse_random(raw: dict, base: Scenario, file: Path) -> dict[str, RandomSpec]:
    specs = {}
    for key, spec in raw.items():
        where = _where("random", key)
        kind, target = _classify(key, base, file, where)
        if not isinstance(spec, dict) or "distribution" not in spec:
            raise ScenarioError(
                f"expected a table {{distribution = ..., ...}} with a distribution of "
                f"{sorted(DISTRIBUTIONS)}",
                file=file,
                field=where,
            )
        dist = spec["distribution"]
        if dist not in DISTRIBUTIONS:
            raise ScenarioError(
                f"unknown distribution {dist!r}; expected one of {sorted(DISTRIBUTIONS)}",
                file=file,
                field=f"{where}.distribution",
            )
        required, optional = DISTRIBUTIONS[dist]
        allowed = {"distribution", "relative", *required, *optional}
        for sub in spec:
            if sub not in allowed:
                raise ScenarioError(
                    f"unknown field {sub!r} for a {dist} distribution; expected {sorted(allowed)}",
                    file=file,
                    field=where,
                )
        for sub in required:
            if sub not in spec:
                raise ScenarioError(
                    f"a {dist} distribution needs {', '.join(required)}", file=file, field=where
                )
        relative = spec.get("relative", False)
        if not isinstance(relative, bool):
            raise ScenarioError("expected true or false", file=file, field=f"{where}.relative")
        _check_relative(kind, target, relative, file, where)
        args: dict[str, Any] = {}
        if dist == "choice":
            values = spec["values"]
            if not isinstance(values, list) or not values:
                raise ScenarioError("expected a non-empty list", file=file, field=f"{where}.values")
            args["values"] = [
                _check_value(kind, target, v, relative, file, f"{where}.values[{i}]")
                for i, v in enumerate(values)
            ]
            if "weights" in spec:
                weights = spec["weights"]
                if not isinstance(weights, list) or len(weights) != len(values):
                    raise ScenarioError(
                        f"expected {len(values)} weights, one per value",
                        file=file,
                        field=f"{where}.weights",
                    )
                args["weights"] = [
                    _number(w, file, f"{where}.weights[{i}]") for i, w in enumerate(weights)
                ]
                if min(args["weights"]) < 0 or sum(args["weights"]) <= 0:
                    raise ScenarioError(
                        "weights must be >= 0 and not all 0", file=file, field=f"{where}.weights"
                    )
        else:
            if kind == "fmu" or target == "algorithm":
                raise ScenarioError(
                    f'a {dist} distribution draws numbers; use distribution = "choice"',
                    file=file,
                    field=where,
                )
            for sub in (*required, *optional):
                if sub in spec:
                    positive = sub in ("std", "sigma", "median")
                    args[sub] = _number(spec[sub], file, f"{where}.{sub}", positive=positive)
            if "low" in args and "high" in args and not args["low"] < args["high"]:
                raise ScenarioError(
                    f"low = {args['low']} must be less than high = {args['high']}",
                    file=file,
                    field=where,
                )
            _check_draw_range(dist, args, file, where)
        specs[key] = RandomSpec(dist, args, relative)
    return specs


def _apply_settings(base: Scenario, scenario: dict, parameters: dict, file: Path) -> Scenario:
    from .api import configure

    changes: dict[str, Any] = {}
    for key, value in scenario.items():
        if key not in SCENARIO_FIELDS:
            raise ScenarioError(
                f"unknown field {key!r}; expected one of {sorted(SCENARIO_FIELDS)}",
                file=file,
                field="[scenario]",
            )
        changes[SCENARIO_FIELDS[key]] = value
    for key in parameters:
        inst, dot, var = key.partition(".")
        if not (dot and var) or inst not in base.instances:
            raise ScenarioError(
                f"expected instance.variable with an instance of {sorted(base.instances)}",
                file=file,
                field=_where("parameters", key),
            )
    try:
        return configure(base, params=parameters, **changes)
    except ScenarioError as err:
        raise ScenarioError(str(err), file=file) from None


def _default_roles(base: Scenario) -> dict[str, str]:
    """The instances the metrics read (``wmr_cosim.compare.Roles``): our plant and path
    controller, and whatever feeds the plant's drive voltage; else the paper's names."""
    plant = next((i.name for i in base.instances.values() if i.component == "TricyclePlant"), None)
    plant = plant or "plant"
    path = next((i.name for i in base.instances.values() if i.component == "PathController"), None)
    feeds = {dst: src for src, dst in base.connections}
    motor = feeds.get(f"{plant}.u_drive", "motor.u_drive").partition(".")[0]
    return {"path": path or "path", "motor": motor, "plant": plant}


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (TOML); raises ScenarioError naming the file and field.

    Args:
        path: the sweep file; its ``base`` is relative to the file's folder.
    """
    from .compare import COLUMNS as METRICS  # the metrics of `wmr-cosim compare`
    from .input_files import read_toml
    from .scenario import load_scenario

    file = Path(path)
    data = read_toml(file, "the sweep file")
    for key in data:
        if key not in _TOP_KEYS:
            raise ScenarioError(
                f"unknown field {key!r}; expected one of {sorted(_TOP_KEYS)}",
                file=file,
                field="top level",
            )
    if not isinstance(data.get("base"), str):
        raise ScenarioError(
            "expected the base scenario file as a string (relative to this file), e.g. "
            'base = "../paper_fig4.toml"',
            file=file,
            field="base",
        )
    base_path = Path(data["base"]).expanduser()
    base_path = (base_path if base_path.is_absolute() else file.parent / base_path).resolve()
    if not base_path.is_file():
        raise ScenarioError(f"base scenario {base_path} not found", file=file, field="base")
    head = _table(data, "sweep", _SWEEP_KEYS, file)
    for key, kind in _SWEEP_KEYS.items():
        if key not in head:
            continue
        value = head[key]
        if kind is float:
            _number(value, file, f"sweep.{key}", positive=True)
        elif isinstance(value, bool) or not isinstance(value, kind):
            raise ScenarioError(
                f"expected {'an integer' if kind is int else 'a string'}, got {value!r}",
                file=file,
                field=f"sweep.{key}",
            )
    scenario_table = _table(data, "scenario", None, file)
    parameters = _table(data, "parameters", None, file)
    base = _apply_settings(load_scenario(base_path), scenario_table, parameters, file)
    grid = _parse_grid(_table(data, "grid", None, file), base, file)
    random = _parse_random(_table(data, "random", None, file), base, file)

    mode = head.get("mode", "random" if random else "grid")
    if mode not in MODES:
        raise ScenarioError(f"expected one of {MODES}, got {mode!r}", file=file, field="sweep.mode")
    samples, seed = head.get("samples"), head.get("seed")
    if mode == "grid":
        if not grid:
            raise ScenarioError("grid mode needs a [grid] table", file=file, field="sweep.mode")
        if random:
            raise ScenarioError(
                'a [random] table needs mode = "random" (grid points x random draws)',
                file=file,
                field="sweep.mode",
            )
        for key in ("samples", "seed"):
            if key in head:
                raise ScenarioError('only for mode = "random"', file=file, field=f"sweep.{key}")
    else:
        if not random:
            raise ScenarioError("random mode needs a [random] table", file=file, field="sweep.mode")
        if samples is None or samples < 1:
            raise ScenarioError(
                "random mode needs samples = N (>= 1): the number of draws",
                file=file,
                field="sweep.samples",
            )
        if seed is None or seed < 0:
            raise ScenarioError(
                "random mode needs seed = S (an integer >= 0): the same seed gives the same "
                "draws, which is how a re-run recognizes the runs already done",
                file=file,
                field="sweep.seed",
            )
        both = sorted(set(grid) & set(random))
        if both:
            raise ScenarioError(f"{both} both in [grid] and [random]", file=file, field="[random]")

    metrics_table = _table(data, "metrics", _METRICS_KEYS, file)
    names = metrics_table.get("names", list(METRICS))
    if not isinstance(names, list) or not names:
        raise ScenarioError("expected a non-empty list", file=file, field="metrics.names")
    for i, name in enumerate(names):
        if name not in METRICS:
            raise ScenarioError(
                f"unknown metric {name!r}; expected one of {list(METRICS)}",
                file=file,
                field=f"metrics.names[{i}]",
            )
    roles = _default_roles(base)
    for key in ("path", "motor", "plant"):
        if key in metrics_table:
            value = metrics_table[key]
            if value not in base.instances:
                raise ScenarioError(
                    f"expected an instance of {sorted(base.instances)}, got {value!r}",
                    file=file,
                    field=f"metrics.{key}",
                )
            roles[key] = value

    output = _table(data, "output", _OUTPUT_KEYS, file)
    keep = output.get("keep_results", [])
    if not isinstance(keep, list) or not all(
        isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in keep
    ):
        raise ScenarioError(
            "expected a list of run numbers (integers >= 0)", file=file, field="output.keep_results"
        )
    keep_worst = None
    if "keep_worst" in output:
        spec = output["keep_worst"]
        if (
            not isinstance(spec, dict)
            or set(spec) != {"metric", "count"}
            or spec["metric"] not in METRICS
            or not isinstance(spec["count"], int)
            or isinstance(spec["count"], bool)
            or spec["count"] < 1
        ):
            raise ScenarioError(
                f"expected {{metric = NAME, count = N}} with a metric of {list(METRICS)} "
                "and N >= 1",
                file=file,
                field="output.keep_worst",
            )
        keep_worst = (spec["count"], spec["metric"])
    plots = output.get("plots", True)
    if not isinstance(plots, bool):
        raise ScenarioError("expected true or false", file=file, field="output.plots")

    sweep = Sweep(
        path=file,
        name=head.get("name", file.stem),
        description=head.get("description", ""),
        base_path=base_path,
        base=base,
        mode=mode,
        grid=grid,
        random=random if mode == "random" else {},
        samples=samples if mode == "random" else None,
        seed=seed if mode == "random" else None,
        timeout=float(head["timeout"]) if "timeout" in head else None,
        settings={"scenario": scenario_table, "parameters": parameters},
        metrics=list(names),
        roles=roles,
        keep_results=sorted(set(keep)),
        keep_worst=keep_worst,
        plots=plots,
    )
    if sweep.n_runs > MAX_RUNS:  # every run is planned (values, id) before one starts
        raise ScenarioError(
            f"the sweep has {sweep.n_runs} runs, more than the limit of {MAX_RUNS}: each run "
            "is planned, hashed and listed before any starts; split it into smaller sweeps",
            file=file,
            field="sweep.samples" if mode == "random" else "grid",
        )
    for i in sweep.keep_results:
        if i >= sweep.n_runs:
            raise ScenarioError(
                f"run {i} does not exist: the sweep has {sweep.n_runs} runs "
                f"(0..{sweep.n_runs - 1})",
                file=file,
                field="output.keep_results",
            )
    return sweep


# --------------------------------------------------------------------------------------------
# The plan: which runs, with which values and ids.


def _sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Resolver:
    """FMU names and files of a sweep: builds our components once, caches what it reads."""

    def __init__(self, sweep: Sweep, build: bool, log: Callable[[str], None] | None):
        from . import build as builder
        from .scenario import COMPONENT_NAMES

        self.sweep = sweep
        names = {i.fmu for i in sweep.base.instances.values()}
        for key, axis in sweep.grid.items():
            if _fmu_key(key, sweep.base):
                names.update(_fmu_name(v) for v in axis.values)
        for key, spec in sweep.random.items():
            if _fmu_key(key, sweep.base):
                names.update(_fmu_name(v) for v in spec.args["values"])
        ours = sorted(n for n in names if n in COMPONENT_NAMES)
        if ours and build:
            try:
                builder.build(ours, log=log)
            except (ValueError, RuntimeError) as err:
                raise WmrCosimError(f"building the FMUs of the sweep failed: {err}") from err
        self._builder = builder
        self._identity: dict[Path, str] = {}
        self._md: dict[Path, Any] = {}

    def path(self, fmu: str, scenario: Scenario | None = None) -> Path:
        """The FMU file of a component name or path (relative paths: to the scenario file)."""
        from .scenario import COMPONENT_NAMES

        if fmu in COMPONENT_NAMES:
            return self._builder.fmu_path(fmu).resolve()
        p = Path(fmu).expanduser()
        if not p.is_absolute() and scenario is not None and scenario.path is not None:
            p = scenario.path.parent / p
        return p.resolve()

    def identity(self, path: Path) -> str:
        """What the run id knows of an FMU: our build's source hash, else the file's hash."""
        if path not in self._identity:
            if not path.is_file():
                raise WmrCosimError(f"{path}: FMU not found (was it built?)")
            self._identity[path] = self._builder.built_hash(path) or _sha256_file(path)
        return self._identity[path]

    def _variables(self, path: Path) -> dict[str, Any]:
        from .master import read_checked_model_description

        if path not in self._md:
            _names, md = read_checked_model_description(path)
            self._md[path] = {v.name: v for v in md.modelVariables}
        return self._md[path]

    def variable(self, path: Path, name: str) -> Any:
        """An FMU's variable by name (None: it has none of that name)."""
        return self._variables(path).get(name)

    def variables(self, path: Path) -> set[str]:
        """The names of an FMU's variables."""
        return set(self._variables(path))

    def start_value(self, path: Path, variable: str) -> Any:
        """The start value an FMU declares for a variable (None: none declared)."""
        v = self._variables(path).get(variable)
        return None if v is None else v.start


def _stable_int(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def _grid_points(sweep: Sweep) -> list[dict[str, tuple[Any, bool]]]:
    axes = [[(k, (v, a.relative)) for v in a.values] for k, a in sweep.grid.items()]
    return [dict(point) for point in itertools.product(*axes)]


def _draws(sweep: Sweep, sample: int) -> dict[str, tuple[Any, bool]]:
    """The random values of one sample: each key from its own stream (seed, sample, key), so a
    draw does not depend on the table's order, on the other keys or on ``samples``."""
    import numpy as np

    out = {}
    for key, spec in sweep.random.items():
        seq = np.random.SeedSequence(sweep.seed, spawn_key=(sample, _stable_int(key)))
        try:
            out[key] = (spec.draw(np.random.default_rng(seq)), spec.relative)
        except ValueError as err:
            raise ScenarioError(str(err), file=sweep.path, field=_where("random", key)) from None
    return out


def _context(sweep: Sweep) -> dict[str, Any]:
    """What every run id depends on besides its values and FMUs."""
    return {
        "base": _sha256_file(sweep.base_path),
        "settings": sweep.settings,
        "roles": sweep.roles,
    }


def _fmu_key(key: str, base: Scenario) -> str | None:
    """The instance of an ``instances.NAME.fmu`` key (None for any other key)."""
    head, _, rest = key.partition(".")
    if head == "instances" and key.endswith(".fmu") and head not in base.instances:
        return rest[: -len(".fmu")]
    return None


def _fmu_name(value: Any) -> str:
    return value["fmu"] if isinstance(value, dict) else value


def plan_runs(
    sweep: Sweep, *, build: bool = True, log: Callable[[str], None] | None = None
) -> list[RunSpec]:
    """The runs of a sweep, in order, each with its scenario ready to send to a worker.

    Builds the component FMUs first (unless ``build`` is False) and checks each distinct
    choice of FMUs once with the master (:meth:`CoSimulation.check
    <wmr_cosim.master.CoSimulation.check>`), with the varied parameters at their base
    values: an unknown variable or a swapped FMU that does not fit fails the whole sweep
    here, with the sweep file named. A bad value of one run (outside the FMU's declared
    range, say) only fails that run.

    Args:
        sweep: the loaded sweep file.
        build: build stale component FMUs first.
        log: callable for the build's messages, or None for silence.

    Returns:
        A list of :class:`RunSpec`, run number = position.
    """
    resolver = _Resolver(sweep, build, log)
    context = _context(sweep)
    base = sweep.base
    base_paths = {name: resolver.path(i.fmu, base) for name, i in base.instances.items()}
    points = _grid_points(sweep)
    if sweep.mode == "grid":
        combos = [(None, p) for p in points]
    else:  # sample-major: more samples later append runs and keep the numbers of the others
        combos = [(s, {**p, **_draws(sweep, s)}) for s in range(sweep.samples or 0) for p in points]
    prepared: dict[str, tuple[dict[str, Any], tuple[str, ...]]] = {}
    runs = []
    for index, (sample, raw) in enumerate(combos):
        choices = {inst: value for key, (value, _) in raw.items() if (inst := _fmu_key(key, base))}
        paths = {**base_paths, **{i: resolver.path(_fmu_name(v)) for i, v in choices.items()}}
        combo = json.dumps(choices, sort_keys=True)
        if combo not in prepared:  # once per choice of FMUs: what changes, and is it sound
            prepared[combo] = _choice_parameters(sweep, resolver, choices, paths)
            _check_combination(sweep, resolver, choices, prepared[combo][0], paths)
        choice_params, notes = prepared[combo]
        values = _applied_values(sweep, resolver, raw, choice_params, paths)
        _check_value_types(sweep, resolver, values, paths)
        scenario, error = None, None
        try:  # a value the scenario refuses (e.g. a base step off the time grid): this run fails
            scenario = _run_scenario(base, values, choices, choice_params)
        except WmrCosimError as err:
            error = str(err)
        ident = {
            "context": context,
            "fmus": {k: resolver.identity(p) for k, p in sorted(paths.items())},
            "values": {k: values[k] for k in sorted(values)},
            "sample": sample,
        }
        blob = json.dumps(ident, sort_keys=True, default=repr).encode()
        run_id = hashlib.sha256(blob).hexdigest()[:12]
        runs.append(RunSpec(index, run_id, sample, values, scenario, error, paths, notes))
    return runs


def _fits(value: Any, fmi_type: str) -> bool:
    """Whether a sweep value can be set on an FMI variable of this type."""
    number = isinstance(value, int | float) and not isinstance(value, bool)
    if fmi_type == "Real":
        return number
    if fmi_type in ("Integer", "Enumeration"):
        return number and float(value).is_integer()
    if fmi_type == "Boolean":
        return isinstance(value, bool)
    return isinstance(value, str)  # String


def _check_value_types(
    sweep: Sweep, resolver: _Resolver, values: Mapping[str, Any], paths: Mapping[str, Path]
) -> None:
    """Refuse, when the sweep is planned, a value the FMU's variable cannot take (a string for
    a Real): otherwise every such run would be recorded as failed and the sweep exit 0."""
    for key, value in values.items():
        kind, target = _classify(key, sweep.base, sweep.path, key)
        if kind != "parameter":
            continue
        inst, _, var = target.partition(".")
        name = sweep.base.instances[inst].ports.get(var, var)
        variable = resolver.variable(paths[inst], name)
        if variable is not None and not _fits(value, variable.type):
            table = "grid" if key in sweep.grid else "random"
            raise ScenarioError(
                f"{value!r} cannot be set on {target}, a {variable.type} variable of "
                f"{paths[inst].name}",
                file=sweep.path,
                field=_where(table, key),
            )


def _choice_parameters(
    sweep: Sweep, resolver: _Resolver, choices: Mapping[str, Any], paths: Mapping[str, Path]
) -> tuple[dict[str, Any], tuple[str, ...]]:
    """What FMU choices change in the parameters (``configure`` params, None = removed), and
    notes on it. As ``wmr-cosim compare`` does, a swapped-in FMU loses the base scenario's
    values of variables it does not have; a choice table then sets and unsets its own."""
    params: dict[str, Any] = {}
    notes = []
    for inst, value in choices.items():
        config = sweep.base.instances[inst]
        known = resolver.variables(paths[inst])
        lost = sorted(v for v in config.parameters if config.ports.get(v, v) not in known)
        if lost:
            notes.append(
                f"{inst} ({_label(value)}) has no {', '.join(lost)}: the base scenario's "
                "values are not set for it"
            )
        params.update({f"{inst}.{var}": None for var in lost})
        if isinstance(value, dict):
            params.update({f"{inst}.{var}": None for var in value["unset"]})
            params.update({f"{inst}.{var}": v for var, v in value["parameters"].items()})
    return params, tuple(notes)


def _base_value(
    sweep: Sweep,
    resolver: _Resolver,
    target: str,
    choice_params: Mapping[str, Any],
    paths: Mapping[str, Path],
) -> Any:
    """What a parameter is in a run before the sweep varies it: the FMU choice's value, the
    base scenario's, or the FMU's start value (None if it declares none)."""
    inst, _, var = target.partition(".")
    # the choice's entry wins, even None (removed): then the FMU's start value applies
    if target in choice_params:
        value = choice_params[target]
    else:
        value = sweep.base.instances[inst].parameters.get(var)
    if value is None:
        start = resolver.start_value(paths[inst], var)
        value = None if start is None else _typed_start(start)
    return value


def _applied_values(
    sweep: Sweep,
    resolver: _Resolver,
    raw: Mapping[str, tuple[Any, bool]],
    choice_params: Mapping[str, Any],
    paths: Mapping[str, Path],
) -> dict[str, Any]:
    """Absolute values: a relative factor times the base value (see :func:`_base_value`)."""
    values = {}
    for key, (value, relative) in raw.items():
        if not relative:
            values[key] = value
            continue
        kind, target = _classify(key, sweep.base, sweep.path, key)
        if kind == "scenario":
            base_value = getattr(sweep.base, target)
            if base_value is None:  # record_interval not set: it is the base step
                base_value = sweep.base.base_step
        else:
            base_value = _base_value(sweep, resolver, target, choice_params, paths)
        if isinstance(base_value, bool) or not isinstance(base_value, int | float):
            raise ScenarioError(
                f"relative = true needs a numeric base value, but {target} is {base_value!r} "
                "(neither the scenario nor the FMU gives a number)",
                file=sweep.path,
                field=key,
            )
        values[key] = float(base_value) * float(value)
    return values


def _run_scenario(
    base: Scenario,
    values: Mapping[str, Any],
    choices: Mapping[str, Any],
    choice_params: Mapping[str, Any],
) -> Scenario:
    """The scenario of one run: FMUs swapped (by component name or absolute path, as the
    metrics want to know our components), the choices' parameters, then the values."""
    from .api import configure

    params, changes = dict(choice_params), {}
    for key, value in values.items():
        head, _, rest = key.partition(".")
        if _fmu_key(key, base):
            continue  # in choices
        if head == "scenario" and head not in base.instances:
            changes[SCENARIO_FIELDS[rest]] = value
        else:
            params[key] = value  # after the choices' parameters: a varied value wins
    swap = {inst: _fmu_name(value) for inst, value in choices.items()}
    return configure(base, params=params, swap=swap, **changes)


def _with_fmus(scenario: Scenario, fmus: Mapping[str, str | Path]) -> Scenario:
    """The scenario with each instance's FMU given as a file: what a worker runs, without
    resolving or building anything."""
    instances = {
        name: dataclasses.replace(inst, fmu=str(fmus[name]))
        for name, inst in scenario.instances.items()
    }
    return dataclasses.replace(scenario, instances=instances)


def _check_combination(
    sweep: Sweep,
    resolver: _Resolver,
    choices: Mapping[str, Any],
    choice_params: Mapping[str, Any],
    paths: Mapping[str, Path],
) -> None:
    """Check the base scenario with these FMU choices, the varied parameters at base values."""
    params: dict[str, Any] = {}
    for key in sweep.keys:
        kind, target = _classify(key, sweep.base, sweep.path, key)
        if kind == "parameter":
            value = _base_value(sweep, resolver, target, choice_params, paths)
            params[target] = 0.0 if value is None else value  # unknown: the check says so
    try:
        scenario = _with_fmus(_run_scenario(sweep.base, params, choices, choice_params), paths)
        with scenario.cosimulation(rebuild=False) as sim:
            sim.check()
    except WmrCosimError as err:
        what = ", ".join(f"instances.{i}.fmu = {_label(v)}" for i, v in choices.items())
        hint = (
            " (a choice table {fmu = ..., parameters = {...}, unset = [...]} sets or removes "
            "the instance's parameters for one FMU, see docs/sweeps.md)"
            if choices
            else ""
        )
        raise ScenarioError(
            f"the runs{' with ' + what if what else ''} cannot work: {err}{hint}",
            file=sweep.path,
        ) from None


def _typed_start(text: str) -> Any:
    """A model description's start value as the Python value the master expects."""
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


# --------------------------------------------------------------------------------------------
# Run servers: the processes in which the co-simulations actually run.


# A run server's answer when the run's FMUs clash with modules it has loaded: the server ends
# and the parent runs the task in a new one (wmr_cosim/module_clash.py).
_FRESH_PROCESS = "fresh_process"


def _send(fh: IO[bytes], obj: Any) -> None:
    blob = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(struct.pack("<Q", len(blob)) + blob)
    fh.flush()


def _recv(fh: IO[bytes]) -> Any:
    """The next message, or None at end of file (the other side is gone)."""
    head = fh.read(8)
    if len(head) < 8:
        return None
    (size,) = struct.unpack("<Q", head)
    body = fh.read(size)
    if len(body) < size:
        return None
    return pickle.loads(body)


def _watch_parent(parent: int) -> None:
    # a server stuck in a hanging FMU never reads its pipe again: leave when the parent is gone
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


def _serve() -> None:
    """Main of a run server: run the co-simulations read from stdin, answer on stdout."""
    import faulthandler

    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything an FMU prints goes to the log, never into the answers
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    faulthandler.enable(file=sys.stderr)  # a crash leaves the Python stack in the log
    if hasattr(signal, "SIGUSR1"):  # the parent's request before it kills us on a timeout
        faulthandler.register(signal.SIGUSR1, file=sys.stderr, chain=False)
    threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()
    logging.basicConfig(
        level=logging.WARNING, stream=sys.stderr, format="%(name)s: %(levelname)s: %(message)s"
    )
    from . import compare, master  # noqa: F401  imported once, not per run

    tasks = sys.stdin.buffer
    _send(answers, {"ready": os.getpid()})
    while True:
        task = _recv(tasks)
        if task is None:
            # end without the interpreter's teardown: it would run the FMU libraries' unload
            # hooks, which abort some finished processes (docs/importing.md), and costs time
            answers.close()
            sys.stderr.flush()
            os._exit(0)
        print(f"--- run {task['index']} ({task['run_id']})", file=sys.stderr, flush=True)
        reply = _execute(task)
        _send(answers, reply)
        if reply["status"] == _FRESH_PROCESS:  # the parent starts a new server for this run
            answers.close()
            sys.stderr.flush()
            os._exit(0)


def _execute(task: dict[str, Any]) -> dict[str, Any]:
    """Run one co-simulation (in a run server) and return what the table needs."""
    from .compare import Roles, variant_metrics
    from .errors import FMUError

    started = time.perf_counter()
    reply: dict[str, Any] = {"status": "ok", "error": None, "metrics": {}, "t_end": None}
    result = None
    try:
        scenario = task["scenario"]
        runnable = _with_fmus(scenario, task["fmus"])
        with runnable.cosimulation(rebuild=False, fmu_logging=task["fmu_logging"]) as sim:
            clashes = sim.module_clashes()
            if clashes:  # an earlier run loaded another build of a module (module_clash.py)
                print(f"needs a fresh process: {clashes[0]}", file=sys.stderr, flush=True)
                return {"status": _FRESH_PROCESS, "error": clashes[0], "wall_time": 0.0}
            result = sim.run()
        # from the scenario as written: the eq. (12) metric needs to know our path controller
        reply["metrics"] = variant_metrics(result, scenario, Roles(**task["roles"]))
    except WmrCosimError as err:
        reply.update(status="error", error=str(err))
        if err.result is not None:  # the rows computed before the failure
            result = err.result
        if isinstance(err, FMUError):
            reply["t_fail"] = err.time
    except Exception as err:  # a bug somewhere: still one failed run, not a dead sweep
        reply.update(status="error", error=f"{type(err).__name__}: {err}")
    reply["wall_time"] = time.perf_counter() - started
    if result is not None and len(result):
        reply["t_end"] = float(result.time[-1])
        if task["keep"]:
            reply["data"] = result.data
    return reply


class _Server:
    """The parent's handle on one run server; :meth:`run` never raises for a run's failure."""

    def __init__(self, log_path: Path, python: str | None = None):
        self.log_path = log_path
        self.python = python or sys.executable
        self.proc: subprocess.Popen | None = None
        self._lock = threading.Lock()
        self._expired = False
        self._aborted = False  # the sweep is being stopped: start nothing, run nothing

    def _start(self) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with self.log_path.open("ab") as log_fh:
            self.proc = subprocess.Popen(
                [self.python, "-c", "from wmr_cosim.sweep import _serve; _serve()"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=log_fh,
            )
        timer = threading.Timer(_SERVER_START_TIMEOUT, self.kill)
        timer.daemon = True
        timer.start()
        try:
            hello = _recv(self.proc.stdout)
        finally:
            timer.cancel()
        if not (isinstance(hello, dict) and "ready" in hello):
            self.kill()
            raise WmrCosimError(
                f"a sweep worker process could not start; its log {self.log_path} ends with: "
                + " | ".join(_tail(self.log_path, 0, 5))
            )

    def run(self, task: dict[str, Any], timeout: float | None) -> dict[str, Any] | None:
        """Send one run and wait for its answer; a crash or a timeout becomes the answer.

        Returns None if the server was aborted (the run did not happen).
        """
        if self._aborted:
            return None
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        if self._aborted:  # stopped while it was starting
            self.kill()
            return None
        assert self.proc is not None and self.proc.stdin is not None
        try:
            offset = self.log_path.stat().st_size
            if offset > _LOG_LIMIT:
                os.truncate(self.log_path, 0)
                offset = 0
        except OSError:
            offset = 0
        self._expired = False
        timer = None
        if timeout is not None:
            timer = threading.Timer(timeout, self._expire)
            timer.daemon = True
            timer.start()
        started = time.monotonic()
        try:
            _send(self.proc.stdin, task)
            reply = _recv(self.proc.stdout)
        except OSError:  # the pipe broke: the server died before reading the task
            reply = None
        finally:
            if timer is not None:
                timer.cancel()
        if reply is not None:
            if self._expired:  # answered just as the timer fired: it is being killed anyway
                self.kill()
            elif reply.get("status") == _FRESH_PROCESS:
                # this server loaded another build of one of the run's pythonfmu modules: it
                # has ended; run the task once more in a new server (a fresh interpreter)
                self.proc.wait()
                self.proc = None
                if not task.get("fresh"):
                    return self.run({**task, "fresh": True}, timeout)
                reply = {**reply, "status": "error"}  # cannot happen in a fresh process
            return reply
        if self._aborted:  # killed by abort(): not a crash of the run
            self.proc = None
            return None
        wall = time.monotonic() - started
        code = self.proc.wait()
        stack = _stack(self.log_path, offset)
        self.proc = None
        where = f"; it was in: {' <- '.join(stack)}" if stack else ""
        if self._expired:
            return {
                "status": "timeout",
                "error": f"did not finish within the timeout of {timeout:g} s of wall time and "
                f"was stopped{where}",
                "wall_time": wall,
            }
        from .isolate import _signal_name  # here: it imports NumPy, the CLI need not

        how = f"was killed by {_signal_name(-code)}" if code < 0 else f"exited with status {code}"
        return {
            "status": "crashed",
            "error": f"the worker process {how} during the run (an FMU crashed or called "
            f"exit){where}; its log: {self.log_path}",
            "wall_time": wall,
        }

    def _expire(self) -> None:
        with self._lock:
            proc = self.proc
            if proc is None or proc.poll() is not None:
                return
            self._expired = True
            if hasattr(signal, "SIGUSR1"):
                try:  # ask for the Python stack first (faulthandler answers from the handler)
                    proc.send_signal(signal.SIGUSR1)
                    time.sleep(_STACK_DUMP_WAIT)
                except OSError:
                    pass
            self.kill()

    def abort(self) -> None:
        """Stop for good: kill the process; a run in progress returns None."""
        self._aborted = True
        self.kill()

    def kill(self) -> None:
        """Kill the server process (ours, by its handle) if it runs."""
        proc = self.proc
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(OSError):  # it ended meanwhile
                proc.kill()

    def close(self) -> None:
        """Let the server finish (end of its input), kill it if it does not."""
        proc = self.proc
        if proc is None:
            return
        try:
            if proc.stdin is not None:
                proc.stdin.close()
            proc.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            self.kill()
            proc.wait()
        self.proc = None


def _tail(path: Path, offset: int, lines: int) -> list[str]:
    try:
        with path.open("rb") as fh:
            fh.seek(offset)
            text = fh.read().decode(errors="replace")
    except OSError:
        return []
    return [line for line in text.splitlines() if line.strip()][-lines:]


def _stack(path: Path, offset: int, frames: int = 3) -> list[str]:
    """The innermost frames of the last faulthandler dump written to a log after offset."""
    from .isolate import _FRAME  # a faulthandler frame line

    found: list[str] = []
    for line in _tail(path, offset, 400):
        if "most recent call first" in line:
            found = []  # a newer dump: keep only that one
            continue
        match = _FRAME.match(line)
        if match:
            found.append(f"{match['func']} ({Path(match['file']).name}:{match['line']})")
    return found[:frames]


# --------------------------------------------------------------------------------------------
# Backends: where the servers live.


class _LocalBackend:
    """``workers`` threads, each driving one run server on this machine."""

    def __init__(self, workers: int, log_dir: Path, timeout: float | None):
        from concurrent.futures import ThreadPoolExecutor

        self.workers = workers
        self.timeout = timeout
        self.log_dir = log_dir
        self.stopping = threading.Event()
        self._servers: list[_Server] = []
        self._local = threading.local()
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="sweep-worker")

    def describe(self) -> str:
        return f"{self.workers} local worker process{'es' if self.workers > 1 else ''}"

    def submit(self, task: dict[str, Any]):
        return self._pool.submit(self._run, task)

    def _run(self, task: dict[str, Any]) -> dict[str, Any] | None:
        server = getattr(self._local, "server", None)
        if server is None:
            with self._lock:  # so that close(abort=True) sees every server
                server = _Server(self.log_dir / f"worker-{len(self._servers)}.log")
                self._servers.append(server)
                if self.stopping.is_set():
                    server.abort()
            self._local.server = server
        return server.run(task, self.timeout)

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from concurrent.futures import as_completed

        return as_completed(list(futures))

    def outcome(self, future: Any) -> dict[str, Any] | None:
        return future.result()  # our own code never raises for a run's failure

    def close(self, abort: bool = False) -> None:
        if abort:
            with self._lock:
                self.stopping.set()
                servers = list(self._servers)
            for server in servers:
                server.abort()
        self._pool.shutdown(wait=True, cancel_futures=abort)
        for server in self._servers:
            server.close()


# Dask: each Dask worker thread keeps its own run server across tasks.
_DASK_LOCAL = threading.local()
_FMU_CACHE: dict[str, Path] = {}
_FMU_CACHE_LOCK = threading.Lock()


def _dask_run(
    task: dict[str, Any], fmus: dict[str, str], blobs: dict[str, bytes], timeout: float | None
) -> dict[str, Any]:
    """The function a Dask worker runs for one run: FMU files from ``blobs`` (``task["fmus"]``
    maps instances to digests), then the run in this thread's run server."""
    import tempfile

    user = os.getuid() if hasattr(os, "getuid") else 0
    root = Path(tempfile.gettempdir()) / f"wmr_cosim_sweep_{user}"
    with _FMU_CACHE_LOCK:  # the FMU files reach each worker machine once, with the first task
        for digest, name in fmus.items():
            path = _FMU_CACHE.get(digest)
            if path is None or not path.is_file():
                path = root / "fmus" / digest[:16] / name
                if not path.is_file():
                    path.parent.mkdir(parents=True, exist_ok=True)
                    tmp = path.with_name(f"{name}.{os.getpid()}.tmp")
                    tmp.write_bytes(blobs[digest])
                    os.replace(tmp, path)
                _FMU_CACHE[digest] = path
    task = {**task, "fmus": {n: str(_FMU_CACHE[d]) for n, d in task["fmus"].items()}}
    server = getattr(_DASK_LOCAL, "server", None)
    if server is None:
        log_path = root / "logs" / f"server-{os.getpid()}-{threading.get_ident()}.log"
        server = _DASK_LOCAL.server = _Server(log_path)
    reply = server.run(task, timeout)
    reply["worker"] = _dask_worker_address()
    return reply


def _dask_worker_address() -> str | None:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


class _DaskBackend:
    """Runs as tasks of a Dask distributed cluster (``distributed.Client(address)``)."""

    def __init__(self, address: str, timeout: float | None, runs: Sequence[RunSpec]):
        try:
            import distributed
        except ImportError:
            raise WmrCosimError(
                "--scheduler needs Dask: pip install 'dask[distributed]' "
                "(or the project's extra: pip install 'wmr-cosim[dask]')"
            ) from None
        self._distributed = distributed
        self.address = address
        self.timeout = timeout
        try:
            self.client = distributed.Client(address, timeout="15s")
        except (OSError, TimeoutError, ValueError) as err:  # ValueError: not an address
            raise WmrCosimError(
                f"cannot reach the Dask scheduler at {address!r}: {err} (expected an address "
                "such as tcp://10.0.0.5:8786)"
            ) from None
        # the FMU files travel with the tasks (once per worker), so workers need no shared disk
        self.fmus: dict[str, str] = {}
        blobs: dict[str, bytes] = {}
        self.digests: dict[str, str] = {}
        for path in {str(p) for run in runs for p in run.fmus.values()}:
            data = Path(path).read_bytes()
            digest = hashlib.sha256(data).hexdigest()
            self.digests[path] = digest
            self.fmus[digest] = Path(path).name
            blobs[digest] = data
        [self.blobs] = self.client.scatter([blobs], broadcast=True)
        self._token = os.urandom(4).hex()
        self._futures: list[Any] = []

    def describe(self) -> str:
        info = self.client.scheduler_info()
        n = len(info.get("workers", {}))
        threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        return f"the Dask cluster at {self.address} ({n} workers, {threads} threads)"

    def submit(self, task: dict[str, Any]):
        digests = {name: self.digests[path] for name, path in task["fmus"].items()}
        future = self.client.submit(
            _dask_run,
            {**task, "fmus": digests},
            self.fmus,
            self.blobs,
            self.timeout,
            key=f"wmr-sweep-{task['run_id']}-{self._token}",
            pure=False,
        )
        self._futures.append(future)
        return future

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        return iter(self._distributed.as_completed(list(futures)))

    def outcome(self, future: Any) -> dict[str, Any] | None:
        from distributed.scheduler import KilledWorker

        try:
            return future.result()
        except KilledWorker as err:  # the Dask worker itself died running it, again and again
            return {"status": "crashed", "error": f"Dask: {err}"}
        except Exception as err:  # the cluster, not the run: stop (the finished runs are kept)
            raise WmrCosimError(
                f"the Dask cluster at {self.address} failed: {type(err).__name__}: {err}"
            ) from err

    def close(self, abort: bool = False) -> None:
        if abort and self._futures:
            self.client.cancel(self._futures)
        self.client.close()


# --------------------------------------------------------------------------------------------
# Records and the table.


class _RunStore:
    """``OUT/runs.jsonl``: one JSON line per finished run, appended and flushed as it comes."""

    def __init__(self, path: Path):
        self.path = path
        self.records, self.bad_lines = self.read(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = path.open("a", encoding="utf-8")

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


def _one_line(text: str | None) -> str | None:
    if text is None:
        return None
    text = " | ".join(line.strip() for line in str(text).splitlines() if line.strip())
    return text if len(text) <= _ERROR_CHARS else text[: _ERROR_CHARS - 3] + "..."


def _columns(sweep: Sweep) -> list[str]:
    head = ["run", "run_id"] + (["sample"] if sweep.mode == "random" else []) + ["status"]
    return [*head, *sweep.keys, *sweep.metrics, "t_end", "wall_time", "error"]


def _write_table(sweep: Sweep, runs: Sequence[RunSpec], store: _RunStore, path: Path) -> int:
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
            cells += [_cell(run.values.get(k)) for k in sweep.keys]
            cells += [_cell(metrics.get(m, math.nan)) for m in sweep.metrics]
            cells += [_cell(record.get("t_end")), _cell(record.get("wall_time"))]
            cells.append(record.get("error") or "")
            writer.writerow(cells)
            rows += 1
    os.replace(tmp, path)
    return rows


def _label(value: Any) -> str:
    """How a value is shown: an FMU choice by its label, an FMU path by its file name."""
    if isinstance(value, dict):
        return value["label"]
    text = str(value)
    return Path(text).name if text.endswith(".fmu") else text


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # exact, as the results CSV
    if isinstance(value, str | dict):
        return _label(value)
    return value


# --------------------------------------------------------------------------------------------
# Running a sweep.


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did.

    ``records`` maps run number -> the run's record (``status``, ``metrics``, ``error``, ...)
    for every run of the plan that has one; ``counts`` status -> number of runs;
    ``skipped`` the runs found done in ``runs.jsonl``; ``files`` what was written.
    """

    out_dir: Path
    runs: list[RunSpec]
    records: dict[int, dict[str, Any]]
    counts: dict[str, int]
    skipped: int
    wall_time: float
    table: Path
    files: list[Path] = field(default_factory=list)

    @property
    def failed(self) -> int:
        """Runs that did not end ok."""
        return sum(n for status, n in self.counts.items() if status != "ok")


def default_out_dir(sweep: Sweep) -> Path:
    """``results/sweeps/<name>`` (relative to the current folder, as ``wmr-cosim run``).

    Args:
        sweep: the sweep (its ``name``).
    """
    return Path("results") / "sweeps" / sweep.name


def _default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def _result_file(out_dir: Path, run: RunSpec) -> Path:
    return out_dir / "results" / f"{run.index:04d}_{run.run_id}.csv"


def run_sweep(
    sweep: Sweep | str | Path,
    out_dir: str | Path | None = None,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    timeout: float | None = None,
    retry_failed: bool = False,
    progress: bool = True,
    plots: bool | None = None,
    fmu_logging: str = "warning",
    build: bool = True,
    echo: Callable[[str], None] | None = None,
) -> SweepOutcome:
    """Run a sweep, or what is left of it, and write its table, plots and kept results.

    Args:
        sweep: a :class:`Sweep` or the path of a sweep file.
        out_dir: output folder (None: ``results/sweeps/<name>``). A folder that holds a
            ``runs.jsonl`` of an earlier (interrupted) call goes on from there.
        workers: local worker processes (None: one per core); not with ``scheduler``.
        scheduler: address of a Dask distributed scheduler (``tcp://host:8786``); the runs
            become tasks of that cluster.
        timeout: wall-time limit of one run [s] (None: the sweep file's ``timeout``, if any).
        retry_failed: run again the runs recorded as failed (error, timeout, crashed).
        progress: show a progress bar on stderr.
        plots: draw the summary plots (None: the sweep file's ``output.plots``).
        fmu_logging: FMU log messages that reach the workers' logs (as ``wmr-cosim run``).
        build: build stale component FMUs first (here, once).
        echo: callable for the few lines of information (None: silent).

    Returns:
        A :class:`SweepOutcome`.

    Raises:
        ScenarioError: a bad sweep file, or runs whose FMUs and names do not fit.
        WmrCosimError: the workers could not be started or reached.
        KeyboardInterrupt: after an interrupt; the finished runs are kept (and the table
            written), the same call goes on from there.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    if workers is not None and scheduler is not None:
        raise WmrCosimError("--workers is for local runs; with --scheduler the cluster decides")
    if workers is not None and workers < 1:
        raise WmrCosimError(f"--workers must be >= 1, got {workers}")
    timeout = sweep.timeout if timeout is None else timeout
    if timeout is not None and not timeout > 0:
        raise WmrCosimError(f"--timeout must be a positive number of seconds, got {timeout!r}")
    say = echo or (lambda text: None)
    out = Path(out_dir) if out_dir is not None else default_out_dir(sweep)
    out.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()

    runs = plan_runs(sweep, build=build)
    store = _RunStore(out / "runs.jsonl")
    if store.bad_lines:
        log.warning("%s: %d unreadable line(s) ignored", store.path, store.bad_lines)
    keeper = _Keeper(sweep, runs, store, out)

    def done(run: RunSpec) -> bool:
        record = store.records.get(run.run_id)
        if record is None or (retry_failed and record["status"] != "ok"):
            return False
        # a run whose results are wanted but not on disk (the list changed): run again
        return not (keeper.listed(run) and record["status"] == "ok" and not keeper.has_csv(run))

    todo = [r for r in runs if not done(r)]
    skipped = len(runs) - len(todo)
    notes = list(dict.fromkeys(note for run in runs for note in run.notes))
    for note in notes:
        say(f"note: {note}")
    backend = None
    try:
        if todo:
            backend = _make_backend(scheduler, workers, out, timeout, runs, todo)
            say(
                f"sweep {sweep.name}: {len(runs)} runs, {skipped} done before, {len(todo)} to "
                f"run on {backend.describe()}"
            )
            _execute_runs(sweep, todo, keeper, backend, store, fmu_logging, progress)
        else:
            say(f"sweep {sweep.name}: all {len(runs)} runs done before")
        # worst runs that finished in an earlier call, when their data was not kept
        extra = keeper.missing()
        if extra:
            backend = backend or _make_backend(scheduler, workers, out, timeout, runs, extra)
            say(f"running {len(extra)} of the worst runs again for their full results")
            _execute_runs(sweep, extra, keeper, backend, store, fmu_logging, progress)
        keeper.prune()
    except BaseException:
        if backend is not None:
            backend.close(abort=True)
        raise
    finally:
        table = out / "sweep.csv"
        _write_table(sweep, runs, store, table)
        store.close()
    if backend is not None:
        backend.close()

    records = {r.index: store.records[r.run_id] for r in runs if r.run_id in store.records}
    counts = {s: 0 for s in STATUSES}
    for record in records.values():
        counts[record["status"]] = counts.get(record["status"], 0) + 1
    outcome = SweepOutcome(
        out_dir=out,
        runs=runs,
        records=records,
        counts=counts,
        skipped=skipped,
        wall_time=time.monotonic() - started,
        table=table,
        files=[table],
    )
    summary = out / "sweep.json"
    info = {**_summary(sweep, outcome, scheduler, workers), "notes": notes}
    summary.write_text(json.dumps(info, indent=2) + "\n")
    outcome.files.append(summary)
    outcome.files += sorted(keeper.files())
    if plots if plots is not None else sweep.plots:
        outcome.files += plot_sweep(sweep, runs, records, out)
    return outcome


def _make_backend(
    scheduler: str | None,
    workers: int | None,
    out: Path,
    timeout: float | None,
    runs: Sequence[RunSpec],
    todo: Sequence[RunSpec],
):
    """The Dask backend (FMUs of all ``runs`` shipped), or local workers, no more than needed."""
    if scheduler is not None:
        return _DaskBackend(scheduler, timeout, runs)
    n = min(workers or _default_workers(), sum(1 for r in todo if r.scenario is not None) or 1)
    return _LocalBackend(n, out / "logs", timeout)


class _Keeper:
    """Which runs' full results go to ``OUT/results/``: those of ``keep_results`` and the
    ``keep_worst`` ones (largest metric among the ok runs; NaN, e.g. never settled, counts as
    worst). While the sweep runs, every worker returns its data when ``keep_worst`` is set and
    the current worst are written as they come; :meth:`prune` removes the files of runs that
    were overtaken, so no run has to be repeated for its results."""

    def __init__(self, sweep: Sweep, runs: Sequence[RunSpec], store: _RunStore, out: Path):
        self.sweep = sweep
        self.runs = {r.run_id: r for r in runs}
        self.store = store
        self.out = out
        self.keep = set(sweep.keep_results)
        self._worst: list[tuple[float, str]] = []  # (badness, run id), worst first
        for run_id in self.runs:
            record = store.records.get(run_id)
            if record is not None:
                self._rank(run_id, record)

    def _rank(self, run_id: str, record: dict[str, Any]) -> bool:
        """Enter a finished run in the worst list; True if it is among the worst now."""
        if self.sweep.keep_worst is None:
            return False
        count, metric = self.sweep.keep_worst
        self._worst = [item for item in self._worst if item[1] != run_id]  # a run done again
        if record["status"] != "ok":
            return False
        value = record.get("metrics", {}).get(metric)
        badness = math.inf if value is None or math.isnan(value) else value
        if len(self._worst) == count and badness <= self._worst[-1][0]:
            return False
        self._worst.append((badness, run_id))
        self._worst.sort(key=lambda item: item[0], reverse=True)
        del self._worst[count:]
        return True

    def listed(self, run: RunSpec) -> bool:
        """In ``keep_results``."""
        return run.index in self.keep

    def wants_data(self, run: RunSpec) -> bool:
        """Whether the worker should send the run's full results back."""
        return self.listed(run) or self.sweep.keep_worst is not None

    def has_csv(self, run: RunSpec) -> bool:
        """A results file of this run is on disk."""
        record = self.store.records.get(run.run_id) or {}
        return bool(record.get("csv")) and (self.out / record["csv"]).is_file()

    def save(self, run: RunSpec, record: dict[str, Any], data: Any) -> None:
        """Rank a finished run and write its results if they are wanted (``record["csv"]``)."""
        among_worst = self._rank(run.run_id, record)
        if data is None or not (self.listed(run) or among_worst):
            return
        from .results import Result

        path = _result_file(self.out, run)
        path.parent.mkdir(parents=True, exist_ok=True)
        Result(data).to_csv(path)
        record["csv"] = str(path.relative_to(self.out))

    def missing(self) -> list[RunSpec]:
        """Worst runs without a results file (finished in an earlier call)."""
        return [self.runs[i] for _, i in self._worst if not self.has_csv(self.runs[i])]

    def prune(self) -> None:
        """Remove the results files of runs neither listed nor among the worst any more."""
        wanted = {run_id for _, run_id in self._worst}
        for run_id, run in self.runs.items():
            record = self.store.records.get(run_id)
            if record and record.get("csv") and not self.listed(run) and run_id not in wanted:
                (self.out / record["csv"]).unlink(missing_ok=True)
                self.store.add({**record, "csv": None})

    def files(self) -> list[Path]:
        """The results files kept."""
        return [self.out / r["csv"] for r in self.store.records.values() if r.get("csv")]


def _execute_runs(
    sweep: Sweep,
    runs: Sequence[RunSpec],
    keeper: _Keeper,
    backend: Any,
    store: _RunStore,
    fmu_logging: str,
    progress: bool,
) -> None:
    """Send runs to the backend, record each as it finishes, show the progress."""
    from tqdm import tqdm

    counts = {"ok": 0, "failed": 0}
    bar = tqdm(total=len(runs), unit="run", desc=sweep.name, disable=not progress, leave=True)

    def finish(run: RunSpec, reply: dict[str, Any]) -> None:
        record = {
            "run": run.index,
            "run_id": run.run_id,
            "sample": run.sample,
            "status": reply["status"],
            "values": run.values,
            "metrics": reply.get("metrics") or {},
            "t_end": reply.get("t_end"),
            "t_fail": reply.get("t_fail"),
            "wall_time": reply.get("wall_time"),
            "error": _one_line(reply.get("error")),
            "worker": reply.get("worker"),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "csv": None,
        }
        keeper.save(run, record, reply.get("data"))
        store.add(record)
        counts["ok" if record["status"] == "ok" else "failed"] += 1
        bar.set_postfix(counts, refresh=False)
        bar.update(1)

    try:
        futures = {}
        for run in runs:
            if run.scenario is None:  # the values themselves were refused: nothing to run
                finish(run, {"status": "error", "error": run.error, "wall_time": 0.0})
                continue
            task = {
                "index": run.index,
                "run_id": run.run_id,
                "scenario": run.scenario,
                "fmus": {name: str(path) for name, path in run.fmus.items()},
                "roles": sweep.roles,
                "keep": keeper.wants_data(run),
                "fmu_logging": fmu_logging,
            }
            futures[backend.submit(task)] = run
        for future in backend.as_completed(list(futures)):
            run = futures.pop(future)  # dropped at once: a Dask cluster frees the result
            reply = backend.outcome(future)
            if reply is not None:
                finish(run, reply)
    finally:
        bar.close()


def _summary(
    sweep: Sweep, outcome: SweepOutcome, scheduler: str | None, workers: int | None
) -> dict[str, Any]:
    from .compare import COLUMNS as METRICS

    units = {m: METRICS[m][0] for m in sweep.metrics}
    units.update({"t_end": "s", "wall_time": "s"})
    return {
        "sweep": str(sweep.path),
        "base": str(sweep.base_path),
        "name": sweep.name,
        "mode": sweep.mode,
        "samples": sweep.samples,
        "seed": sweep.seed,
        "runs": len(outcome.runs),
        "counts": outcome.counts,
        "skipped_as_done": outcome.skipped,
        "wall_time_s": outcome.wall_time,
        "executor": f"dask {scheduler}" if scheduler else f"local ({workers or 'one per core'})",
        "varied": sweep.keys,
        "units": units,
    }


# --------------------------------------------------------------------------------------------
# Summary plots.


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def plot_sweep(
    sweep: Sweep, runs: Sequence[RunSpec], records: Mapping[int, dict[str, Any]], out_dir: Path
) -> list[Path]:
    """Draw ``histograms.png`` (each metric over the ok runs) and ``vs_<key>.png`` (each
    metric against each varied key; failed runs as red crosses on the axis). Runs are
    coloured by the first varied key that is not numeric (e.g. a swapped FMU), if any.

    Args:
        sweep: the sweep.
        runs: its runs (:func:`plan_runs`).
        records: run number -> the run's record (as in ``runs.jsonl``); runs without one
            are left out.
        out_dir: folder of the PNG files.

    Returns:
        The PNG files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .compare import COLUMNS as METRICS

    done = [(r, records[r.index]) for r in runs if r.index in records]
    ok = [(r, rec) for r, rec in done if rec["status"] == "ok"]
    failed = [r for r, rec in done if rec["status"] != "ok"]
    if not done:
        return []
    group_key = next(
        (k for k in sweep.keys if not all(_is_number(r.values.get(k)) for r, _ in done)), None
    )
    groups = sorted({_label(r.values.get(group_key)) for r, _ in done}) if group_key else [None]

    def in_group(run: RunSpec, group: str | None) -> bool:
        return group is None or _label(run.values.get(group_key)) == group

    def finite(pairs: Iterable[tuple[float, Any]]) -> list[tuple[float, float]]:
        return [(x, y) for x, y in pairs if _is_number(y) and math.isfinite(y)]

    def figure(title: str, draw: Callable[[Any, str], bool], name: str) -> Path:
        n = len(sweep.metrics)
        ncols = min(3, n)
        nrows = math.ceil(n / ncols)
        fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows), squeeze=False)
        # fixed margins: tight_layout would double the time of these many-axes figures
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.08, top=0.92, wspace=0.32, hspace=0.4)
        cells = list(axes.flat)
        for ax in cells[n:]:
            ax.set_visible(False)
        for ax, metric in zip(cells, sweep.metrics, strict=False):
            if not draw(ax, metric):
                ax.text(0.5, 0.5, "no finite values", ha="center", transform=ax.transAxes)
        handles, labels = cells[0].get_legend_handles_labels()
        if len(labels) > 1:
            fig.legend(handles, labels, loc="upper right", fontsize="small", title=group_key)
        fig.suptitle(title)
        path = out_dir / name
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path

    def histogram(ax: Any, metric: str) -> bool:
        import numpy as np

        ax.set_xlabel(f"{metric} [{METRICS[metric][0]}]")
        ax.set_ylabel("runs")
        per_group = {
            g: [
                y
                for _, y in finite(
                    (0.0, rec["metrics"].get(metric)) for r, rec in ok if in_group(r, g)
                )
            ]  # fmt: skip
            for g in groups
        }
        every = [y for values in per_group.values() for y in values]
        if not every:
            return False
        edges = np.histogram_bin_edges(every, bins="auto")  # the same bins for every group
        for group, values in per_group.items():
            ax.hist(values, bins=edges, alpha=0.6 if group else 0.9, label=group)
        return True

    title = f"{sweep.name}: {len(ok)} ok runs" + (f", {len(failed)} failed" if failed else "")
    files = [figure(title, histogram, "histograms.png")]

    for key in sweep.keys:
        numeric = all(_is_number(r.values.get(key)) for r, _ in done)
        categories = [] if numeric else sorted({_label(r.values.get(key)) for r, _ in done})

        def x_of(run: RunSpec, key: str = key, numeric: bool = numeric, cats=categories) -> float:
            value = run.values.get(key)
            return float(value) if numeric else float(cats.index(_label(value)))

        def scatter(ax: Any, metric: str, key: str = key, x_of=x_of, cats=categories) -> bool:
            drawn = False
            for group in groups:
                pts = finite((x_of(r), rec["metrics"].get(metric)) for r, rec in ok
                             if in_group(r, group))  # fmt: skip
                if pts:
                    xs, ys = zip(*pts, strict=True)
                    ax.plot(xs, ys, "o", ms=3, alpha=0.7, label=group)
                    drawn = True
            if failed:  # where in the parameter space runs failed, on the x axis
                ax.plot([x_of(r) for r in failed], [0.02] * len(failed), "x", color="red",
                        transform=ax.get_xaxis_transform(), label="failed")  # fmt: skip
            if cats:
                ax.set_xticks(range(len(cats)), cats, fontsize="small")
            ax.set_xlabel(key)
            ax.set_ylabel(f"{metric} [{METRICS[metric][0]}]")
            return drawn

        name = f"vs_{re.sub(r'[^A-Za-z0-9_.-]+', '_', key)}.png"
        files.append(figure(f"{sweep.name}: metrics against {key}", scatter, name))
    return files


# --------------------------------------------------------------------------------------------
# The command.


def _cmd_sweep(args: argparse.Namespace) -> int:
    sweep = load_sweep(args.sweep)
    echo = None if args.quiet else print
    out = Path(args.out) if args.out else default_out_dir(sweep)
    if args.dry_run:
        runs = plan_runs(sweep)
        records, _ = _RunStore.read(out / "runs.jsonl")
        print(f"sweep {sweep.name}: {len(runs)} runs ({sweep.mode})")
        for run in runs:
            state = records[run.run_id]["status"] if run.run_id in records else "to do"
            values = ", ".join(f"{k} = {_cell(v)}" for k, v in run.values.items())
            print(f"  {run.index:4d} {run.run_id} {state:8s} {values}")
        return 0
    try:
        outcome = run_sweep(
            sweep,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            timeout=args.timeout,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
            plots=False if args.no_plot else None,
            fmu_logging=args.log_level,
            echo=echo,
        )
    except KeyboardInterrupt:
        print(
            f"wmr-cosim sweep: interrupted; the finished runs are kept in {out / 'runs.jsonl'} "
            "and the same command goes on from there",
            file=sys.stderr,
        )
        raise
    if echo:
        failed = ", ".join(f"{n} {s}" for s, n in outcome.counts.items() if s != "ok" and n)
        echo(
            f"{len(outcome.records)} runs: {outcome.counts['ok']} ok"
            + (f", {failed}" if failed else "")
            + f" ({outcome.skipped} done before; {outcome.wall_time:.1f} s)"
        )
        for path in outcome.files:
            echo(f"  {path}")
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim sweep`` (called by :mod:`wmr_cosim.cli`).

    Args:
        subparsers: the ``add_subparsers()`` object of the ``wmr-cosim`` parser.
    """
    p = subparsers.add_parser(
        "sweep",
        help="run a scenario many times over a grid or random draws (docs/sweeps.md)",
        description="Run a parameter sweep: a base scenario with variations (grid or seeded "
        "random draws), in local worker processes or on a Dask cluster; writes OUT/sweep.csv "
        "(one row per run with its metrics), summary plots and chosen full results. An "
        "interrupted sweep goes on where it stopped when run again.",
    )
    p.add_argument("sweep", type=Path, help="sweep file (TOML, see docs/sweeps.md)")
    p.add_argument("--out", type=Path, help="output folder (default: results/sweeps/<name>)")
    p.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: one per core)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask distributed cluster of this scheduler, e.g. tcp://127.0.0.1:8786",
    )
    p.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="wall-time limit of one run in seconds (default: the sweep file's, else none)",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="run again the runs recorded as failed (error, timeout, crashed)",
    )
    p.add_argument("--no-plot", action="store_true", help="do not draw the summary plots")
    p.add_argument(
        "--dry-run", action="store_true", help="list the runs (number, id, values, state) only"
    )
    p.add_argument(
        "--log-level",
        default="warning",
        choices=["off", "error", "warning", "info", "debug"],
        help="FMU log messages written to the workers' logs (default: warning)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=_cmd_sweep)
