"""The Python API: load a scenario, change it, run it, look at the results.

Everything here is importable from the package itself (``import wmr_cosim``)::

    import wmr_cosim

    result = wmr_cosim.simulate(
        "scenarios/paper_fig4.toml",
        params={"path.k": 2.0, "motor.kp": 6.0},  # "instance.variable": value
        stop_time=8.0,
    )
    result["path.e_y"]               # a NumPy array, aligned with result.time
    result.data                      # the NumPy structured array ("time" first)
    result.to_csv("fig4.csv")
    wmr_cosim.plot(result, "out/")   # the scenario's standard plots as PNG files
    wmr_cosim.summary(result)        # final errors, peaks, deviation from eq. (12)

A run goes through three steps, each available on its own: :func:`load` reads a scenario
file into a :class:`~wmr_cosim.scenario.Scenario`, :func:`configure` returns a copy with
parameters, inputs, FMUs and time settings changed, and :func:`simulate` runs it (it does
both steps before when given a path or keywords). The FMUs of the project's components are
built on demand, as by the command line.

Keywords and where they come from (fmpy's ``simulate_fmu`` names where there is one,
python-control's ``params`` for parameter values):

| ``simulate`` keyword | ``wmr-cosim run`` | scenario file | ``fmpy.simulate_fmu`` |
|---|---|---|---|
| ``params`` | ``--set inst.var=value`` | ``[instances.NAME.parameters]`` | ``start_values`` |
| ``input`` | - | ``[sources]`` | ``input`` |
| ``swap`` | - | ``[instances.NAME] fmu`` | - |
| ``start_time``, ``stop_time`` | - | ``scenario.start_time``, ``stop_time`` | same |
| ``step_size`` | - | ``scenario.base_step`` | ``step_size`` |
| ``output_interval`` | - | ``scenario.record_interval`` | ``output_interval`` |
| ``algorithm`` | ``--algorithm`` | ``scenario.algorithm`` | - |
| ``output`` | - | ``[record] variables`` | ``output`` |
| ``output_csv`` | ``--out DIR`` (``DIR/results.csv``) | - | - |
| ``progress`` | on unless ``--quiet`` | - | - |
| ``fmu_logging`` | ``--log-level`` | - | ``debug_logging`` |
| ``monolithic`` | ``--monolithic`` | - | - |
| ``isolate`` | ``--isolate`` | - | - |
| ``timeout`` | ``--timeout S`` | - | ``timeout`` |

Swapping an FMU (``swap={"path": "MyController.fmu"}``) replaces the FMU of an instance and
keeps everything else: its connections, step multiple and the parameter values the scenario
sets for it (a ``ports`` table, which adapts names to one FMU, is replaced by the one given
with the swap, if any). A value the new FMU has no variable for is rejected when the run is checked,
with the instance, the variable and close matches named; remove it with ``None`` in
``params`` (``params={"path.k": None}``: the FMU's own start value applies) and set the new
FMU's parameters in ``params`` as usual.

Errors are the package's own exceptions (:mod:`wmr_cosim.errors`), with the messages the
command line prints: :class:`~wmr_cosim.errors.ScenarioError` for a bad scenario, keyword or
value, :class:`~wmr_cosim.errors.ConnectionSpecError` for a bad connection, input or
recorded name, :class:`~wmr_cosim.errors.FMULoadError` for an FMU that cannot be used,
:class:`~wmr_cosim.errors.FMUError` for an FMU that fails during the run; all are
:class:`~wmr_cosim.errors.WmrCosimError`. After a failed run ``err.result`` holds the rows
computed up to the failure.

The components' equations are plain Python functions (no FMI, no build), importable as
``wmr_components.tricycle_plant.model``, ``wmr_components.motor_control.model`` and
``wmr_components.path_controller.model``; a control law can be tested on them directly.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import math
import sys
import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .errors import ConnectionSpecError, FMULoadError, ScenarioError, WmrCosimError
from .results import Result
from .scenario import (
    _PLOT_KINDS,
    ALGORITHMS,
    COMPONENT_NAMES,
    InstanceConfig,
    Scenario,
    load_scenario,
)
from .sources import Constant, Source, Table, source_from_dict

__all__ = [
    "PLOT_KINDS",
    "SimulationResult",
    "build_fmus",
    "configure",
    "end_process",
    "load",
    "plot",
    "simulate",
    "summary",
]

#: The plot kinds :func:`plot` can draw (as in a scenario's ``[plots] kinds``).
PLOT_KINDS: tuple[str, ...] = tuple(_PLOT_KINDS)

ParamValue = float | int | bool | str
InputValue = Source | Callable[[float], float] | float | Mapping[str, Any]


class SimulationResult(Result):
    """The :class:`~wmr_cosim.results.Result` of :func:`simulate`: it knows what was run.

    Everything a :class:`~wmr_cosim.results.Result` has (``result["plant.x"]``, ``.time``,
    ``.data``, ``.to_csv``, ``.to_pandas``), plus the scenario as it was run, so that
    :func:`plot` and :func:`summary` draw the reference curves for the parameters actually
    used.

    Args:
        data: NumPy structured array, field ``"time"`` first, then one float64 field per
            recorded ``"instance.variable"``.
        scenario: the scenario as run (overrides, inputs and swaps applied), or None.
        monolithic: True if the rows come from the monolithic reference, not from FMUs.
        wall_time: wall-clock duration of the run [s] (None if unknown).
    """

    def __init__(
        self,
        data: np.ndarray,
        scenario: Scenario | None = None,
        *,
        monolithic: bool = False,
        wall_time: float | None = None,
    ):
        super().__init__(data)
        self.scenario = scenario
        self.monolithic = monolithic
        self.wall_time = wall_time

    def __repr__(self) -> str:
        name = self.scenario.name if self.scenario is not None else None
        span = f", t={float(self.time[0])!r}..{float(self.time[-1])!r}" if len(self) else ""
        return (
            f"SimulationResult({len(self)} rows{span}, {len(self.variables)} variables, "
            f"scenario {name!r})"
        )


def load(path: str | Path) -> Scenario:
    """Read and check a scenario file: TOML (``.toml``) or SSP 1.0 (``.ssp``, ``.ssd``).

    SSP files are read by :func:`wmr_cosim.ssp.load_ssp` (imported only when needed): the
    FMUs of an archive are extracted to a temporary folder removed when the process exits.

    Args:
        path: the scenario file; relative FMU paths in it are relative to its folder.

    Returns:
        The checked :class:`~wmr_cosim.scenario.Scenario`.

    Raises:
        ScenarioError: the file cannot be read, has a syntax error, an unknown field or an
            impossible value (the message names the file and the field), or its suffix is
            none of ``.toml``, ``.ssp``, ``.ssd``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return load_scenario(path)
    if suffix in (".ssp", ".ssd"):
        try:
            ssp = importlib.import_module("wmr_cosim.ssp")
        except ModuleNotFoundError as err:
            if err.name != "wmr_cosim.ssp":
                raise
            raise ScenarioError(
                "reading SSP files needs the module wmr_cosim.ssp, which this installation "
                "does not have",
                file=path,
            ) from None
        return ssp.load_ssp(path)
    raise ScenarioError(
        f"unknown scenario file type {path.suffix or '(no suffix)'!r}; expected a .toml "
        "scenario or an SSP file (.ssp, .ssd)",
        file=path,
    )


