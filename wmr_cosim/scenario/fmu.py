"""One FMU file as a scenario, and a readable description of an FMU (``run X.fmu``, ``info X.fmu``).

As ``fmpy simulate`` and ``cosim run`` do, ``wmr-cosim run X.fmu`` runs a single FMU: its
``DefaultExperiment`` gives the times (start 0 s, stop 1 s and a step of (stop - start) / 500
when it says nothing, as ``fmpy.simulate_fmu`` does), every output is recorded, and its
inputs keep their start values. ``wmr-cosim info X.fmu`` lists the variables (causality,
variability, type, unit, start, description) and the capabilities of the FMU.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from wmr_cosim.errors import FMULoadError
from wmr_cosim.scenario.model import InstanceConfig, Scenario

__all__ = ["describe_fmu", "fmu_scenario", "read_fmu_description"]

_DEFAULT_STOP = 1.0  # s, fmpy.simulate_fmu's default stop time
_DEFAULT_POINTS = 500  # fmpy.simulate_fmu's default output interval is (stop - start) / 500


def read_fmu_description(path: str | Path) -> Any:
    """fmpy's model description of the FMU at ``path`` (checked as an archive first).

    Raises:
        FMULoadError: not a file, not a safe zip archive, or no readable model description.
    """
    import fmpy

    from wmr_cosim.engine.archive import ArchiveError, check_archive

    path = Path(path)
    if not path.is_file():
        raise FMULoadError("no such FMU file", path=path)
    try:
        check_archive(path)
        return fmpy.read_model_description(str(path), validate=False)
    except ArchiveError as exc:
        raise FMULoadError(f"not a readable FMU: {exc.reason}", path=path) from exc
    except Exception as exc:
        raise FMULoadError(f"not a readable FMU: {exc}", path=path) from exc


def _instance_name(md: Any, path: Path) -> str:
    """A short instance name: the model identifier (names in the results are ``name.var``)."""
    cs = md.coSimulation
    raw = cs.modelIdentifier if cs is not None else (md.modelName or path.stem)
    name = re.sub(r"[^A-Za-z0-9_]", "_", raw)
    return name or "fmu"


def fmu_scenario(path: str | Path) -> Scenario:
    """A scenario that runs the FMU at ``path`` alone with its default experiment.

    Args:
        path: an FMI 2.0 co-simulation FMU.

    Returns:
        A :class:`~wmr_cosim.scenario.Scenario` with one instance (named after the model
        identifier), no connections and no sources; all outputs recorded.

    Raises:
        FMULoadError: the file is not a readable FMU.
    """
    path = Path(path)
    md = read_fmu_description(path)
    experiment = md.defaultExperiment
    start = _number(getattr(experiment, "startTime", None), 0.0)
    stop = _number(getattr(experiment, "stopTime", None), start + _DEFAULT_STOP)
    if stop <= start:
        stop = start + _DEFAULT_STOP
    step = _number(getattr(experiment, "stepSize", None), (stop - start) / _DEFAULT_POINTS)
    n_steps = round((stop - start) / step)
    if n_steps < 1 or abs(start + n_steps * step - stop) > 1e-9 * max(1.0, abs(stop)):
        # the master needs stop on the grid: keep the FMU's step, end on the grid point past it
        n_steps = max(1, -int(-(stop - start) // step))
        stop = start + n_steps * step
    name = _instance_name(md, path)
    return Scenario(
        path=path.resolve(),
        name=path.stem,
        description=md.description or f"{md.modelName} ({path.name}) alone",
        # run alone, as fmpy simulate does: every input keeps its start value, on purpose
        instances={
            name: InstanceConfig(
                name=name,
                fmu=str(path.resolve()),
                unconnected_inputs=[v.name for v in md.modelVariables if v.causality == "input"],
            )
        },
        connections=[],
        sources={},
        start_time=start,
        stop_time=stop,
        base_step=step,
    )


def _number(value: Any, default: float) -> float:
    try:
        return float(value) if value not in (None, "") else default
    except (TypeError, ValueError):
        return default


_CAPABILITIES = (
    ("canHandleVariableCommunicationStepSize", "variable communication step size"),
    ("canGetAndSetFMUstate", "get/set FMU state"),
    ("canSerializeFMUstate", "serialize FMU state"),
    ("providesDirectionalDerivative", "directional derivatives"),
    ("canInterpolateInputs", "interpolates inputs"),
    ("needsExecutionTool", "needs an execution tool"),
    ("canBeInstantiatedOnlyOncePerProcess", "one instance per process only"),
)


def describe_fmu(path: str | Path) -> str:
    """A text description of an FMU: model, interfaces, platforms, capabilities, variables.

    Args:
        path: an FMU file (any FMI version; the master runs FMI 2.0 co-simulation only).

    Raises:
        FMULoadError: the file is not a readable FMU.
    """
    import fmpy

    path = Path(path)
    md = read_fmu_description(path)
    lines = [f"FMU {path.name}: {md.modelName} (FMI {md.fmiVersion})"]
    if md.description:
        lines.append(f"  description: {md.description}")
    if md.generationTool:
        lines.append(f"  generated by: {md.generationTool}")
    parts = (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange))
    interfaces = [label for label, part in parts if part is not None]
    lines.append(f"  interfaces: {', '.join(interfaces) or 'none'}")
    lines.append(f"  platforms: {', '.join(fmpy.supported_platforms(str(path))) or 'none'}")
    experiment = md.defaultExperiment
    if experiment is not None:
        parts = [
            f"{label} {value}"
            for label, value in (
                ("start", experiment.startTime),
                ("stop", experiment.stopTime),
                ("step", experiment.stepSize),
                ("tolerance", experiment.tolerance),
            )
            if value not in (None, "")
        ]
        lines.append(f"  default experiment: {', '.join(parts) or 'empty'}")
    cs = md.coSimulation
    if cs is not None:
        has = [label for attr, label in _CAPABILITIES if getattr(cs, attr, False)]
        lines.append(f"  capabilities: {', '.join(has) or 'none of the optional ones'}")
    lines.append(f"  variables ({len(md.modelVariables)}):")
    rows = [("name", "causality", "variability", "type", "unit", "start", "description")]
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        kind = v.type if v.declaredType is None else f"{v.type}:{v.declaredType.name}"
        rows.append(
            (
                v.name,
                v.causality or "",
                v.variability or "",
                kind,
                unit or "",
                "" if v.start is None else str(v.start),
                v.description or "",
            )
        )
    widths = [max(len(r[k]) for r in rows) for k in range(6)]
    for r in rows:
        cells = [r[k].ljust(widths[k]) for k in range(6)]
        lines.append(("    " + "  ".join(cells) + "  " + r[6]).rstrip())
    return "\n".join(lines)
