"""Benchmark: error against cost for fixed communication steps and the adaptive master.

The Fig. 4 scenario (20 s) with every instance exchanging at the communication step (the
path controller's step_multiple set to 1: that is what the adaptive master's default
``multirate = "synchronous"`` does, so both solve the same problem), against the monolithic
reference (``wmr_cosim.robot.monolithic``, DOP853 at rtol 1e-10).

- error: the largest deviation from the reference over the recorded rows of the plant's
  motion outputs x, y, theta, alpha and v, each divided by 1 + max |reference| (the scale
  the adaptive step control applies to each signal, so that it can be read against the
  tolerance); the cross-track error e_y's largest deviation [m] is stored too;
- cost: wall time of ``CoSimulation.run()`` (extraction, instantiation, the run, freeing),
  median of ``--repeats`` runs, the fixed and adaptive runs interleaved.

Rows every 20 ms (a multiple of every fixed step). One extra profiled run of the adaptive
master at tolerance 1e-3 splits its time into stepping the FMUs, saving/restoring/freeing
FMU states and the rest.

What-if series ``adaptive_cheap_state``: the same adaptive runs with ``copy.deepcopy``
replaced, for the duration of the run, by a plain copy of nested dicts and lists. The
components' ``_get_fmu_state``/``_set_fmu_state`` (components/fmi_support.py) deep-copy
their JSON-like state; this shows what a cheaper state save would buy. The results are
checked to be bit-identical to the normal runs.

Run by hand: ``python bench/bench_adaptive.py [--repeats 3] [--stop-time 20]``; writes
``bench/results/adaptive.json`` and ``docs/img/perf_adaptive.png`` (``--plot-only`` redraws
the plot from the JSON).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import cProfile
import dataclasses
import json
import logging
import pstats
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np
from common import HERE, plot_error_against_cost, write_json

from wmr_cosim.engine.adaptive import AdaptiveSettings, step_statistics
from wmr_cosim.robot.monolithic import run_monolithic
from wmr_cosim.scenario import load_scenario

ROOT = HERE.parent
MOTION = ("plant.x", "plant.y", "plant.theta", "plant.alpha", "plant.v")
FIXED_STEPS = (0.25e-3, 0.5e-3, 1e-3, 2e-3, 4e-3)
TOLERANCES = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5)
DIFFERENCE_TOLERANCES = (1e-1, 3e-2, 1e-2)
MIN_STEP, MAX_STEP = 5e-5, 1e-2


def scenario(stop_time: float):
    sc = load_scenario(ROOT / "scenarios" / "paper_fig4.toml")
    sc = dataclasses.replace(sc, stop_time=stop_time, record_interval=0.02)
    sc.instances["path"] = dataclasses.replace(sc.instances["path"], step_multiple=1)
    return sc


def errors(result, reference) -> dict[str, float]:
    scaled = {
        name: float(
            np.max(np.abs(result[name] - reference[name])) / (1 + np.max(np.abs(reference[name])))
        )
        for name in MOTION
    }
    return {
        "error": max(scaled.values()),
        "error_by_signal": scaled,
        "e_y_error_m": float(np.max(np.abs(result["path.e_y"] - reference["path.e_y"]))),
    }


def _plain_copy(value):
    """deepcopy for JSON-like data (dicts, lists, tuples of immutable scalars)."""
    if isinstance(value, dict):
        return {k: _plain_copy(v) for k, v in value.items()}  # keys are strings
    if isinstance(value, list):
        return [_plain_copy(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_plain_copy(v) for v in value)
    return value


@contextlib.contextmanager
def cheap_state_copies():
    """Swap copy.deepcopy for _plain_copy (the FMUs run in this process and use it)."""
    original = copy.deepcopy
    copy.deepcopy = lambda value, memo=None: _plain_copy(value)
    try:
        yield
    finally:
        copy.deepcopy = original


def timed(sim) -> tuple[float, object]:
    started = time.perf_counter()
    result = sim.run()
    return time.perf_counter() - started, result


def profile_adaptive(sc, tolerance: float) -> dict[str, float]:
    """Split one adaptive run's time into FMU steps, FMU-state calls and the rest."""
    sim = dataclasses.replace(
        sc,
        algorithm="adaptive",
        adaptive=AdaptiveSettings(tolerance=tolerance, min_step=MIN_STEP, max_step=MAX_STEP),
    ).cosimulation(rebuild=False)
    profiler = cProfile.Profile()
    profiler.enable()
    sim.run()
    profiler.disable()
    stats = pstats.Stats(profiler)
    cumulative = {}
    for (filename, _line, name), row in stats.stats.items():  # type: ignore[attr-defined]
        if filename.endswith("adaptive.py") and name in ("advance", "save", "restore", "release"):
            cumulative[name] = cumulative.get(name, 0.0) + row[3]
        if filename.endswith("adaptive.py") and name == "run":
            cumulative["total"] = row[3]
    total = cumulative["total"]
    state = sum(cumulative.get(n, 0.0) for n in ("save", "restore", "release"))
    return {
        "tolerance": tolerance,
        "profiled_total_s": total,
        "share_fmu_steps": cumulative.get("advance", 0.0) / total,
        "share_fmu_state_calls": state / total,
        "note": "cProfile shares (profiling inflates Python-heavy parts)",
    }


