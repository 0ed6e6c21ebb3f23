"""``wmr-cosim export-fmu``: a scenario as one FMU (:mod:`wmr_cosim.scenario.container_fmu`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from wmr_cosim.scenario import default_scenario, load, parse_override
from wmr_cosim.scenario.container_fmu import export_fmu


def _cmd_export_fmu(args: argparse.Namespace) -> int:
    scenario = load(args.scenario or default_scenario())
    scenario = scenario.with_overrides(dict(parse_override(s) for s in args.set))
    out = export_fmu(scenario, args.output or Path(f"{scenario.name}.fmu"))
    print(
        f"{out}: FMI 2.0 co-simulation container FMU (fmpy) with {len(scenario.instances)} "
        f"FMUs ({', '.join(scenario.instances)}), step {scenario.base_step:g} s"
    )
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim export-fmu``."""
    p = subparsers.add_parser(
        "export-fmu",
        help="write a scenario as one FMU (fmpy's container FMU) for tools that take one",
        description="Write the scenario's closed loop as one FMI 2.0 co-simulation FMU, made "
        "with fmpy's container FMU: its outputs, the parameters the scenario sets and the "
        "unconnected inputs are the container's variables. Every FMU runs at the base step.",
    )
    p.add_argument("scenario", nargs="?", type=Path, help="scenario file (default: Fig. 4)")
    p.add_argument("-o", "--output", type=Path, help="the .fmu file (default: NAME.fmu)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="INSTANCE.VARIABLE=VALUE",
        help="override a parameter or start value before exporting (repeatable)",
    )
    p.set_defaults(func=_cmd_export_fmu)