def _as_scenario(scenario: Scenario | str | Path) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | Path):
        return load(scenario)
    raise ScenarioError(
        f"expected a Scenario or the path of a scenario file, got {scenario!r}", field="scenario"
    )


def _split_name(name: Any, where: str, instances: Iterable[str]) -> tuple[str, str]:
    """``"instance.variable"`` -> (instance, variable), with the instance checked."""
    names = sorted(instances)
    if not isinstance(name, str):
        raise ScenarioError(f"expected 'instance.variable', got {name!r}", field=where)
    inst, _, var = name.partition(".")
    if not var or inst not in names:
        raise ScenarioError(
            f"expected 'instance.variable' with an instance of {names}, got {name!r}",
            field=where,
        )
    return inst, var


def _plain(value: Any) -> Any:
    """NumPy scalars (e.g. from ``np.linspace``) as the Python numbers the master expects."""
    return value.item() if isinstance(value, np.generic) else value


def _check_param_value(value: Any, where: str) -> ParamValue:
    value = _plain(value)
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"expected a finite number, got {value!r}", field=where)
    if not isinstance(value, int | float | str | bool):
        raise ScenarioError(
            f"expected a number, boolean or string (or None to remove it), got {value!r}",
            field=where,
        )
    return value


def _as_source(value: Any, where: str) -> Callable[[float], float]:
    value = _plain(value)
    if isinstance(value, Mapping):
        return source_from_dict(value, where)
    if isinstance(value, bool | str):
        raise ScenarioError(f"expected a number or a signal, got {value!r}", field=where)
    if isinstance(value, int | float):
        if not math.isfinite(value):
            raise ScenarioError(f"expected a finite number, got {value!r}", field=where)
        return Constant(float(value))
    if callable(value):
        return value
    raise ScenarioError(
        "expected a number, a source of wmr_cosim.sources, a callable t -> float or a table "
        f"such as {{'type': 'step', 'time': 1.0, 'after': 0.5}}, got {value!r}",
        field=where,
    )


