"""Benchmark: Fig. 4 (20 s at 1 ms) on the Python and the native editions, side by side.

Four runs of the same system (paper_fig4.toml: Gauss-Seidel, the path controller at 10 ms,
a row every 10 ms), alternating so that machine noise hits all alike, medians compared:

- ``python_master``: our master on the pythonfmu FMI 2.0 editions;
- ``native_master``: our master on the native FMI 2.0 editions (paper_fig4_native.toml);
- ``cffi_floor``: the least a Python master must do on the native FMUs: the C host's loop
  (tests/c_host/cosim_host.c, the same calls in the same order as our master) written in
  Python with cffi function pointers and preallocated buffers, one fmi2SetReal, fmi2DoStep
  and fmi2GetReal per instance and step, a row copied every 10 ms;
- ``c_host``: the native FMUs in the project's C host (the floor without Python), started
  as a process from an empty environment.

Each run includes loading, instantiation and teardown. A cProfile of one native master run
then says where the master's own time goes.

Run by hand: ``python bench/bench_native.py [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cffi
import numpy as np
from common import write_json

from wmr_cosim import build
from wmr_cosim.build import native
from wmr_cosim.engine.algorithms import FixedStep
from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
FIG4 = ROOT / "scenarios" / "paper_fig4.toml"
FIG4_NATIVE = ROOT / "scenarios" / "paper_fig4_native.toml"
C_HOST = ROOT / "tests" / "c_host" / "cosim_host.c"

FFI = cffi.FFI()
FFI.cdef(
    """
    typedef struct { void *logger; void *allocateMemory; void *freeMemory;
                     void *stepFinished; void *componentEnvironment; } fmi2CallbackFunctions;
    void *fmi2Instantiate(const char *, int, const char *, const char *,
                          const fmi2CallbackFunctions *, int, int);
    int fmi2SetupExperiment(void *, int, double, double, int, double);
    int fmi2EnterInitializationMode(void *);
    int fmi2ExitInitializationMode(void *);
    int fmi2SetReal(void *, const unsigned int *, size_t, const double *);
    int fmi2GetReal(void *, const unsigned int *, size_t, double *);
    int fmi2SetInteger(void *, const unsigned int *, size_t, const int *);
    int fmi2DoStep(void *, double, double, int);
    int fmi2Terminate(void *);
    void fmi2FreeInstance(void *);
    """
)


_LOOP_TIME: list[float] = []


def _timed_loop(original):
    """Wrap the fixed-step algorithm's run() to measure the stepping loop alone (no
    extraction, loading, instantiation, initialization or teardown)."""

    def loop(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            _LOOP_TIME.append(time.perf_counter() - t)

    return loop


FixedStep.run = _timed_loop(FixedStep.run)


def master(path: Path) -> float:
    """Our master's run; returns the time of its stepping loop [s]."""
    with load_scenario(path).cosimulation(rebuild=False) as sim:
        sim.run()
    return _LOOP_TIME.pop()


def host_config(folder: Path) -> Path:
    """The C host's configuration of Fig. 4 on the native FMUs (tests/test_importers.py)."""
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        from test_importers import write_host_config
    finally:
        sys.path.pop(0)
    config, _ = write_host_config(load_scenario(FIG4_NATIVE), folder)
    return config


