"""``wmr-cosim sweep``: parameter studies (:mod:`wmr_cosim.studies.sweep`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from wmr_cosim.engine.options import FMU_LOGGING
from wmr_cosim.studies.sweep import (
    RunStore,
    default_out_dir,
    format_cell,
    load_sweep,
    plan_runs,
    run_sweep,
)


def _cmd_sweep(args: argparse.Namespace) -> int:
    sweep = load_sweep(args.sweep)
    echo = None if args.quiet else print
    out = Path(args.out) if args.out else default_out_dir(sweep)
    if args.dry_run:
        runs = plan_runs(sweep)
        records, _ = RunStore.read(out / "runs.jsonl")
        print(f"sweep {sweep.name}: {len(runs)} runs ({sweep.mode})")
        for run in runs:
            state = records[run.run_id]["status"] if run.run_id in records else "to do"
            values = ", ".join(f"{k} = {format_cell(v)}" for k, v in run.values.items())
            print(f"  {run.index:4d} {run.run_id} {state:8s} {values}")
        return 0
    try:
        outcome = run_sweep(
            sweep,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            timeout=args.timeout,
            retry_failed=args.retry_failed,
            progress=not args.quiet,
            plots=False if args.no_plot else None,
            fmu_logging=args.log_level,
            echo=echo,
        )
    except KeyboardInterrupt:
        print(
            f"wmr-cosim sweep: interrupted; the finished runs are kept in {out / 'runs.jsonl'} "
            "and the same command goes on from there",
            file=sys.stderr,
        )
        raise
    if echo:
        failed = ", ".join(f"{n} {s}" for s, n in outcome.counts.items() if s != "ok" and n)
        echo(
            f"{len(outcome.records)} runs: {outcome.counts['ok']} ok"
            + (f", {failed}" if failed else "")
            + f" ({outcome.skipped} done before; {outcome.wall_time:.1f} s)"
        )
        for path in outcome.files:
            echo(f"  {path}")
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim sweep`` (called by :mod:`wmr_cosim.cli`).

    Args:
        subparsers: the ``add_subparsers()`` object of the ``wmr-cosim`` parser.
    """
    p = subparsers.add_parser(
        "sweep",
        help="run a scenario many times over a grid or random draws (docs/sweeps.md)",
        description="Run a parameter sweep: a base scenario with variations (grid or seeded "
        "random draws), in local worker processes or on a Dask cluster; writes OUT/sweep.csv "
        "(one row per run with its metrics), summary plots and chosen full results. An "
        "interrupted sweep goes on where it stopped when run again.",
    )
    p.add_argument("sweep", type=Path, help="sweep file (TOML, see docs/sweeps.md)")
    p.add_argument("--out", type=Path, help="output folder (default: results/sweeps/<name>)")
    p.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: one per core)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on the Dask distributed cluster of this scheduler, e.g. tcp://127.0.0.1:8786",
    )
    p.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="wall-time limit of one run in seconds (default: the sweep file's, else none)",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="run again the runs recorded as failed (error, timeout, crashed)",
    )
    p.add_argument("--no-plot", action="store_true", help="do not draw the summary plots")
    p.add_argument(
        "--dry-run", action="store_true", help="list the runs (number, id, values, state) only"
    )
    p.add_argument(
        "--log-level",
        default="warning",
        choices=FMU_LOGGING,
        help="FMU log messages written to the workers' logs (default: warning)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=_cmd_sweep)