def _sources_from(input: Any) -> dict[str, Callable[[float], float]]:
    """``input`` (a mapping or an fmpy-style structured array) -> target -> source."""
    if isinstance(input, np.ndarray):
        names = input.dtype.names
        if not names or names[0] != "time" or len(names) < 2:
            raise ScenarioError(
                "a structured array needs a first field 'time' and one field per "
                "'instance.input' (as fmpy.simulate_fmu's input)",
                field="input",
            )
        times = tuple(float(t) for t in input["time"])
        return {
            name: Table(times, tuple(float(v) for v in input[name]), "linear") for name in names[1:]
        }
    if isinstance(input, Mapping):
        return {target: _as_source(value, f"input[{target!r}]") for target, value in input.items()}
    raise ScenarioError(
        f"expected a mapping 'instance.input' -> signal or a structured array, got {input!r}",
        field="input",
    )


def _check_time(value: Any, keyword: str, *, positive: bool = False) -> float:
    value = _plain(value)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ScenarioError(f"expected a finite number, got {value!r}", field=keyword)
    if positive and value <= 0.0:
        raise ScenarioError(f"must be positive, got {value!r}", field=keyword)
    return float(value)


def _grid_count(interval: float, base: float) -> int | None:
    ratio = interval / base
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * max(1.0, abs(ratio)):
        return None
    return count


def _check_time_grid(s: Scenario) -> None:
    """The checks the master makes on the time grid, made before anything is built."""
    if s.stop_time <= s.start_time:
        raise ScenarioError(
            f"must be after start_time {s.start_time!r}, got {s.stop_time!r}", field="stop_time"
        )
    if _grid_count(s.stop_time - s.start_time, s.base_step) is None:
        raise ScenarioError(
            f"stop_time - start_time = {s.stop_time - s.start_time!r} is not an integer "
            f"multiple of the step size {s.base_step!r}",
            field="stop_time",
        )
    if s.record_interval is not None and _grid_count(s.record_interval, s.base_step) is None:
        raise ScenarioError(
            f"{s.record_interval!r} is not an integer multiple of the step size {s.base_step!r}",
            field="output_interval",
        )


def _swap(inst: InstanceConfig, fmu: Any, where: str) -> None:
    """Point ``inst`` at another FMU (a component name, a path, or a table with ports)."""
    ports = None
    if isinstance(fmu, Mapping):
        unknown = sorted(set(fmu) - {"fmu", "ports"})
        if "fmu" not in fmu or unknown:
            raise ScenarioError(
                "expected a table {'fmu': path, 'ports': {scenario_name: fmu_variable}}"
                + (f"; unknown keys {unknown}" if unknown else "; 'fmu' is missing"),
                field=where,
            )
        ports = fmu.get("ports", {})
        if not isinstance(ports, Mapping) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in ports.items()
        ):
            raise ScenarioError(
                f"ports: expected {{scenario_name: fmu_variable}} strings, got {ports!r}",
                field=where,
            )
        fmu = fmu["fmu"]
    if isinstance(fmu, str) and fmu in COMPONENT_NAMES:
        inst.fmu = fmu
    elif isinstance(fmu, str | Path) and str(fmu).endswith(".fmu"):
        path = Path(fmu).expanduser().resolve()
        if not path.is_file():
            raise FMULoadError(f"FMU for instance '{inst.name}' ({where}) not found", path=path)
        inst.fmu = str(path)
    else:
        raise ScenarioError(
            f"expected a path to a .fmu file or one of {COMPONENT_NAMES}, got {fmu!r}",
            field=where,
        )
    # a ports table adapts names to one particular FMU: the old FMU's does not carry over
    if hasattr(inst, "ports"):
        inst.ports = dict(ports or {})
    elif ports:
        raise ScenarioError("this version has no port mapping (InstanceConfig.ports)", field=where)


