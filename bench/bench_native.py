"""Benchmark: Fig. 4 (20 s at 1 ms) on the Python and the native editions, side by side.

Four runs of the same system (paper_fig4.toml: Gauss-Seidel, the path controller at 10 ms,
a row every 10 ms), alternating so that machine noise hits all alike, medians compared:

- ``python_master``: our master on the pythonfmu FMI 2.0 editions;
- ``native_master``: our master on the native FMI 2.0 editions (paper_fig4_native.toml);
- ``cffi_floor``: the least a Python master must do on the native FMUs: the project's call
  floor (``CallFloor`` of bench_fmi_cost.py) on paper_fig4_native.toml, one fmi2SetReal,
  fmi2DoStep and fmi2GetReal per due instance through the master's cffi pointers, no checks
  and no recording;
- ``c_host``: the native FMUs in the project's C host (the floor without Python), started
  as a process from an empty environment.

Each run includes loading, instantiation and teardown. Then, in runs of their own, the time of
each phase of a master run (plan, extraction, library loading, instantiation, initialization,
the stepping loop, termination, removal of the files) says where a run's time goes.

Run by hand: ``python bench/bench_native.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_fmi_cost import CallFloor
from common import write_json

from wmr_cosim import build
from wmr_cosim.build import native
from wmr_cosim.engine.algorithms import FixedStep
from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
FIG4 = ROOT / "scenarios" / "paper_fig4.toml"
FIG4_NATIVE = ROOT / "scenarios" / "paper_fig4_native.toml"
C_HOST = ROOT / "tests" / "c_host" / "cosim_host.c"

_LOOP_TIME: list[float] = []


def _timed(fn, spent):
    """``fn`` that hands its wall time [s] to ``spent`` after each call."""

    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent(time.perf_counter() - t)

    return wrapper


# the stepping loop alone (no extraction, loading, instantiation, initialization or teardown)
FixedStep.run = _timed(FixedStep.run, _LOOP_TIME.append)
CallFloor.run = _timed(CallFloor.run, _LOOP_TIME.append)


def master(path: Path) -> float:
    """Our master's run; returns the time of its stepping loop [s]."""
    with load_scenario(path).cosimulation(rebuild=False) as sim:
        sim.run()
    return _LOOP_TIME.pop()


def host_config(folder: Path) -> Path:
    """The C host's configuration of Fig. 4 on the native FMUs (tests/test_importers.py)."""
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        from test_importers import write_host_config
    finally:
        sys.path.pop(0)
    config, _ = write_host_config(load_scenario(FIG4_NATIVE), folder)
    return config


def cffi_floor(path: Path) -> float:
    """The project's call floor (``CallFloor`` of bench/bench_fmi_cost.py, an algorithm of the
    engine: the master's loading and initialization, then one fmi2SetReal, fmi2DoStep and
    fmi2GetReal per due instance through the same cffi pointers, no checks, no recording);
    returns the time of its loop [s]."""
    with load_scenario(path).cosimulation(rebuild=False) as sim:
        sim.algorithm = CallFloor()
        sim.run()
    return _LOOP_TIME.pop()


def run_c_host(exe: Path, config: Path, out: Path) -> float:
    """The C host as a process; returns nan (its loop is not timed separately)."""
    subprocess.run(["/usr/bin/env", "-i", str(exe), str(config), str(out)], check=True, env={})
    return float("nan")


