"""Sweep files: the base scenario, the grid and random variations, checked field by field."""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmr_cosim.engine.input_files import read_toml
from wmr_cosim.errors import ScenarioError
from wmr_cosim.robot.roles import loop_roles

if TYPE_CHECKING:
    from wmr_cosim.scenario import Scenario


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


SERVER_START_TIMEOUT = 120.0  # s for a run server to import the master and say it is ready


STACK_DUMP_WAIT = 0.5  # s a timed-out server gets to dump its Python stack before the kill


LOG_LIMIT = 1_000_000  # bytes: a run server's log is emptied before a run beyond this size


ERROR_CHARS = 2000  # of an error message kept in the table and the run records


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
    keyword arguments of :func:`wmr_cosim.robot.metrics.path_metrics`.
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


def field_name(table: str, key: str) -> str:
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


def classify(key: str, base: Scenario, file: Path, where: str) -> tuple[str, str]:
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
    from wmr_cosim.scenario import ALGORITHMS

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
    from wmr_cosim.scenario import COMPONENT_NAMES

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
        where = field_name("grid", key)
        kind, target = classify(key, base, file, where)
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
        where = field_name("random", key)
        kind, target = classify(key, base, file, where)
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
    from wmr_cosim.robot.run import configure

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
                field=field_name("parameters", key),
            )
    try:
        return configure(base, params=parameters, **changes)
    except ScenarioError as err:
        raise ScenarioError(str(err), file=file) from None


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file (TOML); raises ScenarioError naming the file and field.

    Args:
        path: the sweep file; its ``base`` is relative to the file's folder.
    """
    from wmr_cosim.scenario import load
    from wmr_cosim.studies.compare import COLUMNS as METRICS  # the metrics of `wmr-cosim compare`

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
    base = _apply_settings(load(base_path), scenario_table, parameters, file)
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
    roles = dataclasses.asdict(loop_roles(base))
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