def configure(
    scenario: Scenario | str | Path,
    *,
    params: Mapping[str, ParamValue | None] | None = None,
    input: Mapping[str, InputValue] | np.ndarray | None = None,
    swap: Mapping[str, str | Path] | None = None,
    start_time: float | None = None,
    stop_time: float | None = None,
    step_size: float | None = None,
    output_interval: float | None = None,
    algorithm: str | None = None,
    output: Sequence[str] | None = None,
) -> Scenario:
    """A copy of a scenario with parameters, inputs, FMUs and time settings changed.

    Nothing is built or loaded: names of variables are checked against the FMUs when the
    run starts. The original scenario is not modified.

    Args:
        scenario: a :class:`~wmr_cosim.scenario.Scenario` or the path of a scenario file
            (see :func:`load`).
        params: ``{"instance.variable": value}``: parameter and start values (inputs
            included), as ``--set`` on the command line. ``None`` as a value removes what
            the scenario sets for that variable, so the FMU's own start value applies.
        input: signals on inputs not fed by a connection, replacing the scenario's sources
            on the same inputs. Either a mapping ``{"instance.input": signal}`` where a
            signal is a number (constant), a source of :mod:`wmr_cosim.sources`, any
            callable ``t -> float`` or a source table as in a scenario file (``{"type":
            "step", "time": 1.0, "after": 0.5}``); or, as for ``fmpy.simulate_fmu``, a
            NumPy structured array with a field ``"time"`` and one field per
            ``"instance.input"`` (interpolated linearly).
        swap: ``{"instance": fmu}``: run another FMU for an instance; ``fmu`` is a path to
            a ``.fmu`` file (relative to the current folder), the name of one of the
            project's components (``"PathController"``, ...), or a table
            ``{"fmu": path, "ports": {scenario_name: fmu_variable}}`` for an FMU whose
            variables are named differently (as ``ports`` in a scenario file).
            Connections, step multiple and parameter values of the instance are kept, a
            ports table of the old FMU is not (see the module documentation).
        start_time: start of the run [s] (scenario: ``start_time``).
        stop_time: end of the run [s] (scenario: ``stop_time``).
        step_size: base communication step [s] (scenario: ``base_step``).
        output_interval: recording interval [s], an integer multiple of the step size
            (scenario: ``record_interval``).
        algorithm: ``"gauss-seidel"``, ``"jacobi"`` or ``"adaptive"`` (``docs/scenarios.md``).
        output: the ``"instance.variable"`` names to record (scenario: ``[record]``);
            None keeps the scenario's choice (default: all outputs).

    Returns:
        The changed :class:`~wmr_cosim.scenario.Scenario`.

    Raises:
        ScenarioError: an unknown instance, a value of the wrong type, a time setting that
            does not fit the grid; the message names the keyword and the entry.
        FMULoadError: a swapped-in ``.fmu`` file does not exist.
    """
    s = _as_scenario(scenario)
    instances = {name: copy.deepcopy(inst) for name, inst in s.instances.items()}

    for name, fmu in (swap or {}).items():
        where = f"swap[{name!r}]"
        if name not in instances:
            raise ScenarioError(f"unknown instance; instances are {sorted(instances)}", field=where)
        _swap(instances[name], fmu, where)

    for key, value in (params or {}).items():
        where = f"params[{key!r}]"
        inst, var = _split_name(key, where, instances)
        if value is None:
            instances[inst].parameters.pop(var, None)
        else:
            instances[inst].parameters[var] = _check_param_value(value, where)

    sources = dict(s.sources)
    if input is not None:
        for target, source in _sources_from(input).items():
            _split_name(target, f"input[{target!r}]", instances)
            sources[target] = source

    changes: dict[str, Any] = {"instances": instances, "sources": sources}
    if start_time is not None:
        changes["start_time"] = _check_time(start_time, "start_time")
    if stop_time is not None:
        changes["stop_time"] = _check_time(stop_time, "stop_time")
    if step_size is not None:
        changes["base_step"] = _check_time(step_size, "step_size", positive=True)
    if output_interval is not None:
        changes["record_interval"] = _check_time(output_interval, "output_interval", positive=True)
    if algorithm is not None:
        if algorithm not in ALGORITHMS:
            raise ScenarioError(
                f"expected one of {', '.join(ALGORITHMS)}, got {algorithm!r}", field="algorithm"
            )
        changes["algorithm"] = algorithm
    if output is not None:
        if isinstance(output, str):
            raise ScenarioError(
                f"expected a list of 'instance.variable' names, got the string {output!r}",
                field="output",
            )
        record = []
        for i, name in enumerate(output):
            if name != "time":
                _split_name(name, f"output[{i}]", instances)
                record.append(name)
        changes["record"] = record
    configured = dataclasses.replace(s, **changes)
    _check_time_grid(configured)
    return configured


