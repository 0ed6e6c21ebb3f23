"""The co-simulation master: runs FMI 2.0 co-simulation FMUs connected output -> input.

It knows nothing about the models it runs. A run goes:

1. :meth:`CoSimulation.check` reads every model description and validates the instances,
   parameters, connections, sources, recorded names and the time grid, and orders the
   instances (:mod:`wmr_cosim.graph`). Nothing is extracted or instantiated.
2. :meth:`CoSimulation.run` extracts each FMU into one temporary folder (always removed;
   :func:`wmr_cosim.archive.safe_extract` refuses escaping entries, links and zip bombs),
   instantiates all, calls ``fmi2SetupExperiment(t0)`` (no stop time: the FMU's own
   ``t + h`` may land a rounding error past it), sets start values of variables with
   ``initial="approx"``, ``fmi2EnterInitializationMode``, sets the other parameters and start
   values, ``fmi2ExitInitializationMode``; then reads every instance's outputs and, in
   execution order, sets each instance's inputs (connected outputs, sources at ``t0``) and
   reads its outputs again. That state is the first recorded row.
3. Macro step ``n`` covers ``[t_n, t_n+1]`` with ``t_n = t0 + n * base_step`` (an integer step
   count, so the grid does not drift). An instance with ``step_multiple = m`` is stepped when
   ``n % m == 0`` with ``doStep(t_n, m * base_step)``; between its communication points its
   inputs are not set and its outputs keep the values read at its last one.

   * Gauss-Seidel: instances in execution order each set inputs from the current values
     (instances earlier in the order have already stepped, so theirs are at ``t_n+m``), step,
     and read outputs.
   * Jacobi: all due instances set inputs from the values held at ``t_n``, then all step, then
     all outputs are read.

   Sources are sampled at ``t_n`` and held over the step. A row is recorded every
   ``record_interval`` and at the last step; it holds the latest values read.

Status handling: ``fmi2Warning`` is logged and the run goes on. ``fmi2Discard`` from
``fmi2DoStep`` stops the run with :class:`FMUError` (there is no retry with a smaller step).
``fmi2Error`` and ``fmi2Fatal`` stop the run with :class:`FMUError` naming the instance, the
time, the call and the FMU's last log messages; that instance is never called again (not even
``fmi2Terminate`` or ``fmi2FreeInstance``: a pythonfmu instance crashes the process on a call
after a fatal status), the others are terminated and freed. A NaN or infinite value is never
passed to an FMU input: :class:`NonFiniteValueError` (an :class:`FMUError`) names the input,
where its value came from and the time. After any failure the rows recorded so far are on the
exception as ``err.result`` and in ``output_csv``.

The inner loop calls the FMU's functions that fmpy loaded (``FMU2Slave._functions``) through
cffi function pointers of the same addresses (a call costs 0.2-0.5 us less than through
ctypes, see docs/performance.md), with preallocated value-reference arrays and buffers,
batching all Real inputs (and all Real outputs) of an instance in one call; the output
buffers are views into one NumPy array, from which a row is recorded with one ``memmove`` (or
one ``numpy.take`` if the recorded columns are not the first slots of that array in order).
The instances due at each step come from a schedule precomputed over the common period of
their step multiples.
"""

from __future__ import annotations

import ctypes
import difflib
import importlib
import itertools
import logging
import math
import os
import shutil
import sys
import tempfile
import time as _time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2Boolean,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2False,
    fmi2Integer,
    fmi2Real,
    fmi2String,
    fmi2True,
    fmi2ValueReference,
)

from wmr_cosim import graph, module_clash
from wmr_cosim.archive import ArchiveError, UnsafeArchiveError, check_archive, safe_extract
from wmr_cosim.errors import (
    AlgebraicLoopError,
    ConnectionSpecError,
    FMUError,
    FMULoadError,
    NonFiniteValueError,
    ScenarioError,
    WmrCosimError,
)
from wmr_cosim.extraction_paths import check_host_path, extraction_folder
from wmr_cosim.results import Recorder, Result, ResultsWriteError, RowWriter

__all__ = [
    "ALGORITHMS",
    "FMU_LOGGING",
    "CoSimulation",
    "Connection",
    "InstanceSpec",
    "guard_pythonfmu_module",
    "read_checked_model_description",
]

log = logging.getLogger(__name__)
fmu_log = logging.getLogger("wmr_cosim.fmu")

ALGORITHMS = ("gauss-seidel", "jacobi")
FMU_LOGGING = ("off", "error", "warning", "info", "debug")

_STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")
_OK, _WARNING, _DISCARD, _ERROR = 0, 1, 2, 3
# Python logging level for each FMI status (OK messages become INFO or DEBUG, see fmu_logging).
_STATUS_LEVELS = (
    logging.INFO,
    logging.WARNING,
    logging.WARNING,
    logging.ERROR,
    logging.CRITICAL,
    logging.INFO,
)
# Lowest FMI status forwarded to Python logging for each fmu_logging setting.
_FORWARD_FROM = {"error": _ERROR, "warning": _WARNING, "info": _OK, "debug": _OK}
# Relative tolerance for "an integer multiple of base_step".
_GRID_TOL = 1e-9
_PROGRESS_PERIOD = 0.1  # s of wall time between progress-bar updates
_FLUSH_PERIOD = 1.0  # s of wall time between CSV flushes (the promise is at most 2 s)
_LOG_LINES = 5  # FMU log messages quoted in an FMUError
_MAX_SCHEDULE = 10_000  # longest common period of the step multiples given a per-phase list


