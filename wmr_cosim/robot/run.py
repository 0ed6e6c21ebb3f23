"""The one run path: a scenario configured, then co-simulated (or run as the reference).

:func:`configure` and :func:`simulate` are the package's public API
(:mod:`wmr_cosim.api`, documented in ``docs/api.md``); ``wmr-cosim run``, ``compare`` and
``sweep`` run scenarios through them, so a run behaves the same from every door.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time as _time
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from wmr_cosim import build
from wmr_cosim.engine.plan import check_time_grid
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Constant, Source, Table, source_from_dict
from wmr_cosim.errors import (
    ConnectionSpecError,
    FMULoadError,
    ScenarioError,
    SetupError,
    WmrCosimError,
)
from wmr_cosim.scenario import ALGORITHMS, COMPONENT_NAMES, InstanceConfig, Scenario, load

__all__ = ["SimulationResult", "as_scenario", "build_fmus", "configure", "simulate"]

ParamValue = float | int | bool | str
InputValue = Source | Callable[[float], float] | float | Mapping[str, Any]


class SimulationResult(Result):
    """The :class:`~wmr_cosim.engine.results.Result` of :func:`simulate`: it knows what was run.

    Everything a :class:`~wmr_cosim.engine.results.Result` has (``result["plant.x"]``, ``.time``,
    ``.data``, ``.to_csv``, ``.to_pandas``), plus the scenario as it was run, so that
    :func:`plot` and :func:`summary` draw the reference curves for the parameters actually
    used.

    Args:
        data: NumPy structured array, field ``"time"`` first, then one float64 field per
            recorded ``"instance.variable"``.
        scenario: the scenario as run (overrides, inputs and swaps applied), or None.
        monolithic: True if the rows come from the monolithic reference, not from FMUs.
        wall_time: wall-clock duration of the run [s] (None if unknown).
        units: column -> unit, from the FMUs' model descriptions (written next to a CSV).
        integer_names: the Integer, Boolean and Enumeration columns (written as integers).
        termination: when an FMU asked to end the run early, who and when
            (:class:`~wmr_cosim.engine.master.Termination`); None otherwise.
    """

    def __init__(
        self,
        data: np.ndarray,
        scenario: Scenario | None = None,
        *,
        monolithic: bool = False,
        wall_time: float | None = None,
        units: dict[str, str | None] | None = None,
        integer_names: Sequence[str] = (),
        termination: Any = None,
    ):
        super().__init__(data, units=units, integer_names=integer_names, termination=termination)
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


def as_scenario(scenario: Scenario | str | Path) -> Scenario:
    """``scenario`` itself, or the scenario loaded from that file.

    Args:
        scenario: a :class:`~wmr_cosim.scenario.Scenario` or the path of a scenario file.
    """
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
        "expected a number, a source of wmr_cosim.engine.sources, a callable t -> float or a table "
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


# the engine's argument names -> the keywords of configure() and simulate()
_KEYWORDS = {"base_step": "step_size", "record_interval": "output_interval"}


def _check_time_grid(s: Scenario) -> None:
    """The master's checks of the time grid, made before anything is built (keywords named)."""
    try:
        check_time_grid(s.start_time, s.stop_time, s.base_step, s.record_interval)
    except SetupError as err:
        message = str(err).partition(": ")[2] if err.field else str(err)
        for name, keyword in _KEYWORDS.items():
            message = message.replace(name, keyword)
        raise ScenarioError(message, field=_KEYWORDS.get(err.field or "", err.field)) from None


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
    inst.ports = dict(ports or {})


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
            signal is a number (constant), a source of :mod:`wmr_cosim.engine.sources`, any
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
    s = as_scenario(scenario)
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
        Component name -> path of its ``.fmu`` (the primary edition: pythonfmu, FMI 2.0).

    Raises:
        BuildError: an unknown component name, or a failed build (with pythonfmu's
            message).
    """
    if isinstance(names, str):
        names = [names]
    reports = build.build(
        list(names) if names else None,
        Path(dest) if dest is not None else None,
        force=force,
        log=None,
        editions=[build.PRIMARY_EDITION],
    )
    return {r.model_name: Path(r.path) for r in reports}


def _check_monolithic(s: Scenario) -> None:
    """The monolithic reference ignores what it does not know; reject it here instead."""
    import difflib

    from wmr_components.current_limiter.slave import PORTS as AMP_PORTS
    from wmr_components.motor_control.slave import PORTS as MOTOR_PORTS
    from wmr_components.path_controller.slave import PORTS as PATH_PORTS
    from wmr_components.tricycle_plant.slave import PORTS as PLANT_PORTS
    from wmr_components.tricycle_plant.slave import QUASI_STATIC_PORTS

    ports = {
        "TricyclePlant": PLANT_PORTS,
        "TricyclePlantQuasiStatic": QUASI_STATIC_PORTS,
        "MotorControl": MOTOR_PORTS,
        "PathController": PATH_PORTS,
        "CurrentLimiter": AMP_PORTS,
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
    real_time: float | None = None,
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
        isolate: run the co-simulation in a child process (:mod:`wmr_cosim.engine.isolate`), so
            that an FMU that crashes or hangs cannot take this process down; it is reported
            as ``IsolatedRunError`` with the rows computed before.
        timeout: wall-clock limit of the run [s]; implies ``isolate``.
        fmu_dir: where the component FMUs are built and read (None: ``$WMR_COSIM_FMU_DIR``,
            else ``fmus/`` of the checkout).
        real_time: pace the co-simulation against the wall clock at this many simulated
            seconds per wall-clock second (1.0: real time; None: as fast as possible); a
            warning says when it falls behind. Fixed-step algorithms only.

    Returns:
        A :class:`SimulationResult`: the recorded rows and the scenario as run; its
        ``termination`` says when an FMU asked to end the run early.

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
        from wmr_cosim.robot.monolithic import run_monolithic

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
        sim = s.cosimulation(  # builds the editions of our components it needs first
            fmu_dir=fmu_dir,
            output_csv=Path(output_csv) if output_csv is not None else None,
            progress=progress,
            fmu_logging=fmu_logging,
            real_time=real_time,
        )
        try:
            with sim:
                if isolate or timeout is not None:
                    from wmr_cosim.engine.isolate import run_isolated

                    raw = run_isolated(sim, timeout=timeout)
                else:
                    raw = sim.run()
        except WmrCosimError as err:
            if err.result is not None and not isinstance(err.result, SimulationResult):
                err.result = SimulationResult(
                    err.result.data,
                    s,
                    units=err.result.units,
                    integer_names=tuple(err.result.integer_names),
                )
            raise
    return SimulationResult(
        raw.data,
        s,
        monolithic=monolithic,
        wall_time=_time.perf_counter() - started,
        units=raw.units,
        integer_names=tuple(raw.integer_names),
        termination=raw.termination,
    )
