"""Benchmark 1: master overhead per FMU and step, against a minimal raw-pointer loop.

A chain of N trivial pass-through FMUs (y = u), fed by a constant, every output recorded at
every step. The floor is the least a Python master must do: for each FMU and step, one
fmi2SetReal, one fmi2DoStep, one fmi2GetReal through fmpy's raw ctypes function pointers with
preallocated buffers, and a copy of the outputs into a preallocated NumPy array. Since the
master calls the same C functions through cffi pointers, the floor is also measured that way
(the cffi floor), and the master is compared with the lower of the two. All run side by side
in this process, alternating, and the medians are compared.

Run by hand: ``python bench/bench_master_overhead.py [--fmus 5] [--steps 20000]``.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import tempfile

import cffi
import fmpy
import numpy as np
from common import build_bench_fmu, median_time, write_json
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2True, fmi2ValueReference

from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
from wmr_cosim.engine.sources import Constant


def ours(fmu: str, n_fmus: int, n_steps: int, h: float) -> None:
    sim = CoSimulation(
        [InstanceSpec(f"p{i}", fmu) for i in range(n_fmus)],
        [Connection(f"p{i}.y", f"p{i + 1}.u") for i in range(n_fmus - 1)],
        sources={"p0.u": Constant(1.0)},
        stop_time=n_steps * h,
        base_step=h,
        record=[f"p{i}.y" for i in range(n_fmus)],
    )
    with sim:
        sim.run()


FFI = cffi.FFI()
_SIGNATURES = {
    "set": "int (*)(void *, const unsigned int *, size_t, const double *)",
    "step": "int (*)(void *, double, double, int)",
    "get": "int (*)(void *, const unsigned int *, size_t, double *)",
}


def _cffi(fn: object, kind: str) -> object:
    return FFI.cast(_SIGNATURES[kind], ctypes.cast(fn, ctypes.c_void_p).value)


def floor(fmu: str, n_fmus: int, n_steps: int, h: float, use_cffi: bool = False) -> None:
    md = fmpy.read_model_description(fmu)
    unzip = fmpy.extract(fmu)
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        slaves = []
        for i in range(n_fmus):
            s = FMU2Slave(
                guid=md.guid,
                unzipDirectory=unzip,
                modelIdentifier=md.coSimulation.modelIdentifier,
                instanceName=f"f{i}",
            )
            s.instantiate()
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            slaves.append(s)
        vr_u = (fmi2ValueReference * 1)(vr["u"])
        vr_y = (fmi2ValueReference * 1)(vr["y"])
        values = np.zeros(n_fmus + 1)  # values[0] = the constant source, values[i+1] = y_i
        values[0] = 1.0
        bufs = [(fmi2Real * 1).from_address(values.ctypes.data + 8 * i) for i in range(n_fmus + 1)]
        record = np.zeros((n_steps + 1, n_fmus))
        calls = [
            (
                s.component,
                s._functions["fmi2SetReal"],
                s._functions["fmi2DoStep"],
                s._functions["fmi2GetReal"],
            )
            for s in slaves
        ]
        if use_cffi:
            calls = [
                (FFI.cast("void *", c), _cffi(sr, "set"), _cffi(ds, "step"), _cffi(gr, "get"))
                for c, sr, ds, gr in calls
            ]
            vr_u = FFI.cast("unsigned int *", ctypes.addressof(vr_u))
            vr_y = FFI.cast("unsigned int *", ctypes.addressof(vr_y))
            bufs = [FFI.cast("double *", ctypes.addressof(b)) for b in bufs]
        for n in range(n_steps):
            t = n * h
            for i, (c, set_real, do_step, get_real) in enumerate(calls):
                set_real(c, vr_u, 1, bufs[i])
                do_step(c, t, h, fmi2True)
                get_real(c, vr_y, 1, bufs[i + 1])
            ctypes.memmove(record[n + 1].ctypes.data, values.ctypes.data + 8, 8 * n_fmus)
        for s in slaves:
            s.terminate()
            s.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", type=int, default=5)
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    fmu = str(build_bench_fmu("bench_passthrough.py"))
    h = 1e-3
    per = args.fmus * args.steps
    ours_t, floor_t, cffi_t = [], [], []
    for _ in range(args.repeats):  # alternate so that machine noise hits all alike
        ours_t.append(median_time(lambda: ours(fmu, args.fmus, args.steps, h), 1)[0])
        floor_t.append(median_time(lambda: floor(fmu, args.fmus, args.steps, h), 1)[0])
        cffi_t.append(median_time(lambda: floor(fmu, args.fmus, args.steps, h, True), 1)[0])
    ours_us = 1e6 * float(np.median(ours_t)) / per
    floor_us = 1e6 * float(np.median(floor_t)) / per
    cffi_us = 1e6 * float(np.median(cffi_t)) / per
    best = min(floor_us, cffi_us)
    data = {
        "fmus": args.fmus,
        "steps": args.steps,
        "repeats": args.repeats,
        "ours_us_per_fmu_step": ours_us,
        "floor_ctypes_us_per_fmu_step": floor_us,
        "floor_cffi_us_per_fmu_step": cffi_us,
        "ratio": ours_us / best,
        "ratio_to_ctypes_floor": ours_us / floor_us,
        "note": "wall time includes loading, instantiation and teardown for all",
    }
    print(
        f"ours {ours_us:.2f} us, floor {floor_us:.2f} us (ctypes) / {cffi_us:.2f} us (cffi) "
        f"per FMU and step; ratio to the lower floor {ours_us / best:.3f}"
    )
    print(write_json("master_overhead", data))


if __name__ == "__main__":
    tempfile.tempdir = None
    main()
