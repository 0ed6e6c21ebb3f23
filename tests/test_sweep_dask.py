"""Sweeps on a real Dask distributed cluster: a scheduler and two worker processes started by
the test on loopback (``dask scheduler`` / ``dask worker``), reached with ``--scheduler``."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_sweep import FIG4, cli, fault_fmu, records, table, write, write_fault_base

FIXTURES = (fault_fmu,)  # imported for pytest to find it here

pytest.importorskip("distributed")


def _start(args: list[str], log: Path) -> subprocess.Popen:
    with log.open("w") as fh:
        return subprocess.Popen([sys.executable, "-m", *args], stdout=fh, stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory):
    """Address of a Dask scheduler on 127.0.0.1 with 2 single-threaded worker processes."""
    from distributed import Client

    folder = tmp_path_factory.mktemp("dask")
    info = folder / "scheduler.json"
    sched = _start(
        ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--scheduler-file", str(info)],
        folder / "scheduler.log",
    )  # fmt: skip
    workers = None
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() and time.monotonic() < deadline:
            assert sched.poll() is None, (folder / "scheduler.log").read_text()
            time.sleep(0.1)
        workers = _start(
            ["distributed.cli.dask_worker", "--scheduler-file", str(info), "--nworkers", "2",
             "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
             "--local-directory", str(folder / "work")],
            folder / "workers.log",
        )  # fmt: skip
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        if workers is not None:
            _stop(workers)
        _stop(sched)


def test_sweep_on_dask_gives_the_local_results(tmp_path, built_fmus, scheduler):
    sweep_file = write(
        tmp_path / "k.toml",
        f"""\
        base = "{FIG4}"
        [scenario]
        stop_time = 1.0
        [grid]
        "path.k" = [0.5, 1.0, 2.0]
        [output]
        keep_results = [2]
        """,
    )
    on_dask, local = tmp_path / "dask", tmp_path / "local"
    proc = cli("sweep", str(sweep_file), "--out", str(on_dask), "--scheduler", scheduler, "-q")
    assert proc.returncode == 0, proc.stderr
    proc = cli("sweep", str(sweep_file), "--out", str(local), "--workers", "1", "-q", "--no-plot")
    assert proc.returncode == 0, proc.stderr
    dask_rows, local_rows = table(on_dask / "sweep.csv"), table(local / "sweep.csv")
    assert [r["status"] for r in dask_rows] == ["ok"] * 3
    # same runs (ids) and the same numbers, to the last bit: only wall times differ
    for a, b in zip(dask_rows, local_rows, strict=True):
        assert {k: v for k, v in a.items() if k != "wall_time"} == {
            k: v for k, v in b.items() if k != "wall_time"
        }
    assert {r["worker"].rsplit(":", 1)[0] for r in records(on_dask)} == {"tcp://127.0.0.1"}
    # the kept results came back from the worker to this machine's output folder
    name = f"0002_{dask_rows[2]['run_id']}.csv"
    assert (on_dask / "results" / name).read_text() == (local / "results" / name).read_text()
    assert (on_dask / "histograms.png").is_file()


def test_failures_on_dask_are_recorded_and_the_cluster_survives(tmp_path, fault_fmu, scheduler):
    base = write_fault_base(tmp_path, fault_fmu)
    sweep_file = write(
        tmp_path / "faults.toml",
        f"""\
        base = "{base.name}"
        [sweep]
        timeout = 2.0
        [grid]
        "f.fault" = [0, 1, 2, 3, 4]
        """,
    )
    out = tmp_path / "out"
    proc = cli("sweep", str(sweep_file), "--out", str(out), "--scheduler", scheduler, "--no-plot")
    assert proc.returncode == 0, proc.stderr
    rows = table(out / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok", "crashed", "timeout", "error", "error"]
    assert "exited with status 3" in rows[1]["error"]
    assert "timeout of 2 s" in rows[2]["error"]
    assert "fault at t=0.05" in rows[3]["error"]
    # the crash and the hang took down run servers only: both Dask workers are still there
    from distributed import Client

    with Client(scheduler, timeout="30s") as client:
        assert len(client.scheduler_info()["workers"]) == 2
    # and a re-run against the cluster finds everything done
    proc = cli("sweep", str(sweep_file), "--out", str(out), "--scheduler", scheduler, "--no-plot")
    assert proc.returncode == 0 and "all 5 runs done before" in proc.stdout
