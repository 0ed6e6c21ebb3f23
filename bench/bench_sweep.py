"""Benchmark 4: sweep throughput with 1 and 2 local workers.

A grid of N runs of the Fig. 4 scenario (20 s) (k and the initial offset varied),
run with ``run_sweep`` into a fresh folder each time (so nothing is resumed), alternating
1 and 2 workers; medians of the repeats and their ratio. The FMUs are built once before.

Run by hand: ``python bench/bench_sweep.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from common import median_time, write_json

ROOT = Path(__file__).resolve().parent.parent

SWEEP = """
base = "{base}"

[sweep]
name = "bench_throughput"
mode = "grid"

[scenario]
stop_time = 20.0

[grid]
"plant.y0" = [0.02, 0.04, 0.06, 0.08, 0.10, 0.12]
"path.k" = [0.9, 1.1]

[output]
plots = false
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sweep_file = Path(tmp) / "throughput.toml"
        sweep_file.write_text(SWEEP.format(base=ROOT / "scenarios" / "paper_fig4.toml"))
        samples: dict[int, list[float]] = {1: [], 2: []}
        for k in range(args.repeats):
            for workers in (1, 2):
                out = Path(tmp) / f"out_{workers}_{k}"
                command = [sys.executable, "-m", "wmr_cosim.cli", "sweep", str(sweep_file)]
                command += ["--out", str(out), "--workers", str(workers), "--no-plot"]
                samples[workers].append(
                    median_time(
                        lambda command=command: subprocess.run(
                            command, check=True, capture_output=True
                        ),
                        1,
                    )[0]
                )
    med = {w: float(np.median(v)) for w, v in samples.items()}
    data = {
        "runs": 12,
        "scenario": "paper_fig4 (20 s)",
        "repeats": args.repeats,
        "median_wall_s": med,
        "speedup_2_workers": med[1] / med[2],
        "samples": samples,
    }
    print(f"1 worker {med[1]:.2f} s, 2 workers {med[2]:.2f} s, speed-up {med[1] / med[2]:.2f}")
    print(write_json("sweep", data))


if __name__ == "__main__":
    main()
