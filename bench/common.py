"""Shared helpers of the benchmarks: building bench FMUs, timing, machine description."""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
BUILD = HERE / "_build"


def build_bench_fmu(script: str) -> Path:
    """Build a bench FMU from bench/fmu_sources/SCRIPT once (in a child process)."""
    BUILD.mkdir(exist_ok=True)
    src = HERE / "fmu_sources" / script
    fmu = BUILD / (Path(script).stem.title().replace("_", "") + ".fmu")
    if fmu.exists() and fmu.stat().st_mtime > src.stat().st_mtime:
        return fmu
    code = (
        "import sys; from pythonfmu.builder import FmuBuilder; "
        "print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(src), str(BUILD)],
        check=True,
        capture_output=True,
        text=True,
    )
    return Path(out.stdout.strip().splitlines()[-1])


def median_time(fn: Callable[[], object], repeats: int = 5) -> tuple[float, list[float]]:
    """Median wall time [s] of ``repeats`` calls, and all samples."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples), samples


def machine() -> dict[str, str]:
    """What the numbers were measured on."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "date": time.strftime("%Y-%m-%d"),
        "cpu": cpu,
        "cores": str(os.cpu_count()),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


# Where a run writes its JSON: bench/_results/ (git-ignored) unless WMR_BENCH_RESULTS names
# another folder. The tracked bench/results/*.json are the numbers quoted in
# docs/performance.md; to replace them on purpose: WMR_BENCH_RESULTS=bench/results.
RESULTS_ENV = "WMR_BENCH_RESULTS"
DEFAULT_RESULTS = HERE / "_results"


def results_dir() -> Path:
    """The folder benchmark results are written to (see RESULTS_ENV)."""
    value = os.environ.get(RESULTS_ENV)
    return Path(value) if value else DEFAULT_RESULTS


def write_json(name: str, data: dict) -> Path:
    """Store a benchmark's results as NAME.json in :func:`results_dir` (not the tracked ones)."""
    out = results_dir()
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps({"machine": machine(), **data}, indent=2) + "\n")
    return path


def plot_error_against_cost(
    data: dict,
    path: Path,
    series: tuple[tuple[str, str, str, str | None], ...],
    title: str,
    offsets: dict[str, tuple[int, int]] | None = None,
) -> Path:
    """Error against wall time on Fig. 4, two panels: the scaled motion error and the
    cross-track error. Used by bench_adaptive.py and bench_loops.py.

    Args:
        data: the benchmark's results: ``data[key]`` a list of runs with ``wall_s``,
            ``error``, ``e_y_error_m`` and ``step`` or ``tolerance``; ``data["stop_time"]``.
        path: the PNG to write.
        series: (key in data, matplotlib marker, legend label, what labels each point:
            ``"step"``, ``"tolerance"`` or None).
        title: the figure title after "Fig. 4, STOP s, path controller at every step: ".
        offsets: the label offset of each series in points (default (5, 3)).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    for ax, metric, ylabel in (
        (axes[0], "error", "max scaled deviation of x, y, theta, alpha, v"),
        (axes[1], "e_y_error_m", "max deviation of e_y [m]"),
    ):
        for key, marker, label, annotate in series:
            runs = data.get(key, [])
            if not runs:
                continue
            ax.loglog([r["wall_s"] for r in runs], [r[metric] for r in runs], marker, label=label)
            if annotate is None:
                continue
            for r in runs:
                text = f"{r['step'] * 1e3:g} ms" if annotate == "step" else f"{r['tolerance']:g}"
                ax.annotate(
                    text,
                    (r["wall_s"], r[metric]),
                    textcoords="offset points",
                    xytext=(offsets or {}).get(key, (5, 3)),
                    fontsize=7,
                )
        ax.set_xlabel("wall time of the run [s] (median)")
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"Fig. 4, {data['stop_time']:g} s, path controller at every step: {title}", fontsize=10
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