def build_fmus(
    names: Sequence[str] | None = None, *, dest: str | Path | None = None, force: bool = False
) -> dict[str, Path]:
    """Build the project's component FMUs if their sources changed (as ``wmr-cosim build``).

    Args:
        names: component names (``"TricyclePlant"``, ``"MotorControl"``,
            ``"PathController"``, ...: the keys of ``wmr_cosim.build.COMPONENTS``); None
            builds all.
        dest: output folder; None: ``$WMR_COSIM_FMU_DIR``, else ``fmus/`` of the checkout.
        force: rebuild even if up to date.

    Returns:
        Component name -> path of its ``.fmu``.

    Raises:
        WmrCosimError: an unknown component name, or a failed build (with pythonfmu's
            message).
    """
    from . import build

    if isinstance(names, str):
        names = [names]
    try:
        reports = build.build(
            list(names) if names else None,
            Path(dest) if dest is not None else None,
            force=force,
            log=None,
        )
    except (ValueError, RuntimeError) as err:
        raise WmrCosimError(str(err)) from err
    return {r.model_name: Path(r.path) for r in reports}


def _check_monolithic(s: Scenario) -> None:
    """The monolithic reference ignores what it does not know; reject it here instead."""
    import difflib

    from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
    from wmr_components.path_controller.slave import PORTS as PATH_PORTS
    from wmr_components.tricycle_plant.slave import PORTS as PLANT_PORTS

    ports = {
        "TricyclePlant": PLANT_PORTS,
        "MotorControl": MOTOR_PORTS,
        "PathController": PATH_PORTS,
    }
    for inst in s.instances.values():
        if inst.component not in ports:
            continue  # not supported by run_monolithic, which says so
        settable = [p.name for p in ports[inst.component] if p.causality != "output"]
        for var in inst.parameters:
            if var not in settable:
                close = difflib.get_close_matches(var, settable, n=3)
                hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
                raise ScenarioError(
                    f"instance '{inst.name}' ({inst.component}) has no variable '{var}'{hint}",
                    field=f"parameter {inst.name}.{var}",
                )


def _select(result: Result, output: Sequence[str] | None) -> Result:
    if output is None:
        return result
    names = [n for n in output if n != "time"]
    for name in names:
        if name not in result:
            raise ConnectionSpecError(
                f"record: the monolithic reference has no variable '{name}'; it has "
                f"{', '.join(result.variables)}"
            )
    return Result.from_columns({n: result[n] for n in ["time", *names]})


