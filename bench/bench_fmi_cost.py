"""Benchmark 2 and 6: cost of FMI for the real system, and the real-time factor.

The Fig. 4 scenario at 1 ms through the master (three pythonfmu FMUs) against the same
component slave classes stepped in this process without FMI, with the same Gauss-Seidel
order (plant, path every 10 steps, motor) and the same recording (every 10 ms). A third
contender is the call floor: the master's own loading and initialization, then a minimal
loop of one fmi2SetReal, fmi2DoStep and fmi2GetReal per due instance through the same cffi
pointers, with no checks and no recording (the least any Python host pays for these FMUs).
Medians of alternating repeats; the real-time factor is simulated time over wall time of
the FMI run.

Run by hand: ``python bench/bench_fmi_cost.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from common import median_time, write_json

from wmr_components.motor_control.slave import MotorControl
from wmr_components.path_controller.slave import PathController
from wmr_components.tricycle_plant.slave import TricyclePlant
from wmr_cosim.engine.algorithms import Algorithm, RunContext
from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "paper_fig4.toml"


def with_fmi() -> None:
    scenario = load_scenario(SCENARIO)
    with scenario.cosimulation(rebuild=False) as sim:
        sim.run()


class CallFloor(Algorithm):
    """The bare calls as an algorithm of the engine: no checks, no recording."""

    name = "call-floor"

    def run(self, ctx: RunContext) -> None:
        due = [
            (s.step_multiple, h.component, h.set_real, h.in_vr, h.n_in, h.in_buf, h.in_copies,
             h.do_step, h.step_size, h.get_real, h.conn_vr, h.n_conn, h.out_buf)
            for s, h in ((s, s.hot) for s in ctx.instances)
        ]  # fmt: skip
        values = ctx.state_c
        t0, h = ctx.start_time, ctx.base_step
        for n in range(ctx.plan.n_steps):
            t = t0 + n * h
            for m, c, sr, ivr, nin, ibuf, copies, ds, hh, gr, ovr, nout, obuf in due:
                if n % m:
                    continue
                for j, k in copies:
                    ibuf[j] = values[k]
                sr(c, ivr, nin, ibuf)
                ds(c, t, hh, 1)
                gr(c, ovr, nout, obuf)


def call_floor() -> None:
    scenario = load_scenario(SCENARIO)
    with scenario.cosimulation(rebuild=False) as sim:
        sim.algorithm = CallFloor()
        sim.run()


def without_fmi() -> np.ndarray:
    """The slave classes wired by hand, the master's Gauss-Seidel order and recording."""
    scenario = load_scenario(SCENARIO)
    slaves = {
        "plant": TricyclePlant(instance_name="plant"),
        "path": PathController(instance_name="path"),
        "motor": MotorControl(instance_name="motor"),
    }
    for name, slave in slaves.items():
        for key, value in scenario.instances[name].parameters.items():
            setattr(slave, key, value)
        slave.exit_initialization_mode()
    plant, path, motor = slaves["plant"], slaves["path"], slaves["motor"]
    feeds = {
        "path": [(n, plant, n) for n in ("x", "y", "theta", "v")],
        "motor": [("alpha_ref", path, "alpha_ref"), ("v_ref", path, "v_ref")]
        + [(n, plant, n) for n in ("alpha", "omega_steer", "omega_drive")],
        "plant": [("u_drive", motor, "u_drive"), ("u_steer", motor, "u_steer")],
    }
    multiples = {"plant": 1, "path": 10, "motor": 1}
    h = scenario.base_step
    n_steps = round((scenario.stop_time - scenario.start_time) / h)
    every = round(scenario.record_interval / h)
    names = ("x", "y", "theta", "alpha", "v")
    rows = np.zeros((n_steps // every + 1, len(names)))
    for n in range(n_steps):
        t = n * h
        for name in ("plant", "path", "motor"):
            m = multiples[name]
            if n % m:
                continue
            slave = slaves[name]
            for inp, src, out in feeds[name]:
                setattr(slave, inp, src._output(out))
            slave._output_cache = None
            slave.do_step(t, m * h)
        if (n + 1) % every == 0:
            rows[(n + 1) // every] = [plant._output(k) for k in names]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()
    with_fmi()  # build check and warm-up
    fmi, plain, floor = [], [], []
    for _ in range(args.repeats):
        fmi.append(median_time(with_fmi, 1)[0])
        plain.append(median_time(without_fmi, 1)[0])
        floor.append(median_time(call_floor, 1)[0])
    scenario = load_scenario(SCENARIO)
    simulated = scenario.stop_time - scenario.start_time
    data = {
        "scenario": "paper_fig4 (20 s, 1 ms base step, path at 10 ms)",
        "repeats": args.repeats,
        "fmi_wall_s_median": float(np.median(fmi)),
        "plain_wall_s_median": float(np.median(plain)),
        "floor_wall_s_median": float(np.median(floor)),
        "ratio": float(np.median(fmi) / np.median(plain)),
        "floor_ratio": float(np.median(floor) / np.median(plain)),
        "real_time_factor": simulated / float(np.median(fmi)),
        "fmi_samples": fmi,
        "plain_samples": plain,
        "floor_samples": floor,
    }
    print(
        f"FMI {data['fmi_wall_s_median']:.3f} s, plain {data['plain_wall_s_median']:.3f} s, "
        f"ratio {data['ratio']:.3f}, real-time factor {data['real_time_factor']:.1f}; "
        f"call floor {data['floor_wall_s_median']:.3f} s, ratio {data['floor_ratio']:.3f}"
    )
    print(write_json("fmi_cost", data))
    os._exit(0)  # FMUs ran in this process: skip pythonfmu's exit-time teardown


if __name__ == "__main__":
    main()
