"""The plan of a co-simulation: instances, connections, sources, recording, checked up front.

:func:`make_plan` reads every model description and validates the instances, parameters,
connections, sources, recorded names and the time grid, and orders the instances
(:mod:`wmr_cosim.engine.graph`). Nothing is extracted or instantiated. The plan lays out the
master's value array: slot 0 is time, then per instance its Real, Integer and Boolean reads.
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmr_cosim.engine import graph
from wmr_cosim.engine.model_description import (
    element_count,
    element_names,
    is_fmi3,
    read_model_description,
    resolve_interface,
    storage,
    unit_of,
    value_family,
)
from wmr_cosim.engine.solver_options import SolverSettings
from wmr_cosim.errors import AlgebraicLoopError, ConnectionSpecError, SetupError

# Relative tolerance for "an integer multiple of base_step".
GRID_TOLERANCE = 1e-9

# A source is any callable t -> float; wmr_cosim.engine.sources has the ones scenario files use.
SourceFn = Callable[[float], float]


@dataclass
class InstanceSpec:
    """One FMU instance in the co-simulation.

    ``parameters`` are applied during initialization: parameters and start values alike (any
    variable with causality parameter or input, or a non-constant one whose start value may be
    set; an FMI 3.0 array takes a list). ``step_multiple`` makes its communication step
    ``step_multiple * base_step``. ``interface`` is ``"co-simulation"`` or
    ``"model-exchange"`` (None: co-simulation where the FMU has it, else model exchange);
    ``solver`` integrates a model-exchange instance (None: the defaults of
    :class:`~wmr_cosim.engine.solver_options.SolverSettings`).
    """

    name: str
    fmu: Path
    step_multiple: int = 1
    parameters: dict[str, Any] = field(default_factory=dict)
    interface: str | None = None
    solver: SolverSettings | None = None

    def __post_init__(self) -> None:
        self.fmu = Path(self.fmu)


@dataclass
class Connection:
    """``source`` output ``"instance.variable"`` feeds ``target`` input ``"instance.variable"``."""

    source: str
    target: str

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


# A source is any callable t -> float; wmr_cosim.engine.sources has the ones scenario files use.
SourceFn = Callable[[float], float]


def is_number(value: Any) -> bool:
    """A real number (int or float), not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def grid_count(interval: float, base: float) -> int | None:
    """``interval / base`` if it is a positive integer within the tolerance, else None.

    Args:
        interval: a duration [s].
        base: the grid step [s].
    """
    ratio = interval / base
    count = round(ratio)
    if count < 1 or abs(ratio - count) > GRID_TOLERANCE * max(1.0, abs(ratio)):
        return None
    return count


@dataclass
class InputFeed:
    """What feeds one input: a connected output (by state slot) or a source."""

    var: Any  # fmpy ModelVariable of the input
    slot: int | None = None  # of its first element (an FMI 3.0 array fills `size` slots)
    source: SourceFn | None = None
    origin: str = ""  # "from plant.x" or "from source Step(...)", for messages
    size: int = 1  # elements


@dataclass
class InstancePlan:
    """One instance as planned: its model description and what it reads and is fed."""

    spec: InstanceSpec
    md: Any
    variables: dict[str, Any]
    feedthrough: dict[str, frozenset[str]]
    reads: dict[str, list[Any]] = field(
        default_factory=lambda: {"Real": [], "Integer": [], "Boolean": []}
    )
    inputs: dict[str, list[InputFeed]] = field(
        default_factory=lambda: {"Real": [], "Integer": [], "Boolean": []}
    )
    params_before_init: list[tuple[Any, Any]] = field(default_factory=list)
    params_in_init: list[tuple[Any, Any]] = field(default_factory=list)
    first_slot: int = 0
    # the first n_connected_real Real reads feed other instances' inputs; the rest are
    # only recorded and need reading only at recording steps (counted in elements)
    n_connected_real: int = 0
    interface: str = "co-simulation"  # or "model-exchange"
    fmi3: bool = False
    connected: frozenset[str] = frozenset()  # its outputs that feed other inputs

    @property
    def name(self) -> str:
        return self.spec.name

    def kind(self, v: Any) -> str:
        """The get/set family of one of this instance's variables (:func:`storage`)."""
        return storage(v, self.fmi3)

    @property
    def n_slots(self) -> int:
        """Slots of the value array this instance's reads fill."""
        return sum(element_count(v) for reads in self.reads.values() for v in reads)