@dataclass
class InstanceSpec:
    """One FMU instance in the co-simulation.

    ``parameters`` are applied during initialization: parameters and start values alike (any
    variable with causality parameter or input, or a non-constant one whose start value may be
    set). ``step_multiple`` makes its communication step ``step_multiple * base_step``.
    """

    name: str
    fmu: Path
    step_multiple: int = 1
    parameters: dict[str, float | int | bool | str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.fmu = Path(self.fmu)


@dataclass
class Connection:
    """``source`` output ``"instance.variable"`` feeds ``target`` input ``"instance.variable"``."""

    source: str
    target: str

    def __str__(self) -> str:
        return f"{self.source} -> {self.target}"


# A source is any callable t -> float; wmr_cosim.sources has the ones scenario files use.
SourceFn = Callable[[float], float]


def _status_label(status: int) -> str:
    if 0 <= status < len(_STATUS_LABELS):
        return _STATUS_LABELS[status]
    return f"illegal status {status}"


def _fmt_time(t: float) -> str:
    return f"{t:.12g}"


def _unit(mv: Any) -> str | None:
    if mv.unit:
        return mv.unit
    if mv.declaredType is not None and mv.declaredType.unit:
        return mv.declaredType.unit
    return None


def _storage(mv: Any) -> str:
    """Which FMI get/set family a variable uses."""
    return "Integer" if mv.type == "Enumeration" else mv.type


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _grid_count(interval: float, base: float) -> int | None:
    """``interval / base`` if it is a positive integer within the tolerance, else None."""
    ratio = interval / base
    count = round(ratio)
    if count < 1 or abs(ratio - count) > _GRID_TOL * max(1.0, abs(ratio)):
        return None
    return count


# --------------------------------------------------------------------------------------------
# The plan: everything check() derives from the specs and model descriptions.


@dataclass
class _InputFeed:
    """What feeds one input: a connected output (by state slot) or a source."""

    var: Any  # fmpy ModelVariable of the input
    slot: int | None = None
    source: SourceFn | None = None
    origin: str = ""  # "from plant.x" or "from source Step(...)", for messages


@dataclass
class _InstancePlan:
    spec: InstanceSpec
    md: Any
    variables: dict[str, Any]
    feedthrough: dict[str, frozenset[str]]
    reads: dict[str, list[Any]] = field(
        default_factory=lambda: {"Real": [], "Integer": [], "Boolean": []}
    )
    inputs: dict[str, list[_InputFeed]] = field(
        default_factory=lambda: {"Real": [], "Integer": [], "Boolean": []}
    )
    params_before_init: list[tuple[Any, Any]] = field(default_factory=list)
    params_in_init: list[tuple[Any, Any]] = field(default_factory=list)
    first_slot: int = 0
    # the first n_connected_real Real reads feed other instances' inputs; the rest are
    # only recorded and need reading only at recording steps
    n_connected_real: int = 0
    # pythonfmu FMUs: the modules the FMU imports into the process -> digest of their code
    modules: dict[str, str] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.spec.name


@dataclass
class _Plan:
    instances: list[_InstancePlan]
    order: list[str]
    n_steps: int
    record_every: int
    record_names: list[str]
    record_slots: np.ndarray
    n_slots: int

    @property
    def n_rows(self) -> int:
        return (
            self.n_steps // self.record_every + 1 + (1 if self.n_steps % self.record_every else 0)
        )


def read_checked_model_description(path: Path) -> tuple[set[str], Any]:
    """(entry names, model description) of an FMU, after the archive checks.

    The one way an FMU's archive is opened before a run (the master, ``compare --swap``,
    sweeps, the SSP loader): escaping entries, links and zip bombs are refused
    (:func:`wmr_cosim.archive.check_archive`) before fmpy reads it, and every failure,
    a file that is not a ZIP included, is an :class:`FMULoadError` naming the path.
    """
    try:
        names = {info.filename for info in check_archive(path)}
        md = fmpy.read_model_description(str(path), validate=False)
    except UnsafeArchiveError as exc:
        raise FMULoadError(exc.reason, path=path) from exc
    except ArchiveError as exc:
        raise FMULoadError(f"cannot read the FMU: {exc.reason}", path=path) from exc
    except Exception as exc:
        raise FMULoadError(f"cannot read the FMU: {exc}", path=path) from exc
    return names, md


def _is_pythonfmu(md: Any) -> bool:
    return str(md.generationTool or "").startswith("PythonFMU")


def _other_platform_binary(name: str) -> bool:
    """An FMU entry the run never loads: a binary for another platform (not extracted)."""
    parts = name.split("/")
    return len(parts) > 2 and parts[0] == "binaries" and parts[1] != fmpy.platform


# Model descriptions read in this process, keyed by (path, mtime, size), oldest first: a
# sweep's runs or repeated runs in one session parse each FMU's XML once.
_MD_CACHE: dict[tuple[Path, int, int], Any] = {}
_MODULES_CACHE: dict[tuple[Path, int, int], dict[str, str]] = {}
_MD_CACHE_SIZE = 64


# --------------------------------------------------------------------------------------------
# Runtime: one loaded FMU instance with its preallocated buffers.


def _raw_function(fmu: FMU2Slave, name: str) -> Callable[..., int]:
    """fmpy's ctypes function pointer for ``name`` (returns the status, never raises).

    fmpy's methods of the same name wrap it in Python code that raises on error statuses;
    the raw pointer is ~30 % cheaper per call and lets the master inspect the status itself.
    """
    functions = getattr(fmu, "_functions", None)
    if functions and name in functions:
        return functions[name]
    method = getattr(fmu, name)

    def call(*args: Any) -> int:
        try:
            return method(*args)
        except Exception as exc:  # fmpy raises FMICallException with .status on >= discard
            return getattr(exc, "status", _ERROR)

    return call


# C signatures of the three calls of the inner loop (fmi2Status is an int-sized enum).
_HOT_SIGNATURES = {
    "fmi2SetReal": "int (*)(void *, const unsigned int *, size_t, const double *)",
    "fmi2DoStep": "int (*)(void *, double, double, int)",
    "fmi2GetReal": "int (*)(void *, const unsigned int *, size_t, double *)",
}


_FFI: Any = None  # cffi.FFI(), made on first use (creating it costs 20 ms of start-up)


def _ffi() -> Any:
    """The cffi instance, or None if cffi is missing (the ctypes calls work, only slower)."""
    global _FFI
    if _FFI is None:
        try:
            import cffi
        except ImportError:
            return None
        _FFI = cffi.FFI()
    return _FFI


def _hot_function(fn: Any, name: str) -> Any:
    """A cffi pointer to the same C function as fmpy's ctypes pointer ``fn``, or None.

    None when cffi is missing or ``fn`` is not a plain ctypes function pointer (then the
    caller keeps the ctypes call and its buffers).
    """
    ffi = _ffi()
    if ffi is None or not isinstance(fn, ctypes._CFuncPtr):
        return None
    address = ctypes.cast(fn, ctypes.c_void_p).value
    return ffi.cast(_HOT_SIGNATURES[name], address) if address else None


@dataclass
class _LogSink:
    name: str
    messages: deque[str]
    forward_from: int
    ok_level: int


# fmpy's logger proxy keeps ONE Python callback per process (the last one registered), so a
# closure per instance would receive every instance's messages. Instead all instances share one
# callback that dispatches on componentEnvironment, a per-instance id.
_LOG_SINKS: dict[int, _LogSink] = {}
_sink_ids = itertools.count(1)


def _dispatch_log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    # Called from C: an exception here could not propagate, so none may escape.
    try:
        sink = _LOG_SINKS.get(env or 0)
        text = message.decode("utf-8", "replace") if message else ""
        text = " ".join(text.split())  # pythonfmu puts the exception on a line of its own
        label = _status_label(status)
        if sink is None:  # an instance of a finished run, or not ours
            name = instance.decode("utf-8", "replace") if instance else "?"
            fmu_log.info("%s [%s] %s", name, label, text)
            return
        sink.messages.append(f"[{label}] {text}")
        if status >= sink.forward_from:
            level = sink.ok_level if status == _OK else _STATUS_LEVELS[min(status, 5)]
            cat = category.decode("utf-8", "replace") if category else "-"
            fmu_log.log(level, "%s [%s, %s] %s", sink.name, label, cat, text)
    except Exception:
        pass


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)


def guard_pythonfmu_module(md: Any, unzipdir: str | Path) -> None:
    """Call before each ``fmi2Instantiate`` of an FMU extracted to ``unzipdir`` (any host).

    For a pythonfmu FMU it gives the script module one more reference (else a no-op).

    pythonfmu 0.7.0's ``fmi2Instantiate`` (``findClass``) calls ``Py_DECREF`` on the module's
    ``__dict__``, a reference it borrowed from ``PyModule_GetDict``. A script that only
    re-exports its slave class from another module holds almost no other references to that
    dict, so the first instantiation frees it and the next one (or a later garbage collection)
    crashes the process. The module is imported here first (pythonfmu would import it into this
    interpreter anyway) and its dict gets one extra reference per instantiation. With a fixed
    pythonfmu the extra references leak, which is harmless: modules live until exit anyway.
    """
    if not _is_pythonfmu(md):
        return
    resources = str(Path(unzipdir) / "resources")
    try:
        name = Path(resources, "slavemodule.txt").read_text().strip()
        if name not in sys.modules:
            sys.path.insert(0, resources)
            try:
                importlib.import_module(name)
            finally:
                sys.path.remove(resources)
        module_dict = sys.modules[name].__dict__
    except Exception as exc:  # pythonfmu will report the problem when it imports the module
        log.debug("pythonfmu module guard skipped for %s: %s", unzipdir, exc)
        return
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(module_dict))


