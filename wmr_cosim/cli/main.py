"""The ``wmr-cosim`` command: build, run, info, validate.

Exit status, the same for every command: 0 success; 2 a user error (bad scenario, bad
connection, an FMU that fails or does not validate, an unknown component, a platform without
binaries), reported in one message without a traceback; 130 interrupted (Ctrl-C). 1 is left
to Python itself: an unexpected internal error, with its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import sys
from pathlib import Path
from typing import Any

from wmr_cosim.engine.options import ALGORITHMS, FMU_LOGGING
from wmr_cosim.errors import AlgebraicLoopError, FMUError, WmrCosimError
from wmr_cosim.scenario import default_scenario, load

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130

# modules that define more subcommands through add_subcommand(subparsers)
FEATURE_COMMANDS = (
    "wmr_cosim.cli.design",
    "wmr_cosim.cli.ssp",
    "wmr_cosim.cli.hostenv",
    "wmr_cosim.cli.compare",
    "wmr_cosim.cli.sweep",
    "wmr_cosim.cli.fmu_finish",
    "wmr_cosim.cli.export_fmu",
)


def _cmd_build(args: argparse.Namespace) -> int:
    from wmr_cosim import build

    editions = None
    if args.edition or args.fmi_version:
        editions = [
            key
            for key in build.EDITIONS
            if key[0] in (args.edition or build.EDITION_NAMES)
            and key[1] in (args.fmi_version or build.FMI_VERSIONS)
        ]
    try:
        build.build(args.names or None, args.dest, args.force, log=print, editions=editions)
    except build.BuildError as err:
        print(f"wmr-cosim build: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    return 0


def _print(args: argparse.Namespace, text: str) -> None:
    if not args.quiet:
        print(text)


def _show_progress(args: argparse.Namespace) -> bool:
    """A progress bar only for a person watching: not with -q/--no-progress, not into a file."""
    return not (args.quiet or args.no_progress) and sys.stderr.isatty()


def _output_names(args: argparse.Namespace, scenario: Any) -> list[str] | None:
    """``--output-variables``; for one FMU plain variable names, as ``fmpy simulate`` takes."""
    if not args.output_variables:
        return None
    names = [n.strip() for item in args.output_variables for n in item.split(",") if n.strip()]
    if len(scenario.instances) == 1:
        (inst,) = scenario.instances
        names = [n if "." in n else f"{inst}.{n}" for n in names]
    return names


def _failure_note(csv_path: Path, err: FMUError, written_before: int | None) -> str:
    """What is true about the results file after a failed run (the error may say it already)."""
    if str(csv_path) in str(err):
        return ""  # the master's message says how many rows were saved where
    if not csv_path.is_file():
        return f"no rows were computed; {csv_path} was not written"
    if written_before is not None and csv_path.stat().st_mtime_ns == written_before:
        return f"no rows were computed; {csv_path} is from an earlier run and was left as it was"
    return f"results up to the failure are in {csv_path}"


def _cmd_run(args: argparse.Namespace) -> int:
    from wmr_cosim import api
    from wmr_cosim.robot import report as robot
    from wmr_cosim.scenario import parse_override

    scenario = load(args.scenario or default_scenario())  # TOML, SSP or one FMU, by suffix
    scenario = scenario.with_overrides(dict(parse_override(s) for s in args.set))
    out_dir = Path(args.out or Path("results") / scenario.name)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "results.csv"
    before = csv_path.stat().st_mtime_ns if csv_path.is_file() else None
    if args.monolithic and args.real_time is not None:
        print("wmr-cosim run: error: --real-time paces co-simulations only", file=sys.stderr)
        return EXIT_USER_ERROR
    try:
        result = api.simulate(
            scenario,
            algorithm=args.algorithm,
            start_time=args.start_time,
            stop_time=args.stop_time,
            step_size=args.step_size,
            output_interval=args.output_interval,
            output=_output_names(args, scenario),
            output_csv=csv_path,
            progress=_show_progress(args),
            fmu_logging=args.log_level,
            monolithic=args.monolithic,
            isolate=args.isolate,
            timeout=args.timeout,
            real_time=args.real_time,
        )
    except FMUError as err:
        print(f"wmr-cosim: error: {err}", file=sys.stderr)
        note = _failure_note(csv_path, err, before)
        if note:
            print(f"wmr-cosim: {note}", file=sys.stderr)
        return EXIT_USER_ERROR
    scenario = result.scenario or scenario  # as run: the time options applied
    if args.monolithic:
        mode = "monolithic reference (scipy DOP853, rtol 1e-10)"
    else:
        mode = f"co-simulation ({args.algorithm or scenario.algorithm})"
    wall = result.wall_time or 0.0
    simulated = float(result["time"][-1] - result["time"][0]) if len(result) else 0.0
    numbers = robot.summary(result, scenario)
    # summary.json holds results only (two identical runs give identical files); how long the
    # run took is in timing.json. real_time_factor = simulated time / wall-clock time.
    timing = {"wall_time_s": wall, "real_time_factor": simulated / wall if wall > 0 else None}
    plots = [] if args.no_plot else robot.plot(result, scenario, out_dir)
    adaptive = not args.monolithic and (args.algorithm or scenario.algorithm) == "adaptive"
    if adaptive and not args.no_plot and (out_dir / "steps.csv").is_file():
        from wmr_cosim.engine.adaptive import (
            plot_steps,  # the step log the adaptive run wrote next to the CSV
        )

        plots.append(plot_steps(out_dir / "steps.csv", out_dir / "steps.png"))
    (out_dir / "summary.json").write_text(json.dumps(numbers, indent=2) + "\n")
    (out_dir / "timing.json").write_text(json.dumps(timing, indent=2) + "\n")
    _print(args, f"{scenario.name}: {mode}, {simulated:g} s simulated")
    if result.termination is not None:
        _print(args, f"  ended early: {result.termination}")
    for key, value in {**numbers, **timing}.items():
        _print(args, f"  {key:32s} {value: .6g}" if value is not None else f"  {key:32s} n/a")
    _print(args, f"  results: {csv_path}")
    for p in plots:
        _print(args, f"  plot:    {p}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    if args.scenario is not None and args.scenario.suffix.lower() == ".fmu":
        from wmr_cosim.scenario.fmu import describe_fmu

        print(describe_fmu(args.scenario))
        return 0
    from wmr_cosim.engine.loops import LoopCoSimulation

    scenario = load(args.scenario or default_scenario())
    sim = scenario.cosimulation()
    refused: AlgebraicLoopError | None = None
    order: list[str] = []
    with sim:
        kinds = sim.instance_kinds()
        try:
            sim.check()
            order = sim.execution_order()
        except AlgebraicLoopError as err:  # listed below, then reported as before
            refused = err
        found = sim.found_loops() if isinstance(sim, LoopCoSimulation) else []
    print(f"scenario {scenario.name}: {scenario.description}")
    print(
        f"  time {scenario.start_time:g} .. {scenario.stop_time:g} s, base step "
        f"{scenario.base_step:g} s, algorithm {scenario.algorithm}"
    )
    print("  instances:")
    for inst in scenario.instances.values():
        step = inst.step_multiple * scenario.base_step
        version, interface = kinds[inst.name]
        print(
            f"    {inst.name:10s} {inst.fmu:24s} step {step:g} s ({inst.step_multiple} x base), "
            f"FMI {version} {interface}"
        )
        if inst.solver is not None:
            solver = inst.solver
            max_step = "1/50 of the run" if solver.max_step is None else f"{solver.max_step:g} s"
            print(
                f"      solver {solver.method}, relative tolerance "
                f"{solver.rtol:g}, max step {max_step}"
            )
        for key, value in inst.parameters.items():
            print(f"      {key} = {value!r}")
    print("  connections:")
    for src, dst in scenario.connections:
        print(f"    {src} -> {dst}")
    for target, source in scenario.sources.items():
        print(f"    {source!r} -> {target}")
    if refused is not None:
        print(
            "  loops (solver 'refuse', the default): algebraic loop "
            + " -> ".join(refused.loop)
            + " refused; [scenario.loops] solver = 'newton' or 'fixed-point' solves it"
        )
        raise refused
    print(f"  execution order ({scenario.algorithm}): {' -> '.join(order)}")
    if scenario.loops is not None and scenario.loops.active:
        settings = scenario.loops
        print(
            f"  loops ([scenario.loops] solver {settings.solver}, tolerance "
            f"{settings.tolerance:g}, max_iterations {settings.max_iterations}"
            + (", iterate" if settings.iterate else "")
            + "):"
        )
        for loop in found:
            print(f"    {loop.describe(settings.solver)}")
        if not found:
            print("    none (no algebraic loop, and iterate is off)")
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    from wmr_cosim import build

    paths = [Path(p) for p in args.fmus]
    if not paths:
        paths = [report.path for report in build.build(log=None)]  # every edition built here
    failed = 0
    for path in paths:
        if not path.is_file():
            print(f"{path}: no such file", file=sys.stderr)
            failed += 1
            continue
        problems = validate_fmu(str(path))
        if problems:
            failed += 1
            print(f"{path}: {len(problems)} problem(s)")
            for problem in problems:
                print(f"  {problem}")
        else:
            print(f"{path}: no problems found")
    return EXIT_USER_ERROR if failed else 0


def make_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for docs and tests)."""
    from wmr_cosim.version import __version__

    parser = argparse.ArgumentParser(
        prog="wmr-cosim",
        description="FMI co-simulation of Petrov's tricycle mobile robot (IECON'91)",
        epilog="exit status: 0 success, 2 user error, 130 interrupted",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the component FMUs into fmus/ (only what changed)")
    p.add_argument("names", nargs="*", help="components to build (default: all)")
    p.add_argument("--dest", type=Path, help="output folder (default: fmus/)")
    p.add_argument("--force", action="store_true", help="rebuild even if up to date")
    p.add_argument(
        "--edition",
        action="append",
        choices=("python", "native"),
        help="build only this edition (repeatable; default: all)",
    )
    p.add_argument(
        "--fmi-version",
        action="append",
        choices=("2.0", "3.0"),
        help="build only FMUs of this FMI version (repeatable; default: both)",
    )
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser("run", help="run a scenario or one FMU (default: the paper's Fig. 4)")
    p.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        help="scenario TOML file, SSP archive, or one FMU (run alone, its default experiment)",
    )
    p.add_argument("--out", type=Path, help="output folder (default: results/<scenario name>)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="INSTANCE.VARIABLE=VALUE",
        help="override a parameter or start value (repeatable)",
    )
    p.add_argument("--start-time", type=float, metavar="S", help="start time [s]")
    p.add_argument("--stop-time", type=float, metavar="S", help="stop time [s]")
    p.add_argument("--step-size", type=float, metavar="S", help="base communication step [s]")
    p.add_argument(
        "--output-interval",
        type=float,
        metavar="S",
        help="recording interval [s], a multiple of the step size",
    )
    p.add_argument(
        "--output-variables",
        nargs="+",
        metavar="NAME",
        help="variables to record: instance.variable (or variable, for one FMU); "
        "default: all outputs",
    )
    p.add_argument(
        "--real-time",
        type=float,
        nargs="?",
        const=1.0,
        metavar="FACTOR",
        help="pace the run against the wall clock, FACTOR x real time (default 1); "
        "warns when it falls behind",
    )
    p.add_argument("--no-plot", action="store_true", help="do not draw plots")
    p.add_argument(
        "--monolithic",
        action="store_true",
        help="run the monolithic reference (no FMI, scipy at tight tolerance)",
    )
    p.add_argument(
        "--algorithm",
        choices=ALGORITHMS,
        help="override the scenario's (adaptive: [scenario.adaptive], docs/scenarios.md)",
    )
    p.add_argument(
        "--log-level",
        default="warning",
        choices=FMU_LOGGING,
        help="FMU log messages to show (default: warning)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (there is none anyway when stderr is not a terminal)",
    )
    p.add_argument(
        "--isolate",
        action="store_true",
        help="run the co-simulation in a child process: an FMU that crashes or hangs is "
        "reported and the rows computed before are kept",
    )
    p.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="with --isolate (implied): stop the run after S seconds of wall time",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "info",
        help="a scenario's instances, connections, order and steps; an FMU's variables",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        type=Path,
        help="scenario TOML file, SSP archive, or an FMU (variables, units, capabilities)",
    )
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("validate", help="fmpy validate over the FMUs (default: ours)")
    p.add_argument("fmus", nargs="*", help="FMU files (default: the project's, built if needed)")
    p.set_defaults(func=_cmd_validate)

    # the commands of the other CLI modules: add_subcommand(sub) registers them
    for name in FEATURE_COMMANDS:
        importlib.import_module(name).add_subcommand(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command and return its exit status (for use from Python and tests).

    Args:
        argv: the arguments after ``wmr-cosim`` (None: ``sys.argv[1:]``).
    """
    args = make_parser().parse_args(argv)
    # -q: warnings and errors only (the informational lines go with the summary)
    level = logging.WARNING if getattr(args, "quiet", False) else logging.INFO
    logging.basicConfig(level=level, format="%(name)s: %(levelname)s: %(message)s")
    try:
        return args.func(args)
    except WmrCosimError as err:
        print(f"wmr-cosim: error: {err}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("wmr-cosim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader went away (`wmr-cosim info | head`): nothing is wrong with the command
        _silence_stdout()
        return 0


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the final flush cannot raise BrokenPipeError again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a real file (tests): nothing to silence
        pass


def entry() -> None:
    """The console script: :func:`main`, then end the process without library teardown.

    pythonfmu 0.7's FMU libraries run an unload hook at process exit that can abort an
    otherwise finished process with heap corruption (after the interpreter has been
    finalized; seen as "free(): corrupted unsorted chunks" once all results were written).
    The command's work is complete and flushed here, so the process ends with ``os._exit``
    and the exit status of the command.
    """
    import os

    code = main()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except BrokenPipeError:  # `wmr-cosim ... | head`: the rest was not wanted
            _silence_stdout()
    os._exit(code)
