"""Compare variants of a scenario: other controller FMUs, other parameters, same metrics.

``wmr-cosim compare SCENARIO --swap INSTANCE=FMU ...`` runs the scenario as it is (the base)
and once per ``--swap``, with that instance's FMU replaced (one of the project's components,
e.g. ``path=PurePursuit``, ``motor=PIMotorControl``, or a path to any ``.fmu`` with the same
ports), then writes to ``OUT`` (default ``results/compare_<scenario>``):

- ``comparison.csv`` and ``comparison.md``: one row per variant, the metrics of
  :data:`COLUMNS` (SI units: those of :mod:`wmr_cosim.robot.metrics` and a few of the inner loops);
- ``compare_cross_track.png``, ``compare_trajectory.png``, ``compare_steering.png``,
  ``compare_speed.png``, ``compare_velocity_loop.png``: the variants overlaid, each only
  when the runs have what it shows (no cross-track plot without a path controller);
- ``<label>/results.csv``: every variant's recorded results.

A ``--swap`` value is ``[LABEL:]ITEM[,ITEM...]`` where an item is ``INSTANCE=FMU`` (a swap) or
``INSTANCE.VARIABLE=VALUE`` (a parameter of this variant only), e.g.
``--swap "pi_loopgain:motor=PIMotorControl,motor.gain_mode=1"``. ``--set`` applies to every
variant, the base included.

When an instance's FMU is swapped, the parameter values the scenario (or ``--set``) gives it
are kept where the new FMU has a variable of that name and dropped otherwise (reported in the
table's notes): the path followers share the path parameters, so a swapped path controller
follows the same path; ``MotorControl``'s ``ka`` has no counterpart in ``PIMotorControl``.
A value a variant sets itself must exist.

The Python entry points, reusable by other tools (the sweep)::

    from wmr_cosim.studies.compare import Variant, compare

    table = compare(
        "scenarios/circle.toml",
        {"pure pursuit": Variant(swap={"path": "PurePursuit"}),
         "stanley k=2": Variant(swap={"path": "Stanley"}, params={"path.k_stanley": 2.0})},
        out_dir="results/my_comparison",
    )
    table.rows()        # [{"label": ..., "rms_cross_track": ..., ...}, ...]
    table.to_markdown()

:func:`run_variant` runs one variant and returns its metrics and result;
:func:`variant_metrics` computes the metrics of any result.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wmr_cosim.engine.results import Result
from wmr_cosim.errors import FMUError, FMULoadError, ScenarioError
from wmr_cosim.robot.metrics import METRICS, path_metrics
from wmr_cosim.robot.roles import PAPER_NAMES, Roles
from wmr_cosim.scenario import COMPONENT_NAMES, Scenario

__all__ = [
    "COLUMNS",
    "EXTRA_METRICS",
    "Comparison",
    "Roles",
    "Variant",
    "VariantRun",
    "compare",
    "parse_swap",
    "prepare",
    "run_variant",
    "variant_metrics",
]

ParamValue = float | int | bool | str

#: Metrics of the inner loops and of eq. (12), beyond :data:`wmr_cosim.robot.metrics.METRICS`:
#: name -> (unit, description).
EXTRA_METRICS: dict[str, tuple[str, str]] = {
    "max_speed_error": ("m/s", "largest |v - v_ref|: plant speed vs the path controller's command"),
    "max_drive_model_error": (
        "rad/s",
        "largest |Omega_drive - Omega*_drive|: drive motor vs the reference model of eq. (8)",
    ),
    "max_steer_model_error": (
        "rad",
        "largest |alpha - alpha*|: steering angle vs the reference model of eq. (9)",
    ),
    "max_steer_speed_model_error": (
        "rad/s",
        "largest |Omega_steer - Omega*_steer|: steering motor vs the reference model of eq. (8)",
    ),
    "peak_drive_voltage": ("V", "largest |u_drive| commanded"),
    "peak_steer_voltage": ("V", "largest |u_steer| commanded"),
    "max_dev_eq12": (
        "m",
        "largest |e_y - e_y,ref|, e_y,ref the triple-pole solution of eq. (12) from the run's "
        "start (straight line with PathController only)",
    ),
}

#: Every metric column of a comparison, in table order: name -> (unit, description).
COLUMNS: dict[str, tuple[str, str]] = {**METRICS, **EXTRA_METRICS}


@dataclass
class Variant:
    """A variant of the base scenario.

    Attributes:
        swap: ``{"instance": fmu}`` with fmu a component name (``COMPONENT_NAMES``) or a path
            to a ``.fmu`` file.
        params: ``{"instance.variable": value}`` set for this variant only (``None`` removes
            the scenario's value); names must exist in the (swapped) FMU.
    """

    swap: dict[str, str] = field(default_factory=dict)
    params: dict[str, ParamValue | None] = field(default_factory=dict)

    def describe(self) -> str:
        """Short text such as ``motor=PIMotorControl, motor.gain_mode=1`` (``-`` if empty)."""
        items = [f"{k}={Path(v).name if v.endswith('.fmu') else v}" for k, v in self.swap.items()]
        items += [
            f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}" for k, v in self.params.items()
        ]
        return ", ".join(items) or "-"


@dataclass
class VariantRun:
    """One variant as run: its metrics (NaN where a column does not apply), the result, notes.

    Attributes:
        label: the variant's label.
        variant: what was changed.
        metrics: metric name -> value (SI units, keys of :data:`COLUMNS`).
        result: the recorded result (None if the run failed before recording anything).
        notes: messages such as parameters dropped because a swapped FMU lacks them.
        error: the error message if the run failed, else None.
        scenario: the scenario as run.
    """

    label: str
    variant: Variant
    metrics: dict[str, float]
    result: Result | None
    notes: list[str] = field(default_factory=list)
    error: str | None = None
    scenario: Scenario | None = None


@dataclass
class Comparison:
    """The runs of a comparison and their table."""

    scenario: Scenario
    runs: list[VariantRun]

    def rows(self) -> list[dict[str, Any]]:
        """One dict per run: ``label``, ``variant``, ``status``, then the metric columns."""
        out = []
        for run in self.runs:
            row: dict[str, Any] = {
                "label": run.label,
                "variant": run.variant.describe(),
                "status": "ok" if run.error is None else "failed",
            }
            row.update({name: run.metrics.get(name, math.nan) for name in self.columns})
            out.append(row)
        return out

    @property
    def columns(self) -> list[str]:
        """The metric columns any run has, in :data:`COLUMNS` order."""
        present = {name for run in self.runs for name, v in run.metrics.items()}
        return [name for name in COLUMNS if name in present]

    def to_csv(self, path: str | Path) -> Path:
        """Write the table as CSV (SI units, full precision); returns the path.

        Args:
            path: the CSV file.
        """
        path = Path(path)
        rows = self.rows()
        names = ["label", "variant", "status", *self.columns]
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=names, lineterminator="\n")
            writer.writeheader()
            for row in rows:
                writer.writerow(
                    {k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()}
                )
        return path

    def to_markdown(self, columns: Sequence[str] | None = None, digits: int = 4) -> str:
        """The table as Markdown, one column per metric with its unit; notes below.

        Args:
            columns: the metric columns to show (default: all of :attr:`columns`).
            digits: significant digits.
        """
        columns = list(columns or self.columns)
        head = ["variant", *(f"{name} [{COLUMNS[name][0]}]" for name in columns)]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for run in self.runs:
            cells = [f"**{run.label}** ({run.variant.describe()})"]
            for name in columns:
                value = run.metrics.get(name, math.nan)
                cells.append("-" if not math.isfinite(value) else f"{value:.{digits}g}")
            if run.error is not None:
                cells[0] += " **failed**"
            lines.append("| " + " | ".join(cells) + " |")
        notes = [f"- {run.label}: {note}" for run in self.runs for note in run.notes]
        notes += [f"- {run.label}: failed: {run.error}" for run in self.runs if run.error]
        if notes:
            lines += ["", *notes]
        return "\n".join(lines) + "\n"

    def to_text(self, columns: Sequence[str] | None = None) -> str:
        """A plain-text table for the terminal: one line per metric, one column per run.

        Args:
            columns: the metric columns to show (default: all of :attr:`columns`).
        """
        columns = list(columns or self.columns)
        names = [f"{name} [{COLUMNS[name][0]}]" for name in columns]
        left = max([len(n) for n in names] + [8])
        width = max([len(run.label) for run in self.runs] + [11]) + 2
        lines = [" " * left + "".join(f"{run.label:>{width}s}" for run in self.runs)]
        for name, shown in zip(columns, names, strict=True):
            cells = []
            for run in self.runs:
                value = run.metrics.get(name, math.nan)
                cells.append(f"{value:>{width}.5g}" if math.isfinite(value) else f"{'-':>{width}s}")
            lines.append(f"{shown:{left}s}" + "".join(cells))
        return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# parsing


def parse_swap(text: str, instances: Sequence[str] | None = None) -> tuple[str, Variant]:
    """A ``--swap`` value: ``[LABEL:]INSTANCE=FMU[,INSTANCE=FMU|INSTANCE.VARIABLE=VALUE...]``.

    Args:
        text: the value.
        instances: the scenario's instance names, to check them here (None: no check).

    Returns:
        (label, variant); the label defaults to the swapped FMUs' names joined by ``+``.

    Raises:
        ScenarioError: a malformed value, an unknown instance, or an FMU that is neither a
            component name nor an existing ``.fmu`` file (the message says which).
    """
    from wmr_cosim.scenario import parse_override

    where = f"--swap {text!r}"
    label, colon, body = text.partition(":")
    if not colon or "=" in label:  # no label: the colon (if any) belongs to a path
        label, body = "", text
    label = label.strip()
    swap: dict[str, str] = {}
    params: dict[str, ParamValue | None] = {}
    for item in (i.strip() for i in body.split(",")):
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key or not value:
            raise ScenarioError(
                f"{where}: expected INSTANCE=FMU or INSTANCE.VARIABLE=VALUE items separated "
                f"by commas, got {item!r}"
            )
        inst = key.partition(".")[0]
        if instances is not None and inst not in instances:
            raise ScenarioError(
                f"{where}: unknown instance {inst!r}; the scenario's instances are "
                f"{sorted(instances)}"
            )
        if "." in key:
            name, parsed = parse_override(f"{key}={value}")
            params[name] = parsed
            continue
        if value not in COMPONENT_NAMES:
            if not value.endswith(".fmu"):
                raise ScenarioError(
                    f"{where}: {value!r} for instance {key!r} is neither one of the components "
                    f"{list(COMPONENT_NAMES)} nor a path to a .fmu file"
                )
            path = Path(value).expanduser()
            if not path.is_file():
                raise ScenarioError(f"{where}: FMU file {str(path)!r} not found")
            value = str(path.resolve())
        swap[key] = value
    if not label:
        label = "+".join(Path(v).stem for v in swap.values()) or ",".join(params)
    return label, Variant(swap, params)


# --------------------------------------------------------------------------------------------
# running


def _variables_of(fmu: str, scenario: Scenario, fmu_dir: Path | None) -> set[str]:
    """Names of the variables of an FMU (a component, built if stale, or a file)."""
    from wmr_cosim import build
    from wmr_cosim.engine.model_description import read_checked_model_description

    if fmu in COMPONENT_NAMES:
        build.build([fmu], fmu_dir, log=None, editions=[build.PRIMARY_EDITION])
        path = build.fmu_path(fmu, fmu_dir)
    else:
        path = Path(fmu).expanduser()
        if not path.is_absolute() and scenario.path is not None:
            path = scenario.path.parent / path
    if not path.is_file():
        raise FMULoadError("FMU not found", path=path)
    _names, md = read_checked_model_description(path)
    return {v.name for v in md.modelVariables}


def prepare(
    scenario: Scenario | str | Path,
    variant: Variant,
    *,
    params: Mapping[str, ParamValue | None] | None = None,
    stop_time: float | None = None,
    fmu_dir: str | Path | None = None,
) -> tuple[Scenario, list[str]]:
    """The scenario of a variant, and notes on what was dropped.

    ``params`` (common to all variants) are applied first, then the swaps; the values the
    scenario and ``params`` give a swapped instance are dropped where its new FMU has no
    such variable; then the variant's own ``params`` are applied (unknown names fail the
    run).

    Args:
        scenario: the base scenario or its file.
        variant: the swaps and parameters of this variant.
        params: ``{"instance.variable": value}`` for every variant.
        stop_time: end of the run [s] instead of the scenario's (None: the scenario's).
        fmu_dir: folder of the component FMUs (None: the default).

    Raises:
        ScenarioError: an unknown instance or a bad value.
    """
    from wmr_cosim.robot.run import configure

    fmu_dir = Path(fmu_dir) if fmu_dir is not None else None
    s = configure(scenario, params=dict(params or {}), stop_time=stop_time)
    s = configure(s, swap=variant.swap)
    notes = []
    drop: dict[str, None] = {}
    for inst in variant.swap:
        known = _variables_of(s.instances[inst].fmu, s, fmu_dir)
        config = s.instances[inst]
        for var in config.parameters:
            if config.ports.get(var, var) not in known:
                drop[f"{inst}.{var}"] = None
        lost = sorted(k.partition(".")[2] for k in drop if k.partition(".")[0] == inst)
        if lost:
            fmu = Path(config.fmu).name if config.fmu.endswith(".fmu") else config.fmu
            notes.append(f"{inst} ({fmu}) has no {', '.join(lost)}: the scenario's values dropped")
    for key in variant.params:  # the variant's own values must exist: say so before running
        inst, _, var = key.partition(".")
        config = s.instances.get(inst)
        if config is None:
            continue  # configure() names it below
        if config.ports.get(var, var) not in _variables_of(config.fmu, s, fmu_dir):
            fmu = Path(config.fmu).name if config.fmu.endswith(".fmu") else config.fmu
            raise ScenarioError(f"{key}: instance '{inst}' ({fmu}) has no variable '{var}'")
    s = configure(s, params={**drop, **variant.params})
    return s, notes


def variant_metrics(
    result: Result, scenario: Scenario, roles: Roles = PAPER_NAMES
) -> dict[str, float]:
    """All metrics of :data:`COLUMNS` that the result's columns allow (SI units).

    Args:
        result: recorded results.
        scenario: the scenario as run (for eq. (12): the path controller's parameters).
        roles: instance names of path controller, motor control and plant.
    """
    out = path_metrics(
        result,
        path=roles.path,
        plant=roles.plant,
        voltages={"drive": f"{roles.motor}.u_drive", "steer": f"{roles.motor}.u_steer"},
    )

    def pair(a: str, b: str) -> float | None:
        if a in result and b in result:
            return float(np.max(np.abs(result[a] - result[b])))
        return None

    for name, (a, b) in {
        "max_speed_error": (f"{roles.plant}.v", f"{roles.path}.v_ref"),
        "max_drive_model_error": (
            f"{roles.plant}.omega_drive",
            f"{roles.motor}.omega_drive_model",
        ),
        "max_steer_model_error": (f"{roles.plant}.alpha", f"{roles.motor}.alpha_model"),
        "max_steer_speed_model_error": (
            f"{roles.plant}.omega_steer",
            f"{roles.motor}.omega_steer_model",
        ),
    }.items():
        value = pair(a, b)
        if value is not None:
            out[name] = value
    for name, column in (
        ("peak_drive_voltage", f"{roles.motor}.u_drive"),
        ("peak_steer_voltage", f"{roles.motor}.u_steer"),
    ):
        if column in result:
            out[name] = float(np.max(np.abs(result[column])))
    path_inst = scenario.instances.get(roles.path)
    if (
        path_inst is not None
        and path_inst.kind == "PathController"
        and int(path_inst.parameters.get("path_type", 0)) == 0
        and f"{roles.path}.e_y" in result
    ):
        from wmr_cosim.robot.report import cross_track_reference

        ref = cross_track_reference(result, scenario)
        if ref is not None:
            out["max_dev_eq12"] = float(np.max(np.abs(result[f"{roles.path}.e_y"] - ref)))
    return {name: out[name] for name in COLUMNS if name in out}


def run_variant(
    scenario: Scenario | str | Path,
    variant: Variant,
    label: str = "variant",
    *,
    params: Mapping[str, ParamValue | None] | None = None,
    stop_time: float | None = None,
    roles: Roles = PAPER_NAMES,
    output_csv: str | Path | None = None,
    fmu_dir: str | Path | None = None,
    progress: bool = False,
) -> VariantRun:
    """Run one variant and compute its metrics; an FMU failing during the run is reported in
    ``error`` (with the metrics of the rows up to the failure), not raised.

    Args:
        scenario: the base scenario or its file.
        variant: swaps and parameters (see :func:`prepare`).
        label: the variant's label.
        params: parameters for every variant (see :func:`prepare`).
        stop_time: end of the run [s] (None: the scenario's).
        roles: instance names for the metrics.
        output_csv: also write the results there.
        fmu_dir: folder of the component FMUs.
        progress: progress bar on stderr.

    Raises:
        ScenarioError, ConnectionSpecError, FMULoadError: the variant cannot be set up
            (checked before anything runs).
    """
    from wmr_cosim.robot.run import simulate

    s, notes = prepare(scenario, variant, params=params, stop_time=stop_time, fmu_dir=fmu_dir)
    try:
        result = simulate(s, output_csv=output_csv, fmu_dir=fmu_dir, progress=progress)
        error = None
    except FMUError as err:  # failed during the run: keep the rows computed up to then
        result, error = err.result, str(err)
    metrics = variant_metrics(result, s, roles) if result is not None and len(result) else {}
    return VariantRun(label, variant, metrics, result, notes, error, s)


def _safe_name(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]+", "_", label).strip("_") or "variant"


def compare(
    scenario: Scenario | str | Path,
    variants: Mapping[str, Variant | Mapping[str, Any]],
    *,
    include_base: bool = True,
    base_label: str = "base",
    params: Mapping[str, ParamValue | None] | None = None,
    stop_time: float | None = None,
    roles: Roles = PAPER_NAMES,
    out_dir: str | Path | None = None,
    plot: bool = True,
    fmu_dir: str | Path | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
) -> Comparison:
    """Run the base scenario and each variant; compute the table (and write it to out_dir).

    Args:
        scenario: the base scenario or its file.
        variants: label -> :class:`Variant` (or a mapping with keys ``swap``, ``params``).
        include_base: run the scenario unchanged first, labelled ``base_label``.
        base_label: label of the base run.
        params: ``{"instance.variable": value}`` for every run, the base included (dropped
            for a swapped FMU that lacks the variable).
        stop_time: end of every run [s] (None: the scenario's).
        roles: instance names of path controller, motor control and plant.
        out_dir: write ``comparison.csv``, ``comparison.md``, the plots and each run's
            ``<label>/results.csv`` there (None: write nothing).
        plot: draw the overlay plots (with ``out_dir``).
        fmu_dir: folder of the component FMUs.
        progress: progress bars on stderr.
        log: called with a line per finished run (e.g. ``print``), or None.

    Returns:
        The :class:`Comparison`.

    Raises:
        ScenarioError: a bad variant (checked for all variants before the first run).
    """
    from wmr_cosim.scenario import load

    base = load(scenario) if isinstance(scenario, str | Path) else scenario
    todo: list[tuple[str, Variant]] = [(base_label, Variant())] if include_base else []
    for label, spec in variants.items():
        if isinstance(spec, Mapping):
            unknown = set(spec) - {"swap", "params"}
            if unknown:
                raise ScenarioError(
                    f"variant {label!r}: unknown keys {sorted(unknown)}; expected swap, params"
                )
            spec = Variant(dict(spec.get("swap", {})), dict(spec.get("params", {})))
        todo.append((label, spec))
    labels = [label for label, _ in todo]
    if len(set(labels)) != len(labels):
        raise ScenarioError(f"variant labels must be unique, got {labels}")
    for label, variant in todo:  # fail early, before anything runs
        try:
            prepare(base, variant, params=params, stop_time=stop_time, fmu_dir=fmu_dir)
        except ScenarioError as err:
            raise ScenarioError(f"variant {label!r}: {err}") from None
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        _remove_earlier_outputs(out)  # an earlier compare's variants are not this one's
    runs = []
    for label, variant in todo:
        csv_path = out / _safe_name(label) / "results.csv" if out is not None else None
        run = run_variant(
            base,
            variant,
            label,
            params=params,
            stop_time=stop_time,
            roles=roles,
            output_csv=csv_path,
            fmu_dir=fmu_dir,
            progress=progress,
        )
        runs.append(run)
        if log is not None:
            status = "ok" if run.error is None else f"failed: {run.error.splitlines()[0]}"
            log(f"{label}: {variant.describe()}: {status}")
    table = Comparison(base, runs)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        table.to_csv(out / "comparison.csv")
        (out / "comparison.md").write_text(
            f"# {base.name}: comparison\n\n{base.description}\n\n{table.to_markdown()}"
        )
        if plot:
            plot_overlays(table, out, roles)
    return table


# --------------------------------------------------------------------------------------------
# plots


def plot_overlays(table: Comparison, out_dir: str | Path, roles: Roles = PAPER_NAMES) -> list[Path]:
    """Overlay plots of all runs, each only where the runs have what it shows.

    Cross-track error (runs with a path controller), trajectories (when the guide point
    moves more than 1 mm), steering, speed, and the steering motor's velocity loop against its
    reference model, eq. (8) (runs with the motor control's ``omega_steer_model``, as in
    Fig. 3 where nothing drives).

    Args:
        table: the comparison.
        out_dir: folder for ``compare_<kind>.png``.
        roles: instance names.

    Returns:
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmr_cosim.robot.report import reference_path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = table.scenario.name
    runs = [r for r in table.runs if r.result is not None and len(r.result)]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    written = []
    column = {
        "e_y": f"{roles.path}.e_y",
        "x": f"{roles.plant}.x",
        "y": f"{roles.plant}.y",
        "alpha": f"{roles.plant}.alpha",
        "alpha_ref": f"{roles.path}.alpha_ref",
        "v": f"{roles.plant}.v",
        "v_ref": f"{roles.path}.v_ref",
        "omega": f"{roles.plant}.omega_steer",
        "omega_model": f"{roles.motor}.omega_steer_model",
    }

    def having(*keys: str) -> list[tuple[int, VariantRun]]:
        return [(i, r) for i, r in enumerate(runs) if all(column[k] in r.result for k in keys)]

    def finish(fig, ax, kind: str) -> None:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        fig.tight_layout()
        target = out / f"compare_{kind}.png"
        fig.savefig(target, dpi=110)
        plt.close(fig)
        written.append(target)

    if having("e_y"):
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for i, run in having("e_y"):
            ax.plot(run.result.time, 1e3 * run.result[column["e_y"]], color=colors[i % 10],
                    label=run.label)  # fmt: skip
        ax.set_xlabel("time [s]")
        ax.set_ylabel("cross-track error e_y of R [mm]")
        ax.set_title(f"{name}: cross-track error")
        finish(fig, ax, "cross_track")

    moving = [
        (i, r)
        for i, r in having("x", "y")
        if max(np.ptp(r.result[column["x"]]), np.ptp(r.result[column["y"]])) > 1e-3
    ]
    if moving:
        fig, ax = plt.subplots(figsize=(7, 6))
        ref = reference_path(table.scenario, roles.path)
        if ref is not None:
            xs = np.concatenate([r.result[column["x"]] for _, r in moving])
            margin = float(np.ptp(xs)) / 2 + 0.5
            rx, ry = ref.sample(800, margin=margin)
            if not math.isfinite(ref.length):  # the line: centred on the runs
                c = 0.5 * (xs.min() + xs.max()) - ref.x0
                rx, ry = rx + c * math.cos(ref.heading), ry + c * math.sin(ref.heading)
            ax.plot(rx, ry, "k--", lw=1, label="reference path")
        for i, run in moving:
            ax.plot(run.result[column["x"]], run.result[column["y"]], color=colors[i % 10],
                    lw=1.2, label=run.label)  # fmt: skip
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{name}: trajectories of R (true scale)")
        finish(fig, ax, "trajectory")

    if having("alpha"):
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for i, run in having("alpha"):
            c = colors[i % 10]
            ax.plot(run.result.time, run.result[column["alpha"]], color=c,
                    label=f"{run.label}: alpha")  # fmt: skip
            if column["alpha_ref"] in run.result:
                ax.plot(run.result.time, run.result[column["alpha_ref"]], "--", color=c, lw=0.8,
                        label=f"{run.label}: alpha_ref")  # fmt: skip
        ax.set_xlabel("time [s]")
        ax.set_ylabel("steering angle [rad]")
        ax.set_title(f"{name}: steering (solid: plant, dashed: command)")
        finish(fig, ax, "steering")

    if having("v"):
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for i, run in having("v"):
            ax.plot(run.result.time, run.result[column["v"]], color=colors[i % 10],
                    label=run.label)  # fmt: skip
        first = having("v_ref")
        if first:
            run = first[0][1]
            ax.plot(run.result.time, run.result[column["v_ref"]], "k:", lw=1,
                    label=f"v_ref ({run.label})")  # fmt: skip
        ax.set_xlabel("time [s]")
        ax.set_ylabel("speed of R [m/s]")
        ax.set_title(f"{name}: speed")
        finish(fig, ax, "speed")

    if having("omega", "omega_model"):
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for i, run in having("omega", "omega_model"):
            c = colors[i % 10]
            ax.plot(run.result.time, run.result[column["omega"]], color=c,
                    label=f"{run.label}: Omega")  # fmt: skip
            ax.plot(run.result.time, run.result[column["omega_model"]], "--", color=c, lw=0.8,
                    label=f"{run.label}: Omega*, eq. (8)")  # fmt: skip
        ax.set_xlabel("time [s]")
        ax.set_ylabel("steering motor speed [rad/s]")
        ax.set_title(f"{name}: velocity loop (solid: motor, dashed: reference model)")
        finish(fig, ax, "velocity_loop")
    return written


def _remove_earlier_outputs(out: Path) -> None:
    """Remove what an earlier compare wrote into ``out``: the variant folders its
    ``comparison.csv`` lists and its ``compare_*.png`` (nothing else is touched)."""
    import shutil

    table = out / "comparison.csv"
    if table.is_file():
        try:
            with table.open(newline="") as fh:
                labels = [row["label"] for row in csv.DictReader(fh) if row.get("label")]
        except (OSError, KeyError, csv.Error):
            labels = []
        for label in labels:
            folder = out / _safe_name(label)
            if folder.is_dir() and folder.resolve().parent == out.resolve():
                shutil.rmtree(folder, ignore_errors=True)
    for png in out.glob("compare_*.png"):
        png.unlink(missing_ok=True)
