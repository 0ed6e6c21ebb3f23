"""Parameter sweeps (wmr_cosim.studies.sweep): file format, plan, local runs, failures, resume.

The runs are short (1 s of simulated time or a tiny test FMU) so that the module stays within
a few tens of seconds. FMUs that crash or hang are only ever loaded by the sweep's worker
processes, never by the test process.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.engine.results import Result
from wmr_cosim.errors import ScenarioError
from wmr_cosim.robot.metrics import METRICS, path_metrics
from wmr_cosim.studies.compare import COLUMNS
from wmr_cosim.studies.sweep import load_sweep, plan_runs, run_sweep

ROOT = Path(__file__).resolve().parent.parent
FIG4 = ROOT / "scenarios" / "paper_fig4.toml"
ROBUSTNESS = ROOT / "scenarios" / "sweeps" / "robustness.toml"

# A test FMU that misbehaves on request. Its module name is unique in the suite.
FAULT_FMU_SOURCE = '''
"""Sweep test FMU. fault 0: nothing (y = end time of the last step); 1: os._exit(3) at
fault_time; 2: hangs in do_step from fault_time; 3: do_step raises at fault_time (fmi2Fatal);
4: exit_initialization_mode raises; 5: at fault_time forks a child that lives on (its pid
written to the file $WMR_TEST_FORKED) and hangs. Every step first sleeps step_sleep seconds.
With $WMR_TEST_GATE set (a FIFO; GATE.ready another), a run with fault_time >= 2 opens
GATE.ready for writing at its first step (which blocks until the test reads it: the run is
under way) and then reads GATE, which blocks until the test opens it: the test decides when,
whatever the speed of the machine."""

import os
import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class TstSweepFault(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fault = 0
        self.fault_time = 0.05
        self.step_sleep = 0.0
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Integer("fault", **par))
        self.register_variable(Real("fault_time", **par))
        self.register_variable(Real("step_sleep", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def exit_initialization_mode(self):
        if self.fault == 4:
            raise RuntimeError("refusing to initialize")

    def do_step(self, current_time, step_size):
        gate = os.environ.get("WMR_TEST_GATE")
        if gate and current_time == 0.0 and self.fault_time >= 2:
            open(gate + ".ready", "w").close()
            open(gate).read()
        if self.step_sleep > 0.0:
            time.sleep(self.step_sleep)
        if self.fault == 5 and current_time >= self.fault_time - 1e-9:
            pid = os.fork()
            if pid == 0:  # the grandchild: holds the server's pipes until it is killed
                while True:
                    time.sleep(3600)
            with open(os.environ["WMR_TEST_FORKED"], "w") as fh:
                fh.write(str(pid))
            while True:
                pass
        if self.fault in (1, 2, 3) and current_time >= self.fault_time - 1e-9:
            if self.fault == 1:
                os._exit(3)
            if self.fault == 2:
                while True:
                    pass
            raise RuntimeError(f"fault at t={current_time}")
        self.y = current_time + step_size
        return True
'''


def build_fault_fmu(dest: Path) -> Path:
    """Build the fault FMU in a child process (pythonfmu imports the script while building)."""
    script = dest / "tst_sweep_fault.py"
    script.write_text(FAULT_FMU_SOURCE)
    code = (
        "import sys\n"
        "from pythonfmu.builder import FmuBuilder\n"
        "print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(script), str(dest)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return Path(done.stdout.split()[-1])


@pytest.fixture(scope="session")
def fault_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The fault FMU, built once."""
    return build_fault_fmu(tmp_path_factory.mktemp("sweep_fault_fmu"))


def write_fault_base(folder: Path, fmu: Path, stop_time: float = 0.2) -> Path:
    """A scenario with one instance 'f' of the fault FMU, 10 ms steps."""
    path = folder / "fault_base.toml"
    path.write_text(
        f'[scenario]\nstop_time = {stop_time}\nbase_step = 0.01\n\n[instances.f]\nfmu = "{fmu}"\n'
    )
    return path


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=timeout,
    )


def table(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]