@dataclass
class Plan:
    """Everything a run needs that can be known before any FMU is loaded."""

    instances: list[InstancePlan]
    order: list[str]
    n_steps: int
    record_every: int
    record_names: list[str]
    record_slots: np.ndarray
    n_slots: int
    # every connection as (source instance, output, target instance, input)
    edges: list[graph.Edge] = field(default_factory=list)
    # the algebraic loops a loop solver handles (allow_loops): per loop, the sorted
    # "instance.variable" names of its strongly connected part (graph.algebraic_loops)
    loops: list[list[str]] = field(default_factory=list)
    record_units: dict[str, str | None] = field(default_factory=dict)  # "time" included
    integer_names: list[str] = field(default_factory=list)  # Integer/Boolean/Enumeration

    @property
    def n_rows(self) -> int:
        """Rows a run records: the first, one every ``record_every`` steps, and the last."""
        return (
            self.n_steps // self.record_every + 1 + (1 if self.n_steps % self.record_every else 0)
        )


def make_plan(
    instances: Sequence[InstanceSpec],
    connections: Sequence[Connection],
    sources: Mapping[str, SourceFn],
    record: Sequence[str] | None,
    n_steps: int,
    record_every: int,
    allow_loops: bool = False,
) -> Plan:
    """Read and check the model descriptions, connections, sources and recorded names.

    Args:
        instances: the instances (names unique).
        connections: output -> input couplings.
        sources: ``"instance.input"`` -> callable ``t -> float``.
        record: ``"instance.variable"`` names to record (None: every output).
        n_steps: base steps of the run (:func:`check_time_grid`).
        record_every: base steps between two recorded rows.
        allow_loops: an algorithm solves algebraic loops (:mod:`wmr_cosim.engine.loops`):
            keep them in ``plan.loops`` instead of refusing them, and order the instances
            with the connections inside a loop left out (the solver iterates those).

    Raises:
        SetupError, ConnectionSpecError, AlgebraicLoopError, FMULoadError: what is wrong,
            naming the instance, variable or connection.
    """
    if not instances:
        raise SetupError("no instances given", field="instances")

    plans: dict[str, InstancePlan] = {}
    for spec in instances:
        _check_instance_spec(spec, plans, n_steps)
        md = read_model_description(spec.fmu, spec.name, spec.interface)
        interface = resolve_interface(md, spec.interface, spec.name, spec.fmu)
        _check_supported(spec, md, interface)
        plans[spec.name] = InstancePlan(
            spec=spec,
            md=md,
            variables={v.name: v for v in md.modelVariables},
            feedthrough=graph.output_dependencies(md),
            interface=interface,
            fmi3=is_fmi3(md),
        )
    for ip in plans.values():
        _plan_parameters(ip)

    # Connections and sources: resolve, type-check, and collect what each instance reads.
    fed: dict[str, str] = {}
    edges: list[graph.Edge] = []
    pending_feeds: list[tuple[InstancePlan, Any, tuple[InstancePlan, Any] | None, Any]] = []
    for conn in connections:
        what = f"connection '{conn}'"
        src_ip, src = _resolve(plans, conn.source, what)
        dst_ip, dst = _resolve(plans, conn.target, what)
        _check_connection(what, conn, src, dst)
        _mark_fed(fed, conn.target, what)
        edges.append((src_ip.name, src.name, dst_ip.name, dst.name))
        pending_feeds.append((dst_ip, dst, (src_ip, src), None))
    for target, source in sources.items():
        what = f"source for '{target}'"
        dst_ip, dst = _resolve(plans, target, what)
        if dst.causality != "input":
            raise ConnectionSpecError(
                f"{what}: '{target}' has causality {dst.causality}; a source feeds an input"
            )
        if dst_ip.kind(dst) != "Real" or element_count(dst) != 1:
            raise ConnectionSpecError(
                f"{what}: '{target}' is {dst.type}{_shape_text(dst)}; sources feed scalar "
                "Real (FMI 2.0) or Float64 (FMI 3.0) inputs only"
            )
        if not callable(source):
            raise ConnectionSpecError(f"{what}: expected a callable t -> float, got {source!r}")
        _mark_fed(fed, target, what)
        pending_feeds.append((dst_ip, dst, None, source))

    feedthrough = {n: ip.feedthrough for n, ip in plans.items()}
    loop = graph.find_algebraic_loop(edges, feedthrough)
    loops: list[list[str]] = []
    names = [spec.name for spec in instances]
    if loop is not None and allow_loops:
        loops = graph.algebraic_loops(edges, feedthrough)
        order = graph.execution_order_with_loops(names, edges, feedthrough, loops)
    elif loop is not None:
        names = sorted({v.split(".", 1)[0] for v in loop})
        raise AlgebraicLoopError(
            "algebraic loop through direct feedthrough: "
            + " -> ".join(loop + loop[:1])
            + f" (instances {', '.join(names)}); each value on it is needed to compute "
            "itself at the same time. Break it with an instance that has no direct "
            "feedthrough, or a delay",
            loop=loop,
        )
    else:
        order = graph.execution_order(names, edges, feedthrough)

    # Recorded variables.
    if record is None:
        recorded = [
            (ip, v)
            for ip in plans.values()
            for v in ip.md.modelVariables
            if v.causality == "output" and value_family(v) in ("float", "integer", "Boolean")
        ]
    else:
        recorded = []
        seen: set[str] = set()
        for name in record:
            if name == "time":
                continue  # always recorded
            if name in seen:
                raise ConnectionSpecError(f"record: '{name}' is listed twice")
            seen.add(name)
            ip, v = _resolve(plans, name, "record")
            if value_family(v) not in ("float", "integer", "Boolean"):
                raise ConnectionSpecError(
                    f"record: '{name}' is a {v.type}; only numbers and Booleans can be recorded"
                )
            recorded.append((ip, v))

    # What each instance reads after a step: recorded variables and connected outputs.
    for ip, v in recorded:
        _add_read(ip, v)
    for _dst_ip, _dst, src, _source in pending_feeds:
        if src is not None:
            _add_read(*src)
    # Connected outputs first (stable order), so that on steps without a recorded row an
    # instance's read is one shorter fmi2GetReal of that prefix.
    connected = {(src[0].name, src[1].name) for _d, _v, src, _s in pending_feeds if src is not None}
    for ip in plans.values():
        for reads in ip.reads.values():  # (the other types too: an instance may read those
            reads.sort(key=lambda v, ip=ip: (ip.name, v.name) not in connected)  # prefixes)
        real = ip.reads["Real"]
        ip.n_connected_real = sum(element_count(v) for v in real if (ip.name, v.name) in connected)
        ip.connected = frozenset(name for inst, name in connected if inst == ip.name)

    # State layout: slot 0 is time, then per instance its Real, Integer, Boolean (and for
    # FMI 3.0 the other types') reads, one slot per element.
    slots: dict[tuple[str, str], int] = {}
    next_slot = 1
    for ip in plans.values():
        ip.first_slot = next_slot
        for kind in ip.reads:
            for v in ip.reads[kind]:
                slots[(ip.name, v.name)] = next_slot
                next_slot += element_count(v)
    for dst_ip, dst, src, source in pending_feeds:
        if src is not None:
            src_ip, src_var = src
            feed = InputFeed(
                dst,
                slot=slots[(src_ip.name, src_var.name)],
                origin=f"from {src_ip.name}.{src_var.name}",
                size=element_count(dst),
            )
        else:
            feed = InputFeed(dst, source=source, origin=f"from source {source!r}")
        dst_ip.inputs.setdefault(dst_ip.kind(dst), []).append(feed)

    record_names = []
    record_slots = [0]
    for ip, v in recorded:
        first = slots[(ip.name, v.name)]
        for k, element in enumerate(element_names(v)):
            record_names.append(f"{ip.name}.{element}")
            record_slots.append(first + k)

    return Plan(
        instances=list(plans.values()),
        order=order,
        n_steps=n_steps,
        record_every=record_every,
        record_names=record_names,
        record_slots=np.array(record_slots, dtype=np.intp),
        n_slots=next_slot,
        edges=edges,
        loops=loops,
        record_units={
            "time": "s",
            **{f"{ip.name}.{v.name}": unit_of(v) for ip, v in recorded},
        },
        integer_names=[f"{ip.name}.{v.name}" for ip, v in recorded if v.type != "Real"],
    )


