"""Test the path control law in plain Python, without building an FMU.

The components' equations are plain functions (``wmr_components.*.model``). Here the
steering law (13) (``steering_command``, with the errors of eq. (4) from ``line_errors``)
closes the loop around the tricycle's kinematics, v constant, and the steering loop's
reference model (9), alpha' = kp (alpha_ref - alpha). Linearised, that loop is exactly
eq. (12): the run is compared with its triple-pole solution, then with gains that fail the
Routh-Hurwitz test (``PathGains.is_stable``).

    python examples/control_law_pure_python.py [--out DIR]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import wmr_cosim
from wmr_components.path_controller import model

L, V, V_MIN, ALPHA_MAX = 0.16, 0.167, 0.05, 0.5  # wheelbase, speed, guard, command limit


def closed_loop(gains: model.PathGains, y0: float, theta0: float, stop_time: float):
    """Kinematic tricycle + steering reference model (9) + law (13); returns t, e_y, alpha."""

    def rhs(t, s):
        x, y, theta, alpha = s
        _e_x, e_y, e_theta = model.line_errors(x, y, theta, 0.0, 0.0, 0.0)
        e_y_dot = model.cross_track_rate(V, e_theta)
        alpha_ref = model.steering_command(e_y, e_y_dot, V, gains, L, V_MIN, ALPHA_MAX)
        return [
            V * math.cos(theta),
            V * math.sin(theta),
            V * math.tan(alpha) / L,
            gains.kp * (alpha_ref - alpha),  # eq. (9): kp of the law is the steering kp
        ]

    t = np.linspace(0.0, stop_time, 1001)
    sol = solve_ivp(rhs, (0.0, stop_time), [0.0, y0, theta0, 0.0], t_eval=t, rtol=1e-10)
    return sol.t, sol.y[1], sol.y[3]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/examples/control_law"))
    parser.add_argument("--k", type=float, default=1.0, help="triple pole at -k [1/s]")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    # the Fig. 4 start: e_y0 = 0.05 m, e_y'0 = 0.043 m/s
    y0, theta0 = 0.05, math.asin(0.043 / V)
    gains = model.PathGains.triple_pole(args.k)
    t, e_y, alpha = closed_loop(gains, y0, theta0, 10.0)
    ref = np.array([model.triple_pole_solution(ti, args.k, y0, V * math.sin(theta0)) for ti in t])
    print(
        f"gains kp, k1, k0 = {gains.kp:g}, {gains.k1:g}, {gains.k0:g}; stable: {gains.is_stable()}"
    )
    print(f"peak e_y = {1e3 * np.max(np.abs(e_y)):.2f} mm, eq. (12): {1e3 * np.max(ref):.2f} mm")
    print(f"max |e_y - eq. (12)| = {1e3 * np.max(np.abs(e_y - ref)):.3f} mm")
    print(f"peak |alpha| = {np.max(np.abs(alpha)):.4f} rad")
    np.savetxt(
        args.out / "control_law.csv",
        np.column_stack([t, e_y, ref, alpha]),
        delimiter=",",
        header="time,e_y,e_y_eq12,alpha",
        comments="",
    )

    bad = model.PathGains(kp=3.0 * args.k, k1=0.2 * args.k**2, k0=args.k**3)
    t, e_y, _alpha = closed_loop(bad, y0, theta0, 30.0)
    late = np.max(np.abs(e_y[t > 20.0]))
    print(f"gains kp, k1, k0 = {bad.kp:g}, {bad.k1:g}, {bad.k0:g}; stable: {bad.is_stable()}")
    print(f"max |e_y| after 20 s = {1e3 * late:.1f} mm (started at {1e3 * y0:.1f} mm)")


if __name__ == "__main__":
    main()
    # results are written; skip pythonfmu's unload hooks at exit (see end_process)
    wmr_cosim.end_process()
