"""Benchmark: what the loop solvers cost, and what strong coupling buys on Fig. 4.

1. Cost per iteration, on ``scenarios/current_limit.toml`` (3 s, 1 ms, the algebraic loop of
   the amplifier and the quasi-static plant, Newton): its wall time against the same system
   without the loop (the inductive ``TricyclePlant`` in the plant's place: same FMUs and
   connections, no loop to solve). ``(wall_loop - wall_plain) / evaluations`` is the cost of
   one evaluation of the loop (set the two instances' inputs, read their outputs, and the
   solver's arithmetic), from ``loops.csv``'s ``evaluations`` column.
2. Strong coupling on Fig. 4 (20 s, the path controller at every step, as in
   ``bench/bench_adaptive.py``, rows every 20 ms): ``[scenario.loops] iterate = true`` (the
   whole feedback loop of plant, motor control and path controller iterated over each macro
   step, FMU states saved and restored) with the fixed-point and Newton solvers, beside
   plain Gauss-Seidel at the same steps and adaptive steps at a few tolerances; error
   against the monolithic reference as in ``bench_adaptive.py`` (the largest deviation of
   x, y, theta, alpha, v, each over 1 + max |reference|, and of e_y in m).

Every run is timed ``--repeats`` times, interleaved; medians. Run by hand:
``python bench/bench_loops.py [--repeats 3] [--stop-time 20]``; writes
``bench/results/loops.json`` and ``docs/img/perf_loops.png`` (``--plot-only`` redraws it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import statistics
import time
from pathlib import Path

import numpy as np
from bench_adaptive import errors, git_state
from bench_adaptive import scenario as fig4_scenario
from common import HERE, plot_error_against_cost, write_json

from wmr_cosim.engine.adaptive import AdaptiveSettings
from wmr_cosim.engine.options import LoopSettings
from wmr_cosim.errors import WmrCosimError
from wmr_cosim.robot.monolithic import run_monolithic
from wmr_cosim.scenario import load_scenario

ROOT = HERE.parent
STEPS = (1e-3, 2e-3, 5e-3, 10e-3, 20e-3)
TOLERANCES = (1e-2, 1e-3, 1e-4)
MIN_STEP, MAX_STEP = 5e-5, 1e-2
STRONG = {
    "strong_fixed_point": LoopSettings(
        solver="fixed-point", iterate=True, tolerance=1e-8, max_iterations=100
    ),
    "strong_newton": LoopSettings(solver="newton", iterate=True, tolerance=1e-8),
}


def timed(sim):
    started = time.perf_counter()
    result = sim.run()
    return time.perf_counter() - started, result


def loop_cost(repeats: int) -> dict:
    """Part 1: the current-limit loop against the same system without the loop."""
    looped = load_scenario(ROOT / "scenarios" / "current_limit.toml")
    instances = dict(looped.instances)
    instances["plant"] = dataclasses.replace(instances["plant"], fmu="TricyclePlant")
    plain = dataclasses.replace(looped, loops=None, instances=instances)
    looped.fmu_paths()
    plain.fmu_paths()
    walls: dict[str, list[float]] = {"loop": [], "plain": []}
    evaluations = iterations = solves = 0
    for _ in range(repeats):
        for key, sc in (("loop", looped), ("plain", plain)):
            sim = sc.cosimulation(rebuild=False)
            wall, _result = timed(sim)
            walls[key].append(wall)
            if key == "loop":
                log = sim.loop_log
                evaluations = int(log["evaluations"].sum())
                iterations = int(log["iterations"].sum())
                solves = len(log)
    wall_loop, wall_plain = (statistics.median(walls[k]) for k in ("loop", "plain"))
    return {
        "scenario": "current_limit (3 s, 1 ms) vs the same with the inductive plant (no loop)",
        "wall_loop_s": wall_loop,
        "wall_plain_s": wall_plain,
        "wall_samples_s": walls,
        "solves": solves,
        "iterations": iterations,
        "evaluations": evaluations,
        "evaluations_per_solve": evaluations / solves,
        "cost_per_evaluation_us": (wall_loop - wall_plain) / evaluations * 1e6,
        "ratio_loop_to_plain": wall_loop / wall_plain,
    }


def plot(data: dict, path: Path) -> Path:
    """Error against wall time on Fig. 4: fixed steps, strong coupling, adaptive steps."""
    series = (
        ("fixed", "o-", "Gauss-Seidel, fixed step", "step"),
        ("strong_fixed_point", "D-", "strong coupling (iterate), fixed point", "step"),
        ("strong_newton", "v-", "strong coupling (iterate), Newton", "step"),
        ("adaptive", "s-", "adaptive, step doubling", "tolerance"),
    )
    title = "strong coupling against fixed and adaptive steps (labels: step, or tolerance)"
    return plot_error_against_cost(data, path, series, title)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args()
    if args.plot_only:
        data = json.loads((HERE / "results" / "loops.json").read_text())
        print(plot(data, ROOT / "docs" / "img" / "perf_loops.png"))
        return
    logging.getLogger("wmr_cosim").setLevel(logging.ERROR)

    cost = loop_cost(args.repeats)
    print(cost, flush=True)

    sc = fig4_scenario(args.stop_time)
    reference = run_monolithic(sc)
    sc.fmu_paths()
    runs = []
    for h in STEPS:
        runs.append(("fixed", h, dataclasses.replace(sc, base_step=h)))
        for key, settings in STRONG.items():
            runs.append((key, h, dataclasses.replace(sc, base_step=h, loops=settings)))
    for tol in TOLERANCES:
        settings = AdaptiveSettings(tolerance=tol, min_step=MIN_STEP, max_step=MAX_STEP)
        runs.append(
            ("adaptive", tol, dataclasses.replace(sc, algorithm="adaptive", adaptive=settings))
        )
    walls: dict[int, list[float]] = {i: [] for i in range(len(runs))}
    outcome: dict[int, dict] = {}
    for repeat in range(args.repeats):
        for i, (kind, value, s) in enumerate(runs):
            sim = s.cosimulation(rebuild=False)
            if i in outcome and "failed" in outcome[i]:
                continue  # a run that fails fails again: time it once
            try:
                wall, result = timed(sim)
            except WmrCosimError as exc:  # e.g. the fixed point diverging at a long step
                outcome[i] = {"failed": str(exc).split("; ")[0]}
                print(f"repeat {repeat} {kind:20s} {value:8.2g} failed: {exc}", flush=True)
                continue
            walls[i].append(wall)
            if repeat == 0:
                outcome[i] = errors(result, reference)
                if kind.startswith("strong"):
                    log = sim.loop_log
                    outcome[i]["loop"] = {
                        "solves": len(log),
                        "mean_iterations": float(np.mean(log["iterations"])),
                        "max_iterations": int(np.max(log["iterations"])),
                        "mean_evaluations": float(np.mean(log["evaluations"])),
                        "all_converged": bool(np.all(log["converged"] == 1)),
                    }
            print(f"repeat {repeat} {kind:20s} {value:8.2g} {wall:7.2f} s", flush=True)
    data: dict = {
        "scenario": "paper_fig4 (path step_multiple 1, rows every 20 ms)",
        "stop_time": args.stop_time,
        "repeats": args.repeats,
        "git": git_state(),
        "loop_cost": cost,
        "fixed": [],
        "strong_fixed_point": [],
        "strong_newton": [],
        "adaptive": [],
    }
    for i, (kind, value, _s) in enumerate(runs):
        key = "tolerance" if kind == "adaptive" else "step"
        if "failed" in outcome[i]:
            data.setdefault("failed", []).append({"kind": kind, key: value, **outcome[i]})
            continue
        data[kind].append(
            {
                key: value,
                "wall_s": statistics.median(walls[i]),
                "wall_samples_s": walls[i],
                **outcome[i],
            }
        )
    print(write_json("loops", data))
    print(plot(data, ROOT / "docs" / "img" / "perf_loops.png"))
    for row in data.get("failed", []):
        print("failed:", row)
    for kind in ("fixed", "strong_fixed_point", "strong_newton", "adaptive"):
        for row in data[kind]:
            key = "tolerance" if kind == "adaptive" else "step"
            print(
                f"{kind:20s} {key} {row[key]:8.2g}: wall {row['wall_s']:6.2f} s, error "
                f"{row['error']:.2e}, e_y {row['e_y_error_m']:.2e} m {row.get('loop', '')}"
            )


if __name__ == "__main__":
    main()