# --- the file format ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        ('base = "FIG4"\nsurprise = 1\n', "unknown field 'surprise'"),
        ('[grid]\n"path.k" = [1]\n', "base"),
        ('base = "nowhere.toml"\n[grid]\n"path.k" = [1]\n', "not found"),
        ('base = "FIG4"\n[grid]\n"robot.k" = [1]\n', 'grid."robot.k"'),
        ('base = "FIG4"\n[grid]\n"path.k" = []\n', "non-empty list"),
        ('base = "FIG4"\n[grid]\n"path.k" = [1, 1.0]\n', "listed twice"),
        (
            'base = "FIG4"\n[sweep]\nsamples = 3\n[random]\n'
            '"path.k" = { distribution = "uniform", low = 1, high = 2 }\n',
            "sweep.seed",
        ),
        (
            'base = "FIG4"\n[sweep]\nseed = 1\n[random]\n'
            '"path.k" = { distribution = "uniform", low = 1, high = 2 }\n',
            "sweep.samples",
        ),
        (
            'base = "FIG4"\n[sweep]\nseed = 1\nsamples = 2\n[random]\n'
            '"path.k" = { distribution = "uniform", low = 2, high = 1 }\n',
            "must be less than high",
        ),
        (
            'base = "FIG4"\n[sweep]\nseed = 1\nsamples = 2\n[random]\n'
            '"path.k" = { distribution = "gamma", shape = 2 }\n',
            "unknown distribution 'gamma'",
        ),
        (
            'base = "FIG4"\n[sweep]\nseed = 1\nsamples = 2\n[random]\n'
            '"path.k" = { distribution = "normal", mean = 1, std = -1 }\n',
            'random."path.k".std: must be > 0',
        ),
        (
            'base = "FIG4"\n[grid]\n"instances.motor.fmu" = { values = ["MotorControl"], '
            "relative = true }\n",
            "numeric quantity",
        ),
        ('base = "FIG4"\n[grid]\n"instances.motor.fmu" = ["Nope"]\n', "path to a .fmu"),
        ('base = "FIG4"\n[grid]\n"scenario.algorithm" = ["newton"]\n', "expected one of"),
        ('base = "FIG4"\n[grid]\n"path.k" = [1]\n[output]\nkeep_results = [1]\n', "run 1"),
        ('base = "FIG4"\n[grid]\n"path.k" = [1]\n[metrics]\nnames = ["speed"]\n', "'speed'"),
        ('base = "FIG4"\n[grid]\n"path.k" = [1]\n[scenario]\nstop_time = -1\n', "stop_time"),
        ('base = "FIG4"\n[grid]\n"path.k" = [1]\n[sweep]\ntimeout = 0\n', "sweep.timeout"),
    ],
)
def test_bad_sweep_files_are_rejected_naming_file_and_field(tmp_path, body, expected):
    path = write(tmp_path / "bad.toml", body.replace("FIG4", str(FIG4)))
    with pytest.raises(ScenarioError) as info:
        load_sweep(path)
    assert str(path) in str(info.value)
    assert expected in str(info.value)


def test_docs_list_every_metric_column_with_its_unit():
    text = (ROOT / "docs" / "sweeps.md").read_text()
    for name, (unit, _) in COLUMNS.items():
        assert f"| `{name}` | {unit} |" in text, name


