"""FMI 3.0 co-simulation instances: the engine's instance seam for ``fmpy.fmi3.FMU3Slave``.

:class:`Instance3` gives the algorithms the same :class:`~wmr_cosim.engine.instance.HotCalls`
as an FMI 2.0 instance: ``fmi3SetFloat64``/``fmi3GetFloat64`` take the number of values as a
fifth argument and ``fmi3DoStep`` four more output pointers, so the hot calls are thin
wrappers with the FMI 2.0 argument order around fmpy's raw pointers (called through cffi where
it is installed). Float64 goes through the master's fast path (one call per step for all
inputs, one for all outputs); Float32, the integer types and Boolean are exchanged once per
step per type; String (and Binary) only as parameters. Arrays occupy one slot per element of
the value array (row-major) and connect whole.

The instance is created with ``eventModeUsed = false`` and ``earlyReturnAllowed = false``:
the FMU handles its events inside ``fmi3DoStep``. Clocks, event mode and scheduled execution
are refused by the plan (:mod:`wmr_cosim.engine.plan`). An FMU that sets
``terminateSimulation`` in ``fmi3DoStep`` ends the run at its ``lastSuccessfulTime``, as an
FMI 2.0 FMU's request does (:mod:`wmr_cosim.engine.algorithms`).
"""

from __future__ import annotations

import ctypes
import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi3 import (
    FMU3Slave,
    fmi3Boolean,
    fmi3Float64,
    fmi3InstanceEnvironment,
    fmi3IntermediateUpdateCallback,
    fmi3LogMessageCallback,
    fmi3ValueReference,
)

from wmr_cosim.engine.instance import Instance, dispatch_log, ffi, raw_function
from wmr_cosim.engine.model_description import element_count

log = logging.getLogger(__name__)

# The C type of one element of each FMI 3.0 get/set family (plan.kind of a variable).
CTYPES: dict[str, Any] = {
    "Real": ctypes.c_double,
    "Float32": ctypes.c_float,
    "Int8": ctypes.c_int8,
    "UInt8": ctypes.c_uint8,
    "Int16": ctypes.c_int16,
    "UInt16": ctypes.c_uint16,
    "Int32": ctypes.c_int32,
    "UInt32": ctypes.c_uint32,
    "Int64": ctypes.c_int64,
    "UInt64": ctypes.c_uint64,
    "Boolean": ctypes.c_bool,
    "String": ctypes.c_char_p,
}


# The C name of each type (for cffi signatures).
C_NAMES = {
    "Real": "double",
    "Float32": "float",
    "Int8": "int8_t",
    "UInt8": "uint8_t",
    "Int16": "int16_t",
    "UInt16": "uint16_t",
    "Int32": "int32_t",
    "UInt32": "uint32_t",
    "Int64": "int64_t",
    "UInt64": "uint64_t",
    "Boolean": "bool",
}


def function_suffix(kind: str) -> str:
    """``fmi3Get<suffix>``/``fmi3Set<suffix>`` of a get/set family (``"Real"`` is Float64)."""
    return "Float64" if kind == "Real" else kind


def _log3(env: Any, status: int, category: bytes, message: bytes) -> None:
    # FMI 3.0 messages arrive formatted (no varargs); route them like FMI 2.0 ones.
    dispatch_log(env, b"", status, category, message)


#: the one FMI 3.0 logger callback of the process (the instance environment is the sink id)
FMI3_LOGGER = fmi3LogMessageCallback(_log3)
_NO_INTERMEDIATE_UPDATE = fmi3IntermediateUpdateCallback()


