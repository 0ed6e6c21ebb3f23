"""Checks shared by the tests of the alternative controllers (PurePursuit, Stanley,
PIMotorControl), on the plain-Python slave classes and on their built FMUs."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np


def make_slave(cls: type, parameters: Mapping[str, Any] | None = None) -> Any:
    """An initialized slave with ``parameters`` set (as in initialization mode)."""
    slave = cls(instance_name="under_test")
    for name, value in (parameters or {}).items():
        setattr(slave, name, value)
    slave.exit_initialization_mode()
    return slave


def set_inputs(slave: Any, values: Mapping[str, float]) -> None:
    """What fmi2SetReal does: set the values and drop the output cache."""
    for name, value in values.items():
        setattr(slave, name, value)
    slave._output_cache = None


def outputs(slave: Any) -> dict[str, float]:
    """All outputs at the current communication point (get-after-set)."""
    return {p.name: slave._output(p.name) for p in slave.PORTS if p.causality == "output"}


def observed_dependencies(
    cls: type, parameters: Mapping[str, Any], inputs: Mapping[str, float], steps: int = 3
) -> dict[str, set[str]]:
    """Output -> inputs whose perturbation changes it within a communication point."""
    slave = make_slave(cls, parameters)
    for k in range(steps):
        set_inputs(slave, inputs)
        slave.do_step(k * 1e-3, 1e-3)
    set_inputs(slave, inputs)
    base = outputs(slave)
    seen: dict[str, set[str]] = {o: set() for o in base}
    for name, value in inputs.items():
        set_inputs(slave, {name: value + 0.0137 * (1.0 + abs(value))})
        for o, v in outputs(slave).items():
            if v != base[o]:
                seen[o].add(name)
        set_inputs(slave, {name: value})
        assert outputs(slave) == base, "setting an input back must restore the outputs"
    return seen


def declared_dependencies(cls: type) -> dict[str, set[str]]:
    """Output -> inputs declared in the Port table."""
    return {p.name: set(p.depends_on) for p in cls.PORTS if p.causality == "output"}


def state_replay(
    cls: type, parameters: Mapping[str, Any], inputs: Callable[[int], Mapping[str, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """Outputs of steps 20..59, then the same steps again from the state saved at step 20
    (serialized through JSON-like copies as pythonfmu does)."""
    import json

    slave = make_slave(cls, parameters)

    def run(k0: int, n: int) -> np.ndarray:
        rows = []
        for k in range(k0, k0 + n):
            set_inputs(slave, inputs(k))
            slave.do_step(k * 1e-2, 1e-2)
            rows.append(list(outputs(slave).values()))
        return np.array(rows)

    run(0, 20)
    state = json.loads(json.dumps(slave._get_fmu_state()))
    first = run(20, 40)
    slave._set_fmu_state(state)
    return first, run(20, 40)


def fmu_child(fmu: str, parameters: dict, inputs: dict, n: int) -> dict[str, float]:
    """In a child process: the FMU through fmpy for n steps with constant inputs; outputs."""
    import fmpy

    result = fmpy.simulate_fmu(
        fmu,
        start_values=parameters,
        input=_constant_input(inputs, n),
        stop_time=n * 1e-2,
        output_interval=1e-2,
        fmi_type="CoSimulation",
    )
    return {name: float(result[name][-1]) for name in result.dtype.names if name != "time"}


def _constant_input(inputs: dict, n: int) -> np.ndarray:
    dtype = [("time", np.float64)] + [(k, np.float64) for k in inputs]
    signal = np.zeros(2, dtype=dtype)
    signal["time"] = [0.0, n * 1e-2]
    for k, v in inputs.items():
        signal[k] = v
    return signal


def close(a: float, b: float, tol: float) -> bool:
    """|a - b| <= tol (NaN never close)."""
    return math.isfinite(a) and math.isfinite(b) and abs(a - b) <= tol
