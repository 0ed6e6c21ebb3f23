"""``wmr-cosim design``: the paper's design procedure (:mod:`wmr_cosim.robot.design`)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from wmr_cosim.engine import output_folder
from wmr_cosim.robot.design import (
    DEFAULT_SEPARATION,
    DEFAULT_TOLERANCE,
    DesignError,
    format_report,
    loop_setup,
    plot_design,
    run_design,
    write_scenario,
)
from wmr_cosim.scenario import default_scenario, load


def _cmd_design(args: argparse.Namespace) -> int:
    scenario = load(args.scenario or default_scenario())
    if not (math.isfinite(args.tolerance) and args.tolerance > 0.0):
        raise DesignError(f"--tolerance {args.tolerance!r}: must be a positive fraction")
    if args.write:
        if Path(args.write).is_dir():
            raise DesignError(f"--write {args.write}: is a folder; give the new scenario's file")
        setup = loop_setup(scenario)  # --write needs the whole loop: fail before the work
    out_dir = None
    if args.out or not args.no_plot:  # made (or refused) before the work
        out_dir = output_folder.prepare(
            args.out or Path("results") / f"{scenario.name}_design", "--out"
        )
    try:
        report = run_design(
            scenario, args.k, args.separation, args.tolerance, scenario_gains=args.scenario_gains
        )
    except (ArithmeticError, np.linalg.LinAlgError, ValueError) as err:
        raise DesignError(
            f"the design cannot be computed for these numbers ({type(err).__name__}: {err}); "
            "are --k and --separation within a physical range?"
        ) from None
    print(format_report(report))
    if args.write:
        source = scenario.path.name if scenario.path else scenario.name
        out = write_scenario(
            scenario,
            setup.parameter_changes(report.designed),
            Path(args.write),
            note=f"gains from `wmr-cosim design --k {report.k:g} --separation "
            f"{report.separation:g}` applied to {source}",
        )
        print(f"\nwrote {out} (the scenario with the designed gains)")
    if out_dir is not None:
        summary = out_dir / "design.json"
        summary.write_text(json.dumps(report.to_json(), indent=2) + "\n")
        print(f"\n  summary: {summary}")
        if not args.no_plot:
            for path in plot_design(report, out_dir):
                print(f"  plot:    {path}")
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim design`` (called by :func:`wmr_cosim.cli.make_parser`).

    Args:
        subparsers: the CLI's ``add_subparsers()`` object.
    """
    p = subparsers.add_parser(
        "design",
        help="gains from the path pole (section III), closed-loop check, largest stable step",
        description=(
            "Design the cascade of the paper's section III from the path pole k and the "
            "separation N, check it on the linearized closed loop, and predict the largest "
            "stable communication step for Gauss-Seidel and Jacobi. Writes design.json and "
            "the plots into --out (default results/<scenario>_design)."
        ),
    )
    p.add_argument("scenario", nargs="?", type=Path, help="scenario TOML (default: Fig. 4)")
    p.add_argument("--k", type=float, help="path pole k [1/s] (default: the scenario's path k)")
    p.add_argument(
        "--separation",
        type=float,
        default=DEFAULT_SEPARATION,
        metavar="N",
        help=f"each loop N times faster than the next (default {DEFAULT_SEPARATION:g})",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        metavar="F",
        help="report closed-loop poles further than this fraction from the design's (default "
        f"{DEFAULT_TOLERANCE:g})",
    )
    p.add_argument(
        "--scenario-gains",
        action="store_true",
        help="check and predict for the scenario's own gains instead of the designed ones",
    )
    p.add_argument(
        "--write",
        type=Path,
        metavar="OUT.toml",
        help="write a copy of the scenario with the designed gains",
    )
    p.add_argument("--out", type=Path, help="folder for design.json and the plots")
    p.add_argument("--no-plot", action="store_true", help="no plots (and no files unless --out)")
    p.set_defaults(func=_cmd_design)