def test_cli_reports_a_bad_sweep_file_without_traceback(tmp_path):
    path = write(tmp_path / "bad.toml", f'base = "{FIG4}"\n[grid]\n"path.k" = "fast"\n')
    proc = cli("sweep", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert 'grid."path.k"' in proc.stderr and "Traceback" not in proc.stderr


def test_unknown_variable_fails_the_sweep_before_any_run(tmp_path, built_fmus):
    path = write(tmp_path / "s.toml", f'base = "{FIG4}"\n[grid]\n"plant.no_such_mass" = [1, 2]\n')
    with pytest.raises(ScenarioError) as info:
        run_sweep(path, tmp_path / "out", progress=False, plots=False)
    assert str(path) in str(info.value) and "no_such_mass" in str(info.value)
    assert not (tmp_path / "out" / "runs.jsonl").exists()


# --- the plan ----------------------------------------------------------------------------


def test_grid_is_the_full_product_with_ids_that_follow_the_values(tmp_path, built_fmus):
    text = f"""\
        base = "{FIG4}"
        [grid]
        "path.k" = [0.5, 1.0, 2.0]
        "plant.y0" = [0.05, 0.1]
        """
    runs = plan_runs(load_sweep(write(tmp_path / "a.toml", text)))
    assert [r.values for r in runs[:2]] == [
        {"path.k": 0.5, "plant.y0": 0.05},
        {"path.k": 0.5, "plant.y0": 0.1},
    ]
    assert len(runs) == 6 and len({r.run_id for r in runs}) == 6
    # the same variations listed in another order: the same runs (ids), other numbers
    shuffled = text.replace("[0.5, 1.0, 2.0]", "[2.0, 0.5, 1.0]")
    again = plan_runs(load_sweep(write(tmp_path / "b.toml", shuffled)))
    by_values = {json.dumps(r.values, sort_keys=True): r.run_id for r in runs}
    assert {json.dumps(r.values, sort_keys=True): r.run_id for r in again} == by_values
    # a change of the fixed settings makes them other runs
    other = plan_runs(load_sweep(write(tmp_path / "c.toml", text + "[scenario]\nstop_time = 5\n")))
    assert not {r.run_id for r in other} & set(by_values.values())


def test_random_draws_are_seeded_follow_their_distributions_and_extend(tmp_path, built_fmus):
    text = f"""\
        base = "{FIG4}"
        [sweep]
        seed = 7
        samples = 400
        [random]
        "plant.y0" = {{ distribution = "normal", mean = 0.05, std = 0.02, low = 0.0, high = 0.08 }}
        "path.k" = {{ distribution = "lognormal", median = 1.0, sigma = 0.3 }}
        "path.v_cruise" = {{ distribution = "choice", values = [0.1, 0.2], weights = [3, 1] }}
        [random."plant.mass_platform"]
        distribution = "uniform"
        low = 0.7
        high = 1.3
        relative = true
        """
    runs = plan_runs(load_sweep(write(tmp_path / "r.toml", text)))
    n = len(runs)
    assert n == 400 and [r.sample for r in runs[:3]] == [0, 1, 2]
    mass = np.array([r.values["plant.mass_platform"] for r in runs])
    # relative to the plant FMU's start value (the scenario does not set the mass): 22 kg
    assert mass.min() >= 0.7 * 22.0 and mass.max() <= 1.3 * 22.0
    assert abs(mass.mean() - 22.0) < 4 * (0.6 * 22.0 / math.sqrt(12)) / math.sqrt(n)
    y0 = np.array([r.values["plant.y0"] for r in runs])
    assert y0.min() >= 0.0 and y0.max() <= 0.08  # truncated by redrawing
    k = np.array([r.values["path.k"] for r in runs])
    assert abs(np.median(np.log(k))) < 0.1 and abs(np.std(np.log(k)) - 0.3) < 0.05
    slow = sum(r.values["path.v_cruise"] == 0.1 for r in runs)
    assert abs(slow / n - 0.75) < 4 * math.sqrt(0.75 * 0.25 / n)
    # the same seed, fewer samples: the same first runs (which is what resume relies on)
    fewer = plan_runs(load_sweep(write(tmp_path / "f.toml", text.replace("400", "50"))))
    assert [(r.run_id, r.values) for r in fewer] == [(r.run_id, r.values) for r in runs[:50]]
    other = plan_runs(load_sweep(write(tmp_path / "o.toml", text.replace("seed = 7", "seed = 8"))))
    assert other[0].values != runs[0].values


def test_robustness_sweep_file_pairs_both_controllers_on_the_same_plants(built_fmus):
    sweep = load_sweep(ROBUSTNESS)
    runs = plan_runs(sweep)
    assert len(runs) == sweep.n_runs == 2 * sweep.samples
    for first, second in zip(runs[::2], runs[1::2], strict=True):
        assert first.sample == second.sample
        assert {k: v for k, v in first.values.items() if k.startswith("plant.")} == {
            k: v for k, v in second.values.items() if k.startswith("plant.")
        }
    assert runs[0].values["instances.motor.fmu"] == "MotorControl"
    assert runs[1].values["instances.motor.fmu"] == "PIMotorControl"
    assert runs[1].notes  # its motor.ka is not set
    mass = [r.values["plant.mass_platform"] for r in runs]
    assert min(mass) >= 0.7 * 22.0 and max(mass) <= 1.3 * 22.0  # +-30 % on the FMU's 22 kg
    inertia = [r.values["plant.inertia_front"] for r in runs]
    assert min(inertia) >= 0.005 and max(inertia) <= 3 * 0.005


# --- running locally -------------------------------------------------------------------------


def test_local_sweep_writes_the_table_plots_and_results_of_chosen_runs(tmp_path, built_fmus):
    sweep_file = write(
        tmp_path / "k.toml",
        f"""\
        base = "{FIG4}"
        [scenario]
        stop_time = 1.0
        [grid]
        "path.k" = [0.5, 2.0]
        "plant.mass_platform" = {{ values = [0.7, 1.3], relative = true }}
        [output]
        keep_results = [1]
        keep_worst = {{ metric = "final_cross_track", count = 1 }}
        """,
    )
    out = tmp_path / "out"
    proc = cli("sweep", str(sweep_file), "--out", str(out), "--workers", "2")
    assert proc.returncode == 0, proc.stderr
    assert "4 runs: 4 ok" in proc.stdout
    rows = table(out / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert list(rows[0])[:5] == ["run", "run_id", "status", "path.k", "plant.mass_platform"]
    assert set(COLUMNS) <= set(rows[0])  # the metrics of `wmr-cosim compare`
    assert float(rows[1]["plant.mass_platform"]) == 1.3 * 22.0
    # rows: k = 0.5 with both masses, then k = 2; a faster path loop (k = 2 1/s) leaves a
    # smaller cross-track error after 1 s, whatever the mass
    final = [float(r["final_cross_track"]) for r in rows]
    assert final[2] < final[0] and final[3] < final[1]
    # the full results of run 1 and of the worst run by final_cross_track, nothing else
    worst = max(rows, key=lambda r: float(r["final_cross_track"]))
    kept = sorted(p.name for p in (out / "results").iterdir())
    expected = {f"0001_{rows[1]['run_id']}.csv", f"{int(worst['run']):04d}_{worst['run_id']}.csv"}
    assert set(kept) == expected
    # the metrics in the table are those of the kept results, and of a plain `wmr-cosim run`
    kept_run = Result.from_csv(out / "results" / f"0001_{rows[1]['run_id']}.csv")
    metrics = path_metrics(kept_run)
    for name in METRICS:
        assert float(rows[1][name]) == pytest.approx(metrics[name], rel=1e-12, nan_ok=True)
    single = tmp_path / "single"
    proc = cli(
        "run", str(FIG4), "--out", str(single), "-q", "--no-plot",
        "--set", "path.k=0.5", "--set", f"plant.mass_platform={1.3 * 22.0!r}",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    direct = Result.from_csv(single / "results.csv")
    # the single run goes on to 20 s: compare the first second, sample for sample
    n = len(kept_run)
    np.testing.assert_array_equal(direct.data[:n].tolist(), kept_run.data.tolist())
    assert (out / "histograms.png").stat().st_size > 10_000
    assert (out / "vs_path.k.png").is_file() and (out / "vs_plant.mass_platform.png").is_file()
    summary = json.loads((out / "sweep.json").read_text())
    assert summary["counts"]["ok"] == 4 and summary["units"]["rms_cross_track"] == "m"


def test_failed_runs_are_recorded_and_the_others_go_on(tmp_path, fault_fmu):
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
    started = time.monotonic()
    outcome = run_sweep(sweep_file, out, workers=2, progress=False, plots=False)
    assert time.monotonic() - started < 60
    rows = table(out / "sweep.csv")
    status = [r["status"] for r in rows]
    assert status == ["ok", "crashed", "timeout", "error", "error"]
    assert outcome.counts == {"ok": 1, "error": 2, "timeout": 1, "crashed": 1}
    assert float(rows[0]["t_end"]) == pytest.approx(0.2)
    assert "exited with status 3" in rows[1]["error"]
    assert "timeout of 2 s" in rows[2]["error"] and "do_step" in rows[2]["error"]
    assert float(rows[2]["wall_time"]) >= 2.0
    assert "fmi2DoStep" in rows[3]["error"] and "fault at t=0.05" in rows[3]["error"]
    assert float(rows[3]["t_end"]) == pytest.approx(0.05)  # the rows computed before
    assert "fmi2ExitInitializationMode" in rows[4]["error"]

    # run again: everything is done, nothing runs
    n_lines = len(records(out))
    again = run_sweep(sweep_file, out, workers=2, progress=False, plots=False)
    assert again.skipped == 5 and len(records(out)) == n_lines
    # --retry-failed runs the failed ones again, and only them
    retried = run_sweep(
        sweep_file, out, workers=2, progress=False, plots=False, retry_failed=True, timeout=1.0
    )
    assert retried.skipped == 1 and len(records(out)) == n_lines + 4
    assert "timeout of 1 s" in retried.records[2]["error"]


def test_a_value_the_variable_cannot_take_fails_the_sweep_when_planned(tmp_path, fault_fmu):
    # issue 18: 0.5 for an Integer used to become one failed run per such value, exit 0
    base = write_fault_base(tmp_path, fault_fmu)
    sweep_file = write(
        tmp_path / "bad.toml", f'base = "{base.name}"\n[grid]\n"f.fault" = [0, 0.5]\n'
    )
    with pytest.raises(ScenarioError, match=r"0\.5 cannot be set on f\.fault, an Integer"):
        run_sweep(sweep_file, tmp_path / "out", workers=1, progress=False, plots=False)


def test_a_timeout_ends_what_a_forking_fmu_started(tmp_path, fault_fmu):
    # before: the run took the grandchild's lifetime (unbounded: this one never exits)
    base = write_fault_base(tmp_path, fault_fmu)
    sweep_file = write(
        tmp_path / "fork.toml",
        f'base = "{base.name}"\n[sweep]\ntimeout = 2.0\n[grid]\n"f.fault" = [5]\n',
    )
    forked = tmp_path / "forked.pid"
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_cosim.cli", "sweep", str(sweep_file), "--out",
         str(tmp_path / "out"), "--workers", "1", "-q", "--no-plot"],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "WMR_TEST_FORKED": str(forked)},
    )  # fmt: skip
    try:
        _, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    grandchild = int(forked.read_text())
    try:
        state = Path(f"/proc/{grandchild}/stat").read_text().split(")")[-1].split()[0]
    except FileNotFoundError:
        state = "gone"
    ours = state != "gone" and b"sweep.servers" in Path(f"/proc/{grandchild}/cmdline").read_bytes()
    if state not in ("gone", "Z") and ours:  # the test failed: do not leave it running
        os.kill(grandchild, signal.SIGKILL)
    assert proc.returncode == 0, err
    assert [r["status"] for r in table(tmp_path / "out" / "sweep.csv")] == ["timeout"]
    assert state in ("gone", "Z")  # killed with its process group (a zombie until reaped)


