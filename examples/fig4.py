"""Run the paper's Fig. 4 (return to a straight line) and plot it.

The scenario file ``scenarios/paper_fig4.toml`` holds the whole experiment: the three FMUs,
their parameters, the wiring, 20 s at a 1 ms step. ``simulate`` builds the FMUs if needed
and runs it; ``plot`` draws the scenario's plots (trajectory, cross-track error against the
triple-pole solution of eq. (12), steering angle); ``summary`` gives the key numbers.

    python examples/fig4.py [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import wmr_cosim

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper_fig4.toml"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/examples/fig4"))
    args = parser.parse_args(argv)

    result = wmr_cosim.simulate(SCENARIO, output_csv=args.out / "results.csv")
    print(f"{result!r}, {result.wall_time:.1f} s wall time")

    # the result is a NumPy structured array underneath; columns are "instance.variable"
    t, e_y = result.time, result["path.e_y"]
    peak = int(np.argmax(np.abs(e_y)))
    print(f"peak e_y = {1e3 * e_y[peak]:.2f} mm at t = {t[peak]:.2f} s")
    print(f"final e_y = {1e3 * e_y[-1]:.4f} mm")

    numbers = wmr_cosim.summary(result)
    print(f"max |e_y - eq. (12)| = {1e3 * numbers['max_abs_e_y_minus_eq12']:.3f} mm")
    print(f"peak |alpha| = {numbers['peak_abs_alpha']:.4f} rad")

    for path in wmr_cosim.plot(result, args.out):
        print(f"plot: {path}")
    print(f"results: {args.out / 'results.csv'}")


if __name__ == "__main__":
    main()
    # results are written; skip pythonfmu's unload hooks at exit (see end_process)
    wmr_cosim.end_process()
