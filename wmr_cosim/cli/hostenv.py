"""``wmr-cosim host-env``: what a non-Python host needs (:mod:`wmr_cosim.build.hostenv`)."""

from __future__ import annotations

import argparse
import platform
import sys
from typing import Any

from wmr_cosim.build.hostenv import (
    SHELLS,
    format_environment,
    host_environment,
)


def _cmd_host_env(args: argparse.Namespace) -> int:
    system = args.system or platform.system()
    env = host_environment(system)
    shell = args.shell or ("cmd" if system == "Windows" else "sh")
    print(format_environment(env, "json" if args.json else shell))
    if not env.ok:
        print("wmr-cosim host-env: no settings make these FMUs work there", file=sys.stderr)
        return 1
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim host-env``."""
    p = subparsers.add_parser(
        "host-env",
        help="print the environment a non-Python host (C, Simulink, Dymola) needs for the FMUs",
        description="Print, for the running Python environment, the environment variables a "
        "non-Python FMU host needs to load pythonfmu FMUs (LD_PRELOAD, PYTHONHOME, PYTHONPATH "
        "on Linux; the PATH entry on Windows), as lines for a shell. Example: "
        'eval "$(wmr-cosim host-env)" && ./my_host',
    )
    p.add_argument("--shell", choices=SHELLS[:3], help="syntax (default: sh, cmd on Windows)")
    p.add_argument("--json", action="store_true", help="print JSON instead of shell lines")
    p.add_argument(
        "--system",
        choices=("Linux", "Windows", "Darwin"),
        help="describe another platform's needs for this Python (default: this platform)",
    )
    p.set_defaults(func=_cmd_host_env)
