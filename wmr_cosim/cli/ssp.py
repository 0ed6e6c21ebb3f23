"""``wmr-cosim export-ssp``: a scenario as an SSP archive (:mod:`wmr_cosim.scenario.ssp`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from wmr_cosim.errors import WmrCosimError
from wmr_cosim.scenario import (
    default_scenario,
    load,
    parse_override,
)
from wmr_cosim.scenario.ssp import (
    export_ssp,
)


def _cmd_export(args: argparse.Namespace) -> int:
    scenario = load(args.scenario or default_scenario())
    scenario = scenario.with_overrides(dict(parse_override(s) for s in args.set))
    out = Path(args.output or f"{scenario.name}.ssp")
    if out.suffix.lower() != ".ssp":
        raise WmrCosimError(f"{out}: the output file must end in .ssp")
    export_ssp(scenario, out, parameter_files=args.ssv, enumerations=args.enumerations)
    print(
        f"{out}: SSP 1.0 with {len(scenario.instances)} components "
        f"({', '.join(f'{i.name}: {Path(i.fmu).name}' for i in scenario.instances.values())}), "
        f"{len(scenario.connections)} connections, "
        f"parameters {'in .ssv files' if args.ssv else 'inline'}"
    )
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim export-ssp`` (``wmr-cosim run FILE.ssp`` imports)."""
    p = subparsers.add_parser(
        "export-ssp",
        help="write a scenario as an SSP 1.0 archive (SystemStructure.ssd + FMUs)",
        description="Write a scenario as an SSP 1.0 archive: SystemStructure.ssd (components, "
        "connectors with units, connections, parameter values, default experiment) and the "
        "FMUs under resources/. `wmr-cosim run FILE.ssp` runs it again.",
    )
    p.add_argument("scenario", nargs="?", type=Path, help="scenario TOML file (default: Fig. 4)")
    p.add_argument("-o", "--output", type=Path, help="the .ssp file (default: NAME.ssp)")
    p.add_argument(
        "--ssv",
        action="store_true",
        help="parameter values in resources/INSTANCE.ssv files instead of inline",
    )
    p.add_argument(
        "--enumerations",
        choices=("items", "integers"),
        default="items",
        help="Enumeration values as ssv:Enumeration item names with typed connectors "
        "(default), or as ssv:Integer without Enumeration connectors (for libcosim 0.0.6, "
        "which aborts on Enumerations)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="INSTANCE.VARIABLE=VALUE",
        help="override a parameter or start value before exporting (repeatable)",
    )
    p.set_defaults(func=_cmd_export)