class FMI3Calls:
    """What FMI 3.0 co-simulation and model-exchange instances share (a mixin of
    :class:`~wmr_cosim.engine.instance.Instance` subclasses): the lifecycle, typed get/set of
    all FMI 3.0 types and arrays, buffers and the Float64 hot-call wrappers."""

    TERMINATE = "fmi3Terminate"
    CALL_NAMES = {
        "fmi2SetReal": "fmi3SetFloat64",
        "fmi2GetReal": "fmi3GetFloat64",
        "fmi2DoStep": "fmi3DoStep",
        "fmi2GetFMUstate": "fmi3GetFMUState",
        "fmi2SetFMUstate": "fmi3SetFMUState",
        "fmi2FreeFMUstate": "fmi3FreeFMUState",
    }
    COMMON_FUNCTIONS: tuple[str, ...] = (
        "fmi3EnterInitializationMode",
        "fmi3ExitInitializationMode",
        "fmi3Terminate",
        *(f"fmi3{op}{function_suffix(kind)}" for kind in CTYPES for op in ("Get", "Set")),
    )

    # -- lifecycle --------------------------------------------------------------------------

    def setup_experiment(self: Any, t0: float) -> None:
        # FMI 3.0 has no setup call: the start time goes with initialization mode.
        pass

    def enter_initialization(self: Any, t0: float) -> None:
        # no tolerance, no stop time (the FMU's own t + h may land a rounding error past it)
        self.call("fmi3EnterInitializationMode", t0, False, 0.0, t0, False, 0.0)
        self.lifecycle = "initializing"

    def exit_initialization(self: Any, t0: float) -> None:
        self.call("fmi3ExitInitializationMode", t0)
        self.lifecycle = "initialized"

    def resource_path(self: Any) -> bytes:
        return (os.path.join(self.fmu.unzipDirectory, "resources") + os.path.sep).encode()

    # -- values outside the inner loop ------------------------------------------------------

    def set_value(self: Any, mv: Any, value: Any, t: float) -> None:
        kind = self.plan.kind(mv)
        values = list(value) if isinstance(value, list | tuple) else [value]
        ctype = CTYPES.get(kind)
        if ctype is None:
            raise self.error(f"cannot set {mv.name}: type {mv.type} is not supported", "", t)
        if kind == "String":
            converted = [str(v).encode("utf-8") for v in values]
        elif kind in ("Real", "Float32"):
            converted = [float(v) for v in values]
        elif kind == "Boolean":
            converted = [bool(v) for v in values]
        else:
            converted = [int(v) for v in values]
        vr = (fmi3ValueReference * 1)(mv.valueReference)
        buf = (ctype * len(converted))(*converted)
        call = f"fmi3Set{function_suffix(kind)}"
        status = self.fn[call](self.component, vr, 1, buf, len(converted))
        self.check(status, call, t, context=f" (setting {self.name}.{mv.name} = {value!r})")

    # -- buffers ----------------------------------------------------------------------------

    def allocate(self: Any, state: np.ndarray, state_c: Any) -> None:
        """Value-reference arrays and buffers; the Float64 output buffer is a view of ``state``."""
        plan = self.plan
        self.state_c = state_c
        slot = plan.first_slot
        real = plan.reads["Real"]
        n = sum(element_count(v) for v in real)
        self.out_real_n = n
        self.out_nvr = len(real)
        self.out_real_vr = (fmi3ValueReference * len(real))(*(v.valueReference for v in real))
        self.out_real_buf = (fmi3Float64 * n).from_buffer(state, 8 * slot)
        # connected outputs come first (the plan sorts them so); n_connected_real counts elements
        k, count = 0, 0
        while k < len(real) and count < plan.n_connected_real:
            count += element_count(real[k])
            k += 1
        self.conn_real_n = count
        self.conn_nvr = k
        self.conn_real_vr = (fmi3ValueReference * k)(*(v.valueReference for v in real[:k]))
        slot += n
        self.out_generic = []
        self._out_slots: list[int] = []
        for kind, reads in plan.reads.items():
            if kind == "Real" or not reads:
                continue
            m = sum(element_count(v) for v in reads)
            vr = (fmi3ValueReference * len(reads))(*(v.valueReference for v in reads))
            buf = (CTYPES[kind] * m)()
            self.out_generic.append(
                (kind, vr, len(reads), buf, np.ctypeslib.as_array(buf), state[slot : slot + m], m)
            )
            self._out_slots.append(slot)
            slot += m

        feeds = plan.inputs["Real"]
        n = sum(f.size for f in feeds)
        self.in_real_n = n
        self.in_nvr = len(feeds)
        self.in_real_vr = (fmi3ValueReference * len(feeds))(*(f.var.valueReference for f in feeds))
        self.in_real_buf = (fmi3Float64 * n)()
        copies, sources, desc = [], [], []
        j = 0
        for f in feeds:
            for e in range(f.size):
                if f.slot is not None:
                    copies.append((j, f.slot + e))
                suffix = f"[{e + 1}]" if f.size > 1 else ""
                desc.append(f"{self.name}.{f.var.name}{suffix} ({f.origin})")
                j += 1
            if f.source is not None:
                sources.append((j - 1, f.source))
        self.in_real_copies, self.in_real_sources = tuple(copies), tuple(sources)
        self.in_real_desc = desc
        self.in_generic = []
        for kind, feeds in plan.inputs.items():
            if kind == "Real" or not feeds:
                continue
            m = sum(f.size for f in feeds)
            vr = (fmi3ValueReference * len(feeds))(*(f.var.valueReference for f in feeds))
            buf = (CTYPES[kind] * m)()
            element_copies = []
            j = 0
            for f in feeds:
                for e in range(f.size):
                    element_copies.append((j, f.slot + e))
                    j += 1
            self.in_generic.append((kind, vr, len(feeds), buf, tuple(element_copies), m))
        self._prepare_hot_calls()
        self._prepare_generic_calls()
        if self.out_generic and self.out_real_n:
            # The Float64 read of a step comes just before read_generic_outputs: the value
            # references it is given (the HotCalls' out_vr object, or conn_vr) say whether
            # this step records a row, so other types that feed nothing are read only then.
            raw, vr_count = self._raw_get_real, {self.out_real_n: self.out_nvr,
                                                  self.conn_real_n: self.conn_nvr}  # fmt: skip

            def get_float64(
                c: Any, vr: Any, n: int, buf: Any, _f: Any = raw, _all: Any = self.hot.out_vr
            ) -> int:
                self._full_read = vr is _all
                return _f(c, vr, vr_count[n], buf, n)

            self.hot = self.hot._replace(get_real=get_float64)

    def _prepare_generic_calls(self: Any) -> None:
        """cffi calls for the non-Float64 types, read and set every step (None: no cffi).

        A ctypes call with its argument conversion costs about 1 us, a NumPy slice assignment
        as much: with five types that would be most of a cheap FMU's step.
        """
        self._fast_out = self._fast_in = None
        cffi = ffi()
        if cffi is None:
            return
        component = cffi.cast("void *", self.component)

        def pointer(ctype: str, array: Any) -> Any:
            return cffi.cast(ctype, ctypes.addressof(array))

        def function(name: str, kind: str, const: str) -> Any:
            fn = self.fn[name]
            if not isinstance(fn, ctypes._CFuncPtr):
                return None
            address = ctypes.cast(fn, ctypes.c_void_p).value
            c_type = C_NAMES[kind]
            signature = f"int (*)(void *, const unsigned int *, size_t, {const}{c_type} *, size_t)"
            return cffi.cast(signature, address)

        out, conn = [], []
        for (kind, vr, nvr, buf, _values, _dest, m), slot in zip(
            self.out_generic, self._out_slots, strict=True
        ):
            call = f"fmi3Get{function_suffix(kind)}"
            fn = function(call, kind, "")
            if fn is None:
                return
            # the connected ones come first (the plan sorts them so): a step that records no
            # row reads only those
            reads = self.plan.reads[kind]
            nvr_conn = sum(v.name in self.plan.connected for v in reads)
            m_conn = sum(element_count(v) for v in reads[:nvr_conn])
            pairs = tuple((j, slot + j) for j in range(m))
            vr_c, buf_c = pointer("unsigned int *", vr), pointer(f"{C_NAMES[kind]} *", buf)
            out.append((fn, component, vr_c, nvr, buf_c, m, pairs, call))
            if nvr_conn:
                conn.append((fn, component, vr_c, nvr_conn, buf_c, m_conn, pairs[:m_conn], call))
        inputs = []
        for kind, vr, nvr, buf, copies, m in self.in_generic:
            call = f"fmi3Set{function_suffix(kind)}"
            fn = function(call, kind, "const ")
            if fn is None:
                return
            convert = bool if kind == "Boolean" else float if kind == "Float32" else int
            values = pointer(f"{C_NAMES[kind]} *", buf)
            inputs.append((fn, component, pointer("unsigned int *", vr), nvr, values, m,
                           copies, convert, call))  # fmt: skip
        self._fast_out, self._fast_conn, self._fast_in = tuple(out), tuple(conn), tuple(inputs)

    def _real_functions(self: Any, set_real: Any, get_real: Any) -> tuple[Any, Any]:
        # fmi3Set/GetFloat64 take (instance, vrs, nvr, values, nValues): the HotCalls
        # pass (instance, vrs, nValues, values), so the wrappers add the vr count.
        n_in, nvr_in = self.in_real_n, self.in_nvr
        vr_count = {self.out_real_n: self.out_nvr, self.conn_real_n: self.conn_nvr}
        no_arrays = all(n == m for n, m in vr_count.items())
        self._full_read = False

        self._raw_get_real = get_real
        if no_arrays:

            def get_float64(c: Any, vr: Any, n: int, buf: Any, _f: Any = get_real) -> int:
                return _f(c, vr, n, buf, n)

        else:

            def get_float64(c: Any, vr: Any, n: int, buf: Any, _f: Any = get_real) -> int:
                return _f(c, vr, vr_count[n], buf, n)

        if n_in == nvr_in:

            def set_float64(c: Any, vr: Any, n: int, buf: Any, _f: Any = set_real) -> int:
                return _f(c, vr, n, buf, n)

        else:

            def set_float64(c: Any, vr: Any, n: int, buf: Any, _f: Any = set_real) -> int:
                return _f(c, vr, nvr_in, buf, n)

        return set_float64, get_float64

    def set_generic_inputs(self: Any, t: float) -> None:
        state_c = self.state_c
        if self._fast_in is not None:
            for fn, c, vr, nvr, buf, m, copies, convert, call in self._fast_in:
                for j, k in copies:
                    buf[j] = convert(state_c[k])
                status = fn(c, vr, nvr, buf, m)
                if status:
                    self.check(status, call, t)
            return
        for kind, vr, nvr, buf, copies, m in self.in_generic:
            if kind == "Boolean":
                for j, k in copies:
                    buf[j] = state_c[k] != 0.0
            elif kind == "Float32":
                for j, k in copies:
                    buf[j] = state_c[k]
            else:
                for j, k in copies:
                    buf[j] = int(state_c[k])
            call = f"fmi3Set{function_suffix(kind)}"
            self.check(self.fn[call](self.component, vr, nvr, buf, m), call, t)

    def read_generic_outputs(self: Any, t: float) -> None:
        if self._fast_out is not None:
            # (see allocate: after a Float64 read of only the connected outputs, only the
            # other types' connected outputs are read)
            calls = self._fast_out if self._full_read or not self.out_real_n else self._fast_conn
            self._full_read = False
            state_c = self.state_c
            for fn, c, vr, nvr, buf, m, pairs, call in calls:
                status = fn(c, vr, nvr, buf, m)
                if status:
                    self.check(status, call, t)
                for j, k in pairs:
                    state_c[k] = buf[j]
            return
        for kind, vr, nvr, buf, values, dest, m in self.out_generic:
            call = f"fmi3Get{function_suffix(kind)}"
            self.check(self.fn[call](self.component, vr, nvr, buf, m), call, t)
            dest[:] = values

    termination_request: tuple[float, float] | None = None  # (t of the step, t_s)

    def accept_termination(self: Any, t: float) -> bool:
        """After a discard from the step at ``t``: did the FMU ask to end the run there?

        True when the step set ``terminateSimulation`` (FMI 3.0) or the model-exchange
        integration met a request to terminate; :attr:`terminated_at` is then the last time
        the FMU reached (``lastSuccessfulTime``), kept within the step.
        """
        request, self.termination_request = self.termination_request, None
        if self.terminated_at is not None or request is None or request[0] != t:
            return False
        t_s = request[1]
        if not t <= t_s <= t + self.step_size * (1 + 1e-9) + 1e-12:
            t_s = t + self.step_size  # an FMU that reports no time: the end of its step
        self.terminated_at = t_s
        log.debug("%s asked to end the simulation at t=%s", self.name, t_s)
        return True

    def state_functions(self: Any) -> tuple[Any, Any, Any]:
        """``fmi3GetFMUState``, ``fmi3SetFMUState``, ``fmi3FreeFMUState`` (raw, return status)."""
        names = ("fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState")
        for name in names:
            if name not in self.fn:
                self.fn[name] = raw_function(self.fmu, name)
        return self.fn[names[0]], self.fn[names[1]], self.fn[names[2]]


