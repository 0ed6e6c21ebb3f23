"""Run a small sweep: how does the return to the line depend on the initial offset?

Five co-simulations of the Fig. 4 set-up, started parallel to the line (theta0 = 0) at
offsets y0 from 2 cm to 40 cm, 8 s each, collected in one table (printed, and written as
``sweep.csv``). Eq. (12) is linear: e_y / y0 should be the same curve for every y0,
(1 + k t + k^2 t^2 / 2) exp(-k t), until the offset is large enough for the nonlinearities
(sin(e_theta), tan(alpha), the steering limit) to show.

    python examples/sweep.py [--out DIR] [--y0 0.02 0.05 ...]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import wmr_cosim

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper_fig4.toml"


def metrics(result: wmr_cosim.Result, y0: float) -> dict[str, float]:
    """The numbers of one run (SI units)."""
    t, e_y = result.time, result["path.e_y"]
    outside = np.nonzero(np.abs(e_y) > 0.1 * y0)[0]
    return {
        "y0": y0,
        "e_y_at_2s_over_y0": float(np.interp(2.0, t, e_y)) / y0,
        "time_to_10pct": float(t[outside[-1] + 1]) if len(outside) else 0.0,
        "peak_abs_alpha": float(np.max(np.abs(result["plant.alpha"]))),
        "peak_abs_alpha_ref": float(np.max(np.abs(result["path.alpha_ref"]))),
        "final_e_y": float(e_y[-1]),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/examples/sweep"))
    parser.add_argument("--y0", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2, 0.4])
    parser.add_argument("--stop-time", type=float, default=8.0, help="s")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    scenario = wmr_cosim.load(SCENARIO)  # read once, changed per run
    rows = []
    for y0 in args.y0:
        result = wmr_cosim.simulate(
            scenario,
            params={"plant.y0": y0, "plant.theta0": 0.0},
            stop_time=args.stop_time,
            output=["plant.alpha", "path.e_y", "path.alpha_ref"],
        )
        rows.append(metrics(result, y0))

    names = list(rows[0])
    print("  ".join(f"{n:>18}" for n in names))
    for row in rows:
        print("  ".join(f"{row[n]:18.6g}" for n in names))
    with (args.out / "sweep.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
    print(f"eq. (12) for k = 1 1/s: e_y(2 s) / y0 = 5 exp(-2) = {5 * np.exp(-2.0):.6g}")
    print(f"table: {args.out / 'sweep.csv'}")


if __name__ == "__main__":
    main()
    # results are written; skip pythonfmu's unload hooks at exit (see end_process)
    wmr_cosim.end_process()
