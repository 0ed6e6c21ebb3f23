"""Change the path pole k and compare the runs.

The path law (13) places the three poles of the error dynamics (12) at -k. Its gain kp is
the steering loop's kp, which lives in the motor control: for eq. (12) to hold, change
``motor.kp`` to 3k together with ``path.k``. A faster path loop asks for more steering; at
k = 2 1/s the command reaches its limit alpha_max = 0.5 rad and the run leaves eq. (12).

    python examples/compare_k.py [--out DIR] [--k 0.5 1 2]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure  # no pyplot: no window, no global state

import wmr_cosim
from wmr_components.path_controller import model as path_model

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper_fig4.toml"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/examples/compare_k"))
    parser.add_argument("--k", type=float, nargs="+", default=[0.5, 1.0, 2.0], help="1/s")
    parser.add_argument("--stop-time", type=float, default=10.0, help="s")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    scenario = wmr_cosim.load(SCENARIO)
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    print(f"{'k':>5} {'peak e_y':>10} {'eq. (12)':>10} {'at t':>6} {'max dev':>9} {'alpha_ref':>9}")
    for k in args.k:
        result = wmr_cosim.simulate(
            scenario, params={"path.k": k, "motor.kp": 3.0 * k}, stop_time=args.stop_time
        )
        t, e_y = result.time, result["path.e_y"]
        # eq. (12) from the run's own start (alpha0 = 0: e_y''(0) = 0)
        v0 = result["plant.v"][0]
        e_y_dot0 = path_model.cross_track_rate(v0, result["path.e_theta"][0])
        ref = np.array([path_model.triple_pole_solution(ti, k, e_y[0], e_y_dot0) for ti in t])
        peak, peak_ref = int(np.argmax(np.abs(e_y))), int(np.argmax(np.abs(ref)))
        deviation = np.max(np.abs(e_y - ref))
        alpha_ref = np.max(np.abs(result["path.alpha_ref"]))
        print(
            f"{k:5.2f} {1e3 * e_y[peak]:8.2f}mm {1e3 * ref[peak_ref]:8.2f}mm "
            f"{t[peak]:5.2f}s {1e3 * deviation:7.3f}mm {alpha_ref:8.4f}"
        )
        (line,) = ax.plot(t, 1e3 * e_y, label=f"k = {k:g} 1/s")
        ax.plot(t, 1e3 * ref, "--", color=line.get_color(), lw=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("cross-track error e_y [mm]")
    ax.set_title("Fig. 4 start for several k (dashed: eq. (12))")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    target = args.out / "compare_k.png"
    fig.savefig(target, dpi=110)
    print(f"plot: {target}")


if __name__ == "__main__":
    main()
    # results are written; skip pythonfmu's unload hooks at exit (see end_process)
    wmr_cosim.end_process()
