"""Benchmark 5: peak memory of a 200 s Fig. 4 run recording every 1 ms step.

Runs in a child process per configuration and reads the child's peak resident set size
(ru_maxrss), so the numbers are not polluted by this process. Compares recording every step
(200,001 rows x all outputs) with the scenario's 10 ms recording, and also reports the size
of the result array itself.

Run by hand: ``python bench/bench_memory.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from common import write_json

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, resource, sys, tempfile, time
from dataclasses import replace
from wmr_cosim.scenario import load_scenario
s = load_scenario(sys.argv[1])
interval = float(sys.argv[2])
s = replace(s, stop_time=200.0, record_interval=interval)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
with tempfile.TemporaryDirectory() as tmp:
    with s.cosimulation(rebuild=False, output_csv=f"{tmp}/r.csv") as sim:
        t0 = time.perf_counter()
        r = sim.run()
        wall = time.perf_counter() - t0
print(json.dumps({"rows": len(r), "columns": len(r.names), "array_mb": r.data.nbytes / 2**20,
                  "rss_before_mb": before / 1024,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "wall_s": wall}))
"""


def main() -> None:
    results = {}
    for label, interval in (("every_step_1ms", 0.001), ("every_10ms", 0.01)):
        out = subprocess.run(
            [
                sys.executable,
                "-c",
                CHILD,
                str(ROOT / "scenarios" / "paper_fig4.toml"),
                str(interval),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        results[label] = json.loads(out.stdout.strip().splitlines()[-1])
        print(label, results[label])
    print(
        write_json(
            "memory", {"scenario": "paper_fig4, stop_time 200 s, base step 1 ms", "runs": results}
        )
    )


if __name__ == "__main__":
    main()
