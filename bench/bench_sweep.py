"""Benchmark 4: sweep throughput with 1 and 2 local workers.

A grid of 12 runs of the Fig. 4 scenario (k and the initial offset varied), run into a
fresh folder each time (so nothing is resumed), alternating 1 and 2 workers; medians of the
repeats and their ratio. Two cases: 20 s runs through the command line (``wmr-cosim sweep``,
start-up included), and short 5 s runs through the Python API (``run_sweep``), where the
fixed costs per sweep and per run weigh most. The FMUs are built once before.

Run by hand: ``python bench/bench_sweep.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import median_time, write_json

ROOT = Path(__file__).resolve().parent.parent
BASE = ROOT / "scenarios" / "paper_fig4.toml"

SWEEP = """
base = "{base}"

[sweep]
name = "bench_throughput"
mode = "grid"

[scenario]
stop_time = {stop_time}

[grid]
"plant.y0" = [0.02, 0.04, 0.06, 0.08, 0.10, 0.12]
"path.k" = [0.9, 1.1]

[output]
plots = false
"""


def cli_case(tmp: Path, repeats: int) -> dict[int, list[float]]:
    sweep_file = tmp / "throughput.toml"
    sweep_file.write_text(SWEEP.format(base=BASE, stop_time=20.0))
    samples: dict[int, list[float]] = {1: [], 2: []}
    for k in range(repeats):
        for workers in (1, 2):
            out = tmp / f"out_{workers}_{k}"
            command = [sys.executable, "-m", "wmr_cosim.cli", "sweep", str(sweep_file)]
            command += ["--out", str(out), "--workers", str(workers), "--no-plot"]
            run = lambda command=command: subprocess.run(command, check=True, capture_output=True)  # noqa: E731
            samples[workers].append(median_time(run, 1)[0])
    return samples


def api_case(tmp: Path, repeats: int) -> dict[int, list[float]]:
    from wmr_cosim.studies.sweep import run_sweep

    sweep_file = tmp / "short.toml"
    sweep_file.write_text(SWEEP.format(base=BASE, stop_time=5.0))
    samples: dict[int, list[float]] = {1: [], 2: []}
    for k in range(repeats):
        for workers in (1, 2):
            out = tmp / f"api_{workers}_{k}"
            samples[workers].append(
                median_time(
                    lambda out=out, workers=workers: run_sweep(
                        sweep_file, out, workers=workers, progress=False
                    ),
                    1,
                )[0]
            )
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    data: dict[str, object] = {"runs": 12, "repeats": args.repeats}
    with tempfile.TemporaryDirectory() as tmp:
        for case, scenario, run in (
            ("cli", "paper_fig4 (20 s), wmr-cosim sweep", cli_case),
            ("api", "paper_fig4 (5 s), wmr_cosim.studies.sweep.run_sweep", api_case),
        ):
            samples = run(Path(tmp), args.repeats)
            med = {w: float(np.median(v)) for w, v in samples.items()}
            data[case] = {
                "scenario": scenario,
                "median_wall_s": med,
                "speedup_2_workers": med[1] / med[2],
                "samples": samples,
            }
            print(
                f"{case}: 1 worker {med[1]:.2f} s, 2 workers {med[2]:.2f} s, "
                f"speed-up {med[1] / med[2]:.2f}"
            )
    print(write_json("sweep", data))
    os._exit(0)  # the API case ran FMUs in this process: skip pythonfmu's exit-time teardown


if __name__ == "__main__":
    main()