class _Slave:
    """A running instance: the FMU, its raw functions, buffers, lifecycle and log messages."""

    def __init__(self, plan: _InstancePlan, base_step: float):
        self.plan = plan
        self.name = plan.name
        self.step_multiple = plan.spec.step_multiple
        self.step_size = plan.spec.step_multiple * base_step
        self.messages: deque[str] = deque(maxlen=50)
        self.lifecycle = "new"  # -> instantiated -> initializing -> initialized -> terminated
        self.failed = False  # an error/fatal status: never call this instance again
        self.freed = False
        self.fmu: FMU2Slave | None = None
        self.logging_on = True
        self.component: int | None = None
        self.fn: dict[str, Callable[..., int]] = {}
        self.sink_id = 0
        self.warnings: dict[str, int] = {}  # FMI call -> number of fmi2Warning statuses

    # -- loading ---------------------------------------------------------------------------

    def load(self, unzipdir: Path, fmu_logging: str) -> None:
        md = self.plan.md
        cwd = os.getcwd()
        try:
            self.fmu = FMU2Slave(
                guid=md.guid,
                unzipDirectory=str(unzipdir),
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=self.name,
            )
        except Exception as exc:
            raise FMULoadError(
                f"cannot load the shared library for instance '{self.name}': {exc}",
                path=self.plan.spec.fmu,
            ) from exc
        finally:
            # fmpy changes into binaries/<platform> to load the library and does not change
            # back if that fails; the folder is removed after the run, and the process would
            # be left in a deleted working directory.
            os.chdir(cwd)
        for name in (
            "fmi2SetupExperiment",
            "fmi2EnterInitializationMode",
            "fmi2ExitInitializationMode",
            "fmi2Terminate",
            "fmi2DoStep",
            "fmi2SetReal",
            "fmi2GetReal",
            "fmi2SetInteger",
            "fmi2GetInteger",
            "fmi2SetBoolean",
            "fmi2GetBoolean",
            "fmi2SetString",
        ):
            self.fn[name] = _raw_function(self.fmu, name)
        self.logging_on = fmu_logging != "off"
        self.callbacks = self._make_callbacks(fmu_logging)
        guard_pythonfmu_module(md, unzipdir)
        try:
            self.fmu.instantiate(callbacks=self.callbacks, loggingOn=self.logging_on)
        except Exception as exc:
            # fmi2Instantiate returned NULL: there is no instance to call or free.
            self.failed = True
            raise self.error(
                "fmi2Instantiate returned no instance", "fmi2Instantiate", 0.0
            ) from exc
        self.component = self.fmu.component
        self.lifecycle = "instantiated"

    def _make_callbacks(self, fmu_logging: str) -> fmi2CallbackFunctions:
        self.sink_id = next(_sink_ids)
        _LOG_SINKS[self.sink_id] = _LogSink(
            self.name,
            self.messages,
            _FORWARD_FROM.get(fmu_logging, len(_STATUS_LABELS)),
            logging.DEBUG if fmu_logging == "debug" else logging.INFO,
        )
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = _LOGGER
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        callbacks.componentEnvironment = self.sink_id
        try:
            # fmpy's native proxy formats the printf-style message; ctypes cannot do varargs.
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))
        except Exception as exc:  # then messages arrive unformatted, which is still useful
            log.debug("fmpy logger proxy unavailable (%s); FMU messages arrive unformatted", exc)
        return callbacks

    # -- buffers ---------------------------------------------------------------------------

    def allocate(self, state: np.ndarray, state_c: Any) -> None:
        """Create value-reference arrays and buffers; output buffers are views into ``state``."""
        plan = self.plan
        self.state_c = state_c
        slot = plan.first_slot
        reads = plan.reads
        n = len(reads["Real"])
        self.out_real_n = n
        self.out_real_vr = (fmi2ValueReference * n)(*(v.valueReference for v in reads["Real"]))
        self.out_real_buf = (fmi2Real * n).from_buffer(state, 8 * slot)
        k = plan.n_connected_real
        self.conn_real_n = k
        self.conn_real_vr = (fmi2ValueReference * k)(*(v.valueReference for v in reads["Real"][:k]))
        slot += n
        self.out_generic = []
        for kind, ctype in (("Integer", fmi2Integer), ("Boolean", fmi2Boolean)):
            k = len(reads[kind])
            if k:
                vr = (fmi2ValueReference * k)(*(v.valueReference for v in reads[kind]))
                buf = (ctype * k)()
                self.out_generic.append(
                    (kind, vr, k, buf, np.frombuffer(buf, dtype=np.int32), state[slot : slot + k])
                )
                slot += k

        feeds = plan.inputs["Real"]
        n = len(feeds)
        self.in_real_n = n
        self.in_real_vr = (fmi2ValueReference * n)(*(f.var.valueReference for f in feeds))
        self.in_real_buf = (fmi2Real * n)()
        self.in_real_copies = tuple((j, f.slot) for j, f in enumerate(feeds) if f.slot is not None)
        self.in_real_sources = tuple(
            (j, f.source) for j, f in enumerate(feeds) if f.source is not None
        )
        self.in_real_desc = [f"{self.name}.{f.var.name} ({f.origin})" for f in feeds]
        self.in_generic = []
        for kind, ctype in (("Integer", fmi2Integer), ("Boolean", fmi2Boolean)):
            feeds = plan.inputs[kind]
            if feeds:
                vr = (fmi2ValueReference * len(feeds))(*(f.var.valueReference for f in feeds))
                buf = (ctype * len(feeds))()
                copies = tuple((j, f.slot) for j, f in enumerate(feeds))
                self.in_generic.append((kind, vr, len(feeds), buf, copies))
        self._prepare_hot_calls()

    def _prepare_hot_calls(self) -> None:
        """The inner loop's three calls and their arguments, through cffi where possible.

        The cffi pointers address the same memory as the ctypes arrays above (which stay
        alive with this object), so both views always agree.
        """
        names = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
        hot = [_hot_function(self.fn[name], name) for name in names]
        if any(f is None for f in hot):
            self.hot_fn = tuple(self.fn[name] for name in names)
            self.hot_component: Any = self.component
            self.hot_in_vr: Any = self.in_real_vr
            self.hot_in_buf: Any = self.in_real_buf
            self.hot_out_vr: Any = self.out_real_vr
            self.hot_out_buf: Any = self.out_real_buf
            self.hot_conn_vr: Any = self.conn_real_vr
            return

        ffi = _ffi()

        def pointer(ctype: str, array: Any) -> Any:
            return ffi.cast(ctype, ctypes.addressof(array))

        self.hot_fn = tuple(hot)
        self.hot_component = ffi.cast("void *", self.component)
        self.hot_in_vr = pointer("unsigned int *", self.in_real_vr)
        self.hot_in_buf = pointer("double *", self.in_real_buf)
        self.hot_out_vr = pointer("unsigned int *", self.out_real_vr)
        self.hot_out_buf = pointer("double *", self.out_real_buf)
        self.hot_conn_vr = pointer("unsigned int *", self.conn_real_vr)

    def fast_record(self) -> tuple[Any, ...]:
        """The fields the inner loop unpacks (tuple unpacking beats attribute access)."""
        set_real, do_step, get_real = self.hot_fn
        return (
            self,
            self.step_multiple,
            self.hot_component,
            set_real,
            self.hot_in_vr,
            self.in_real_n,
            self.hot_in_buf,
            self.in_real_copies,
            self.in_real_sources,
            do_step,
            self.step_size,
            get_real,
            self.hot_out_vr,
            self.out_real_n,
            self.hot_out_buf,
            bool(self.in_generic),
            bool(self.out_generic),
        )

    def connected_reads(self) -> tuple[Any, int]:
        """The value references and count of the Real outputs that feed other inputs.

        On a macro step without a recorded row, an instance stepping every base step reads
        only these (they are the prefix of its output buffer); the rest are read when a row
        is recorded.
        """
        return self.hot_conn_vr, self.conn_real_n

    # -- calls used outside the inner loop --------------------------------------------------

    def error(self, what: str, call: str, t: float, status: str = "error") -> FMUError:
        spec = self.plan.spec
        text = f"instance '{self.name}' ({spec.fmu.name}): {what} at t={_fmt_time(t)}"
        recent = list(self.messages)[-_LOG_LINES:]
        if recent:
            text += "; FMU log: " + " | ".join(recent)
        elif not self.logging_on:
            text += "; no FMU log (fmu_logging='off')"
        else:
            text += "; the FMU logged nothing"
        return FMUError(text, instance=self.name, time=t, call=call, status=status, log=recent)

    def check(self, status: int, call: str, t: float, context: str = "") -> None:
        """Raise FMUError unless ``status`` is OK or warning (warnings are logged)."""
        if status == _OK:
            return
        if status == _WARNING:
            # Log the first warning of each call; a warning every step would drown the log.
            count = self.warnings[call] = self.warnings.get(call, 0) + 1
            if count == 1:
                log.warning(
                    "%s: %s returned warning at t=%s%s (later ones are counted)",
                    self.name,
                    call,
                    _fmt_time(t),
                    context,
                )
            return
        label = _status_label(status)
        if status >= _ERROR:
            self.failed = True
        what = f"{call}{context} returned {label}"
        if status == _DISCARD and call == "fmi2DoStep":
            what += " (the FMU discarded the step; the master does not retry with a smaller one)"
        raise self.error(what, call, t, status=label)

    def call(self, name: str, t: float, *args: Any) -> None:
        self.check(self.fn[name](self.component, *args), name, t)

    def set_value(self, mv: Any, value: Any, t: float) -> None:
        kind = _storage(mv)
        vr = (fmi2ValueReference * 1)(mv.valueReference)
        if kind == "Real":
            buf: Any = (fmi2Real * 1)(float(value))
        elif kind == "Integer":
            buf = (fmi2Integer * 1)(int(value))
        elif kind == "Boolean":
            buf = (fmi2Boolean * 1)(fmi2True if value else fmi2False)
        else:
            buf = (fmi2String * 1)(str(value).encode("utf-8"))
        call = f"fmi2Set{kind}"
        status = self.fn[call](self.component, vr, 1, buf)
        self.check(status, call, t, context=f" (setting {self.name}.{mv.name} = {value!r})")

    def set_inputs(self, t: float) -> None:
        """Set all inputs from the state and sources (the inner loop inlines the Real part)."""
        if self.in_real_n:
            buf = self.in_real_buf
            for j, k in self.in_real_copies:
                buf[j] = self.state_c[k]
            for j, source in self.in_real_sources:
                buf[j] = source(t)
            self.check_finite(t)
            status = self.fn["fmi2SetReal"](self.component, self.in_real_vr, self.in_real_n, buf)
            self.check(status, "fmi2SetReal", t)
        if self.in_generic:
            self.set_generic_inputs(t)

    def check_finite(self, t: float) -> None:
        for j, value in enumerate(self.in_real_buf):
            if not math.isfinite(value):
                raise NonFiniteValueError(
                    f"non-finite value {value!r} for input {self.in_real_desc[j]} at "
                    f"t={_fmt_time(t)}; it was not passed to the FMU",
                    instance=self.name,
                    time=t,
                    call="fmi2SetReal",
                    status="refused",
                )

    def set_generic_inputs(self, t: float) -> None:
        state_c = self.state_c
        for kind, vr, n, buf, copies in self.in_generic:
            if kind == "Integer":
                for j, k in copies:
                    buf[j] = int(state_c[k])
            else:
                for j, k in copies:
                    buf[j] = fmi2True if state_c[k] != 0.0 else fmi2False
            call = f"fmi2Set{kind}"
            self.check(self.fn[call](self.component, vr, n, buf), call, t)

    def read_outputs(self, t: float) -> None:
        if self.out_real_n:
            status = self.fn["fmi2GetReal"](
                self.component, self.out_real_vr, self.out_real_n, self.out_real_buf
            )
            self.check(status, "fmi2GetReal", t)
        if self.out_generic:
            self.read_generic_outputs(t)

    def read_generic_outputs(self, t: float) -> None:
        for kind, vr, n, buf, values, dest in self.out_generic:
            call = f"fmi2Get{kind}"
            self.check(self.fn[call](self.component, vr, n, buf), call, t)
            dest[:] = values

    def shutdown(self, t: float) -> FMUError | None:
        """Terminate (if initialized) and free, unless the instance failed; return any error.

        A failed instance is never called again (a pythonfmu instance crashes the process on
        the next call), but its copy of the shared library is unloaded: each run extracts and
        loads its own copy, and a process that kept them (a sweep's run server) gained 8
        memory mappings per failed run up to the system's limit.
        """
        error = None
        if self.freed or self.fmu is None:
            return None
        if self.failed:
            self.fmu.freeLibrary()  # dlclose only: no FMI call on the failed instance
            self.freed = True
            return None
        if self.lifecycle == "initialized":
            status = self.fn["fmi2Terminate"](self.component)
            self.lifecycle = "terminated"
            try:
                self.check(status, "fmi2Terminate", t)
            except FMUError as exc:
                error = exc
        if not self.failed and self.lifecycle != "new":
            self.fmu.freeInstance()
            self.freed = True
        return error

    def release_log(self) -> None:
        """Stop collecting this instance's messages and report the warnings counted."""
        _LOG_SINKS.pop(self.sink_id, None)
        for call, count in self.warnings.items():
            if count > 1:
                log.warning("%s: %s returned warning %d times in this run", self.name, call, count)


