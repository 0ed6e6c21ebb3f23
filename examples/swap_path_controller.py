"""Replace the path controller with your own FMU and compare it with the paper's law.

``my_path_controller.py`` is a pythonfmu script (a line-of-sight steering law). This builds
it with pythonfmu's command line, then runs the Fig. 4 scenario twice: as it is, and with
the ``path`` instance swapped for the new FMU. The swap keeps the instance's connections,
its 10 ms step and the parameter values the scenario sets; the paper's ``k`` does not exist
on the new FMU, so it is removed (``None``) and the new law's parameters are set instead.

    python examples/swap_path_controller.py [--out DIR]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import wmr_cosim

HERE = Path(__file__).resolve().parent
SCENARIO = HERE.parent / "scenarios" / "paper_fig4.toml"
SCRIPT = HERE / "my_path_controller.py"


def build_my_fmu(dest: Path) -> Path:
    """``pythonfmu build`` in a child process (the builder imports the script), then
    ``wmr-cosim finish-fmu``: units, direct feedthrough and initial unknowns, which pythonfmu
    does not write (without them ``fmpy validate`` rejects the FMU)."""
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(SCRIPT), "-d", str(dest)],
        check=True,
        capture_output=True,
    )
    fmu = dest / "MyPathController.fmu"
    units = {"x": "m", "y": "m", "theta": "rad", "v": "m/s", "lookahead": "m",
             "k_heading": "1", "v_cruise": "m/s", "alpha_max": "rad", "line_x": "m",
             "line_y": "m", "line_heading": "rad", "alpha_ref": "rad", "v_ref": "m/s",
             "e_y": "m"}  # fmt: skip
    # alpha_ref and e_y are computed from the inputs at the same point; v_ref from none
    depends = {"alpha_ref": "x,y,theta", "e_y": "x,y", "v_ref": ""}
    subprocess.run(
        [sys.executable, "-m", "wmr_cosim", "finish-fmu", str(fmu)]
        + [f"--unit={name}={unit}" for name, unit in units.items()]
        + [f"--depends={name}={inputs}" for name, inputs in depends.items()],
        check=True,
        capture_output=True,
    )
    return fmu


def settling_time(t: np.ndarray, e_y: np.ndarray, band: float) -> float:
    """First time after which |e_y| stays within band."""
    outside = np.nonzero(np.abs(e_y) > band)[0]
    return float(t[outside[-1] + 1]) if len(outside) else float(t[0])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/examples/swap"))
    parser.add_argument("--stop-time", type=float, default=12.0, help="s")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    fmu = build_my_fmu(args.out)
    print(f"built {fmu}")

    scenario = wmr_cosim.load(SCENARIO)
    try:  # the scenario sets path.k, which the new FMU does not have
        wmr_cosim.simulate(scenario, swap={"path": fmu}, stop_time=args.stop_time)
    except wmr_cosim.ScenarioError as err:
        print(f"rejected as expected: {err}")

    paper = wmr_cosim.simulate(scenario, stop_time=args.stop_time)
    mine = wmr_cosim.simulate(
        scenario,
        swap={"path": fmu},
        params={"path.k": None, "path.lookahead": 0.3, "path.k_heading": 1.0},
        stop_time=args.stop_time,
        # record the controller's inputs too: alpha_ref is computed from exactly these
        output=["plant.x", "plant.y", "plant.theta", "plant.alpha", "path.alpha_ref"]
        + ["path.e_y", "path.x", "path.y", "path.theta", "path.v"],
        output_csv=args.out / "my_controller.csv",
    )

    print(f"{'controller':>16} {'peak |e_y|':>11} {'settled (2 mm)':>15} {'peak |alpha|':>13}")
    for name, result in (("paper, eq. (13)", paper), ("line-of-sight", mine)):
        t, e_y = result.time, result["path.e_y"]
        print(
            f"{name:>16} {1e3 * np.max(np.abs(e_y)):9.2f}mm {settling_time(t, e_y, 2e-3):13.2f}s "
            f"{np.max(np.abs(result['plant.alpha'])):12.4f}"
        )
    print(f"final e_y, line-of-sight: {1e3 * mine['path.e_y'][-1]:.4f} mm")

    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    ax.plot(paper.time, 1e3 * paper["path.e_y"], label="PathController, eq. (13), k = 1 1/s")
    ax.plot(mine.time, 1e3 * mine["path.e_y"], label="MyPathController, line of sight")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("cross-track error e_y [mm]")
    ax.set_title("Fig. 4 start with two path controllers")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "swap.png", dpi=110)
    print(f"plot: {args.out / 'swap.png'}")
    print(f"results: {args.out / 'my_controller.csv'}")


if __name__ == "__main__":
    main()
    # results are written; skip pythonfmu's unload hooks at exit (see end_process)
    wmr_cosim.end_process()
