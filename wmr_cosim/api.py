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
| ``memory_limit`` | ``--memory-limit MB`` | - | - |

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

import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from wmr_cosim.engine.results import Result
from wmr_cosim.errors import IsolatedRunError, ScenarioError
from wmr_cosim.robot.run import SimulationResult, as_scenario, build_fmus, configure, simulate
from wmr_cosim.scenario import PLOT_KINDS as SCENARIO_PLOT_KINDS
from wmr_cosim.scenario import Scenario
from wmr_cosim.scenario import load as scenario_load

__all__ = [
    "PLOT_KINDS",
    "IsolatedRunError",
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
PLOT_KINDS: tuple[str, ...] = tuple(SCENARIO_PLOT_KINDS)


def load(path: str | Path) -> Scenario:
    """Read and check a scenario file: TOML (``.toml``) or SSP 1.0 (``.ssp``, ``.ssd``).

    SSP files are read by :func:`wmr_cosim.scenario.ssp.load_ssp` (imported only when needed): the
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
    return scenario_load(path)


def _scenario_of(result: Result, scenario: Scenario | str | Path | None) -> Scenario:
    if scenario is not None:
        return as_scenario(scenario)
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
    from wmr_cosim.robot import report as robot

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

    ``final_along_track_position`` (e_x, the along-track coordinate), ``final_e_y``,
    ``final_e_theta`` (last row), ``max_abs_e_y_minus_eq12``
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
    from wmr_cosim.robot import report as robot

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

    from wmr_cosim.scenario.ssp.archive import remove_extracted

    remove_extracted()  # os._exit skips atexit, which would have removed them
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
