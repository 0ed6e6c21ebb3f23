"""One running FMU instance: its loaded functions, buffers, lifecycle, statuses and log.

:class:`Instance` is the engine's instance seam for FMI 2.0 co-simulation FMUs: the plan says
what it reads and what feeds it; the instance loads the FMU, holds preallocated value-reference
arrays and buffers (its output buffers are views into the master's value array) and checks
every status. The algorithms drive it through :class:`HotCalls`
(:func:`wmr_cosim.engine.algorithms.step_groups`), which set all Real inputs (and read all Real
outputs) in one call each.
"""

from __future__ import annotations

import ctypes
import importlib
import itertools
import logging
import math
import os
import sys
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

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

from wmr_cosim.engine.plan import InstancePlan
from wmr_cosim.errors import FMUError, FMULoadError, NonFiniteValueError

log = logging.getLogger(__name__)
fmu_log = logging.getLogger("wmr_cosim.fmu")


_STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3  # fmi2Status values
FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3  # fmi2StatusKind values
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
_FORWARD_FROM = {"error": ERROR, "warning": WARNING, "info": OK, "debug": OK}
_LOG_LINES = 5  # FMU log messages quoted in an FMUError


def status_label(status: int) -> str:
    """``"ok"``, ``"warning"``, ... for an FMI status (or ``"illegal status N"``)."""
    if 0 <= status < len(_STATUS_LABELS):
        return _STATUS_LABELS[status]
    return f"illegal status {status}"


def format_time(t: float) -> str:
    """A simulation time for messages (12 significant digits)."""
    return f"{t:.12g}"


def raw_function(fmu: FMU2Slave, name: str) -> Callable[..., int]:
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
            return getattr(exc, "status", ERROR)

    return call


# C signatures of the calls of the inner loop (fmi2Status and fmi3Status are int-sized enums).
HOT_SIGNATURES = {
    "fmi2SetReal": "int (*)(void *, const unsigned int *, size_t, const double *)",
    "fmi2DoStep": "int (*)(void *, double, double, int)",
    "fmi2GetReal": "int (*)(void *, const unsigned int *, size_t, double *)",
    "fmi3SetFloat64": "int (*)(void *, const unsigned int *, size_t, const double *, size_t)",
    "fmi3GetFloat64": "int (*)(void *, const unsigned int *, size_t, double *, size_t)",
    "fmi3DoStep": "int (*)(void *, double, double, bool, bool *, bool *, bool *, double *)",
}


_FFI: Any = None  # cffi.FFI(), made on first use (creating it costs 20 ms of start-up)


def ffi() -> Any:
    """The process's cffi.FFI() (None if cffi is missing)."""
    return _ffi()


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


def hot_function(fn: Any, name: str) -> Any:
    """A cffi pointer to fmpy's ctypes function ``fn`` of :data:`HOT_SIGNATURES`, or None."""
    return _hot_function(fn, name)


def _hot_function(fn: Any, name: str) -> Any:
    """A cffi pointer to the same C function as fmpy's ctypes pointer ``fn``, or None.

    None when cffi is missing or ``fn`` is not a plain ctypes function pointer (then the
    caller keeps the ctypes call and its buffers).
    """
    ffi = _ffi()
    if ffi is None or not isinstance(fn, ctypes._CFuncPtr):
        return None
    address = ctypes.cast(fn, ctypes.c_void_p).value
    return ffi.cast(HOT_SIGNATURES[name], address) if address else None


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
        label = status_label(status)
        if sink is None:  # an instance of a finished run, or not ours
            name = instance.decode("utf-8", "replace") if instance else "?"
            fmu_log.info("%s [%s] %s", name, label, text)
            return
        sink.messages.append(f"[{label}] {text}")
        if status >= sink.forward_from:
            level = sink.ok_level if status == OK else _STATUS_LEVELS[min(status, 5)]
            cat = category.decode("utf-8", "replace") if category else "-"
            fmu_log.log(level, "%s [%s, %s] %s", sink.name, label, cat, text)
    except Exception:
        pass


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)


def dispatch_log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    """Route one FMU log message to the instance whose sink id is ``env`` (any FMI version)."""
    _dispatch_log(env, instance, status, category, message)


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
    if not str(md.generationTool or "").startswith("PythonFMU"):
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