def simulate(
    scenario: Scenario | str | Path,
    *,
    params: Mapping[str, ParamValue | None] | None = None,
    input: Mapping[str, InputValue] | np.ndarray | None = None,
    swap: Mapping[str, str | Path] | None = None,
    start_time: float | None = None,
    stop_time: float | None = None,
    step_size: float | None = None,
    output_interval: float | None = None,
    algorithm: str | None = None,
    output: Sequence[str] | None = None,
    output_csv: str | Path | None = None,
    progress: bool = False,
    fmu_logging: str = "warning",
    monolithic: bool = False,
    isolate: bool = False,
    timeout: float | None = None,
    fmu_dir: str | Path | None = None,
) -> SimulationResult:
    """Run a scenario (co-simulation of its FMUs, or the monolithic reference).

    The keywords from ``params`` to ``output`` change the scenario as :func:`configure`
    does; the others choose how it runs. The project's component FMUs are built first if
    their sources changed.

    Args:
        scenario: a :class:`~wmr_cosim.scenario.Scenario` or the path of a scenario file.
        params: ``{"instance.variable": value}`` parameter and start values; ``None``
            removes the scenario's value (see :func:`configure`).
        input: signals on unconnected inputs (see :func:`configure`).
        swap: ``{"instance": fmu}``: another FMU for an instance (see :func:`configure`).
        start_time: start of the run [s].
        stop_time: end of the run [s].
        step_size: base communication step [s].
        output_interval: recording interval [s], an integer multiple of the step size.
        algorithm: ``"gauss-seidel"``, ``"jacobi"`` or ``"adaptive"`` (``docs/scenarios.md``).
        output: the ``"instance.variable"`` names to record (None: the scenario's choice,
            by default all outputs).
        output_csv: also write the rows to this CSV file (folders are created); during a
            co-simulation they are written as the run goes and kept if it fails.
        progress: show a progress bar on stderr.
        fmu_logging: which FMU log messages reach the Python logger ``"wmr_cosim.fmu"``:
            ``"off"``, ``"error"``, ``"warning"``, ``"info"`` or ``"debug"``.
        monolithic: run the monolithic reference instead (the same equations as one ODE,
            without FMI, scipy DOP853 at rtol 1e-10); only the project's components in the
            standard wiring. ``algorithm``, ``progress`` and ``fmu_logging`` do not apply.
        isolate: run the co-simulation in a child process (:mod:`wmr_cosim.isolate`), so
            that an FMU that crashes or hangs cannot take this process down; it is reported
            as ``IsolatedRunError`` with the rows computed before.
        timeout: wall-clock limit of the run [s]; implies ``isolate``.
        fmu_dir: where the component FMUs are built and read (None: ``$WMR_COSIM_FMU_DIR``,
            else ``fmus/`` of the checkout).

    Returns:
        A :class:`SimulationResult`: the recorded rows and the scenario as run.

    Raises:
        ScenarioError: a bad scenario, keyword, parameter name or value.
        ConnectionSpecError: a bad connection, input or recorded name.
        FMULoadError: an FMU that is missing, unreadable or not FMI 2.0 co-simulation.
        FMUError: an FMU failed during the run; ``err.result`` has the rows up to then.
        IsolatedRunError: with ``isolate`` or ``timeout``: the child process crashed, exited
            or ran out of time.
        WmrCosimError: a component FMU could not be built, or the monolithic reference
            failed.
    """
    s = configure(
        scenario,
        params=params,
        input=input,
        swap=swap,
        start_time=start_time,
        stop_time=stop_time,
        step_size=step_size,
        output_interval=output_interval,
        algorithm=algorithm,
        output=output,
    )
    fmu_dir = Path(fmu_dir) if fmu_dir is not None else None
    started = _time.perf_counter()
    if monolithic and (isolate or timeout is not None):
        raise ScenarioError(
            "the monolithic reference runs in this process; isolate and timeout apply to "
            "co-simulations only",
            field="monolithic",
        )
    if monolithic:
        from .monolithic import run_monolithic

        _check_monolithic(s)
        try:
            raw = run_monolithic(s)
        except RuntimeError as err:
            raise WmrCosimError(str(err)) from err
        raw = _select(raw, s.record)
        if output_csv is not None:
            Path(output_csv).parent.mkdir(parents=True, exist_ok=True)
            raw.to_csv(output_csv)
    else:
        ours = sorted({i.component for i in s.instances.values() if i.component})
        if ours:
            build_fmus(ours, dest=fmu_dir)
        sim = s.cosimulation(
            fmu_dir=fmu_dir,
            output_csv=Path(output_csv) if output_csv is not None else None,
            progress=progress,
            fmu_logging=fmu_logging,
            rebuild=False,
        )
        try:
            with sim:
                from .isolate import run_here_or_isolated

                raw = run_here_or_isolated(sim, isolate=isolate, timeout=timeout)
        except WmrCosimError as err:
            if err.result is not None and not isinstance(err.result, SimulationResult):
                err.result = SimulationResult(err.result.data, s)
            raise
    return SimulationResult(
        raw.data, s, monolithic=monolithic, wall_time=_time.perf_counter() - started
    )