def test_a_changed_sweep_runs_only_what_is_new(tmp_path, fault_fmu):
    base = write_fault_base(tmp_path, fault_fmu)
    text = f'base = "{base}"\n[grid]\n"f.fault_time" = [1, 2]\n'
    out = tmp_path / "out"
    first = run_sweep(write(tmp_path / "s.toml", text), out, progress=False, plots=False)
    assert first.counts["ok"] == 2 and first.skipped == 0
    more = run_sweep(
        write(tmp_path / "s.toml", text.replace("[1, 2]", "[3, 1, 2]")),
        out,
        progress=False,
        plots=False,
    )
    assert more.skipped == 2 and more.counts["ok"] == 3 and len(records(out)) == 3
    assert [r["f.fault_time"] for r in table(out / "sweep.csv")] == ["3", "1", "2"]


def wait_for_fifo_writer(path: str, proc: subprocess.Popen, limit: float = 300.0) -> None:
    """Block until a writer opens (and closes) the FIFO ``path``; fail if ``proc`` dies first.

    The open blocks in a helper thread; ``limit`` only turns a bug into a failure instead of a
    hang (it is not a synchronisation: the FMU decides when it opens the FIFO).
    """
    import threading

    opened = threading.Event()

    def read() -> None:
        with open(path) as fh:
            fh.read()
        opened.set()

    threading.Thread(target=read, daemon=True).start()
    waited = 0.0
    while not opened.wait(0.5):
        waited += 0.5
        assert proc.poll() is None, proc.communicate()[1]
        assert waited < limit, "the gated run never started"