class Instance3(FMI3Calls, Instance):
    """A running FMI 3.0 co-simulation instance (see the module docstring)."""

    FUNCTIONS = (
        *FMI3Calls.COMMON_FUNCTIONS,
        "fmi3DoStep",
    )
    HOT_NAMES = ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64")
    INSTANTIATE = "fmi3InstantiateCoSimulation"

    def _library(self, unzipdir: Path) -> Any:
        md = self.plan.md
        return FMU3Slave(
            guid=md.guid,
            unzipDirectory=str(unzipdir),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=self.name,
        )

    def _instantiate(self, fmu_logging: str) -> Any:
        env = self.open_log_sink(fmu_logging)
        self._no_required = (fmi3ValueReference * 0)()
        component = self.fmu.fmi3InstantiateCoSimulation(
            self.name.encode("utf-8"),
            self.plan.md.guid.encode("utf-8"),
            self.resource_path(),
            fmi3Boolean(False),  # visible
            fmi3Boolean(self.logging_on),
            fmi3Boolean(False),  # eventModeUsed: the FMU handles its events in fmi3DoStep
            fmi3Boolean(False),  # earlyReturnAllowed
            self._no_required,
            0,
            fmi3InstanceEnvironment(env),
            FMI3_LOGGER,
            _NO_INTERMEDIATE_UPDATE,
        )
        self.fmu.component = component  # fmpy's freeInstance() frees this one
        return component

    def _step_function(self, do_step: Any) -> Any:
        # fmi3DoStep's four outputs go to buffers made once; terminateSimulation is checked
        # after each step (eventHandlingNeeded is only informative without event mode).
        cffi = ffi()
        if cffi is not None and not isinstance(do_step, ctypes._CFuncPtr):
            flags = cffi.new("bool[3]")
            last = cffi.new("double *")
            event, terminate, early = flags + 0, flags + 1, flags + 2
        else:
            self._step_flags = (fmi3Boolean * 3)()
            self._last_time = fmi3Float64()
            flags = self._step_flags
            base = ctypes.addressof(flags)
            size = ctypes.sizeof(fmi3Boolean)
            event, terminate, early = (
                ctypes.cast(base + k * size, ctypes.POINTER(fmi3Boolean)) for k in range(3)
            )
            last = ctypes.pointer(self._last_time)

        def step(
            c: Any,
            t: float,
            h: float,
            no_set_prior: int,
            _f: Any = do_step,
            _e: Any = event,
            _t: Any = terminate,
            _r: Any = early,
            _l: Any = last,
            _flags: Any = flags,
        ) -> int:
            # (the pointers are default arguments: locals are the cheapest lookups)
            status = _f(c, t, h, no_set_prior, _e, _t, _r, _l)
            if _flags[1] and status <= 1:
                # a request to end the run: reported as a discard, which the algorithm
                # answers with accept_termination (the FMI 2.0 path's convention)
                _flags[1] = False
                self.termination_request = (t, float(_l[0]))
                return 2  # fmi3Discard
            return status

        return step


__all__ = ["CTYPES", "FMI3_LOGGER", "FMI3Calls", "Instance3", "function_suffix"]