def _scenario_of(result: Result, scenario: Scenario | str | Path | None) -> Scenario:
    if scenario is not None:
        return _as_scenario(scenario)
    if isinstance(result, SimulationResult) and result.scenario is not None:
        return result.scenario
    raise ScenarioError(
        "this result does not know its scenario (it was not made by simulate()); pass scenario=",
        field="scenario",
    )


def plot(
    result: Result,
    out_dir: str | Path,
    *,
    scenario: Scenario | str | Path | None = None,
    kinds: Sequence[str] | None = None,
) -> list[Path]:
    """Draw the standard plots of a run as PNG files ``<scenario name>_<kind>.png``.

    Args:
        result: the rows to plot, usually from :func:`simulate`.
        out_dir: folder for the PNG files (created if missing).
        scenario: the scenario that was run; None takes it from a :class:`SimulationResult`.
            The reference curves (eq. (12), the reference line) use its parameters.
        kinds: plot kinds out of :data:`PLOT_KINDS` (``"trajectory"``, ``"cross_track"``,
            ``"steering"``, ``"velocity_loop"``, ``"speed"``); None: the scenario's
            ``[plots] kinds``. A kind needs the project's components in the scenario (an
            instance of ``PathController`` for ``"cross_track"``, for example); kinds the
            scenario cannot provide are skipped.

    Returns:
        The paths of the files written.

    Raises:
        ScenarioError: an unknown plot kind, or no scenario to take the parameters from.
    """
    from . import robot

    s = _scenario_of(result, scenario)
    if kinds is not None:
        if isinstance(kinds, str):
            kinds = [kinds]
        for kind in kinds:
            if kind not in PLOT_KINDS:
                raise ScenarioError(
                    f"unknown plot {kind!r}; expected one of {', '.join(PLOT_KINDS)}",
                    field="kinds",
                )
        s = dataclasses.replace(s, plots=list(kinds))
    return robot.plot(result, s, Path(out_dir))


def summary(result: Result, *, scenario: Scenario | str | Path | None = None) -> dict[str, float]:
    """The key numbers of a run, as printed by ``wmr-cosim run`` (SI units).

    ``final_e_x``, ``final_e_y``, ``final_e_theta`` (last row), ``max_abs_e_y_minus_eq12``
    (largest deviation from the triple-pole solution of eq. (12) started from the run's own
    first row), ``peak_abs_alpha``, ``max_abs_omega_steer_minus_eq8``; each only when the
    scenario has the instances and the result the columns it needs.

    Args:
        result: the rows, usually from :func:`simulate`.
        scenario: the scenario that was run; None takes it from a :class:`SimulationResult`.

    Returns:
        Name -> value.

    Raises:
        ScenarioError: no scenario to take the parameters from.
    """
    from . import robot

    return robot.summary(result, _scenario_of(result, scenario))


def end_process(code: int = 0) -> NoReturn:
    """End a script that ran FMUs, skipping the FMU libraries' unload hooks.

    pythonfmu 0.7's FMU libraries run a hook when the process exits, after Python has been
    finalized, which can abort a finished script with heap corruption ("corrupted
    double-linked list"): its results are all written, but the exit status says it failed.
    Call this last in a script (the examples do) to flush the output and end with ``code``.

    Args:
        code: the exit status.
    """
    import logging
    import os

    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