def check_time_grid(
    start_time: float, stop_time: float, base_step: float, record_interval: float | None
) -> tuple[int, int]:
    """The number of base steps of a run and of base steps between two recorded rows.

    Args:
        start_time: t0 [s].
        stop_time: end [s], an integer number of ``base_step`` after t0.
        base_step: the base communication step [s].
        record_interval: recording interval [s], a multiple of ``base_step`` (None: every step).

    Raises:
        SetupError: naming the argument that is not finite, not positive or off the grid.
    """
    given = {"start_time": start_time, "stop_time": stop_time, "base_step": base_step}
    for name, value in given.items():
        if not is_number(value) or not abs(value) <= sys.float_info.max:  # finite
            raise SetupError(f"expected a finite number, got {value!r}", field=name)
    if base_step <= 0:
        raise SetupError(f"must be positive, got {base_step!r}", field="base_step")
    if stop_time <= start_time:
        raise SetupError(
            f"must be after start_time {start_time!r}, got {stop_time!r}",
            field="stop_time",
        )
    n_steps = grid_count(stop_time - start_time, base_step)
    if n_steps is None:
        raise SetupError(
            f"stop_time - start_time = {stop_time - start_time!r} is not an integer "
            f"multiple of base_step {base_step!r}",
            field="stop_time",
        )
    if record_interval is None:
        return n_steps, 1
    if not is_number(record_interval) or not record_interval > 0:
        raise SetupError(
            f"expected a positive number, got {record_interval!r}", field="record_interval"
        )
    every = grid_count(record_interval, base_step)
    if every is None:
        raise SetupError(
            f"{record_interval!r} is not an integer multiple of base_step {base_step!r}",
            field="record_interval",
        )
    return n_steps, every


