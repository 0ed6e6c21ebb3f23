"""``wmr-cosim compare``: variants of a scenario side by side (:mod:`wmr_cosim.studies.compare`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from wmr_cosim.errors import ScenarioError
from wmr_cosim.studies.compare import (
    Variant,
    compare,
    parse_swap,
)


def _cmd_compare(args: argparse.Namespace) -> int:
    from wmr_cosim.api import load
    from wmr_cosim.scenario import parse_override

    scenario = load(args.scenario)
    params = dict(parse_override(s) for s in args.set)
    variants: dict[str, Variant] = {}
    for text in args.swap:
        label, variant = parse_swap(text, list(scenario.instances))
        if label in variants or (label == "base" and not args.no_base):
            raise ScenarioError(f"--swap {text!r}: label {label!r} used twice; give LABEL:...")
        variants[label] = variant
    if not variants and args.no_base:
        raise ScenarioError("nothing to run: --no-base without --swap")
    out = Path(args.out or Path("results") / f"compare_{scenario.name}")
    table = compare(
        scenario,
        variants,
        include_base=not args.no_base,
        params=params,
        stop_time=args.stop_time,
        out_dir=out,
        plot=not args.no_plot,
        progress=not args.quiet,
        log=None if args.quiet else print,
    )
    if not args.quiet:
        print(f"{scenario.name}: {len(table.runs)} runs")
        print(table.to_text())
        for run in table.runs:
            for note in run.notes:
                print(f"  note: {run.label}: {note}")
        print(f"  table: {out / 'comparison.csv'}, {out / 'comparison.md'}")
    failed = [run for run in table.runs if run.error is not None]
    for run in failed:
        print(f"wmr-cosim compare: {run.label} failed: {run.error}", file=sys.stderr)
    return 2 if failed else 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim compare`` (called by :func:`wmr_cosim.cli.make_parser`)."""
    p = subparsers.add_parser(
        "compare",
        help="run a scenario and variants with other FMUs swapped in; table of metrics, plots",
        description=(
            "Run SCENARIO (the base) and one variant per --swap, then write "
            "comparison.csv, comparison.md, overlay plots and every run's results.csv "
            "into --out (default results/compare_<scenario>)."
        ),
    )
    p.add_argument("scenario", type=Path, help="scenario file (.toml or .ssp)")
    p.add_argument(
        "--swap",
        action="append",
        default=[],
        metavar="[LABEL:]INSTANCE=FMU[,...]",
        help="a variant: INSTANCE=FMU swaps an FMU (a component name such as PurePursuit, "
        "Stanley, PIMotorControl, or a .fmu path), INSTANCE.VARIABLE=VALUE sets a parameter "
        "for this variant; repeatable, one variant each",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="INSTANCE.VARIABLE=VALUE",
        help="override a parameter or start value in every run (repeatable)",
    )
    p.add_argument("--out", type=Path, help="output folder (default results/compare_<scenario>)")
    p.add_argument("--stop-time", type=float, metavar="S", help="end of every run [s]")
    p.add_argument("--no-base", action="store_true", help="run only the --swap variants")
    p.add_argument("--no-plot", action="store_true", help="do not draw the overlay plots")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, no table on stdout")
    p.set_defaults(func=_cmd_compare)
