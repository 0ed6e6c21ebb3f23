"""Issue 18, item 7: ``--isolate`` trusts nothing the child writes; it caps the child's memory.

The FMU runs in the child, so the child's outcome is untrusted: the parent reads JSON and a
CSV, never a pickle (BadOutcome plants a pickle that would create a file when unpickled).
"""

from __future__ import annotations

import pytest

from wmr_cosim.engine.isolate import run_isolated
from wmr_cosim.engine.master import CoSimulation, InstanceSpec
from wmr_cosim.errors import IsolatedRunError


def test_the_parent_never_unpickles_what_the_child_wrote(bad_fmus, tmp_path):
    marker = tmp_path / "code_ran_in_the_parent"
    sim = CoSimulation(
        [InstanceSpec("bad", bad_fmus["bad_outcome"], parameters={"marker": str(marker)})],
        [],
        stop_time=0.2,
        base_step=0.1,
    )
    with pytest.raises(IsolatedRunError, match="without reporting a result"):
        run_isolated(sim)
    assert not marker.exists()


def test_a_memory_limit_stops_an_fmu_that_allocates_too_much(bad_fmus):
    from wmr_cosim.errors import FMUError

    def sim(alloc_mib: float) -> CoSimulation:
        return CoSimulation(
            [InstanceSpec("hog", bad_fmus["bad_memory"], parameters={"alloc_mib": alloc_mib})],
            [],
            stop_time=0.2,
            base_step=0.1,
            fmu_logging="error",
        )

    limit = 2 * 2**30  # the child's interpreter, NumPy and fmpy map well below this
    ok = run_isolated(sim(16.0), memory_limit=limit)  # a modest allocation goes through
    assert ok["hog.y"][-1] == 16 * 2**20
    with pytest.raises(FMUError, match="fmi2DoStep returned fatal.*could map at most 2048 MiB"):
        run_isolated(sim(8 * 1024.0), memory_limit=limit)  # 8 GiB: refused inside the child
