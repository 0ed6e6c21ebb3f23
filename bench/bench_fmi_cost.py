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
import types
from pathlib import Path

import numpy as np
from common import median_time, write_json

from wmr_components.motor_control.slave import MotorControl
from wmr_components.path_controller.slave import PathController
from wmr_components.tricycle_plant.slave import TricyclePlant
from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "paper_fig4.toml"


def with_fmi() -> None:
    scenario = load_scenario(SCENARIO)
    with scenario.cosimulation(rebuild=False) as sim:
        sim.run()


def _floor_loop(self, plan, slaves, state, recorder, writer) -> None:
    """CoSimulation._loop replaced by the bare calls (uses the master's private fields)."""
    by_name = {s.name: s for s in slaves}
    due = []
    for name in plan.order:
        s = by_name[name]
        sr, ds, gr = s.hot_fn
        due.append(
            (s.step_multiple, s.hot_component, sr, s.hot_in_vr, s.in_real_n, s.hot_in_buf,
             s.in_real_copies, ds, s.step_size, gr, s.hot_conn_vr, s.conn_real_n, s.hot_out_buf)
        )  # fmt: skip
    values = slaves[0].state_c
    t0, h = self.start_time, self.base_step
    for n in range(plan.n_steps):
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
        sim._loop = types.MethodType(_floor_loop, sim)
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
