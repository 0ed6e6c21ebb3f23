"""``wmr-cosim finish-fmu``: complete a pythonfmu FMU's model description
(:mod:`wmr_cosim.build.fmu_finish`)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wmr_cosim.build.fmu_finish import finish_fmu
from wmr_cosim.errors import ScenarioError


def _parse_pairs(items: Sequence[str], option: str) -> dict[str, str]:
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ScenarioError(f"{option} {item!r}: expected NAME=VALUE")
        out[key.strip()] = value.strip()
    return out


def _cmd_finish(args: argparse.Namespace) -> int:
    deps = {
        k: [d.strip() for d in v.split(",") if d.strip()]
        for k, v in _parse_pairs(args.depends, "--depends").items()
    }
    path = finish_fmu(
        args.fmu, args.output, units=_parse_pairs(args.unit, "--unit"), dependencies=deps
    )
    print(f"{path}: model description completed")
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim finish-fmu``."""
    p = subparsers.add_parser(
        "finish-fmu",
        help="complete a pythonfmu FMU's model description (units, dependencies, initial)",
        description="Add units, output dependencies, InitialUnknowns and discrete "
        "variabilities to the model description of a pythonfmu FMU, so that fmpy validate "
        "accepts it and importers know its direct feedthrough (see wmr_cosim.build.fmu_finish).",
    )
    p.add_argument("fmu", type=Path, help="the pythonfmu FMU")
    p.add_argument("-o", "--output", type=Path, help="write here (default: replace the FMU)")
    p.add_argument(
        "--unit", action="append", default=[], metavar="VARIABLE=UNIT", help="(repeatable)"
    )
    p.add_argument(
        "--depends",
        action="append",
        default=[],
        metavar="OUTPUT=INPUT,...",
        help="the inputs an output depends on directly; empty: none (repeatable)",
    )
    p.set_defaults(func=_cmd_finish)
