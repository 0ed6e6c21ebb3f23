"""The plan of a sweep: which runs, with which values, and their stable ids."""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wmr_cosim.engine.model_description import FLOAT_TYPES, INTEGER_TYPES
from wmr_cosim.errors import ScenarioError, WmrCosimError

if TYPE_CHECKING:
    from wmr_cosim.scenario import Scenario
from wmr_cosim.studies.sweep.records import value_label
from wmr_cosim.studies.sweep.spec import SCENARIO_FIELDS, RunSpec, Sweep, classify, field_name


def _sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Resolver:
    """FMU names and files of a sweep: builds our components once, caches what it reads."""

    def __init__(self, sweep: Sweep, build: bool, log: Callable[[str], None] | None):
        from wmr_cosim import build as builder
        from wmr_cosim.scenario import COMPONENT_NAMES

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
                builder.build(ours, log=log, editions=[builder.PRIMARY_EDITION])
            except builder.BuildError as err:
                raise WmrCosimError(f"building the FMUs of the sweep failed: {err}") from err
        self._builder = builder
        self._identity: dict[Path, str] = {}
        self._md: dict[Path, Any] = {}

    def path(self, fmu: str, scenario: Scenario | None = None) -> Path:
        """The FMU file of a component name or path (relative paths: to the scenario file)."""
        from wmr_cosim.scenario import COMPONENT_NAMES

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
        from wmr_cosim.engine.model_description import read_checked_model_description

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
            raise ScenarioError(
                str(err), file=sweep.path, field=field_name("random", key)
            ) from None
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
    <wmr_cosim.engine.master.CoSimulation.check>`), with the varied parameters at their base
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
    if fmi_type in FLOAT_TYPES:  # FMI 2.0 Real, FMI 3.0 Float64 and Float32
        return number
    if fmi_type in INTEGER_TYPES:  # FMI 2.0 Integer, Enumeration, FMI 3.0 Int8 ... UInt64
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
        kind, target = classify(key, sweep.base, sweep.path, key)
        if kind != "parameter":
            continue
        inst, _, var = target.partition(".")
        name = sweep.base.instances[inst].ports.get(var, var)
        variable = resolver.variable(paths[inst], name)
        if variable is not None and not _fits(value, variable.type):
            table = "grid" if key in sweep.grid else "random"
            raise ScenarioError(
                f"{value!r} cannot be set on {target}, "
                f"{'an' if variable.type[0] in 'AEIOU' else 'a'} {variable.type} variable of "
                f"{paths[inst].name}",
                file=sweep.path,
                field=field_name(table, key),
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
                f"{inst} ({value_label(value)}) has no {', '.join(lost)}: the base scenario's "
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
        kind, target = classify(key, sweep.base, sweep.path, key)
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
    from wmr_cosim.robot.run import configure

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


def with_fmus(scenario: Scenario, fmus: Mapping[str, str | Path]) -> Scenario:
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
        kind, target = classify(key, sweep.base, sweep.path, key)
        if kind == "parameter":
            value = _base_value(sweep, resolver, target, choice_params, paths)
            params[target] = 0.0 if value is None else value  # unknown: the check says so
    try:
        scenario = with_fmus(_run_scenario(sweep.base, params, choices, choice_params), paths)
        with scenario.cosimulation(rebuild=False) as sim:
            sim.check()
    except WmrCosimError as err:
        what = ", ".join(f"instances.{i}.fmu = {value_label(v)}" for i, v in choices.items())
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