def test_interrupted_sweep_keeps_finished_runs_and_goes_on(tmp_path, fault_fmu):
    # Deterministic on a loaded machine: run 0 finishes, run 1 blocks on a FIFO this test
    # never opens, so the signal always lands mid-sweep (it once landed after the end).
    base = write_fault_base(tmp_path, fault_fmu)
    sweep_file = write(
        tmp_path / "gated.toml",
        f"""\
        base = "{base}"
        [grid]
        "f.fault_time" = [1, 2, 3, 4, 5, 6, 7, 8]
        """,
    )
    out = tmp_path / "out"
    gate = tmp_path / "gate"
    os.mkfifo(gate)
    os.mkfifo(f"{gate}.ready")
    proc = subprocess.Popen(
        [sys.executable, "-m", "wmr_cosim.cli", "sweep", str(sweep_file), "--out", str(out),
         "--workers", "1", "-q", "--no-plot"],
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "WMR_TEST_GATE": str(gate)},
    )  # fmt: skip
    wait_for_fifo_writer(f"{gate}.ready", proc)  # run 1 is under way, run 0 recorded
    proc.send_signal(signal.SIGINT)  # as Ctrl-C does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    first = records(out)
    assert len(first) == 1
    assert {r["status"] for r in first} == {"ok"}  # the run cut short is not recorded
    assert len(table(out / "sweep.csv")) == len(first)

    proc2 = cli("sweep", str(sweep_file), "--out", str(out), "--workers", "2", "--no-plot")
    assert proc2.returncode == 0, proc2.stderr
    assert f"{len(first)} done before" in proc2.stdout
    rows = table(out / "sweep.csv")
    assert [r["status"] for r in rows] == ["ok"] * 8
    final = records(out)
    assert len(final) == 8 and len({r["run_id"] for r in final}) == 8
    assert final[: len(first)] == first  # finished runs are not redone