def where_the_time_goes(path: Path, repeats: int) -> dict[str, float]:
    """Median wall time [s] of each phase of a master run on ``path``, timed by wrapping the
    engine's functions for these runs only (the runs timed above are not wrapped)."""
    from wmr_cosim.engine import master as master_module
    from wmr_cosim.engine.instance import Instance
    from wmr_cosim.engine.master import CoSimulation

    phases = {
        "plan (model descriptions, connections)": (CoSimulation, "_plan"),
        "extraction of the FMUs": (master_module, "safe_extract"),
        "library loading (fmpy FMU2Slave)": (Instance, "_library"),
        "instantiation (all of it)": (CoSimulation, "_instantiate"),
        "initialization": (CoSimulation, "_initialize"),
        "stepping loop": (FixedStep, "run"),
        "termination and freeing": (Instance, "shutdown"),
        "removal of the extracted files": (master_module.shutil, "rmtree"),
    }
    spent: dict[str, float] = {}

    def add_to(name):
        def add(seconds):
            spent[name] = spent.get(name, 0.0) + seconds

        return add

    originals = {name: getattr(owner, attr) for name, (owner, attr) in phases.items()}
    samples: dict[str, list[float]] = {name: [] for name in [*phases, "whole run"]}
    try:
        for name, (owner, attr) in phases.items():
            setattr(owner, attr, _timed(originals[name], add_to(name)))
        for _ in range(repeats):
            spent.clear()
            t = time.perf_counter()
            master(path)
            samples["whole run"].append(time.perf_counter() - t)
            for name in phases:
                samples[name].append(spent.get(name, 0.0))
    finally:
        for name, (owner, attr) in phases.items():
            setattr(owner, attr, originals[name])
    return {name: float(np.median(v)) for name, v in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if native.find_compiler() is None:
        sys.exit("bench_native: no C compiler, the native editions cannot be built")
    build.build(["TricyclePlant", "MotorControl", "PathController"], log=None)
    work = Path(tempfile.mkdtemp(prefix="bench_native_"))
    try:
        exe = work / "cosim_host"
        subprocess.run(
            [native.find_compiler(), "-std=c99", "-O2", f"-I{native.fmi_header_dir()}",
             str(C_HOST), "-o", str(exe), "-ldl"],
            check=True,
        )  # fmt: skip
        config = host_config(work / "fmus")
        runs = {
            "python_master": lambda: master(FIG4),
            "native_master": lambda: master(FIG4_NATIVE),
            "cffi_floor": lambda: cffi_floor(FIG4_NATIVE),
            "c_host": lambda: run_c_host(exe, config, work / "out.csv"),
        }
        samples: dict[str, list[float]] = {k: [] for k in runs}
        loops: dict[str, list[float]] = {k: [] for k in runs}
        for _ in range(args.repeats):
            for name, fn in runs.items():
                t = time.perf_counter()
                loops[name].append(fn())
                samples[name].append(time.perf_counter() - t)
        med = {k: float(np.median(v)) for k, v in samples.items()}
        loop = {k: float(np.median(v)) for k, v in loops.items() if k != "c_host"}
        phases = {
            "native_master": where_the_time_goes(FIG4_NATIVE, args.repeats),
            "python_master": where_the_time_goes(FIG4, args.repeats),
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)
    steps = 20000
    data = {
        "scenario": "paper_fig4 (20 s, 1 ms base step, path at 10 ms, Gauss-Seidel)",
        "repeats": args.repeats,
        "median_total_s": med,
        "median_loop_s": loop,
        "samples_total_s": samples,
        "samples_loop_s": loops,
        "us_per_base_step_total": {k: 1e6 * v / steps for k, v in med.items()},
        "us_per_base_step_loop": {k: 1e6 * v / steps for k, v in loop.items()},
        "speedup_native_over_python_in_master_total": med["python_master"] / med["native_master"],
        "speedup_native_over_python_in_master_loop": loop["python_master"] / loop["native_master"],
        "master_loop_over_cffi_floor_loop": loop["native_master"] / loop["cffi_floor"],
        "native_master_total_over_c_host_total": med["native_master"] / med["c_host"],
        "median_phase_s": phases,
        "note": "total: wall time of the whole run incl. extraction, loading, instantiation and "
        "teardown (the C host: its process); loop: the stepping loop alone. The cffi floor "
        "uses FMUs extracted once beforehand.",
    }
    for k, v in med.items():
        lp = loop.get(k, float("nan"))
        print(f"{k:15s} total {v:7.3f} s ({1e6 * v / steps:6.2f} us/step)  loop {lp:7.3f} s "
              f"({1e6 * lp / steps:6.2f} us/step)")  # fmt: skip
    total_x = data["speedup_native_over_python_in_master_total"]
    loop_x = data["speedup_native_over_python_in_master_loop"]
    print(f"native/python in our master: total {total_x:.1f}x, loop {loop_x:.1f}x")
    print(f"our master's loop / cffi floor's loop: {data['master_loop_over_cffi_floor_loop']:.3f}")
    print("where a run's time goes (median ms; instantiation includes extraction and loading):")
    for name in phases["native_master"]:
        native_ms, python_ms = (1e3 * phases[k][name] for k in ("native_master", "python_master"))
        print(f"  {name:42s} native {native_ms:8.2f}  python {python_ms:8.2f}")
    print(write_json("native", data))


if __name__ == "__main__":
    main()