def cffi_floor(config: Path) -> float:
    """The C host's loop in Python over cffi pointers (see the module docstring); returns the
    time of the stepping loop [s].

    As in our master, every instance's outputs are read by one fmi2GetReal straight into the
    value table (its slots are consecutive), its inputs gathered element by element from the
    table into one buffer for one fmi2SetReal, and a row copied every record interval.
    """
    lines = [ln.split() for ln in config.read_text().splitlines() if ln and ln[0] != "#"]
    head = {ln[0]: ln[1:] for ln in lines if ln[0] in ("t0", "step", "steps", "record_every",
                                                       "slots", "order")}  # fmt: skip
    t0, h = float(head["t0"][0]), float(head["step"][0])
    steps, every = int(head["steps"][0]), int(head["record_every"][0])
    order = [int(i) for i in head["order"]]
    n_slots = int(head["slots"][0])
    table = np.zeros(n_slots)
    state = FFI.cast("double *", table.ctypes.data)
    callbacks = FFI.new("fmi2CallbackFunctions *")
    inst = []
    for ln in lines:
        if ln[0] == "instance":
            name, multiple, guid, model_id, unzipdir, uri = ln[1:]
            lib = FFI.dlopen(str(Path(unzipdir) / "binaries" / "linux64" / f"{model_id}.so"))
            c = lib.fmi2Instantiate(name.encode(), 1, guid.encode(), uri.encode(), callbacks,
                                    0, 0)  # fmt: skip
            inst.append({"lib": lib, "c": c, "m": int(multiple), "par": [], "in": [],
                         "out": []})  # fmt: skip
        elif ln[0] == "param":
            inst[int(ln[1])]["par"].append((ln[2], int(ln[3]), float(ln[4])))
        elif ln[0] == "read":
            inst[int(ln[1])]["out"].append((int(ln[2]), int(ln[3])))
        elif ln[0] in ("feed", "const"):
            inst[int(ln[1])]["in"].append((int(ln[2]), ln[0], float(ln[3])))
    for s in inst:
        lib, c = s["lib"], s["c"]
        lib.fmi2SetupExperiment(c, 0, 0.0, t0, 0, 0.0)
        lib.fmi2EnterInitializationMode(c)
        for kind, vr, value in s["par"]:
            ref = FFI.new("unsigned int[1]", [vr])
            if kind == "R":
                lib.fmi2SetReal(c, ref, 1, FFI.new("double[1]", [value]))
            else:
                lib.fmi2SetInteger(c, ref, 1, FFI.new("int[1]", [int(value)]))
    for s in inst:
        s["lib"].fmi2ExitInitializationMode(s["c"])
        slots = [slot for _, slot in s["out"]]
        assert slots == list(range(slots[0], slots[0] + len(slots))), "outputs not consecutive"
        s["in_vr"] = FFI.new("unsigned int[]", [vr for vr, _, _ in s["in"]] or [0])
        s["in_buf"] = FFI.new("double[]", [v for _, _, v in s["in"]] or [0.0])
        s["feeds"] = [(k, int(v)) for k, (_, kind, v) in enumerate(s["in"]) if kind == "feed"]
        s["out_vr"] = FFI.new("unsigned int[]", [vr for vr, _ in s["out"]])
        s["out_at"] = state + slots[0]

    def put(s):
        buf = s["in_buf"]
        for k, slot in s["feeds"]:
            buf[k] = state[slot]
        s["lib"].fmi2SetReal(s["c"], s["in_vr"], len(s["in"]), buf)

    for s in inst:
        s["lib"].fmi2GetReal(s["c"], s["out_vr"], len(s["out"]), s["out_at"])
    for i in order:
        put(inst[i])
        inst[i]["lib"].fmi2GetReal(inst[i]["c"], inst[i]["out_vr"], len(inst[i]["out"]),
                                   inst[i]["out_at"])  # fmt: skip
    rows = np.zeros((steps // every + 2, n_slots))
    plan = [
        (s["lib"].fmi2SetReal, s["lib"].fmi2DoStep, s["lib"].fmi2GetReal, s["c"], s["m"],
         s["feeds"], s["in_vr"], s["in_buf"], len(s["in"]), s["out_vr"], s["out_at"],
         len(s["out"]))
        for s in (inst[i] for i in order)
    ]  # fmt: skip
    row = 0
    start = time.perf_counter()
    for n in range(steps):
        t = t0 + n * h
        for (
            set_real,
            do_step,
            get_real,
            c,
            m,
            feeds,
            in_vr,
            buf,
            n_in,
            vr,
            out,
            n_out,
        ) in plan:
            if n % m:
                continue
            for k, slot in feeds:
                buf[k] = state[slot]
            set_real(c, in_vr, n_in, buf)
            do_step(c, t, m * h, 1)
            get_real(c, vr, n_out, out)
        if (n + 1) % every == 0:
            table[0] = t0 + (n + 1) * h
            row += 1
            rows[row] = table
    loop = time.perf_counter() - start
    for s in inst:
        s["lib"].fmi2Terminate(s["c"])
        s["lib"].fmi2FreeInstance(s["c"])
    return loop


def run_c_host(exe: Path, config: Path, out: Path) -> float:
    """The C host as a process; returns nan (its loop is not timed separately)."""
    subprocess.run(["/usr/bin/env", "-i", str(exe), str(config), str(out)], check=True, env={})
    return float("nan")


def where_the_time_goes() -> list[tuple[str, float, float]]:
    """cProfile of one native master run: (function, own time [s], share of the total)."""
    with load_scenario(FIG4_NATIVE).cosimulation(rebuild=False) as sim:
        profile = cProfile.Profile()
        profile.enable()
        sim.run()
        profile.disable()
    stream = io.StringIO()
    stats = pstats.Stats(profile, stream=stream)
    total = sum(v[2] for v in stats.stats.values())
    top = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:12]
    return [
        (f"{Path(f).name}:{line}({name})", own, own / total)
        for (f, line, name), (_, _, own, _, _) in top
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if native.find_compiler() is None:
        sys.exit("bench_native: no C compiler, the native editions cannot be built")
    build.build(["TricyclePlant", "MotorControl", "PathController"], log=None)
    work = Path(tempfile.mkdtemp(prefix="bench_native_"))
    try:
        exe = work / "cosim_host"
        subprocess.run(
            [native.find_compiler(), "-std=c99", "-O2", f"-I{native.fmi_header_dir()}",
             str(C_HOST), "-o", str(exe), "-ldl"],
            check=True,
        )  # fmt: skip
        config = host_config(work / "fmus")
        runs = {
            "python_master": lambda: master(FIG4),
            "native_master": lambda: master(FIG4_NATIVE),
            "cffi_floor": lambda: cffi_floor(config),
            "c_host": lambda: run_c_host(exe, config, work / "out.csv"),
        }
        samples: dict[str, list[float]] = {k: [] for k in runs}
        loops: dict[str, list[float]] = {k: [] for k in runs}
        for _ in range(args.repeats):
            for name, fn in runs.items():
                t = time.perf_counter()
                loops[name].append(fn())
                samples[name].append(time.perf_counter() - t)
        med = {k: float(np.median(v)) for k, v in samples.items()}
        loop = {k: float(np.median(v)) for k, v in loops.items() if k != "c_host"}
        profile = where_the_time_goes()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    steps = 20000
    data = {
        "scenario": "paper_fig4 (20 s, 1 ms base step, path at 10 ms, Gauss-Seidel)",
        "repeats": args.repeats,
        "median_total_s": med,
        "median_loop_s": loop,
        "samples_total_s": samples,
        "samples_loop_s": loops,
        "us_per_base_step_total": {k: 1e6 * v / steps for k, v in med.items()},
        "us_per_base_step_loop": {k: 1e6 * v / steps for k, v in loop.items()},
        "speedup_native_over_python_in_master_total": med["python_master"] / med["native_master"],
        "speedup_native_over_python_in_master_loop": loop["python_master"] / loop["native_master"],
        "master_loop_over_cffi_floor_loop": loop["native_master"] / loop["cffi_floor"],
        "native_master_total_over_c_host_total": med["native_master"] / med["c_host"],
        "profile_native_master_top": [
            {"function": f, "own_s": own, "share": share} for f, own, share in profile
        ],
        "note": "total: wall time of the whole run incl. extraction, loading, instantiation and "
        "teardown (the C host: its process); loop: the stepping loop alone. The cffi floor "
        "uses FMUs extracted once beforehand.",
    }
    for k, v in med.items():
        lp = loop.get(k, float("nan"))
        print(f"{k:15s} total {v:7.3f} s ({1e6 * v / steps:6.2f} us/step)  loop {lp:7.3f} s "
              f"({1e6 * lp / steps:6.2f} us/step)")  # fmt: skip
    total_x = data["speedup_native_over_python_in_master_total"]
    loop_x = data["speedup_native_over_python_in_master_loop"]
    print(f"native/python in our master: total {total_x:.1f}x, loop {loop_x:.1f}x")
    print(f"our master's loop / cffi floor's loop: {data['master_loop_over_cffi_floor_loop']:.3f}")
    for f, own, share in profile:
        print(f"  {share:6.1%} {own:7.3f} s  {f}")
    print(write_json("native", data))


if __name__ == "__main__":
    main()
