"""wmr-cosim: FMI co-simulation of a tricycle mobile robot and a generic fmpy-based master.

The Python API (``docs/api.md``)::

    import wmr_cosim

    result = wmr_cosim.simulate("scenarios/paper_fig4.toml", params={"path.k": 2.0})
    wmr_cosim.plot(result, "out/")

The names below are imported on first use, so ``import wmr_cosim`` stays cheap (the master
and fmpy are loaded by the first call that needs them).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from wmr_cosim.version import __version__

__all__ = [
    "PLOT_KINDS",
    "AlgebraicLoopError",
    "BuildError",
    "CoSimulation",
    "Connection",
    "ConnectionSpecError",
    "FMUError",
    "FMULoadError",
    "InstanceConfig",
    "InstanceSpec",
    "IsolatedRunError",
    "NonFiniteValueError",
    "ResultsFileError",
    "Result",
    "Scenario",
    "ScenarioError",
    "SetupError",
    "SimulationResult",
    "WmrCosimError",
    "__version__",
    "build_fmus",
    "configure",
    "end_process",
    "load",
    "plot",
    "simulate",
    "summary",
]

# public name -> module that defines it
_EXPORTS = {
    **dict.fromkeys(
        (
            "load",
            "configure",
            "simulate",
            "plot",
            "summary",
            "build_fmus",
            "end_process",
            "SimulationResult",
        ),
        "wmr_cosim.api",
    ),
    "PLOT_KINDS": "wmr_cosim.api",
    "Result": "wmr_cosim.engine.results",
    "Scenario": "wmr_cosim.scenario",
    "InstanceConfig": "wmr_cosim.scenario",
    "CoSimulation": "wmr_cosim.engine.master",
    "InstanceSpec": "wmr_cosim.engine.master",
    "Connection": "wmr_cosim.engine.master",
    **dict.fromkeys(
        (
            "WmrCosimError",
            "ScenarioError",
            "ConnectionSpecError",
            "AlgebraicLoopError",
            "FMUError",
            "FMULoadError",
            "NonFiniteValueError",
            "BuildError",
            "IsolatedRunError",
            "ResultsFileError",
            "SetupError",
        ),
        "wmr_cosim.errors",
    ),
}

if TYPE_CHECKING:
    from wmr_cosim.api import (
        PLOT_KINDS,
        SimulationResult,
        build_fmus,
        configure,
        load,
        plot,
        simulate,
        summary,
    )
    from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
    from wmr_cosim.engine.results import Result
    from wmr_cosim.errors import (
        AlgebraicLoopError,
        BuildError,
        ConnectionSpecError,
        FMUError,
        FMULoadError,
        IsolatedRunError,
        NonFiniteValueError,
        ResultsFileError,
        ScenarioError,
        SetupError,
        WmrCosimError,
    )
    from wmr_cosim.scenario import InstanceConfig, Scenario


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'wmr_cosim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
