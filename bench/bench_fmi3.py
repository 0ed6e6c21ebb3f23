"""Benchmark: the master's FMI 3.0 path against its FMI 2.0 path and bare call loops.

The same two-FMU closed loop (a six-state plant and a controller, stepped at 1 ms for 20 s,
a row recorded every 10 ms as in Fig. 4) built twice from the same equations: with pythonfmu
(FMI 2.0) and with pythonfmu3 (FMI 3.0). Contenders, run alternately in one process:

* ``fmi2 master`` / ``fmi3 master``: ``CoSimulation.run()`` with Gauss-Seidel;
* ``fmi2 bare`` / ``fmi3 bare``: the master's loading and initialization, then a minimal loop
  of one set-inputs, doStep and get-outputs call per instance and step through cffi pointers
  to the FMU's own functions (FMI 3.0: ``fmi3SetFloat64`` with its five arguments,
  ``fmi3DoStep`` with its eight), no checks and no recording: the least a Python host pays.

And the model-exchange path: the bouncing ball of the tests (pythonfmu3, ME) through the
master (fmpy's CVode between 1 ms points) against ``fmpy.simulate_fmu`` on the same FMU and
grid. Medians of alternating repeats.

With ``--fig4-fmus DIR`` (our FMI 2.0 FMUs in DIR, the FMI 3.0 editions in DIR/fmi3: ``fmus``
after ``python build.py``) it adds
the Fig. 4 scenario at 1 ms: FMI 2.0 editions, FMI 3.0 editions (master and bare loop each)
and the FMI 3.0 plant as model exchange under the master's CVode (rtol 1e-8, max step 1 ms).

Run by hand: ``python bench/bench_fmi3.py [--repeats 5] [--fig4-fmus DIR]``.
"""

from __future__ import annotations

import argparse
import itertools
import subprocess
import sys
from pathlib import Path
from typing import Any

from bench_fmi_cost import CallFloor  # the FMI 2.0 bare loop: SetReal, DoStep, GetReal
from common import BUILD, HERE, build_bench_fmu, median_time, write_json

from wmr_cosim.engine.algorithms import Algorithm, RunContext
from wmr_cosim.engine.instance import ffi, hot_function
from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec

ROOT = HERE.parent
STOP, STEP, RECORD = 20.0, 1e-3, 1e-2


def build_fmi3(script: Path, **options: str) -> Path:
    """Build a pythonfmu3 FMU once (in a child process: its module must not load here)."""
    BUILD.mkdir(exist_ok=True)
    fmu = BUILD / (script.stem.title().replace("_", "") + ".fmu")
    if fmu.exists() and fmu.stat().st_mtime > script.stat().st_mtime:
        return fmu
    code = (
        "import sys, json; from pythonfmu3.builder import FmuBuilder; "
        "print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], **json.loads(sys.argv[3])))"
    )
    import json

    out = subprocess.run(
        [sys.executable, "-c", code, str(script), str(BUILD), json.dumps(options)],
        check=True,
        capture_output=True,
        text=True,
    )
    return Path(out.stdout.strip().splitlines()[-1])


def system(plant: Path, control: Path, algorithm: str | Algorithm = "gauss-seidel") -> CoSimulation:
    return CoSimulation(
        [InstanceSpec("plant", plant), InstanceSpec("control", control)],
        [Connection("control.u", "plant.u"), Connection("plant.x0", "control.x0")],
        stop_time=STOP,
        base_step=STEP,
        record_interval=RECORD,
        algorithm=algorithm,
    )