def _check_instance_spec(spec: InstanceSpec, seen: Mapping[str, Any], n_steps: int) -> None:
    where = f"instance '{spec.name}'"
    if not isinstance(spec.name, str) or not spec.name or "." in spec.name:
        raise SetupError(
            f"instance names must be non-empty and contain no '.', got {spec.name!r}",
            field="instances",
        )
    if spec.name in seen:
        raise SetupError(f"two instances are named '{spec.name}'", field="instances")
    m = spec.step_multiple
    if isinstance(m, bool) or not isinstance(m, int) or m < 1:
        raise SetupError(
            f"step_multiple must be a positive integer, got {m!r}",
            field=f"{where}.step_multiple",
        )
    if n_steps % m:
        raise SetupError(
            f"step_multiple {m} does not divide the {n_steps} base steps of the run, so its "
            "last step would end after stop_time",
            field=f"{where}.step_multiple",
        )


def _unknown_variable(ip: InstancePlan, var: str) -> str:
    close = difflib.get_close_matches(var, list(ip.variables), n=3)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return f"instance '{ip.name}' ({ip.spec.fmu.name}) has no variable '{var}'{hint}"


def _resolve(plans: Mapping[str, InstancePlan], name: str, what: str) -> tuple[InstancePlan, Any]:
    if not isinstance(name, str) or "." not in name:
        raise ConnectionSpecError(f"{what}: expected 'instance.variable', got {name!r}")
    inst, var = name.split(".", 1)
    if inst not in plans:
        raise ConnectionSpecError(
            f"{what}: unknown instance '{inst}'; instances: {', '.join(plans)}"
        )
    ip = plans[inst]
    if var not in ip.variables:
        raise ConnectionSpecError(f"{what}: {_unknown_variable(ip, var)}")
    return ip, ip.variables[var]


def _check_connection(what: str, conn: Connection, src: Any, dst: Any) -> None:
    if src.causality != "output":
        raise ConnectionSpecError(
            f"{what}: source '{conn.source}' has causality {src.causality}; it must be an output"
        )
    if dst.causality != "input":
        raise ConnectionSpecError(
            f"{what}: target '{conn.target}' has causality {dst.causality}; it must be an input"
        )
    if value_family(src) != value_family(dst):
        raise ConnectionSpecError(
            f"{what}: type mismatch, '{conn.source}' is {src.type} but '{conn.target}' is "
            f"{dst.type}"
        )
    if value_family(src) not in ("float", "integer", "Boolean"):
        raise ConnectionSpecError(f"{what}: {src.type} connections are not supported")
    if tuple(getattr(src, "shape", ()) or ()) != tuple(getattr(dst, "shape", ()) or ()):
        raise ConnectionSpecError(
            f"{what}: shape mismatch, '{conn.source}' is {src.type}{_shape_text(src)} but "
            f"'{conn.target}' is {dst.type}{_shape_text(dst)}; arrays connect whole, with the "
            "same shape"
        )
    src_unit, dst_unit = unit_of(src), unit_of(dst)
    if src_unit and dst_unit and src_unit != dst_unit:
        raise ConnectionSpecError(
            f"{what}: unit mismatch, '{conn.source}' is in {src_unit} but '{conn.target}' "
            f"expects {dst_unit}"
        )


def _mark_fed(fed: dict[str, str], target: str, what: str) -> None:
    if target in fed:
        raise ConnectionSpecError(
            f"{what}: input '{target}' is already fed by {fed[target]}; an input takes one feed"
        )
    fed[target] = what


