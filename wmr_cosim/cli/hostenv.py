"""``wmr-cosim host-env``: what a non-Python host needs (:mod:`wmr_cosim.build.hostenv`),
and ``--check``: does this machine have it (:mod:`wmr_cosim.build.host_check`)."""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path
from typing import Any

from wmr_cosim.build.hostenv import (
    SHELLS,
    format_environment,
    host_environment,
)


def _cmd_host_env(args: argparse.Namespace) -> int:
    if args.check:
        from wmr_cosim.build.host_check import check_host, format_findings

        findings = check_host(args.fmus or None)
        print(format_findings(findings))
        bad = [f for f in findings if not f.ok]
        if bad:
            print(f"wmr-cosim host-env: {len(bad)} problem(s) on this machine", file=sys.stderr)
            return 2
        return 0
    system = args.system or platform.system()
    env = host_environment(system)
    if not env.ok:
        # say it plainly; settings would suggest that something could work
        for note in env.notes:
            print(f"wmr-cosim host-env: {note}", file=sys.stderr)
        return 2  # a user error: the platform asked for cannot run these FMUs
    shell = args.shell or ("cmd" if system == "Windows" else "sh")
    print(format_environment(env, "json" if args.json else shell))
    return 0


def add_subcommand(subparsers: Any) -> None:
    """Register ``wmr-cosim host-env``."""
    p = subparsers.add_parser(
        "host-env",
        help="print the environment a non-Python host (C, Simulink, Dymola) needs for the FMUs",
        description="Print, for the running Python environment, the environment variables a "
        "non-Python FMU host needs to load pythonfmu FMUs (LD_PRELOAD, PYTHONHOME, PYTHONPATH "
        "on Linux; the PATH entry on Windows), as lines for a shell; with --check, test this "
        "machine against what the FMUs need. Use the lines for the host only, in a subshell: "
        '(eval "$(wmr-cosim host-env)" && exec ./my_host)',
    )
    p.add_argument("--shell", choices=SHELLS[:3], help="syntax (default: sh, cmd on Windows)")
    p.add_argument("--json", action="store_true", help="print JSON instead of shell lines")
    p.add_argument(
        "--system",
        choices=("Linux", "Windows", "Darwin"),
        help="describe another platform's needs (default: this platform)",
    )
    p.add_argument(
        "--check",
        action="store_true",
        help="check this machine: Python version and shared library, NumPy, the glibc and "
        "libstdc++ symbol versions the FMU binaries need",
    )
    p.add_argument(
        "fmus",
        nargs="*",
        type=Path,
        help="with --check: FMUs whose binaries to check (default: the project's)",
    )
    p.set_defaults(func=_cmd_host_env)