class BareLoop3(Algorithm):
    """FMI 3.0: the FMU's fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64 called directly."""

    name = "bare-fmi3"

    def run(self, ctx: RunContext) -> None:
        flags = ffi().new("bool[3]")
        last = ffi().new("double *")
        due = []
        for s in ctx.instances:
            h = s.hot
            names = ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64")
            sr, ds, gr = (hot_function(s.fn[name], name) for name in names)
            due.append((s.step_multiple, h.component, sr, h.in_vr, h.n_in, h.in_buf,
                        h.in_copies, ds, h.step_size, gr, h.conn_vr, h.n_conn,
                        h.out_buf))  # fmt: skip
        values = ctx.state_c
        t0, h = ctx.start_time, ctx.base_step
        e, term, early = flags + 0, flags + 1, flags + 2
        for n in range(ctx.plan.n_steps):
            t = t0 + n * h
            for m, c, sr, ivr, nin, ibuf, copies, ds, hh, gr, ovr, nout, obuf in due:
                if n % m:
                    continue
                for j, k in copies:
                    ibuf[j] = values[k]
                sr(c, ivr, nin, ibuf, nin)
                ds(c, t, hh, True, e, term, early, last)
                gr(c, ovr, nout, obuf, nout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--stop", type=float, default=20.0, help="simulated time [s]")
    parser.add_argument(
        "--fig4-fmus",
        type=Path,
        default=None,
        help="a folder with our FMI 2.0 FMUs and fmi3/ with the FMI 3.0 editions: adds Fig. 4",
    )
    args = parser.parse_args()
    global STOP
    STOP = args.stop

    sources = HERE / "fmu_sources"
    fmi2 = (build_bench_fmu("bench2_plant.py"), build_bench_fmu("bench2_control.py"))
    fmi3 = (build_fmi3(sources / "bench3_plant.py"), build_fmi3(sources / "bench3_control.py"))
    ball = build_fmi3(ROOT / "tests" / "fmu_sources3" / "tst3_ball.py")

    # the two editions compute the same rows (else the comparison would be meaningless)
    a, b = system(*fmi2).run(), system(*fmi3).run()
    assert all(abs(x - y) < 1e-12 for x, y in zip(a["plant.x5"], b["plant.x5"], strict=True))

    import fmpy

    def me_master() -> None:
        CoSimulation(
            [InstanceSpec("ball", ball, interface="model-exchange")],
            [],
            stop_time=2.0,
            base_step=STEP,
        ).run()

    def me_fmpy() -> None:
        fmpy.simulate_fmu(
            str(ball), fmi_type="ModelExchange", stop_time=2.0, output_interval=STEP,
            record_events=False,
        )  # fmt: skip

    # a chain of five C FMI 3.0 FMUs (tests/fmu_sources_c/tst3_typed.c; ~0.1 us per step of
    # their own): what the master's FMI 3.0 path costs per instance and step
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "build_c_fmus", ROOT / "tests" / "fmu_sources_c" / "build_c_fmus.py"
    )
    c_fmus = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(c_fmus)
    typed = c_fmus.build_fmi3_typed(BUILD)
    chain = 5

    def c_chain(algorithm: str | Algorithm = "gauss-seidel") -> Any:
        names = [f"c{i}" for i in range(chain)]
        return CoSimulation(
            [InstanceSpec(n, typed, unconnected_inputs=("f", "i8", "w", "b")) for n in names],
            [Connection(f"{a}.x", f"{b}.u") for a, b in itertools.pairwise(names)],
            sources={"c0.u": lambda t: 1.0},
            stop_time=STOP,
            base_step=STEP,
            record_interval=RECORD,
            algorithm=algorithm,
        ).run()

    contenders: dict[str, Any] = {
        "c fmi3 master": c_chain,
        "c fmi3 bare": lambda: c_chain(BareLoop3()),
        "fmi2 master": lambda: system(*fmi2).run(),
        "fmi2 bare": lambda: system(*fmi2, CallFloor()).run(),
        "fmi3 master": lambda: system(*fmi3).run(),
        "fmi3 bare": lambda: system(*fmi3, BareLoop3()).run(),
        "me master": me_master,
        "me fmpy": me_fmpy,
    }
    if args.fig4_fmus is not None:
        from wmr_cosim.scenario import load

        def fig4(version: str, algorithm: Algorithm | None = None, me: bool = False) -> Any:
            scenario = load(ROOT / "scenarios" / "paper_fig4.toml")
            for inst in scenario.instances.values():
                inst.fmi_version = version
            if me:
                from wmr_cosim.engine.solver_options import SolverSettings

                plant = scenario.instances["plant"]
                plant.interface = "model-exchange"
                plant.solver = SolverSettings(rtol=1e-8, max_step=STEP)
            with scenario.cosimulation(fmu_dir=args.fig4_fmus, rebuild=False) as sim:
                if algorithm is not None:
                    sim.algorithm = algorithm
                return sim.run()

        a, b = fig4("2.0"), fig4("3.0")
        assert all((a[n] == b[n]).all() for n in a.names)  # the editions agree to the bit
        contenders.update(
            {
                "fig4 fmi2 master": lambda: fig4("2.0"),
                "fig4 fmi2 bare": lambda: fig4("2.0", CallFloor()),
                "fig4 fmi3 master": lambda: fig4("3.0"),
                "fig4 fmi3 bare": lambda: fig4("3.0", BareLoop3()),
                "fig4 me master": lambda: fig4("3.0", me=True),
            }
        )
    samples: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(args.repeats):  # alternate, so that drifts of the machine hit all alike
        for name, fn in contenders.items():
            samples[name] += median_time(fn, 1)[1]
    import statistics

    med = {name: statistics.median(s) for name, s in samples.items()}

    def ratio(a: str, b: str) -> float:
        # the median of per-repeat ratios: each from two runs a moment apart, so that a load
        # change of the shared machine between repeats cancels
        return statistics.median(x / y for x, y in zip(samples[a], samples[b], strict=True))

    ratios = {
        "c fmi3 master / bare": ratio("c fmi3 master", "c fmi3 bare"),
        "fmi2 master / fmi2 bare": ratio("fmi2 master", "fmi2 bare"),
        "fmi3 master / fmi3 bare": ratio("fmi3 master", "fmi3 bare"),
        "fmi3 master / fmi2 master": ratio("fmi3 master", "fmi2 master"),
        "me master / me fmpy": ratio("me master", "me fmpy"),
    }
    if args.fig4_fmus is not None:
        ratios.update(
            {
                "fig4 fmi2 master / bare": ratio("fig4 fmi2 master", "fig4 fmi2 bare"),
                "fig4 fmi3 master / bare": ratio("fig4 fmi3 master", "fig4 fmi3 bare"),
                "fig4 fmi3 / fmi2 master": ratio("fig4 fmi3 master", "fig4 fmi2 master"),
                "fig4 me / fmi2 master": ratio("fig4 me master", "fig4 fmi2 master"),
            }
        )
    for name, value in med.items():
        print(
            f"{name:18s} {value:8.3f} s  (samples {', '.join(f'{s:.3f}' for s in samples[name])})"
        )
    for name, value in ratios.items():
        print(f"{name:28s} {value:6.3f}")
    per_step = statistics.median(
        (x - y) / (chain * round(STOP / STEP))
        for x, y in zip(samples["c fmi3 master"], samples["c fmi3 bare"], strict=True)
    )
    print(
        f"FMI 3.0 master's cost over the bare loop per instance and step: {per_step * 1e6:.2f} us"
    )
    ratios["c fmi3 master - bare per instance-step [us]"] = per_step * 1e6
    write_json(
        "fmi3",
        {"steps": int(round(STOP / STEP)), "median_s": med, "samples_s": samples, "ratios": ratios},
    )


if __name__ == "__main__":
    main()