def plot(data: dict, path: Path) -> Path:
    """Error against wall time: left the scaled motion error, right the cross-track error."""
    series = (
        ("fixed", "o-", "fixed step", "step"),
        ("adaptive", "s-", "adaptive, step doubling", "tolerance"),
        ("adaptive_cheap_state", "s:", "adaptive, doubling, cheap state copy (what-if)", None),
        ("adaptive_difference", "^-", "adaptive, signal difference", "tolerance"),
    )
    offsets = {"fixed": (5, 4), "adaptive": (5, -10), "adaptive_difference": (6, -2)}
    title = "error against cost (labels: fixed step, or tolerance)"
    return plot_error_against_cost(data, path, series, title, offsets)


def git_state() -> dict[str, str]:
    def run(*args: str) -> str:
        done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
        return done.stdout.strip()

    return {
        "commit": run("rev-parse", "--short", "HEAD"),
        "dirty_files": run("status", "--porcelain", "--untracked-files=no"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument(
        "--plot-only", action="store_true", help="redraw the plot from bench/results/adaptive.json"
    )
    args = parser.parse_args()
    if args.plot_only:
        data = json.loads((HERE / "results" / "adaptive.json").read_text())
        print(plot(data, ROOT / "docs" / "img" / "perf_adaptive.png"))
        return
    logging.getLogger("wmr_cosim").setLevel(logging.ERROR)  # the forced-first-step warning

    sc = scenario(args.stop_time)
    reference = run_monolithic(sc)
    sc.fmu_paths()  # build once, then run without rebuild checks

    runs = []  # (kind, parameter, scenario)
    for h in FIXED_STEPS:
        runs.append(("fixed", h, dataclasses.replace(sc, base_step=h)))
    for kind, estimator, tolerances in (
        ("adaptive", "doubling", TOLERANCES),
        ("adaptive_difference", "difference", DIFFERENCE_TOLERANCES),
    ):
        for tol in tolerances:
            settings = AdaptiveSettings(
                tolerance=tol, min_step=MIN_STEP, max_step=MAX_STEP, estimator=estimator
            )
            adaptive = dataclasses.replace(sc, algorithm="adaptive", adaptive=settings)
            runs.append((kind, tol, adaptive))
            if kind == "adaptive":
                runs.append(("adaptive_cheap_state", tol, adaptive))

    walls: dict[int, list[float]] = {i: [] for i in range(len(runs))}
    outcome: dict[int, dict] = {}
    for repeat in range(args.repeats):  # interleaved, so that machine noise hits all alike
        for i, (kind, value, s) in enumerate(runs):
            sim = s.cosimulation(rebuild=False)
            patch = cheap_state_copies() if kind == "adaptive_cheap_state" else None
            with patch or contextlib.nullcontext():
                wall, result = timed(sim)
            walls[i].append(wall)
            if repeat == 0:
                outcome[i] = errors(result, reference)
                if kind != "fixed":
                    outcome[i]["steps"] = step_statistics(sim.steps)
                if kind == "adaptive_cheap_state":  # the same run, only the copies differ
                    assert outcome[i]["error"] == outcome[i - 1]["error"]
            print(f"repeat {repeat} {kind:20s} {value:8.2g} {wall:7.2f} s", flush=True)

    data: dict = {
        "scenario": "paper_fig4 (path step_multiple 1, rows every 20 ms)",
        "stop_time": args.stop_time,
        "repeats": args.repeats,
        "min_step": MIN_STEP,
        "max_step": MAX_STEP,
        "git": git_state(),
        "fixed": [],
        "adaptive": [],
        "adaptive_cheap_state": [],
        "adaptive_difference": [],
    }
    for i, (kind, value, _s) in enumerate(runs):
        row = {
            ("step" if kind == "fixed" else "tolerance"): value,
            "wall_s": statistics.median(walls[i]),
            "wall_samples_s": walls[i],
            **outcome[i],
        }
        data[kind].append(row)
    data["profile"] = profile_adaptive(sc, 1e-3)
    print(write_json("adaptive", data))
    print(plot(data, ROOT / "docs" / "img" / "perf_adaptive.png"))
    for kind in ("fixed", "adaptive", "adaptive_cheap_state", "adaptive_difference"):
        for row in data[kind]:
            key = "step" if kind == "fixed" else "tolerance"
            extra = ""
            if "steps" in row:
                st = row["steps"]
                extra = (
                    f" accepted {st['accepted']} rejected {st['rejected']} "
                    f"mean step {st['mean_step'] * 1e3:.2f} ms"
                )
            print(
                f"{kind:20s} {key} {row[key]:8.2g}: wall {row['wall_s']:6.2f} s, error "
                f"{row['error']:.2e}, e_y {row['e_y_error_m']:.2e} m{extra}"
            )
    print(data["profile"])


if __name__ == "__main__":
    main()
