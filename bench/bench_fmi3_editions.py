"""Fig. 4 with the FMI 2.0 editions vs the FMI 3.0 editions vs the Model Exchange plant.

Our master does not run FMI 3.0 yet, so all three run in the same small hand loop over
fmpy's FMU objects (``tests/test_fmi3_fig4.py``: the master's Gauss-Seidel order, plant and
motor at 1 ms, path every 10 ms, 20 s): FMI 2.0 ``FMU2Slave``, FMI 3.0 ``FMU3Slave``, and the
FMI 3.0 plant as ``FMU3Model`` under fmpy's CVode (rtol 1e-8, restarted at every
communication step since the held voltages jump there) with the FMI 3.0 controllers.
Wall times include extraction, instantiation and teardown. Medians of alternating repeats.

Run by hand: ``python bench/bench_fmi3_editions.py [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from common import write_json

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from test_fmi3_fig4 import fig4_loop  # noqa: E402 - the loop the tests check

from wmr_cosim import build  # noqa: E402

NAMES = ("TricyclePlant", "MotorControl", "PathController")
CONTENDERS = {  # name -> (FMI version of the FMUs, plant through Model Exchange)
    "fmi2_cs": ("2.0", False),
    "fmi3_cs": ("3.0", False),
    "fmi3_me_plant": ("3.0", True),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    build.build(log=None)
    samples: dict[str, list[float]] = {name: [] for name in CONTENDERS}
    with tempfile.TemporaryDirectory(prefix="wmr_bench3_") as tmp:
        for r in range(args.repeats):
            for name, (version, me) in CONTENDERS.items():
                fmus = [build.fmu_path(n, None, "python", version) for n in NAMES]
                t0 = time.perf_counter()
                fig4_loop(*fmus, Path(tmp) / f"{name}_{r}", me=me)
                samples[name].append(time.perf_counter() - t0)
    medians = {name: statistics.median(s) for name, s in samples.items()}
    base = medians["fmi2_cs"]
    for name, m in medians.items():
        print(f"{name:14s} median {m:7.3f} s  ({m / base:5.2f} x FMI 2.0)  samples {samples[name]}")
    path = write_json(
        "fmi3_editions",
        {
            "repeats": args.repeats,
            "samples_s": samples,
            "median_s": medians,
            "ratio_to_fmi2": {n: m / base for n, m in medians.items()},
        },
    )
    print(f"wrote {path}")
    sys.stdout.flush()
    os._exit(0)  # FMUs ran in this process: skip the libraries' exit-time teardown


if __name__ == "__main__":
    main()
