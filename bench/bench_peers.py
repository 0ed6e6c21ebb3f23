"""Benchmark 3: the exported Fig. 4 SSP in our master, fmpy's simulate_ssp and libcosim.

Same system (exported with ``wmr-cosim export-ssp``, all instances at the 1 ms base step so
that fmpy's single-step loop runs the same system), same step, Jacobi in all three (the one
algorithm all three share), same stop time, recording every step: ours records all outputs,
fmpy's simulate_ssp records all outputs (its default), libcosim records the same outputs with
a time-series observer. Wall time from "load the SSP" to "results in memory", medians of
alternating repeats.

Run by hand: ``python bench/bench_peers.py [--stop 5] [--repeats 3]`` (needs libcosimpy).
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import fmpy
import numpy as np
from common import median_time, write_json

from wmr_cosim.scenario import load_scenario
from wmr_cosim.scenario.ssp import export_ssp, load_ssp

ROOT = Path(__file__).resolve().parent.parent
H = 1e-3


def ours(ssp: Path, stop: float) -> None:
    scenario = replace(load_ssp(ssp), stop_time=stop, record_interval=None)
    with scenario.cosimulation(rebuild=False, algorithm="jacobi") as sim:
        sim.run()


def fmpy_ssp(ssp: Path, stop: float) -> None:
    from fmpy.ssp.simulation import simulate_ssp

    simulate_ssp(str(ssp), stop_time=stop, step_size=H)


def libcosim(ssp: Path, stop: float) -> None:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    scenario = load_ssp(ssp)
    execution = CosimExecution.from_ssp_file(str(ssp))
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    for name, inst in scenario.instances.items():
        md = fmpy.read_model_description(inst.fmu)
        index = execution.slave_index_from_instance_name(name)
        for v in md.modelVariables:
            if v.causality == "output" and v.type == "Real":
                observer.start_time_series(
                    index, value_reference=v.valueReference, variable_type=CosimVariableType.REAL
                )
    assert execution.simulate_until(target_time=round(stop * 1e9))  # libcosim: integer ns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stop", type=float, default=5.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = load_scenario(ROOT / "scenarios" / "paper_fig4.toml")
    # one rate for all: fmpy's simulate_ssp has a single step size
    scenario = replace(
        scenario,
        instances={k: replace(v, step_multiple=1) for k, v in scenario.instances.items()},
    )
    with tempfile.TemporaryDirectory() as tmp:
        ssp = export_ssp(scenario, Path(tmp) / "fig4.ssp")
        runners = {"ours": ours, "fmpy_simulate_ssp": fmpy_ssp, "libcosim": libcosim}
        samples: dict[str, list[float]] = {k: [] for k in runners}
        for _ in range(args.repeats):
            for name, fn in runners.items():
                samples[name].append(median_time(lambda fn=fn: fn(ssp, args.stop), 1)[0])
    medians = {k: float(np.median(v)) for k, v in samples.items()}
    data = {
        "system": "paper_fig4 exported as SSP, all instances at 1 ms, Jacobi",
        "stop_time_s": args.stop,
        "repeats": args.repeats,
        "median_wall_s": medians,
        "ratio_to_ours": {k: v / medians["ours"] for k, v in medians.items()},
        "samples": samples,
    }
    for k, v in medians.items():
        print(f"{k:20s} {v:.3f} s  ({v / medians['ours']:.2f} x ours)")
    print(write_json("peers", data))


if __name__ == "__main__":
    main()
