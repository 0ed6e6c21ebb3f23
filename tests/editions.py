"""Every edition of a component behind the interface of the plain-Python slave classes.

The component tests drive the slave classes directly (``setattr`` for inputs and parameters,
``_output(name)`` for outputs, ``exit_initialization_mode()``, ``do_step(t, h)``).
:func:`make_slave` gives the same interface for the native editions too, through fmpy's
``FMU2Slave`` / ``FMU3Slave`` on the built FMU, so that a test of a component is a test of all
its editions (parametrize over :data:`EDITIONS`). An error status of the FMU becomes a
``ValueError`` with the message the FMU logged, as the Python slave raises it.

The Python edition is the slave class itself: the pythonfmu FMU runs exactly that code.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import shutil
from pathlib import Path
from typing import Any

import pytest

# edition ids used in parametrize: ("python", "2.0") is the slave class the pythonfmu FMU runs
EDITIONS = ("python", "native-fmi2", "native-fmi3")
NATIVE_EDITIONS = ("native-fmi2", "native-fmi3")
FMI_VERSION = {"native-fmi2": "2.0", "native-fmi3": "3.0"}

_extracted: dict[Path, Path] = {}


def native_fmu(model_name: str, edition: str) -> Path:
    """The built native FMU of ``model_name`` (built if stale; skip without a C compiler)."""
    from wmr_cosim import build
    from wmr_cosim.build import native

    if native.find_compiler() is None:
        pytest.skip("no C compiler: the native editions are not built here")
    key = ("native", FMI_VERSION[edition])
    build.build([model_name], log=None, editions=[key])
    return build.fmu_path(model_name, None, *key)


def _unzipped(fmu: Path) -> Path:
    import fmpy

    if fmu not in _extracted:
        path = Path(fmpy.extract(str(fmu)))
        atexit.register(shutil.rmtree, path, ignore_errors=True)
        _extracted[fmu] = path
    return _extracted[fmu]


# fmpy's logger proxy (fmpy.logging.addLoggerProxy, which formats the printf-style FMI 2.0
# message) keeps ONE logger in a global of its C library: the last one registered serves
# every FMU that uses the proxy. So the tests register one module-level logger, alive for the
# process, that hands each message to the list of the instance named by componentEnvironment
# (a per-instance Python logger would be freed with its instance while the proxy still points
# at it: the next message from any FMU then jumps into freed memory).
_SINKS: dict[int, list[str]] = {}


def _dispatch(env, instance, status, category, message) -> None:  # noqa: ARG001
    text = message.decode("utf-8", "replace")
    sink = _SINKS.get(env or 0)
    if sink is None:  # an FMU with fmpy's default callbacks: print as fmpy's logger does
        print(f"[{status}] {text}")
    else:
        sink.append(text)


_LOGGER = None


def _fmi2_callbacks(sink: list[str]):
    """FMI 2.0 callbacks whose messages land in ``sink`` (through the one global logger)."""
    global _LOGGER
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )
    from fmpy.logging import addLoggerProxy

    if _LOGGER is None:
        _LOGGER = fmi2CallbackLoggerTYPE(_dispatch)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _LOGGER
    libc = ctypes.CDLL(None)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
    callbacks.componentEnvironment = id(sink)
    _SINKS[id(sink)] = sink
    addLoggerProxy(ctypes.byref(callbacks))
    return callbacks


class NativeSlave:
    """A native FMU instance that looks like a ComponentSlave to the tests.

    Args:
        model_name: the component's FMU model name.
        edition: ``"native-fmi2"`` or ``"native-fmi3"``.
        instance_name: the FMI instance name.
    """

    def __init__(self, model_name: str, edition: str, instance_name: str = "under_test"):
        import fmpy

        fmu = native_fmu(model_name, edition)
        unzipdir = _unzipped(fmu)
        md = fmpy.read_model_description(str(unzipdir))
        d = self.__dict__
        d["_md"] = md
        d["_messages"] = []
        d["_vars"] = {v.name: v for v in md.modelVariables}
        d["PORTS"] = _ports(model_name)
        d["_fmi3"] = edition == "native-fmi3"
        if self._fmi3:
            from fmpy.fmi3 import FMU3Slave

            fmu_obj = FMU3Slave(
                guid=md.guid,
                unzipDirectory=str(unzipdir),
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=instance_name,
            )

            def log(env, status, category, message):  # noqa: ARG001
                self._messages.append(message.decode())

            fmu_obj.instantiate(logMessage=log)
        else:
            from fmpy.fmi2 import FMU2Slave

            fmu_obj = FMU2Slave(
                guid=md.guid,
                unzipDirectory=str(unzipdir),
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=instance_name,
            )
            log = None
            callbacks = _fmi2_callbacks(self._messages)
            d["_callbacks"] = callbacks  # kept alive with the instance
            fmu_obj.instantiate(callbacks=callbacks)
        d["_fmu"] = fmu_obj
        d["_log_fn"] = log
        d["_initialized"] = False
        d["modelName"] = model_name

    # -- the ComponentSlave-like interface ------------------------------------------------------
    def _call(self, fn, *args):
        from fmpy.fmi1 import FMICallException

        del self._messages[:]
        try:
            return fn(*args)
        except FMICallException as err:
            text = "; ".join(self._messages) or f"status {err.status}"
            raise ValueError(text) from None

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "_output_cache":  # what the tests do after setting inputs: nothing to do
            return
        var = self._vars.get(name)
        if var is None:
            raise AttributeError(f"{self.modelName} has no variable {name!r}")
        vr = [var.valueReference]
        if var.type == "String":
            setter = self._fmu.setString
            value = [str(value)]
        elif var.type in ("Integer", "Int32"):
            setter = self._fmu.setInteger if not self._fmi3 else self._fmu.setInt32
            value = [int(value)]
        else:
            setter = self._fmu.setReal if not self._fmi3 else self._fmu.setFloat64
            value = [float(value)]
        self._call(setter, vr, value)

    def __getattr__(self, name: str) -> Any:
        var = self.__dict__["_vars"].get(name)
        if var is None:
            raise AttributeError(name)
        return self._output(name)

    def _output(self, name: str) -> float:
        var = self._vars[name]
        if var.type in ("Integer", "Int32"):
            getter = self._fmu.getInteger if not self._fmi3 else self._fmu.getInt32
        elif var.type == "String":
            return self._call(self._fmu.getString, [var.valueReference])[0].decode()
        else:
            getter = self._fmu.getReal if not self._fmi3 else self._fmu.getFloat64
        return self._call(getter, [var.valueReference])[0]

    def exit_initialization_mode(self) -> None:
        if self._fmi3:
            self._call(self._fmu.enterInitializationMode)
        else:
            self._call(self._fmu.setupExperiment, None, 0.0)
            self._call(self._fmu.enterInitializationMode)
        self._call(self._fmu.exitInitializationMode)
        self.__dict__["_initialized"] = True

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self._initialized:
            self.exit_initialization_mode()
        self._call(self._fmu.doStep, current_time, step_size)
        return True

    def outputs(self) -> dict[str, float]:
        """All outputs in one getReal/getFloat64 call (the order of the Port table)."""
        names = [p.name for p in self.PORTS if p.causality == "output"]
        vrs = [self._vars[n].valueReference for n in names]
        getter = self._fmu.getReal if not self._fmi3 else self._fmu.getFloat64
        return dict(zip(names, self._call(getter, vrs), strict=True))

    def free(self) -> None:
        """Terminate and free the instance (also done when the object is collected)."""
        fmu = self.__dict__.pop("_fmu", None)
        if fmu is not None:
            fmu.terminate()
            fmu.freeInstance()
        _SINKS.pop(id(self.__dict__.get("_messages")), None)

    def __del__(self) -> None:
        # a failed instance cannot be freed more than this
        with contextlib.suppress(Exception):
            self.free()


def _ports(model_name: str) -> tuple:
    import importlib

    from wmr_cosim.build import COMPONENTS

    package, class_name = COMPONENTS[model_name]
    module = importlib.import_module(f"wmr_components.{package}.slave")
    return getattr(module, class_name).PORTS


def make_slave(model_name: str, edition: str, instance_name: str = "under_test") -> Any:
    """A new, not yet initialized instance of a component in one edition.

    Args:
        model_name: ``TricyclePlant``, ``MotorControl`` or ``PathController``.
        edition: one of :data:`EDITIONS`.
        instance_name: the instance name.
    """
    if edition == "python":
        import importlib

        from wmr_cosim.build import COMPONENTS

        package, class_name = COMPONENTS[model_name]
        module = importlib.import_module(f"wmr_components.{package}.slave")
        return getattr(module, class_name)(instance_name=instance_name)
    return NativeSlave(model_name, edition, instance_name)