class Instance:
    """A running instance: the FMU, its raw functions, buffers, lifecycle and log messages.

    This class runs FMI 2.0 co-simulation; :mod:`wmr_cosim.engine.fmi3` and
    :mod:`wmr_cosim.engine.model_exchange` subclass it for FMI 3.0 and model exchange
    (:func:`wmr_cosim.engine.instances.make_instance` picks the class). Subclasses change
    the library class, the functions loaded, the lifecycle calls and the hot calls; the
    algorithms see the same :class:`HotCalls` whatever the kind.
    """

    #: the FMI function names loaded into ``fn`` (raw pointers that return the status)
    FUNCTIONS: tuple[str, ...] = (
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
        "fmi2GetBooleanStatus",
        "fmi2GetRealStatus",
    )
    #: the calls of the inner loop: set Real inputs, step, get Real outputs
    HOT_NAMES = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
    TERMINATE = "fmi2Terminate"
    INSTANTIATE = "fmi2Instantiate"

    def __init__(self, plan: InstancePlan, base_step: float):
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
        self.terminated_at: float | None = None  # fmi2LastSuccessfulTime of a request to end
        self.callbacks: fmi2CallbackFunctions | None = None
        # buffers, made by allocate(); the output buffers are views into the value array
        self.state_c: Any = None
        self.out_real_n = self.conn_real_n = self.in_real_n = 0
        self.out_real_vr: Any = None
        self.out_real_buf: Any = None
        self.conn_real_vr: Any = None
        self.in_real_vr: Any = None
        self.in_real_buf: Any = None
        self.in_real_copies: tuple[tuple[int, int], ...] = ()
        self.in_real_sources: tuple[tuple[int, Any], ...] = ()
        self.in_real_desc: list[str] = []
        self.out_generic: list[tuple[Any, ...]] = []
        self.in_generic: list[tuple[Any, ...]] = []
        self.hot: HotCalls | None = None

    # -- loading ---------------------------------------------------------------------------

    def _library(self, unzipdir: Path) -> Any:
        """fmpy's wrapper of the shared library (loads it)."""
        md = self.plan.md
        return FMU2Slave(
            guid=md.guid,
            unzipDirectory=str(unzipdir),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=self.name,
        )

    def _instantiate(self, fmu_logging: str) -> Any:
        """Instantiate; return the instance pointer (raise if the FMU returned NULL)."""
        self.callbacks = self._make_callbacks(fmu_logging)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=self.logging_on)
        return self.fmu.component

    def load(self, unzipdir: Path, fmu_logging: str) -> None:
        md = self.plan.md
        cwd = os.getcwd()
        try:
            self.fmu = self._library(unzipdir)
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
        for name in self.FUNCTIONS:
            self.fn[name] = raw_function(self.fmu, name)
        self.logging_on = fmu_logging != "off"
        guard_pythonfmu_module(md, unzipdir)
        try:
            self.component = self._instantiate(fmu_logging)
            if not self.component:
                raise RuntimeError("NULL instance")
        except Exception as exc:
            # the instantiate function returned NULL: there is no instance to call or free.
            self.failed = True
            raise self.error(
                f"{self.INSTANTIATE} returned no instance", self.INSTANTIATE, 0.0
            ) from exc
        self.lifecycle = "instantiated"

    def open_log_sink(self, fmu_logging: str) -> int:
        """Start collecting this instance's log messages; return the sink id (its env)."""
        self.sink_id = next(_sink_ids)
        _LOG_SINKS[self.sink_id] = _LogSink(
            self.name,
            self.messages,
            _FORWARD_FROM.get(fmu_logging, len(_STATUS_LABELS)),
            logging.DEBUG if fmu_logging == "debug" else logging.INFO,
        )
        return self.sink_id

    # -- lifecycle (what the master calls to initialize) ------------------------------------

    def setup_experiment(self, t0: float) -> None:
        """Tell the FMU its start time (FMI 2.0 ``fmi2SetupExperiment``, no stop time)."""
        self.call("fmi2SetupExperiment", t0, fmi2False, 0.0, t0, fmi2False, 0.0)

    def enter_initialization(self, t0: float) -> None:
        """Enter initialization mode."""
        self.call("fmi2EnterInitializationMode", t0)
        self.lifecycle = "initializing"

    def exit_initialization(self, t0: float) -> None:
        """Exit initialization mode: the instance is ready to step."""
        self.call("fmi2ExitInitializationMode", t0)
        self.lifecycle = "initialized"

    def _make_callbacks(self, fmu_logging: str) -> fmi2CallbackFunctions:
        self.open_log_sink(fmu_logging)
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
        set_name, step_name, get_name = self.HOT_NAMES
        set_real, get_real = self.fn[set_name], self.fn[get_name]
        do_step = self.fn[step_name] if step_name else None
        hot_set, hot_get = _hot_function(set_real, set_name), _hot_function(get_real, get_name)
        if hot_set is None or hot_get is None:
            component: Any = self.component
            in_vr, in_buf = self.in_real_vr, self.in_real_buf
            out_vr, out_buf, conn_vr = self.out_real_vr, self.out_real_buf, self.conn_real_vr
        else:
            ffi = _ffi()

            def pointer(ctype: str, array: Any) -> Any:
                return ffi.cast(ctype, ctypes.addressof(array))

            set_real, get_real = hot_set, hot_get
            if do_step is not None:
                do_step = _hot_function(do_step, step_name) or do_step
            component = ffi.cast("void *", self.component)
            in_vr = pointer("unsigned int *", self.in_real_vr)
            in_buf = pointer("double *", self.in_real_buf)
            out_vr = pointer("unsigned int *", self.out_real_vr)
            out_buf = pointer("double *", self.out_real_buf)
            conn_vr = pointer("unsigned int *", self.conn_real_vr)
        do_step = self._step_function(do_step)
        set_real, get_real = self._real_functions(set_real, get_real)
        self.hot = HotCalls(
            instance=self,
            component=component,
            set_real=set_real,
            in_vr=in_vr,
            n_in=self.in_real_n,
            in_buf=in_buf,
            in_copies=self.in_real_copies,
            in_sources=self.in_real_sources,
            generic_in=bool(self.in_generic),
            do_step=do_step,
            step_size=self.step_size,
            get_real=get_real,
            out_vr=out_vr,
            n_out=self.out_real_n,
            out_buf=out_buf,
            conn_vr=conn_vr,
            n_conn=self.conn_real_n,
            generic_out=bool(self.out_generic),
        )

    def _step_function(self, do_step: Any) -> Any:
        """The ``do_step(component, t, h, no_set_prior) -> status`` the algorithms call."""
        return do_step

    def _real_functions(self, set_real: Any, get_real: Any) -> tuple[Any, Any]:
        """The ``set_real``/``get_real(component, vr, n, buf) -> status`` of the hot calls."""
        return set_real, get_real

    def state_functions(self) -> tuple[Callable[..., int], Callable[..., int], Callable[..., int]]:
        """``fmi2GetFMUstate``, ``fmi2SetFMUstate``, ``fmi2FreeFMUstate`` (raw, return status)."""
        names = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate")
        for name in names:
            if name not in self.fn:
                self.fn[name] = raw_function(self.fmu, name)
        return self.fn[names[0]], self.fn[names[1]], self.fn[names[2]]

    # -- calls used outside the inner loop --------------------------------------------------

    def error(self, what: str, call: str, t: float, status: str = "error") -> FMUError:
        spec = self.plan.spec
        text = f"instance '{self.name}' ({spec.fmu.name}): {what} at t={format_time(t)}"
        recent = list(self.messages)[-_LOG_LINES:]
        if recent:
            text += "; FMU log: " + " | ".join(recent)
        elif not self.logging_on:
            text += "; no FMU log (fmu_logging='off')"
        else:
            text += "; the FMU logged nothing"
        return FMUError(text, instance=self.name, time=t, call=call, status=status, log=recent)

    #: what the algorithms' FMI 2.0 call names are called for this kind of instance
    CALL_NAMES: dict[str, str] = {}

    def check(self, status: int, call: str, t: float, context: str = "") -> None:
        """Raise FMUError unless ``status`` is OK or warning (warnings are logged)."""
        if status == OK:
            return
        call = self.CALL_NAMES.get(call, call)
        if status == WARNING:
            # Log the first warning of each call; a warning every step would drown the log.
            count = self.warnings[call] = self.warnings.get(call, 0) + 1
            if count == 1:
                log.warning(
                    "%s: %s returned warning at t=%s%s (later ones are counted)",
                    self.name,
                    call,
                    format_time(t),
                    context,
                )
            return
        label = status_label(status)
        if status >= ERROR:
            self.failed = True
        what = f"{call}{context} returned {label}"
        if status == DISCARD and call in ("fmi2DoStep", "fmi3DoStep"):
            what += " (the FMU discarded the step; the master does not retry with a smaller one)"
        elif status == DISCARD and call.startswith("integration"):
            what += (
                " (the solver gave up on this step; try a smaller base step, other "
                "[instances.NAME.solver] settings, or the adaptive algorithm)"
            )
        raise self.error(what, call, t, status=label)

    def accept_termination(self, t: float) -> bool:
        """After fmi2Discard from ``fmi2DoStep(t, h)``: is it the FMU's request to end the run?

        True when ``fmi2GetBooleanStatus(fmi2Terminated)`` answers OK and true and
        ``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` a time in ``[t, t + h]`` (FMI 2.0
        section 4.2.3); that time is then :attr:`terminated_at`. False for any other discard.
        """
        if self.terminated_at is not None:
            return False  # asked once already: another discard is a failure
        flag = fmi2Boolean(fmi2False)
        status = self.fn["fmi2GetBooleanStatus"](
            self.component, FMI2_TERMINATED, ctypes.byref(flag)
        )
        if status != OK or not flag.value:
            return False
        when = fmi2Real(math.nan)
        status = self.fn["fmi2GetRealStatus"](
            self.component, FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(when)
        )
        tol = 1e-9 * max(1.0, abs(t) + self.step_size)
        if status != OK or not t - tol <= when.value <= t + self.step_size + tol:
            log.warning(
                "%s: asked to terminate in fmi2DoStep(%s, %s) but reported the last "
                "successful time %r; treated as a discarded step",
                self.name,
                format_time(t),
                format_time(self.step_size),
                when.value,
            )
            return False
        self.terminated_at = float(when.value)
        log.debug("%s asked to end the simulation at t=%s", self.name, format_time(when.value))
        return True

    def call(self, name: str, t: float, *args: Any) -> None:
        self.check(self.fn[name](self.component, *args), name, t)

    def set_value(self, mv: Any, value: Any, t: float) -> None:
        kind = self.plan.kind(mv)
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

    def check_finite(self, t: float) -> None:
        for j, value in enumerate(self.in_real_buf):
            if not math.isfinite(value):
                raise NonFiniteValueError(
                    f"non-finite value {value!r} for input {self.in_real_desc[j]} at "
                    f"t={format_time(t)}; it was not passed to the FMU",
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

    def read_generic_outputs(self, t: float) -> None:
        for kind, vr, n, buf, values, dest in self.out_generic:
            call = f"fmi2Get{kind}"
            self.check(self.fn[call](self.component, vr, n, buf), call, t)
            dest[:] = values

    def shutdown(self, t: float) -> FMUError | None:
        """Terminate (if initialized) and free, unless the instance failed; return any error."""
        error = None
        if self.failed or self.freed or self.fmu is None:
            return None
        if self.lifecycle == "initialized":
            status = self.fn[self.TERMINATE](self.component)
            self.lifecycle = "terminated"
            try:
                self.check(status, self.TERMINATE, t)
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


class HotCalls(NamedTuple):
    """What the macro-step loops need of one instance, unpacked once per step.

    A NamedTuple: the loops read fields by name, and unpacking it costs what a tuple does.
    ``conn_vr``/``n_conn`` read only the Real outputs that feed other inputs (the prefix of
    the output buffer): what a step that records no row needs. An algorithm that needs every
    output after each step gives the instance ``hot._replace(conn_vr=out_vr, n_conn=n_out)``.
    """

    instance: Instance
    component: Any
    set_real: Any
    in_vr: Any
    n_in: int
    in_buf: Any
    in_copies: tuple[tuple[int, int], ...]  # (input index, value-array slot)
    in_sources: tuple[tuple[int, Any], ...]  # (input index, source t -> value)
    generic_in: bool  # Integer or Boolean inputs too
    do_step: Any
    step_size: float
    get_real: Any
    out_vr: Any
    n_out: int
    out_buf: Any
    conn_vr: Any
    n_conn: int
    generic_out: bool  # Integer or Boolean outputs too
