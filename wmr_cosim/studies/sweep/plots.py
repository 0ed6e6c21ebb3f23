"""Summary plots of a sweep (metrics against the swept values)."""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    pass
from wmr_cosim.studies.sweep.records import value_label
from wmr_cosim.studies.sweep.spec import RunSpec, Sweep


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def plot_sweep(
    sweep: Sweep, runs: Sequence[RunSpec], records: Mapping[int, dict[str, Any]], out_dir: Path
) -> list[Path]:
    """Draw ``histograms.png`` (each metric over the ok runs) and ``vs_<key>.png`` (each
    metric against each varied key; failed runs as red crosses on the axis). Runs are
    coloured by the first varied key that is not numeric (e.g. a swapped FMU), if any.

    Args:
        sweep: the sweep.
        runs: its runs (:func:`plan_runs`).
        records: run number -> the run's record (as in ``runs.jsonl``); runs without one
            are left out.
        out_dir: folder of the PNG files.

    Returns:
        The PNG files written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from wmr_cosim.studies.compare import COLUMNS as METRICS

    done = [(r, records[r.index]) for r in runs if r.index in records]
    ok = [(r, rec) for r, rec in done if rec["status"] == "ok"]
    failed = [r for r, rec in done if rec["status"] != "ok"]
    if not done:
        return []
    group_key = next(
        (k for k in sweep.keys if not all(_is_number(r.values.get(k)) for r, _ in done)), None
    )
    groups = (
        sorted({value_label(r.values.get(group_key)) for r, _ in done}) if group_key else [None]
    )

    def in_group(run: RunSpec, group: str | None) -> bool:
        return group is None or value_label(run.values.get(group_key)) == group

    def finite(pairs: Iterable[tuple[float, Any]]) -> list[tuple[float, float]]:
        return [(x, y) for x, y in pairs if _is_number(y) and math.isfinite(y)]

    def figure(title: str, draw: Callable[[Any, str], bool], name: str) -> Path:
        n = len(sweep.metrics)
        ncols = min(3, n)
        nrows = math.ceil(n / ncols)
        fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows), squeeze=False)
        # fixed margins: tight_layout would double the time of these many-axes figures
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.08, top=0.92, wspace=0.32, hspace=0.4)
        cells = list(axes.flat)
        for ax in cells[n:]:
            ax.set_visible(False)
        for ax, metric in zip(cells, sweep.metrics, strict=False):
            if not draw(ax, metric):
                ax.text(0.5, 0.5, "no finite values", ha="center", transform=ax.transAxes)
        handles, labels = cells[0].get_legend_handles_labels()
        if len(labels) > 1:
            fig.legend(handles, labels, loc="upper right", fontsize="small", title=group_key)
        fig.suptitle(title)
        path = out_dir / name
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path

    def histogram(ax: Any, metric: str) -> bool:
        import numpy as np

        ax.set_xlabel(f"{metric} [{METRICS[metric][0]}]")
        ax.set_ylabel("runs")
        per_group = {
            g: [
                y
                for _, y in finite(
                    (0.0, rec["metrics"].get(metric)) for r, rec in ok if in_group(r, g)
                )
            ]  # fmt: skip
            for g in groups
        }
        every = [y for values in per_group.values() for y in values]
        if not every:
            return False
        edges = np.histogram_bin_edges(every, bins="auto")  # the same bins for every group
        for group, values in per_group.items():
            ax.hist(values, bins=edges, alpha=0.6 if group else 0.9, label=group)
        return True

    title = f"{sweep.name}: {len(ok)} ok runs" + (f", {len(failed)} failed" if failed else "")
    files = [figure(title, histogram, "histograms.png")]

    for key in sweep.keys:
        numeric = all(_is_number(r.values.get(key)) for r, _ in done)
        categories = [] if numeric else sorted({value_label(r.values.get(key)) for r, _ in done})

        def x_of(run: RunSpec, key: str = key, numeric: bool = numeric, cats=categories) -> float:
            value = run.values.get(key)
            return float(value) if numeric else float(cats.index(value_label(value)))

        def scatter(ax: Any, metric: str, key: str = key, x_of=x_of, cats=categories) -> bool:
            drawn = False
            for group in groups:
                pts = finite((x_of(r), rec["metrics"].get(metric)) for r, rec in ok
                             if in_group(r, group))  # fmt: skip
                if pts:
                    xs, ys = zip(*pts, strict=True)
                    ax.plot(xs, ys, "o", ms=3, alpha=0.7, label=group)
                    drawn = True
            if failed:  # where in the parameter space runs failed, on the x axis
                ax.plot([x_of(r) for r in failed], [0.02] * len(failed), "x", color="red",
                        transform=ax.get_xaxis_transform(), label="failed")  # fmt: skip
            if cats:
                ax.set_xticks(range(len(cats)), cats, fontsize="small")
            ax.set_xlabel(key)
            ax.set_ylabel(f"{metric} [{METRICS[metric][0]}]")
            return drawn

        name = f"vs_{re.sub(r'[^A-Za-z0-9_.-]+', '_', key)}.png"
        files.append(figure(f"{sweep.name}: metrics against {key}", scatter, name))
    return files
