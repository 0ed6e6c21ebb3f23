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