# --------------------------------------------------------------------------------------------


class CoSimulation:
    """A co-simulation of FMI 2.0 co-simulation FMUs; see the module docstring for the rules.

    Use as a context manager (or call :meth:`close`) so extracted FMUs are removed even if a
    run is interrupted; :meth:`run` removes its own extraction folder in any case.
    """

    def __init__(
        self,
        instances: Sequence[InstanceSpec],
        connections: Sequence[Connection],
        *,
        sources: Mapping[str, SourceFn] | None = None,
        start_time: float = 0.0,
        stop_time: float,
        base_step: float,
        algorithm: str = "gauss-seidel",
        record: Sequence[str] | None = None,
        record_interval: float | None = None,
        output_csv: str | Path | None = None,
        progress: bool = False,
        fmu_logging: str = "warning",
    ):
        """Describe a co-simulation; nothing is loaded until :meth:`check` or :meth:`run`.

        Args:
            instances: the FMU instances (:class:`InstanceSpec`), names unique.
            connections: output -> input couplings (:class:`Connection`); an input takes
                one feed.
            sources: ``"instance.input"`` -> callable ``t -> float``
                (:mod:`wmr_cosim.sources`) for inputs not fed by a connection.
            start_time: t0 [s].
            stop_time: end of the run [s]; an integer number of ``base_step`` after t0.
            base_step: the base communication step h [s]; t_n = t0 + n h.
            algorithm: ``"gauss-seidel"`` or ``"jacobi"`` (see the module docstring).
            record: ``"instance.variable"`` names to record (None: all outputs of all
                instances).
            record_interval: recording interval [s], an integer multiple of ``base_step``
                (None: every step).
            output_csv: CSV file that receives the rows as the run goes (None: none).
            progress: show a tqdm progress bar on stderr.
            fmu_logging: which FMU log messages reach the Python logger
                ``"wmr_cosim.fmu"``: ``"off"`` (FMU logging switched off entirely, so an
                FMUError cannot quote the FMU), ``"error"``, ``"warning"``, ``"info"`` or
                ``"debug"``.
        """
        self.instances = list(instances)
        self.connections = list(connections)
        self.sources = dict(sources or {})
        self.start_time = start_time
        self.stop_time = stop_time
        self.base_step = base_step
        self.algorithm = algorithm
        self.record = None if record is None else list(record)
        self.record_interval = record_interval
        self.output_csv = None if output_csv is None else Path(output_csv)
        self.progress = progress
        self.fmu_logging = fmu_logging
        self._md_cache: dict[tuple[Path, int, int], Any] = _MD_CACHE
        self._tmpdirs: list[Path] = []

    # -- context management -----------------------------------------------------------------

    def __enter__(self) -> CoSimulation:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()

    def close(self) -> None:
        """Remove any extraction folder left behind (run() normally removes its own)."""
        while self._tmpdirs:
            shutil.rmtree(self._tmpdirs.pop(), ignore_errors=True)

    # -- validation --------------------------------------------------------------------------

    def check(self) -> None:
        """Validate everything without running; raises a :class:`WmrCosimError` subclass."""
        self._plan()

    def execution_order(self) -> list[str]:
        """Instance names in the order Gauss-Seidel steps them (see :mod:`wmr_cosim.graph`)."""
        return self._plan().order

    def _model_description(self, spec: InstanceSpec) -> Any:
        path = spec.fmu
        if not path.is_file():
            raise FMULoadError(f"FMU of instance '{spec.name}' not found", path=path)
        stat = path.stat()
        # Keyed by modification time too: an FMU rebuilt between two runs is read again.
        key = (path.resolve(), stat.st_mtime_ns, stat.st_size)
        if key in self._md_cache:
            return self._md_cache[key]
        names, md = read_checked_model_description(path)
        if md.fmiVersion != "2.0":
            raise FMULoadError(
                f"FMI version {md.fmiVersion} is not supported; the master runs FMI 2.0 only",
                path=path,
            )
        if md.coSimulation is None:
            raise FMULoadError(
                "the FMU has no CoSimulation interface (model exchange only?)", path=path
            )
        binary = (
            f"binaries/{fmpy.platform}/{md.coSimulation.modelIdentifier}"
            f"{fmpy.sharedLibraryExtension}"
        )
        if binary not in names:
            platforms = ", ".join(fmpy.supported_platforms(str(path))) or "none"
            raise FMULoadError(
                f"no binary for this platform ({binary} missing; the FMU supports: {platforms})",
                path=path,
            )
        if len(self._md_cache) >= _MD_CACHE_SIZE:
            self._md_cache.pop(next(iter(self._md_cache)))
        self._md_cache[key] = md
        return md

    @staticmethod
    def _fmu_modules(ip: _InstancePlan) -> dict[str, str]:
        path = ip.spec.fmu
        stat = path.stat()
        key = (path.resolve(), stat.st_mtime_ns, stat.st_size)
        if key not in _MODULES_CACHE:
            if len(_MODULES_CACHE) >= _MD_CACHE_SIZE:
                _MODULES_CACHE.pop(next(iter(_MODULES_CACHE)))
            _MODULES_CACHE[key] = module_clash.fmu_modules(path, ip.md.generationTool)
        return _MODULES_CACHE[key]

    def module_clashes(self) -> list[str]:
        """Why this co-simulation cannot run in this process (empty: it can).

        A pythonfmu FMU whose module this process already imported from different code would
        silently run that code (:mod:`wmr_cosim.module_clash`); such a run belongs in a
        process of its own (:func:`wmr_cosim.isolate.run_isolated`).
        """
        return [
            why
            for ip in self._plan().instances
            for why in module_clash.clashes_in_process(ip.name, ip.spec.fmu, ip.modules)
        ]

    def _plan(self) -> _Plan:
        n_steps, record_every = self._check_time_grid()
        if self.algorithm not in ALGORITHMS:
            raise ScenarioError(
                f"expected one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}",
                field="algorithm",
            )
        if self.fmu_logging not in FMU_LOGGING:
            raise ScenarioError(
                f"expected one of {', '.join(FMU_LOGGING)}, got {self.fmu_logging!r}",
                field="fmu_logging",
            )
        if not self.instances:
            raise ScenarioError("no instances given", field="instances")

        plans: dict[str, _InstancePlan] = {}
        for spec in self.instances:
            self._check_instance_spec(spec, plans, n_steps)
            md = self._model_description(spec)
            plans[spec.name] = _InstancePlan(
                spec=spec,
                md=md,
                variables={v.name: v for v in md.modelVariables},
                feedthrough=graph.output_dependencies(md),
            )
        for ip in plans.values():
            self._plan_parameters(ip)
            ip.modules = self._fmu_modules(ip)
        clashes = module_clash.clashes_between(
            (ip.name, ip.spec.fmu, ip.modules) for ip in plans.values()
        )
        if clashes:
            raise module_clash.ModuleClashError(clashes[0][1], path=clashes[0][0])

        # Connections and sources: resolve, type-check, and collect what each instance reads.
        fed: dict[str, str] = {}
        edges: list[graph.Edge] = []
        pending_feeds: list[tuple[_InstancePlan, Any, tuple[_InstancePlan, Any] | None, Any]] = []
        for conn in self.connections:
            what = f"connection '{conn}'"
            src_ip, src = self._resolve(plans, conn.source, what)
            dst_ip, dst = self._resolve(plans, conn.target, what)
            self._check_connection(what, conn, src, dst)
            self._mark_fed(fed, conn.target, what)
            edges.append((src_ip.name, src.name, dst_ip.name, dst.name))
            pending_feeds.append((dst_ip, dst, (src_ip, src), None))
        for target, source in self.sources.items():
            what = f"source for '{target}'"
            dst_ip, dst = self._resolve(plans, target, what)
            if dst.causality != "input":
                raise ConnectionSpecError(
                    f"{what}: '{target}' has causality {dst.causality}; a source feeds an input"
                )
            if dst.type != "Real":
                raise ConnectionSpecError(
                    f"{what}: '{target}' is {dst.type}; sources feed Real inputs only"
                )
            if not callable(source):
                raise ConnectionSpecError(f"{what}: expected a callable t -> float, got {source!r}")
            self._mark_fed(fed, target, what)
            pending_feeds.append((dst_ip, dst, None, source))

        loop = graph.find_algebraic_loop(edges, {n: ip.feedthrough for n, ip in plans.items()})
        if loop is not None:
            names = sorted({v.split(".", 1)[0] for v in loop})
            raise AlgebraicLoopError(
                "algebraic loop through direct feedthrough: "
                + " -> ".join(loop + loop[:1])
                + f" (instances {', '.join(names)}); each value on it is needed to compute "
                "itself at the same time. Break it with an instance that has no direct "
                "feedthrough, or a delay",
                loop=loop,
            )
        order = graph.execution_order(
            [spec.name for spec in self.instances],
            edges,
            {n: ip.feedthrough for n, ip in plans.items()},
        )

        # Recorded variables.
        if self.record is None:
            recorded = [
                (ip, v)
                for ip in plans.values()
                for v in ip.md.modelVariables
                if v.causality == "output" and v.type != "String"
            ]
        else:
            recorded = []
            seen: set[str] = set()
            for name in self.record:
                if name == "time":
                    continue  # always recorded
                if name in seen:
                    raise ConnectionSpecError(f"record: '{name}' is listed twice")
                seen.add(name)
                ip, v = self._resolve(plans, name, "record")
                if v.type == "String":
                    raise ConnectionSpecError(
                        f"record: '{name}' is a String; only numbers can be recorded"
                    )
                recorded.append((ip, v))

        # What each instance reads after a step: recorded variables and connected outputs.
        for ip, v in recorded:
            self._add_read(ip, v)
        for _dst_ip, _dst, src, _source in pending_feeds:
            if src is not None:
                self._add_read(*src)
        # Connected outputs first (stable order), so that on steps without a recorded row an
        # instance's read is one shorter fmi2GetReal of that prefix.
        connected = {
            (src[0].name, src[1].name) for _d, _v, src, _s in pending_feeds if src is not None
        }
        for ip in plans.values():
            real = ip.reads["Real"]
            real.sort(key=lambda v, ip=ip: (ip.name, v.name) not in connected)
            ip.n_connected_real = sum((ip.name, v.name) in connected for v in real)

        # State layout: slot 0 is time, then per instance its Real, Integer, Boolean reads.
        slots: dict[tuple[str, str], int] = {}
        next_slot = 1
        for ip in plans.values():
            ip.first_slot = next_slot
            for kind in ("Real", "Integer", "Boolean"):
                for v in ip.reads[kind]:
                    slots[(ip.name, v.name)] = next_slot
                    next_slot += 1
        for dst_ip, dst, src, source in pending_feeds:
            if src is not None:
                src_ip, src_var = src
                feed = _InputFeed(
                    dst,
                    slot=slots[(src_ip.name, src_var.name)],
                    origin=f"from {src_ip.name}.{src_var.name}",
                )
            else:
                feed = _InputFeed(dst, source=source, origin=f"from source {source!r}")
            dst_ip.inputs[_storage(dst)].append(feed)

        return _Plan(
            instances=list(plans.values()),
            order=order,
            n_steps=n_steps,
            record_every=record_every,
            record_names=[f"{ip.name}.{v.name}" for ip, v in recorded],
            record_slots=np.array(
                [0] + [slots[(ip.name, v.name)] for ip, v in recorded], dtype=np.intp
            ),
            n_slots=next_slot,
        )

    def _check_time_grid(self) -> tuple[int, int]:
        for name in ("start_time", "stop_time", "base_step"):
            value = getattr(self, name)
            if not _is_number(value) or not abs(value) <= sys.float_info.max:  # finite
                raise ScenarioError(f"expected a finite number, got {value!r}", field=name)
        if self.base_step <= 0:
            raise ScenarioError(f"must be positive, got {self.base_step!r}", field="base_step")
        if self.stop_time <= self.start_time:
            raise ScenarioError(
                f"must be after start_time {self.start_time!r}, got {self.stop_time!r}",
                field="stop_time",
            )
        n_steps = _grid_count(self.stop_time - self.start_time, self.base_step)
        if n_steps is None:
            raise ScenarioError(
                f"stop_time - start_time = {self.stop_time - self.start_time!r} is not an integer "
                f"multiple of base_step {self.base_step!r}",
                field="stop_time",
            )
        if self.record_interval is None:
            return n_steps, 1
        if not _is_number(self.record_interval) or not self.record_interval > 0:
            raise ScenarioError(
                f"expected a positive number, got {self.record_interval!r}", field="record_interval"
            )
        every = _grid_count(self.record_interval, self.base_step)
        if every is None:
            raise ScenarioError(
                f"{self.record_interval!r} is not an integer multiple of base_step "
                f"{self.base_step!r}",
                field="record_interval",
            )
        return n_steps, every

    @staticmethod
    def _check_instance_spec(spec: InstanceSpec, seen: Mapping[str, Any], n_steps: int) -> None:
        where = f"instance '{spec.name}'"
        if not isinstance(spec.name, str) or not spec.name or "." in spec.name:
            raise ScenarioError(
                f"instance names must be non-empty and contain no '.', got {spec.name!r}",
                field="instances",
            )
        if spec.name in seen:
            raise ScenarioError(f"two instances are named '{spec.name}'", field="instances")
        m = spec.step_multiple
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            raise ScenarioError(
                f"step_multiple must be a positive integer, got {m!r}",
                field=f"{where}.step_multiple",
            )
        if n_steps % m:
            raise ScenarioError(
                f"step_multiple {m} does not divide the {n_steps} base steps of the run, so its "
                "last step would end after stop_time",
                field=f"{where}.step_multiple",
            )

    @staticmethod
    def _unknown_variable(ip: _InstancePlan, var: str) -> str:
        close = difflib.get_close_matches(var, list(ip.variables), n=3)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        return f"instance '{ip.name}' ({ip.spec.fmu.name}) has no variable '{var}'{hint}"

    def _resolve(
        self, plans: Mapping[str, _InstancePlan], name: str, what: str
    ) -> tuple[_InstancePlan, Any]:
        if not isinstance(name, str) or "." not in name:
            raise ConnectionSpecError(f"{what}: expected 'instance.variable', got {name!r}")
        inst, var = name.split(".", 1)
        if inst not in plans:
            raise ConnectionSpecError(
                f"{what}: unknown instance '{inst}'; instances: {', '.join(plans)}"
            )
        ip = plans[inst]
        if var not in ip.variables:
            raise ConnectionSpecError(f"{what}: {self._unknown_variable(ip, var)}")
        return ip, ip.variables[var]

    @staticmethod
    def _check_connection(what: str, conn: Connection, src: Any, dst: Any) -> None:
        if src.causality != "output":
            raise ConnectionSpecError(
                f"{what}: source '{conn.source}' has causality {src.causality}; "
                "it must be an output"
            )
        if dst.causality != "input":
            raise ConnectionSpecError(
                f"{what}: target '{conn.target}' has causality {dst.causality}; it must be an input"
            )
        if src.type != dst.type:
            raise ConnectionSpecError(
                f"{what}: type mismatch, '{conn.source}' is {src.type} but '{conn.target}' is "
                f"{dst.type}"
            )
        if src.type == "String":
            raise ConnectionSpecError(f"{what}: String connections are not supported")
        src_unit, dst_unit = _unit(src), _unit(dst)
        if src_unit and dst_unit and src_unit != dst_unit:
            raise ConnectionSpecError(
                f"{what}: unit mismatch, '{conn.source}' is in {src_unit} but '{conn.target}' "
                f"expects {dst_unit}"
            )

    @staticmethod
    def _mark_fed(fed: dict[str, str], target: str, what: str) -> None:
        if target in fed:
            raise ConnectionSpecError(
                f"{what}: input '{target}' is already fed by {fed[target]}; an input takes one feed"
            )
        fed[target] = what

    @staticmethod
    def _add_read(ip: _InstancePlan, v: Any) -> None:
        reads = ip.reads[_storage(v)]
        if all(r is not v for r in reads):
            reads.append(v)

    def _plan_parameters(self, ip: _InstancePlan) -> None:
        for name, value in ip.spec.parameters.items():
            where = f"{ip.name}.{name}"
            if name not in ip.variables:
                raise ScenarioError(self._unknown_variable(ip, name), field=f"parameter {where}")
            v = ip.variables[name]
            if v.variability == "constant":
                raise ScenarioError("is a constant and cannot be set", field=f"parameter {where}")
            if v.causality in ("calculatedParameter", "independent") or (
                v.causality not in ("parameter", "input") and v.initial not in ("exact", "approx")
            ):
                raise ScenarioError(
                    f"has causality {v.causality} and initial {v.initial}: the FMU computes it, "
                    "so it cannot be set",
                    field=f"parameter {where}",
                )
            kind = _storage(v)
            ok = {
                "Real": _is_number(value) and abs(value) <= sys.float_info.max,  # finite
                "Integer": isinstance(value, int)
                and not isinstance(value, bool)
                and -(2**31) <= value < 2**31,  # fmi2Integer is a C int
                "Boolean": isinstance(value, bool),
                "String": isinstance(value, str),
            }.get(kind, False)
            if not ok:
                expected = {
                    "Real": "a finite number",
                    "Integer": "a 32-bit integer",
                    "Boolean": "true or false",
                    "String": "a string",
                }.get(kind, f"a value of type {v.type}")
                raise ScenarioError(
                    f"is {v.type}, expected {expected}, got {value!r}", field=f"parameter {where}"
                )
            self._check_bounds(ip, v, value, where)
            # FMI 2.0 allows "approx" start values only before initialization mode.
            target = ip.params_before_init if v.initial == "approx" else ip.params_in_init
            target.append((v, value))

    @staticmethod
    def _check_bounds(ip: _InstancePlan, v: Any, value: Any, where: str) -> None:
        """Refuse a number outside the min/max the model description declares for ``v``."""
        if not _is_number(value):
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
                raise ScenarioError(
                    f"{value!r} is {side} {text} (declared in {ip.spec.fmu.name})",
                    field=f"parameter {where}",
                )

    # -- running -----------------------------------------------------------------------------

    def run(self) -> Result:
        """Run the co-simulation and return the recorded :class:`Result`.

        On failure the raised :class:`WmrCosimError` carries the rows computed so far as
        ``err.result``, and ``output_csv`` (if given) holds them too.
        """
        plan = self._plan()
        for ip in plan.instances:
            clashes = module_clash.clashes_in_process(ip.name, ip.spec.fmu, ip.modules)
            if clashes:
                raise module_clash.ModuleClashError(clashes[0], path=ip.spec.fmu)
        recorder = Recorder(plan.record_names, plan.n_rows)
        tmp = Path(tempfile.mkdtemp(prefix="wmr_cosim_"))
        self._tmpdirs.append(tmp)
        slaves: list[_Slave] = []
        writer: RowWriter | None = None
        try:
            if any(_is_pythonfmu(ip.md) for ip in plan.instances):
                check_host_path(tmp.absolute())  # before any FMU is called: it would crash
            if self.output_csv is not None:
                writer = RowWriter(self.output_csv, plan.record_names)
            self._instantiate(plan, tmp, slaves)  # fills slaves as it goes, for cleanup
            state = self._initialize(plan, slaves, recorder)
            self._loop(plan, slaves, state, recorder, writer)
            t_end = self.start_time + plan.n_steps * self.base_step
            errors = [e for e in (s.shutdown(t_end) for s in slaves) if e is not None]
            if errors:
                raise errors[0]
        except BaseException as exc:
            self._abort(slaves, recorder, writer, exc)
            raise
        finally:
            for slave in slaves:
                slave.release_log()
            shutil.rmtree(tmp, ignore_errors=True)
            if tmp in self._tmpdirs:
                self._tmpdirs.remove(tmp)
        if writer is not None:
            try:
                writer.write(recorder.rows[writer.rows_written : recorder.count])
                writer.close()
            except ResultsWriteError as exc:  # the disk filled up at the very end
                path, rows = writer.salvage()
                if path is not None:
                    exc.append_detail(f"the {rows} complete rows written were kept in {path}")
                exc.result = recorder.result()
                raise
        return recorder.result()

    def _abort(
        self, slaves: list[_Slave], recorder: Recorder, writer: RowWriter | None, exc: BaseException
    ) -> None:
        """After a failure: release healthy instances, keep what was computed, and say where."""
        t = recorder.rows[recorder.count - 1, 0] if recorder.count else self.start_time
        for slave in slaves:
            try:
                error = slave.shutdown(float(t))
            except Exception as cleanup_exc:  # the first failure is the one reported
                error = cleanup_exc
            if error is not None and error is not exc:
                log.warning("while stopping after a failure: %s", error)
        count = recorder.count
        detail = None
        if writer is not None and writer.failed:  # the disk is full: keep what reached it
            path, rows = writer.salvage()
            if path is not None:
                detail = f"the {rows} complete rows written before were kept in {path}"
        elif writer is not None:
            try:
                if count:
                    writer.write(recorder.rows[writer.rows_written : count])
                    path = writer.close()
                    detail = (
                        f"the {count} rows computed up to "
                        f"t={_fmt_time(recorder.rows[count - 1, 0])} were saved to {path}"
                    )
                else:
                    writer.discard()  # keep an older FILE rather than replace it by a header
            except ResultsWriteError as write_exc:
                log.error("could not save partial results: %s", write_exc)
                path, rows = writer.salvage()
                if path is not None:
                    detail = f"the {rows} complete rows written before were kept in {path}"
            except OSError as write_exc:
                log.error("could not save partial results: %s", write_exc)
        if isinstance(exc, WmrCosimError):
            exc.result = recorder.result()
            if detail:
                exc.append_detail(detail)
        elif detail:
            log.error("run stopped by %s; %s", type(exc).__name__, detail)

    def _instantiate(self, plan: _Plan, tmp: Path, slaves: list[_Slave]) -> None:
        unzipped: dict[Path, Path] = {}
        for k, ip in enumerate(plan.instances):
            path = ip.spec.fmu.resolve()
            if path not in unzipped:
                target = extraction_folder(tmp, k)  # never the instance name (a crash)
                try:
                    unzipped[path] = safe_extract(path, target, skip=_other_platform_binary)
                except ArchiveError as exc:
                    raise FMULoadError(
                        f"cannot extract the FMU: {exc.reason}", path=ip.spec.fmu
                    ) from exc
            slave = _Slave(ip, self.base_step)
            slaves.append(slave)
            module_clash.remember(ip.spec.fmu, ip.modules)  # before pythonfmu imports them
            slave.load(unzipped[path], self.fmu_logging)

    def _initialize(self, plan: _Plan, slaves: list[_Slave], recorder: Recorder) -> np.ndarray:
        """Initialize all instances, propagate at t0, record the first row; return the state.

        The state holds time (slot 0) and every value read from the FMUs; their output
        buffers are views into it.
        """
        t0 = self.start_time
        state = np.zeros(plan.n_slots)
        state_c = (ctypes.c_double * plan.n_slots).from_buffer(state)
        for slave in slaves:
            slave.allocate(state, state_c)
        for slave in slaves:
            slave.call("fmi2SetupExperiment", t0, fmi2False, 0.0, t0, fmi2False, 0.0)
            for v, value in slave.plan.params_before_init:
                slave.set_value(v, value, t0)
        for slave in slaves:
            slave.call("fmi2EnterInitializationMode", t0)
            slave.lifecycle = "initializing"
            for v, value in slave.plan.params_in_init:
                slave.set_value(v, value, t0)
        for slave in slaves:
            slave.call("fmi2ExitInitializationMode", t0)
            slave.lifecycle = "initialized"
        # Initial propagation: read everything once so inputs fed "backwards" (from instances
        # later in the order, which never feed a direct feedthrough) get a value, then go in
        # execution order so feedthrough chains settle at t0.
        for slave in slaves:
            slave.read_outputs(t0)
        by_name = {s.name: s for s in slaves}
        for name in plan.order:
            by_name[name].set_inputs(t0)
            by_name[name].read_outputs(t0)
        state[0] = t0
        np.take(state, plan.record_slots, out=recorder.rows[0], mode="clip")
        recorder.count = 1
        return state

    def _loop(
        self,
        plan: _Plan,
        slaves: list[_Slave],
        state: np.ndarray,
        recorder: Recorder,
        writer: RowWriter | None,
    ) -> None:
        """The macro steps (see the module docstring); statuses are checked after each call."""
        by_name = {s.name: s for s in slaves}
        ordered = [by_name[name] for name in plan.order]
        # Per instance, the fields the loop unpacks. On steps that record no row an instance
        # stepping every base step reads only its connected outputs; one with a longer period
        # always reads everything (its reads must cover rows recorded between its points).
        fields = []
        for slave in ordered:
            (_s, _m, c, sr, ivr, nin, ibuf, copies, sources,
             ds, hh, gr, ovr, nout, obuf, gin, gout) = slave.fast_record()  # fmt: skip
            cvr, cn = slave.connected_reads() if slave.step_multiple == 1 else (ovr, nout)
            fields.append(
                (slave, c, sr, ivr, nin, ibuf, copies, sources, ds, hh, gr, ovr, nout, cvr, cn,
                 obuf, gin, gout)
            )  # fmt: skip
        # The instances due at each phase of the common period, in execution order, so the
        # loop needs no per-instance modulo test. Periods with no short common multiple fall
        # back to one list per step built on the fly.
        period = math.lcm(*(s.step_multiple for s in ordered))
        if period <= _MAX_SCHEDULE:
            schedule = [
                [f for f, s in zip(fields, ordered, strict=True) if k % s.step_multiple == 0]
                for k in range(period)
            ]
        else:
            schedule = None
        multiples = [s.step_multiple for s in ordered]
        state_c = slaves[0].state_c
        rows = recorder.rows
        rec_slots = plan.record_slots
        # When the recorded columns are the first slots of the state in order (the default:
        # all outputs, all Real), a row is one memmove instead of a gather.
        contiguous = bool(np.array_equal(rec_slots, np.arange(len(rec_slots))))
        memmove = ctypes.memmove
        state_addr = state.ctypes.data
        rows_addr = rows.ctypes.data
        row_bytes = rows.strides[0]
        rec_bytes = 8 * len(rec_slots)
        n_rows = len(rows)
        take = np.take
        t0, h = float(self.start_time), float(self.base_step)
        n_steps, every = plan.n_steps, plan.record_every
        jacobi = self.algorithm == "jacobi"
        count = recorder.count
        next_record = min(every, n_steps)

        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=n_steps, unit="step", desc="co-simulation", leave=True)
        housekeeping = bar is not None or writer is not None
        monotonic = _time.monotonic
        next_progress = next_flush = monotonic()
        shown = n1 = 0

        try:
            for n in range(n_steps):
                t = t0 + n * h
                recording = n + 1 == next_record
                if schedule is not None:
                    due = schedule[n % period]
                else:
                    due = [f for f, m in zip(fields, multiples, strict=True) if n % m == 0]
                if jacobi:
                    # Jacobi: every due instance gets inputs from the values held at t_n first.
                    for (slave, c, sr, ivr, nin, ibuf, copies, sources, _ds, _hh, _gr,
                         _ovr, _nout, _cvr, _cn, _obuf, gin, _gout) in due:  # fmt: skip
                        if nin:
                            bad = 0.0  # v - v is 0.0 for finite v, NaN for NaN and inf
                            for j, k in copies:
                                v = state_c[k]
                                ibuf[j] = v
                                bad += v - v
                            for j, src in sources:
                                v = src(t)
                                ibuf[j] = v
                                bad += v - v
                            if bad != 0.0:
                                slave.check_finite(t)
                            status = sr(c, ivr, nin, ibuf)
                            if status:
                                slave.check(status, "fmi2SetReal", t)
                        if gin:
                            slave.set_generic_inputs(t)
                    for (slave, c, _sr, _ivr, _nin, _ibuf, _copies, _sources, ds, hh, _gr,
                         _ovr, _nout, _cvr, _cn, _obuf, _gin, _gout) in due:  # fmt: skip
                        status = ds(c, t, hh, fmi2True)
                        if status:
                            slave.check(status, "fmi2DoStep", t)
                    for (slave, c, _sr, _ivr, _nin, _ibuf, _copies, _sources, _ds, _hh, gr,
                         ovr, nout, cvr, cn, obuf, _gin, gout) in due:  # fmt: skip
                        if not recording:
                            ovr, nout = cvr, cn
                        if nout:
                            status = gr(c, ovr, nout, obuf)
                            if status:
                                slave.check(status, "fmi2GetReal", t)
                        if gout:
                            slave.read_generic_outputs(t)
                else:
                    for (slave, c, sr, ivr, nin, ibuf, copies, sources, ds, hh, gr,
                         ovr, nout, cvr, cn, obuf, gin, gout) in due:  # fmt: skip
                        if nin:
                            bad = 0.0  # v - v is 0.0 for finite v, NaN for NaN and inf
                            for j, k in copies:
                                v = state_c[k]
                                ibuf[j] = v
                                bad += v - v
                            for j, src in sources:
                                v = src(t)
                                ibuf[j] = v
                                bad += v - v
                            if bad != 0.0:
                                slave.check_finite(t)
                            status = sr(c, ivr, nin, ibuf)
                            if status:
                                slave.check(status, "fmi2SetReal", t)
                        if gin:
                            slave.set_generic_inputs(t)
                        status = ds(c, t, hh, fmi2True)
                        if status:
                            slave.check(status, "fmi2DoStep", t)
                        if not recording:
                            ovr, nout = cvr, cn
                        if nout:
                            status = gr(c, ovr, nout, obuf)
                            if status:
                                slave.check(status, "fmi2GetReal", t)
                        if gout:
                            slave.read_generic_outputs(t)

                n1 = n + 1
                if n1 == next_record:
                    state[0] = t0 + n1 * h
                    if count >= n_rows:  # the recorder grows as rows come (memmove can't check)
                        rows = recorder.grow()
                        rows_addr = rows.ctypes.data
                        n_rows = len(rows)
                    if contiguous:
                        memmove(rows_addr + count * row_bytes, state_addr, rec_bytes)
                    else:
                        take(state, rec_slots, out=rows[count], mode="clip")
                    count += 1
                    recorder.count = count
                    next_record = n1 + every if n1 + every <= n_steps else n_steps
                if housekeeping:
                    now = monotonic()
                    if now >= next_progress:
                        next_progress = now + _PROGRESS_PERIOD
                        if bar is not None:
                            bar.update(n1 - shown)
                            shown = n1
                        if writer is not None and now >= next_flush:
                            next_flush = now + _FLUSH_PERIOD
                            writer.write(rows[writer.rows_written : count])
                            writer.flush()
        finally:
            if bar is not None:
                bar.update(n1 - shown)  # n1: the last macro step completed
                bar.close()