def test_fmu_swap_variation_runs_both_controllers(tmp_path, built_fmus):
    from wmr_cosim.scenario import COMPONENT_NAMES

    if "PIMotorControl" not in COMPONENT_NAMES:
        pytest.skip("no PIMotorControl component in this checkout")
    text = f"""\
        base = "{FIG4}"
        [scenario]
        stop_time = 0.5
        [grid]
        "instances.motor.fmu" = [
            "MotorControl",
            "PIMotorControl",
            {{ fmu = "PIMotorControl", label = "PI slow", parameters = {{ kv = 10.0 }} }},
        ]
        """
    lines = []
    outcome = run_sweep(
        write(tmp_path / "s.toml", text), tmp_path / "out", progress=False, echo=lines.append
    )
    rows = table(tmp_path / "out" / "sweep.csv")
    assert [r["instances.motor.fmu"] for r in rows] == ["MotorControl", "PIMotorControl", "PI slow"]
    assert outcome.counts["ok"] == 3
    assert len({r["rms_steering_command"] for r in rows}) == 3
    # as `wmr-cosim compare` does: the base's motor.ka is not set on PIMotorControl, said once
    assert [line for line in lines if "has no ka" in line] == [
        "note: motor (PIMotorControl) has no ka: the base scenario's values are not set for it",
        "note: motor (PI slow) has no ka: the base scenario's values are not set for it",
    ]
    assert json.loads((tmp_path / "out" / "sweep.json").read_text())["notes"]
    assert (tmp_path / "out" / "vs_instances.motor.fmu.png").is_file()
    # a parameter the chosen FMU does not have fails the sweep before running
    bad = text.replace("kv = 10.0", "no_such_gain = 1.0")
    with pytest.raises(ScenarioError) as info:
        plan_runs(load_sweep(write(tmp_path / "t.toml", bad)))
    assert "PI slow" in str(info.value) and "no_such_gain" in str(info.value)
