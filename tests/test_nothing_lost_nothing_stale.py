"""Issue 18, item 6: nothing lost, nothing stale.

No test here races the machine: a second run "at the same time" is a run started while this
process holds the folder's lock; a torn line is written by the test itself.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wmr_cosim.engine.output_folder import FolderLock
from wmr_cosim.engine.results import Result, RowWriter
from wmr_cosim.studies.sweep.records import RunStore

ROOT = Path(__file__).resolve().parent.parent


def _integrator_scenario(folder: Path, fmu: Path, stop_time: float = 0.05) -> Path:
    path = folder / "integ.toml"
    path.write_text(
        f"[scenario]\nname = 'integ'\nstop_time = {stop_time}\nbase_step = 0.01\n"
        f"[instances.integ]\nfmu = '{fmu}'\n"
        "[sources]\n'integ.u' = { type = 'constant', value = 1.0 }\n"
    )
    return path


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def test_an_older_results_csv_never_looks_current(tmp_path, helper_fmus):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").write_text("time,old.x\n0.0,1.0\n")
    (out / "summary.json").write_text("{}\n")
    # a run that fails before its first row (in initialization): before the fix the old
    # results.csv stayed beside the error as if it were this run's
    scenario = tmp_path / "fail.toml"
    scenario.write_text(
        "[scenario]\nname = 'fail'\nstop_time = 0.05\nbase_step = 0.01\n"
        f"[instances.f]\nfmu = '{helper_fmus['tst_fail']}'\n"
        "[instances.f.parameters]\nmode = 2\n"
    )
    done = _cli("run", str(scenario), "--out", str(out), "-q", "--no-plot", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert not (out / "results.csv").exists() or "old.x" not in (out / "results.csv").read_text()
    assert (out / "previous" / "results.csv").read_text() == "time,old.x\n0.0,1.0\n"
    assert not (out / "summary.json").exists()


def test_a_second_run_into_a_folder_in_use_is_refused_naming_the_holder(tmp_path, helper_fmus):
    out = tmp_path / "out"
    out.mkdir()
    scenario = _integrator_scenario(tmp_path, helper_fmus["tst_integrator"])
    with FolderLock(out, "wmr-cosim run"):  # the "first run", held by this process
        done = _cli("run", str(scenario), "--out", str(out), "-q", "--no-plot", cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "in use by another wmr-cosim command" in done.stderr
    assert f"pid {os.getpid()}" in done.stderr
    assert not (out / "results.csv").exists()
    # once free, the folder is usable again
    done = _cli("run", str(scenario), "--out", str(out), "-q", "--no-plot", cwd=tmp_path)
    assert done.returncode == 0, done.stderr


def test_a_second_sweep_into_a_folder_in_use_is_refused(tmp_path):
    from wmr_cosim.errors import WmrCosimError
    from wmr_cosim.studies.sweep import run_sweep

    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f"base = '{ROOT / 'scenarios' / 'paper_fig4.toml'}'\n[scenario]\nstop_time = 0.01\n"
        "[sweep]\nmode = 'grid'\n[grid]\n'path.k' = [1.0]\n[output]\nplots = false\n"
    )
    out = tmp_path / "out"
    out.mkdir()
    with FolderLock(out, "wmr-cosim sweep"), pytest.raises(WmrCosimError, match="in use"):
        run_sweep(sweep, out, workers=1, progress=False)
    assert not (out / "runs.jsonl").exists()


def test_a_planted_partial_symlink_is_not_followed(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    csv = tmp_path / "results.csv"
    os.symlink(victim, csv.with_name("results.csv.partial"))
    os.symlink(victim, csv)  # and one at the final name too
    writer = RowWriter(csv, ["a.x"])
    import numpy as np

    writer.write(np.array([[0.0, 1.0]]))
    writer.close()
    assert victim.read_text() == "precious\n"
    assert not csv.is_symlink()
    assert Result.from_csv(csv)["a.x"][0] == 1.0


def test_a_relative_out_is_resolved_before_an_fmu_changes_directory(tmp_path, helper_fmus):
    # the FMU itself may chdir; the writer and the folder are absolute from the start
    writer = RowWriter(Path("rel_out") / "results.csv", ["a.x"])
    try:
        assert writer.path.is_absolute() and writer.partial.is_absolute()
    finally:
        writer.discard()
    from wmr_cosim.engine import output_folder

    assert output_folder.prepare(Path("rel_out2")).is_absolute()


def test_running_an_ssp_leaves_no_temporary_folder(tmp_path, helper_fmus):
    from wmr_cosim.scenario import load
    from wmr_cosim.scenario.ssp import export_ssp

    ssp = tmp_path / "integ.ssp"
    export_ssp(load(_integrator_scenario(tmp_path, helper_fmus["tst_integrator"])), ssp)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    for command in ("info", "run"):
        done = subprocess.run(
            [sys.executable, "-m", "wmr_cosim.cli", command, str(ssp)]
            + (["-q", "--no-plot", "--out", str(tmp_path / "o")] if command == "run" else []),
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env={**os.environ, "TMPDIR": str(tmp)},
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        assert list(tmp.iterdir()) == [], command


def test_a_torn_last_line_of_runs_jsonl_loses_only_that_line(tmp_path):
    path = tmp_path / "runs.jsonl"
    good = {"run_id": "aaaaaaaaaaaa", "status": "ok"}
    path.write_text(json.dumps(good) + "\n" + '{"run_id": "bbbbbbbbbbbb", "sta')  # torn
    store = RunStore(path)
    assert store.records == {"aaaaaaaaaaaa": good}
    store.add({"run_id": "cccccccccccc", "status": "ok"})
    store.close()
    records, bad = RunStore.read(path)
    assert set(records) == {"aaaaaaaaaaaa", "cccccccccccc"} and bad == 0


def test_an_fmu_that_changes_directory_does_not_move_the_results(tmp_path, helper_fmus):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    work = tmp_path / "work"
    work.mkdir()
    scenario = tmp_path / "chdir.toml"
    scenario.write_text(
        "[scenario]\nname = 'chdir'\nstop_time = 0.05\nbase_step = 0.01\n"
        f"[instances.c]\nfmu = '{helper_fmus['tst_chdir']}'\n"
        f"[instances.c.parameters]\nelsewhere = '{elsewhere}'\n"
    )
    done = _cli("run", str(scenario), "--out", "rel_out", "-q", cwd=work)  # plots too
    assert done.returncode == 0, done.stderr
    assert Result.from_csv(work / "rel_out" / "results.csv")["c.y"][-1] == pytest.approx(0.05)
    assert (work / "rel_out" / "summary.json").is_file()
    assert list(elsewhere.iterdir()) == []
