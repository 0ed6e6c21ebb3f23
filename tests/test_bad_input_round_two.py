"""Issue 18, items 3-5: tracebacks, hangs and wrong accepts found by the second attack round.

Each case runs the command as a user does and asks for exit status 2, one line
``wmr-cosim: error: ...`` naming the place, and no traceback (or, for a wrong accept, a refusal).
Commands that run no FMU are called in-process (``cli.main``); the rest in a child process.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim import cli
from wmr_cosim.engine.results import Recorder, Result
from wmr_cosim.master import CoSimulation, InstanceSpec
from wmr_cosim.sources import Constant

ROOT = Path(__file__).resolve().parent.parent
FIG4 = ROOT / "scenarios" / "paper_fig4.toml"


def _main(capsys, *args: str) -> tuple[int, str]:
    code = cli.main(list(args))
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err


def _integrator_scenario(folder: Path, fmu: Path, stop_time: float, **head: str) -> Path:
    extra = "".join(f"{k} = {v}\n" for k, v in head.items())
    path = folder / "integ.toml"
    path.write_text(
        f"[scenario]\nname = 'integ'\nstop_time = {stop_time}\nbase_step = 0.001\n{extra}"
        f"[instances.integ]\nfmu = '{fmu}'\n"
        "[sources]\n'integ.u' = { type = 'constant', value = 1.0 }\n"
    )
    return path


# --- item 3: clear errors instead of tracebacks ---------------------------------------------


@pytest.mark.parametrize("command", ["run", "info", "export-ssp", "design", "sweep"])
def test_a_binary_file_is_a_clear_error(capsys, tmp_path, command):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00\x01binary\x00")
    code, err = _main(capsys, command, str(path))
    assert code == 2
    assert str(path) in err and "not UTF-8" in err


def test_deeply_nested_toml_is_a_clear_error(capsys, tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    code, err = _main(capsys, "info", str(path))
    assert code == 2 and "nested too deeply" in err and str(path) in err


def test_out_naming_an_existing_file_is_a_clear_error(capsys, tmp_path):
    existing = tmp_path / "a_file"
    existing.write_text("keep me\n")
    code, err = _main(capsys, "run", str(FIG4), "--out", str(existing), "-q", "--no-plot")
    assert code == 2 and "not a folder" in err and str(existing) in err
    assert existing.read_text() == "keep me\n"


def test_a_very_long_scenario_name_does_not_break_the_paths(tmp_path, helper_fmus):
    path = _integrator_scenario(tmp_path, helper_fmus["tst_integrator"], 0.01)
    path.write_text(path.read_text().replace("name = 'integ'", "name = '" + "n" * 300 + "'"))
    done = subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", "run", str(path), "-q", "--no-plot"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    (folder,) = (tmp_path / "results").iterdir()
    assert len(folder.name) <= 100 and (folder / "results.csv").is_file()


@pytest.mark.parametrize(
    "args, words",
    [
        (["--k", "1e300"], "overflow"),
        (["--separation", "1e300"], "overflow"),
    ],
)
def test_design_with_overflowing_numbers_is_a_clear_error(capsys, args, words):
    code, err = _main(capsys, "design", str(FIG4), "--no-plot", *args)
    assert code == 2 and words in err


def test_design_out_file_and_write_folder_are_clear_errors(capsys, tmp_path):
    existing = tmp_path / "a_file"
    existing.write_text("")
    code, err = _main(capsys, "design", str(FIG4), "--out", str(existing))
    assert code == 2 and "not a folder" in err
    code, err = _main(capsys, "design", str(FIG4), "--no-plot", "--write", str(tmp_path))
    assert code == 2 and "is a folder" in err


def test_an_fmu_that_is_not_a_zip_is_a_clear_error_everywhere(capsys, tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip\n")
    code = cli.main(["validate", str(bad)])
    out = capsys.readouterr()
    assert code == 2 and "not a ZIP archive" in out.out and "Traceback" not in out.err
    code, err = _main(
        capsys, "compare", str(FIG4), "--swap", f"v2:path={bad}", "-q", "--out", str(tmp_path)
    )
    assert code == 2 and "not a ZIP archive" in err
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f"base = '{FIG4}'\n[sweep]\nmode = 'grid'\n"
        f"[grid]\n'instances.path.fmu' = ['PathController', '{bad}']\n"
    )
    code, err = _main(capsys, "sweep", str(sweep), "--dry-run")
    assert code == 2 and "not a ZIP archive" in err


def test_sweep_bounds_that_overflow_are_refused(capsys, tmp_path):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f"base = '{FIG4}'\n[sweep]\nmode = 'random'\nsamples = 2\nseed = 1\n[random]\n"
        "'plant.mass_platform' = { distribution = 'uniform', low = -1.7e308, high = 1.7e308 }\n"
    )
    code, err = _main(capsys, "sweep", str(sweep), "--dry-run")
    assert code == 2 and "overflow" in err and "plant.mass_platform" in err


def test_a_scheduler_that_is_not_an_address_is_a_clear_error(capsys, tmp_path):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f"base = '{FIG4}'\n[sweep]\nmode = 'grid'\n[grid]\n'path.k' = [1.0]\n"
        "[output]\nplots = false\n"
    )
    code, err = _main(
        capsys, "sweep", str(sweep), "--scheduler", "not an address", "--out", str(tmp_path / "o")
    )
    assert code == 2 and "not an address" in err


def test_the_recorder_does_not_preallocate_the_whole_run():
    # stop_time = 1e7 at 1 ms with 14 columns would be 1.2 TB preallocated
    recorder = Recorder([f"c{k}" for k in range(14)], 10**10)
    assert recorder.data.nbytes < 1_000_000


def test_rows_beyond_the_first_block_are_recorded_exactly(helper_fmus):
    sim = CoSimulation(
        [InstanceSpec("integ", helper_fmus["tst_integrator"])],
        [],
        sources={"integ.u": Constant(1.0)},
        stop_time=12.5,
        base_step=0.001,
    )
    result = sim.run()
    n = np.arange(12501)
    # x' = 1 by explicit Euler from 0 at h = 1 ms: x(t_n) = n h to rounding
    assert len(result) == 12501
    np.testing.assert_array_equal(result.time, n * 0.001)
    np.testing.assert_allclose(result["integ.x"], n * 0.001, rtol=1e-9, atol=1e-12)


def test_a_full_disk_is_a_clear_error_and_keeps_complete_rows(tmp_path, helper_fmus):
    import zipfile

    fmu = helper_fmus["tst_integrator"]
    with zipfile.ZipFile(fmu) as zf:  # extracting the FMU must fit under the limit
        largest = max(info.file_size for info in zf.infolist())
    limit = largest + 64 * 1024
    # about 40 bytes per row (time, x, as repr): enough rows to pass the limit
    scenario = _integrator_scenario(tmp_path, fmu, round(limit / 40 * 2 * 0.001, 3))

    def small_files() -> None:  # ulimit -f: writes beyond the limit fail with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    done = subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", "run", str(scenario), "-q", "--no-plot"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
        preexec_fn=small_files,
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and "cannot write results" in done.stderr
    csv = tmp_path / "results" / "integ" / "results.csv"
    data = csv.read_bytes()
    assert data.endswith(b"\n") and len(data) <= limit
    kept = Result.from_csv(csv)  # readable, no torn line
    assert len(kept) > 100
    np.testing.assert_allclose(kept["integ.x"], kept.time, rtol=1e-9, atol=1e-12)


# --- item 4: hangs -----------------------------------------------------------------------------


def test_a_fifo_as_scenario_or_table_file_is_refused(capsys, tmp_path):
    fifo = tmp_path / "scenario.toml"
    os.mkfifo(fifo)
    code, err = _main(capsys, "info", str(fifo))  # before the fix: blocked for ever
    assert code == 2 and "FIFO" in err
    table_fifo = tmp_path / "table.csv"
    os.mkfifo(table_fifo)
    scenario = tmp_path / "table.toml"
    scenario.write_text(
        "[scenario]\nname = 'table'\nstop_time = 0.01\nbase_step = 0.001\n"
        "[instances.integ]\nfmu = 'Integrator.fmu'\n"
        f"[sources]\n'integ.u' = {{ type = 'table', file = '{table_fifo}', column = 1 }}\n"
    )
    code, err = _main(capsys, "info", str(scenario))
    assert code == 2 and "FIFO" in err and str(table_fifo) in err


def test_a_sweep_of_a_trillion_samples_is_refused_at_once(capsys, tmp_path):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f"base = '{FIG4}'\n[sweep]\nmode = 'random'\nsamples = 1000000000000\nseed = 1\n"
        "[random]\n'plant.mass_platform' = { distribution = 'uniform', low = 0.5, high = 1.5 }\n"
    )
    code, err = _main(capsys, "sweep", str(sweep), "--dry-run")
    assert code == 2 and "more than the limit" in err and "sweep.samples" in err


# --- item 5: wrong accepts ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["../../escaped", "ABSOLUTE", "a/../../b"])
def test_a_scenario_name_cannot_put_results_outside_results(tmp_path, helper_fmus, name):
    absolute = tmp_path / "absolute_escape"
    name = name.replace("ABSOLUTE", str(absolute))
    path = _integrator_scenario(tmp_path, helper_fmus["tst_integrator"], 0.01)
    path.write_text(path.read_text().replace("name = 'integ'", f"name = '{name}'"))
    work = tmp_path / "work"
    work.mkdir()
    done = subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", "run", str(path), "-q", "--no-plot"],
        capture_output=True,
        text=True,
        cwd=work,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    written = [p for p in tmp_path.rglob("results.csv")]
    assert len(written) == 1 and written[0].parent.parent == work / "results"
    assert not absolute.exists()


def test_a_grid_of_strings_for_a_real_parameter_is_refused_when_planned(capsys, tmp_path):
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f"base = '{FIG4}'\n[sweep]\nmode = 'grid'\n[grid]\n'plant.mass_platform' = ['a', 'b']\n"
    )
    code, err = _main(capsys, "sweep", str(sweep), "--dry-run")
    assert code == 2 and "Real" in err and "plant.mass_platform" in err


def test_an_input_fed_by_nothing_is_an_error_unless_listed(helper_fmus, tmp_path, capsys):
    from wmr_cosim.errors import ConnectionSpecError

    fmu = helper_fmus["tst_integrator"]
    with pytest.raises(ConnectionSpecError, match=r"fed by nothing: integ\.u;.*unconnected_inputs"):
        CoSimulation([InstanceSpec("integ", fmu)], [], stop_time=0.02, base_step=0.01).check()
    kept = CoSimulation(
        [InstanceSpec("integ", fmu, unconnected_inputs=("u",))], [], stop_time=0.02, base_step=0.01
    ).run()
    assert list(kept["integ.x"]) == [0.0, 0.0, 0.0]  # u keeps its start value 0
    with pytest.raises(ConnectionSpecError, match="feeds it"):  # listed and fed: which one?
        CoSimulation(
            [InstanceSpec("integ", fmu, unconnected_inputs=("u",))],
            [],
            sources={"integ.u": Constant(1.0)},
            stop_time=0.02,
            base_step=0.01,
        ).check()
    with pytest.raises(ConnectionSpecError, match="its causality is output"):
        CoSimulation(
            [InstanceSpec("integ", fmu, unconnected_inputs=("x",))],
            [],
            stop_time=0.02,
            base_step=0.01,
        ).check()
    # the scenario field, and `info` lists it
    path = tmp_path / "unfed.toml"
    path.write_text(
        "[scenario]\nname = 'unfed'\nstop_time = 0.02\nbase_step = 0.01\n"
        f"[instances.integ]\nfmu = '{fmu}'\nunconnected_inputs = ['u']\n"
    )
    code, _err = _main(capsys, "info", str(path))
    assert code == 0
    path.write_text(path.read_text().replace("unconnected_inputs = ['u']\n", ""))
    code, err = _main(capsys, "info", str(path))
    assert code == 2 and "integ.u" in err


def test_fig4_with_all_connections_removed_is_refused(capsys, tmp_path):
    text = FIG4.read_text()
    start = text.index("[connections]")
    end = text.index("[plots]")
    path = tmp_path / "fig4_unwired.toml"
    path.write_text(text[:start] + text[end:])  # before the fix: ran, exit 0
    code, err = _main(capsys, "info", str(path))
    assert code == 2 and "fed by nothing" in err and "plant.u_drive" in err


def _zip(path: Path, entries: list[tuple[str, bytes]]) -> Path:
    import zipfile

    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in entries:
            zf.writestr(name, data)
    return path


def test_an_ssp_with_a_second_ssd_or_a_duplicated_fmu_is_refused(tmp_path, capsys):
    import warnings

    ssd = b"<ssd:SystemStructureDescription/>"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns about the duplicate name
        two_ssd = _zip(tmp_path / "two.ssp", [("SystemStructure.ssd", ssd)] * 2)
        two_fmu = _zip(
            tmp_path / "fmu.ssp",
            [("SystemStructure.ssd", ssd), ("resources/a.fmu", b"1"), ("resources/a.fmu", b"2")],
        )
        dot = _zip(
            tmp_path / "dot.ssp", [("SystemStructure.ssd", ssd), ("./SystemStructure.ssd", ssd)]
        )
    for ssp in (two_ssd, two_fmu, dot):
        code, err = _main(capsys, "info", str(ssp))
        assert code == 2 and "appears twice" in err, (ssp, err)


def test_an_ssp_whose_ssd_is_a_zip_bomb_is_refused_before_it_is_read(tmp_path, capsys):
    bomb = _zip(tmp_path / "bomb.ssp", [("SystemStructure.ssd", b" " * (64 * 1024**2))])
    assert bomb.stat().st_size < 200_000
    code, err = _main(capsys, "info", str(bomb))
    assert code == 2 and "zip bomb" in err
