"""Soak: many load-run-free cycles in one process; memory, file handles, temp folders.

Each cycle builds the paper's Fig. 4 co-simulation (three pythonfmu FMUs), runs 50 steps
(stop_time 0.05 s), writes the CSV and frees everything: checks the model descriptions,
extracts the three FMUs, instantiates, initializes, steps, terminates, frees and removes the
extraction folder. The resident set size (VmRSS) and the number of open file descriptors are
sampled as it goes; the growth that matters is from cycle ``--warm`` (caches filled) to the
end. Run by hand, or by the slow-marked test in tests/test_reliability.py::

    python bench/soak.py --cycles 1000            # a table
    python bench/soak.py --cycles 1000 --json     # the report as one JSON line at the end
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def rss_mb() -> float:
    """Resident set size of this process [MB] (Linux /proc)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def open_fds() -> int:
    """Number of open file descriptors of this process (Linux /proc)."""
    return len(os.listdir("/proc/self/fd"))


def mappings() -> int:
    """Number of memory mappings of this process (a library never unloaded shows here)."""
    return len(Path("/proc/self/maps").read_text().splitlines())


def soak(cycles: int, warm: int = 100, every: int = 100) -> dict[str, object]:
    """Run the cycles; return the samples and the growth after warm-up."""
    from wmr_cosim import build
    from wmr_cosim.scenario import load_scenario

    build.build(log=None)
    scenario = load_scenario(ROOT / "scenarios" / "paper_fig4.toml")
    scenario = dataclasses.replace(scenario, stop_time=0.05, record_interval=None)
    work = Path(tempfile.mkdtemp(prefix="wmr_soak_"))
    tempfile.tempdir = str(work / "tmp")  # the master's extraction folders go there
    (work / "tmp").mkdir()
    csv = work / "results.csv"
    samples = []
    started = time.perf_counter()
    for cycle in range(1, cycles + 1):
        with scenario.cosimulation(output_csv=csv, rebuild=False) as sim:
            result = sim.run()
        assert len(result) == 51
        if cycle in (1, 10, warm) or cycle % every == 0 or cycle == cycles:
            gc.collect()
            samples.append(
                {
                    "cycle": cycle,
                    "rss_mb": round(rss_mb(), 2),
                    "fds": open_fds(),
                    "maps": mappings(),
                    "wall_s": round(time.perf_counter() - started, 2),
                }
            )
    left = [p.name for p in (work / "tmp").iterdir()]
    tempfile.tempdir = None
    shutil.rmtree(work, ignore_errors=True)
    base = next(s for s in samples if s["cycle"] >= min(warm, cycles))
    last = samples[-1]
    return {
        "cycles": cycles,
        "wall_s": last["wall_s"],
        "ms_per_cycle": round(1000.0 * last["wall_s"] / cycles, 2),
        "rss_start_mb": samples[0]["rss_mb"],
        "rss_warm_mb": base["rss_mb"],
        "rss_end_mb": last["rss_mb"],
        "rss_growth_mb": round(last["rss_mb"] - base["rss_mb"], 2),
        "fds_warm": base["fds"],
        "fds_end": last["fds"],
        "fd_growth": last["fds"] - base["fds"],
        "maps_warm": base["maps"],
        "maps_end": last["maps"],
        "temp_dirs_left": len(left),
        "samples": samples,
    }


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--cycles N`` (default 1000), ``--warm N``, ``--json``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cycles", type=int, default=1000)
    parser.add_argument("--warm", type=int, default=100, help="growth is measured from here")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    report = soak(args.cycles, args.warm)
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"{'cycle':>6} {'RSS MB':>8} {'fds':>5} {'maps':>6} {'wall s':>8}")
    for s in report["samples"]:
        print(
            f"{s['cycle']:>6} {s['rss_mb']:>8.1f} {s['fds']:>5} {s['maps']:>6} {s['wall_s']:>8.1f}"
        )
    print(
        f"{report['cycles']} cycles, {report['ms_per_cycle']} ms each; after cycle "
        f"{args.warm}: RSS {report['rss_growth_mb']:+.1f} MB, fds {report['fd_growth']:+d}; "
        f"temporary folders left: {report['temp_dirs_left']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
