"""Unit-test the PathController FMU on its own with fmpy.simulate_fmu.

The FMU gets made-up input signals (a vehicle weaving about the line, slowing below the
standstill guard v_min at the start) and its steering command is compared with eq. (13)
written out here, and with the component's pure model function.

    python examples/path_controller_alone.py [--out DIR] [--k 1.5]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import fmpy
import numpy as np

import wmr_cosim
from wmr_components.path_controller import model

WHEELBASE, V_MIN, ALPHA_MAX = 0.16, 0.05, 0.5  # the FMU's defaults (l, v_min, alpha_max)


def eq13(y: float, theta: float, v: float, k: float) -> float:
    """alpha_ref = l / (kp v^2) (-k1 e_y' - k0 e_y) for the line along +X (e_y = y,
    e_theta = theta), triple pole at -k, |v| >= v_min in the divisor, clipped."""
    kp, k1, k0 = 3.0 * k, 3.0 * k**2, k**3
    e_y_dot = v * math.sin(theta)
    v_eff = max(abs(v), V_MIN)
    alpha = WHEELBASE / (kp * v_eff**2) * (-k1 * e_y_dot - k0 * y)
    return min(ALPHA_MAX, max(-ALPHA_MAX, alpha))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/examples/path_alone"))
    parser.add_argument("--k", type=float, default=1.5, help="triple pole at -k [1/s]")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    fmu = wmr_cosim.build_fmus(["PathController"])["PathController"]

    # input signals as fmpy wants them: a structured array, time first
    t = np.arange(201) * 0.01
    signals = np.zeros(len(t), dtype=[(n, float) for n in ("time", "x", "y", "theta", "v")])
    signals["time"] = t
    signals["x"] = 0.3 * t
    signals["y"] = 0.05 * np.cos(2.0 * t)
    signals["theta"] = 0.2 * np.sin(3.0 * t)
    signals["v"] = 0.03 + 0.2 * t  # below v_min = 0.05 m/s for the first 0.1 s

    res = fmpy.simulate_fmu(
        str(fmu),
        start_values={"k": args.k},
        input=signals,
        stop_time=2.0,
        output_interval=0.01,
        output=["alpha_ref", "e_y", "e_y_dot", "x", "y", "theta", "v"],
    )
    # fmpy's result is a structured array with "time" first: a wmr_cosim Result as it is
    wmr_cosim.Result(res).to_csv(args.out / "path_controller_alone.csv")

    # the FMU holds the inputs it was given at each row; eq. (13) of those inputs
    expected = np.array(
        [eq13(y, th, v, args.k) for y, th, v in zip(res["y"], res["theta"], res["v"], strict=True)]
    )
    gains = model.PathGains.triple_pole(args.k)
    by_model = np.array(
        [
            model.steering_command(
                y, model.cross_track_rate(v, th), v, gains, WHEELBASE, V_MIN, ALPHA_MAX
            )
            for y, th, v in zip(res["y"], res["theta"], res["v"], strict=True)
        ]
    )
    low, high = res["alpha_ref"].min(), res["alpha_ref"].max()
    print(f"rows: {len(res)}, alpha_ref from {low:.4f} to {high:.4f} rad")
    print(f"max |alpha_ref - eq. (13)| = {np.max(np.abs(res['alpha_ref'] - expected)):.3e} rad")
    deviation = np.max(np.abs(res["alpha_ref"] - by_model))
    print(f"max |alpha_ref - model.steering_command| = {deviation:.3e} rad")
    print(f"max |e_y - y| = {np.max(np.abs(res['e_y'] - res['y'])):.3e} m")
    print(f"rows with v < v_min: {int(np.sum(res['v'] < V_MIN))}")
    print(f"results: {args.out / 'path_controller_alone.csv'}")


if __name__ == "__main__":
    main()
    # results are written; skip pythonfmu's unload hooks at exit (see end_process)
    wmr_cosim.end_process()