def _shape_text(v: Any) -> str:
    shape = tuple(getattr(v, "shape", ()) or ())
    return f"[{','.join(str(n) for n in shape)}]" if shape else ""


def _check_supported(spec: InstanceSpec, md: Any, interface: str) -> None:
    """Refuse, naming the instance, what the master does not run: clocks, Binary ports."""
    where = f"instance '{spec.name}' ({spec.fmu.name})"
    clocks = [v.name for v in md.modelVariables if v.type == "Clock"]
    if clocks:
        raise SetupError(
            f"{where} has clocks ({', '.join(clocks[:3])}); the master runs neither clocked "
            "partitions, event mode nor scheduled execution",
            field=f"instances.{spec.name}",
        )
    if spec.solver is not None:
        if interface != "model-exchange":
            raise SetupError(
                f"{where} runs as {interface}; solver settings apply to model exchange only",
                field=f"instances.{spec.name}.solver",
            )
        for name, problem in spec.solver.problems():
            raise SetupError(problem, field=f"instances.{spec.name}.solver.{name}")


def _add_read(ip: InstancePlan, v: Any) -> None:
    reads = ip.reads.setdefault(ip.kind(v), [])
    if all(r is not v for r in reads):
        reads.append(v)


def _plan_parameters(ip: InstancePlan) -> None:
    for name, value in ip.spec.parameters.items():
        where = f"{ip.name}.{name}"
        if name not in ip.variables:
            raise SetupError(_unknown_variable(ip, name), field=f"parameter {where}")
        v = ip.variables[name]
        if v.variability == "constant":
            raise SetupError("is a constant and cannot be set", field=f"parameter {where}")
        if v.causality in ("calculatedParameter", "independent") or (
            v.causality not in ("parameter", "input") and v.initial not in ("exact", "approx")
        ):
            raise SetupError(
                f"has causality {v.causality} and initial {v.initial}: the FMU computes it, "
                "so it cannot be set",
                field=f"parameter {where}",
            )
        kind = ip.kind(v)
        count = element_count(v)
        if getattr(v, "shape", None):
            if not isinstance(value, list | tuple) or len(value) != count:
                raise SetupError(
                    f"is an array {v.type}{_shape_text(v)}, expected a list of {count} values "
                    f"(row-major), got {value!r}",
                    field=f"parameter {where}",
                )
            elements = list(value)
        else:
            elements = [value]
        for element in elements:
            if not _value_fits(kind, element):
                raise SetupError(
                    f"is {v.type}, expected {_EXPECTED.get(kind, f'a value of type {v.type}')}, "
                    f"got {element!r}",
                    field=f"parameter {where}",
                )
            _check_bounds(ip, v, element, where)
        # FMI 2.0 allows "approx" start values only before initialization mode.
        target = ip.params_before_init if v.initial == "approx" else ip.params_in_init
        target.append((v, value))


# The C integer types of FMI 2.0 and 3.0: (lowest, highest) value.
_INTEGER_RANGES = {
    "Integer": (-(2**31), 2**31 - 1),  # fmi2Integer is a C int
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}
_EXPECTED = {
    "Real": "a finite number",
    "Float32": "a finite number",
    "Integer": "a 32-bit integer",
    "Boolean": "true or false",
    "String": "a string",
    **{
        kind: f"an integer in [{low}, {high}]"
        for kind, (low, high) in _INTEGER_RANGES.items()
        if kind != "Integer"
    },
}


def _value_fits(kind: str, value: Any) -> bool:
    """``value`` can be set through the get/set family ``kind``."""
    if kind in ("Real", "Float32"):
        return is_number(value) and abs(value) <= sys.float_info.max  # finite
    if kind in _INTEGER_RANGES:
        low, high = _INTEGER_RANGES[kind]
        return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high
    if kind == "Boolean":
        return isinstance(value, bool)
    if kind == "String":
        return isinstance(value, str)
    return False


def _check_bounds(ip: InstancePlan, v: Any, value: Any, where: str) -> None:
    """Refuse a number outside the min/max the model description declares for ``v``."""
    if not is_number(value):
        return
    for bound in ("min", "max"):
        text = getattr(v, bound, None)
        if text is None and v.declaredType is not None:
            text = getattr(v.declaredType, bound, None)
        try:
            limit = float(text)
        except (TypeError, ValueError):  # absent, or malformed: nothing to check against
            continue
        if value < limit if bound == "min" else value > limit:
            side = "below its minimum" if bound == "min" else "above its maximum"
            raise SetupError(
                f"{value!r} is {side} {text} (declared in {ip.spec.fmu.name})",
                field=f"parameter {where}",
            )
