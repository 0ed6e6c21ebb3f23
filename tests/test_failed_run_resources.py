"""A failed run frees what it loaded (issue 18, item 2).

The master never calls a failed pythonfmu instance again (the next call crashes), so it did
not free it either, and the FMU's shared library (a fresh copy per run: each run extracts its
own) stayed mapped: 8 memory mappings and ~300 kB per failure, until a long sweep with
failures reached the process's mapping limit.
"""

from __future__ import annotations

import pytest

from wmr_cosim.errors import FMUError
from wmr_cosim.master import CoSimulation, InstanceSpec


def _mappings() -> int:
    with open("/proc/self/maps") as fh:
        return sum(1 for _ in fh)


def _failing_run(fmu) -> None:
    sim = CoSimulation(
        [InstanceSpec("f", fmu, parameters={"fail_time": 0.01, "mode": 0})],
        [],
        stop_time=0.05,
        base_step=0.01,
        fmu_logging="off",
    )
    with pytest.raises(FMUError, match="fmi2DoStep returned fatal"):
        sim.run()


def test_failed_runs_do_not_keep_their_libraries_mapped(helper_fmus):
    fmu = helper_fmus["tst_fail"]
    for _ in range(3):  # warm-up: first imports, caches
        _failing_run(fmu)
    before = _mappings()
    for _ in range(20):
        _failing_run(fmu)
    # before the fix: 8 more mappings per failed run (160 here)
    assert _mappings() - before < 20
