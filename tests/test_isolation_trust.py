"""Issue 18, item 7: ``--isolate`` trusts nothing the child writes; it caps the child's memory.

The FMU runs in the child, so the child's outcome is untrusted: the parent reads JSON and a
CSV, never a pickle (BadOutcome plants a pickle that would create a file when unpickled).
"""

from __future__ import annotations

import os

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


def test_the_dask_workers_fmu_cache_is_private_and_checked(tmp_path, monkeypatch):
    import hashlib
    import stat
    import tempfile

    from wmr_cosim.studies.sweep.backends import cached_fmu, private_cache_root

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    blob = b"the real FMU"
    digest = hashlib.sha256(blob).hexdigest()
    # another process planted a file at the predictable path, in a folder anyone can write
    planted = tmp_path / f"wmr_cosim_sweep_{os.getuid()}" / "fmus" / digest[:16] / "A.fmu"
    planted.parent.mkdir(parents=True)
    planted.write_bytes(b"malicious")
    planted.parent.parent.parent.chmod(0o777)
    root = private_cache_root()
    assert stat.S_IMODE(root.stat().st_mode) == 0o700
    path = cached_fmu(root, digest, "A.fmu", blob)
    assert path.read_bytes() == blob  # checked against its hash, not trusted


def test_a_cache_folder_that_is_a_link_is_refused(tmp_path, monkeypatch):
    import tempfile

    from wmr_cosim.errors import WmrCosimError
    from wmr_cosim.studies.sweep.backends import private_cache_root

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / f"wmr_cosim_sweep_{os.getuid()}").symlink_to(elsewhere)
    with pytest.raises(WmrCosimError, match="not a folder of this user"):
        private_cache_root()
