"""Other importers run our FMUs: fmpy's simulate_ssp, libcosim (libcosimpy), and a C program.

Each runs the exported Fig. 4 system (3 s) and is compared with our master at the same step.
What agrees how well, and why:

fmpy ``simulate_ssp`` (Jacobi, all FMUs at one step)
    Its loop is our Jacobi loop, except that every connector starts at 0.0 and the first step
    uses those zeros instead of the outputs at t0 (our master propagates the initial outputs
    first). MotorControl latches Omega(0) at its first step, so it latches 0 instead of
    2.78 rad/s and starts with a saturated transient: the robot starts about one step late.
    Measured: |dx| 1.7e-4 m (= v h), |dy| 4.0e-5 m, |dtheta| 3.4e-4 rad, |dalpha| 1.3e-3 rad,
    |dv| 5.4e-3 m/s at 9 ms (1e-10 at 3 s); the bounds below are about twice these. With the
    initial outputs propagated into fmpy's connectors before its first step (a test-only
    patch), fmpy's loop gives our Jacobi numbers bit for bit.
libcosim (fixed-step, Jacobi-like, from the SSP with its OSP step annotations)
    libcosim propagates initial values in initialization mode, where our plant still reports
    its default state (it applies x0 ... v0 when initialization ends): for the first step the
    motor control gets alpha_ref computed from the pose (0, 0, 0) instead of the real one.
    Measured single-rate: |dy| 4.9e-5 m, |dtheta| 2.7e-4 rad, |dalpha| 8.8e-4 rad. From a
    start where the default state is the real one (robot at rest at the origin) the numbers
    agree to 4e-13 (V, on u_drive; 1e-16 on the states): libcosim passes the step size as
    t_n+1 - t_n computed from nanosecond time points, which is 0.001 only to a few ulps.
    Multi-rate (path at 10 ms) libcosim makes a slow instance's outputs visible at the end of
    its step, our master right after the doStep call: a 10 ms difference in the path loop
    (measured |dy| 3.4e-4 m, |dtheta| 2.6e-3 rad).
Ecos (ecospy, fixed step, Jacobi, every FMU at the simulation's one step size)
    Reads the SSP's bindings through one named parameter set (the export names every
    component's set alike) and, after initialization, passes the initial outputs on before
    the first step, as our master does: single-rate Jacobi from the Fig. 4 start gives our
    plant states bit for bit. It reads a feedthrough output after setting the new inputs, our
    master before: the path controller's outputs are ours one row later, exactly. It does not
    read the OSP StepSizeHint (0.7.2), so the default export runs the path controller at 1 ms
    instead of 10 ms; against `wmr-cosim run` (Gauss-Seidel, path at 10 ms) the difference is
    that of the path loop's sample and hold, a delay of about T/2 + h = 6 ms: bounded by
    6 ms times the largest rate of each state (measured |dy| 1.7e-4 m, |dtheta| 6.0e-4 rad,
    |dalpha| 6.1e-4 rad over 20 s against bounds 2.6e-4 m, 1.8e-3 rad, 5.3e-3 rad).
the C host (tests/c_host/cosim_host.c, our master's calls in our master's order)
    bit-identical results, plant alone and closed loop, asserted exactly.
"""

from __future__ import annotations

import math
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import replace
from pathlib import Path

import fmpy
import numpy as np
import pytest

from wmr_components.path_controller import model as path_model
from wmr_cosim.build import hostenv
from wmr_cosim.cli import main as cli_main
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Constant
from wmr_cosim.scenario import InstanceConfig, Scenario, load_scenario
from wmr_cosim.scenario.importer_recipes import fmpy_parameter_set, write_host_config
from wmr_cosim.scenario.ssp import PARAMETER_SET_NAME, export_ssp, load_ssp

REPO = Path(__file__).resolve().parent.parent
FIG4 = REPO / "scenarios" / "paper_fig4.toml"
STOP = 3.0  # s
H = 1e-3  # s
STATES = ["plant.x", "plant.y", "plant.theta", "plant.alpha", "plant.v"]
RECORD = [*STATES, "motor.u_drive", "motor.u_steer", "path.alpha_ref", "path.e_y"]

# bounds |importer - our master| for the Fig. 4 start (see the module docstring for why)
FMPY_TOL = {"plant.x": 3e-4, "plant.y": 1e-4, "plant.theta": 1e-3, "plant.alpha": 3e-3,
            "plant.v": 1e-2}  # fmt: skip
LIBCOSIM_TOL = {"plant.x": 2e-5, "plant.y": 1e-4, "plant.theta": 6e-4, "plant.alpha": 2e-3,
                "plant.v": 1e-5}  # fmt: skip
LIBCOSIM_MULTIRATE_TOL = {"plant.y": 1e-3, "plant.theta": 6e-3, "plant.alpha": 2e-2}
EXACT_TOL = 1e-9  # the same algorithm from a consistent start (measured 4e-13)


def fig4(single_rate: bool = True, **changes) -> Scenario:
    """Fig. 4 for 3 s, Jacobi, recorded every step; all instances at 1 ms if ``single_rate``."""
    scenario = load_scenario(FIG4)
    instances = scenario.instances
    if single_rate:
        instances = {k: replace(v, step_multiple=1) for k, v in instances.items()}
    return replace(
        scenario,
        stop_time=STOP,
        algorithm="jacobi",
        record_interval=None,
        record=list(RECORD),
        instances=instances,
        **changes,
    )


def at_rest(scenario: Scenario) -> Scenario:
    """The same system started at rest at the origin (the plant's default state)."""
    plant = replace(scenario.instances["plant"], parameters={})
    return replace(scenario, instances={**scenario.instances, "plant": plant})


def ours(scenario_or_ssp: Scenario | Path) -> Result:
    """Our master's run of a scenario, or of an SSP re-imported (Jacobi, RECORD)."""
    scenario = scenario_or_ssp
    if isinstance(scenario_or_ssp, Path):
        scenario = replace(load_ssp(scenario_or_ssp), record=list(RECORD))
    with scenario.cosimulation() as sim:
        return sim.run()


@pytest.fixture(scope="module")
def exports(tmp_path_factory, built_fmus) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("importers")
    return {
        "fig4": export_ssp(fig4(), folder / "fig4_1ms.ssp"),
        "rest": export_ssp(at_rest(fig4()), folder / "rest_1ms.ssp"),
        "multirate": export_ssp(fig4(single_rate=False), folder / "fig4_multirate.ssp"),
    }


def max_diff(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    return float(np.max(np.abs(np.asarray(a[:n], float) - np.asarray(b[:n], float))))


# --- fmpy.ssp.simulate_ssp ----------------------------------------------------------------------


def run_fmpy(ssp: Path) -> np.ndarray:
    from fmpy.ssp.simulation import simulate_ssp

    rows = simulate_ssp(
        str(ssp), stop_time=STOP, step_size=H, parameter_set=fmpy_parameter_set(ssp)
    )
    # fmpy labels the values after the step from t_k with t_k, and its `time += step` can add
    # a step at the end: row k is our row k + 1
    n = round(STOP / H)
    assert n <= len(rows) <= n + 1
    return rows[:n]


def test_fmpy_simulate_ssp_runs_the_exported_fig4_system(exports):
    theirs = run_fmpy(exports["fig4"])
    reference = ours(exports["fig4"])
    assert np.allclose(theirs["time"], reference.time[:-1], atol=1e-9)
    for name, tol in FMPY_TOL.items():
        assert max_diff(theirs[name], reference[name][1:]) < tol, name
    # the start-up difference fades: at the end the cross-track errors agree to 0.1 % of e_y0
    assert abs(theirs["path.e_y"][-1] - reference["path.e_y"][-1]) < 5e-5


def test_fmpy_loop_is_our_jacobi_once_its_connectors_start_from_t0(exports, monkeypatch):
    """The difference above is only fmpy's zero start: patch it away, and all bits agree."""
    import fmpy.ssp.simulation as fs

    components, connections = [], []
    original_instantiate, original_step = fs.instantiate_fmu, fs.do_step
    original_connections = fs.get_connections

    def instantiate(component, *args, **kwargs):
        original_instantiate(component, *args, **kwargs)
        components.append(component)

    def get_connections(system, *args, **kwargs):
        found = original_connections(system, *args, **kwargs)
        connections.extend(found)
        return found

    def propagate():  # what our master does at t0: outputs to inputs until the chain settles
        for _ in components:
            for c in components:
                for connector in c.connectors:
                    if connector.kind == "input":
                        fs.set_value(c, connector.name, connector.value)
                for connector in c.connectors:
                    if connector.kind == "output":
                        connector.value = fs.get_value(c, connector.name)
            for start, end in connections:
                end.value = start.value

    def do_step(component, time, step_size):
        if not getattr(do_step, "started", False):
            do_step.started = True
            propagate()
        original_step(component, time, step_size)

    monkeypatch.setattr(fs, "instantiate_fmu", instantiate)
    monkeypatch.setattr(fs, "get_connections", get_connections)
    monkeypatch.setattr(fs, "do_step", do_step)
    theirs = run_fmpy(exports["fig4"])
    reference = ours(exports["fig4"])
    for name in RECORD:
        assert max_diff(theirs[name], reference[name][1:]) == 0.0, name


# --- libcosim ------------------------------------------------------------------------------------


def run_libcosim(ssp: Path, names: list[str]) -> dict[str, np.ndarray]:
    """Step libcosim's execution of the SSP and read ``names`` after every base step."""
    pytest.importorskip("libcosimpy", reason="libcosimpy (test extra) is not installed")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    scenario = load_ssp(ssp)
    execution = CosimExecution.from_ssp_file(str(ssp))  # base step from the OSP annotation
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    refs, variables = {}, {}
    for name in names:
        inst, var = name.split(".", 1)
        if inst not in variables:
            md = fmpy.read_model_description(scenario.instances[inst].fmu)
            variables[inst] = {v.name: v.valueReference for v in md.modelVariables}
        refs[name] = (execution.slave_index_from_instance_name(inst), variables[inst][var])
    n = round(STOP / H)
    out = {name: np.empty(n) for name in names}
    for k in range(n):
        assert execution.step()
        for name, (index, vr) in refs.items():
            out[name][k] = observer.last_real_values(index, [vr])[0]
    return out


def test_libcosim_runs_the_exported_fig4_system(exports):
    theirs = run_libcosim(exports["fig4"], RECORD)
    reference = ours(exports["fig4"])
    for name, tol in LIBCOSIM_TOL.items():
        assert max_diff(theirs[name], reference[name][1:]) < tol, name


def test_libcosim_is_our_jacobi_from_a_consistent_start(exports):
    theirs = run_libcosim(exports["rest"], RECORD)
    reference = ours(exports["rest"])
    assert reference["plant.v"][-1] > 0.1  # it drives: v_ref = 0.167 m/s from the path controller
    for name in RECORD:
        assert max_diff(theirs[name], reference[name][1:]) < EXACT_TOL, name


def test_libcosim_runs_the_path_controller_at_its_own_step(exports):
    theirs = run_libcosim(exports["multirate"], RECORD)
    reference = ours(exports["multirate"])
    # the path controller steps every 10 ms (StepSizeHint): its outputs change only after
    # base steps 10, 20, ... (row k holds the values after base step k + 1)
    changed_after = np.nonzero(np.diff(theirs["path.e_y"]))[0] + 2
    assert len(changed_after) > 100 and np.all(changed_after % 10 == 0)
    for name, tol in LIBCOSIM_MULTIRATE_TOL.items():
        assert max_diff(theirs[name], reference[name][1:]) < tol, name


# --- Ecos (ecospy) -------------------------------------------------------------------------------


def ecos_name(name: str) -> str:
    """Ecos names variables ``instance::variable``."""
    inst, var = name.split(".", 1)
    return f"{inst}::{var}"


def run_ecos(ecospy, ssp: Path, names: list[str], steps: int, every: int = 1):
    """Ecos's run of an SSP: the values of ``names`` after init (row 0) and after every
    ``every`` steps of H, up to ``steps`` steps."""
    with ecospy.EcosSimulation(ssp_path=str(ssp), step_size=H) as sim:
        assert sim.init(parameter_set=PARAMETER_SET_NAME)
        rows = [[sim.get_real(ecos_name(n)) for n in names]]
        for _ in range(steps // every):
            sim.step(every)  # a count of steps: its step_until compares a float sum of steps
            rows.append([sim.get_real(ecos_name(n)) for n in names])
        sim.terminate()
    table = np.array(rows)
    return {n: table[:, j] for j, n in enumerate(names)}


def test_ecos_applies_the_one_parameter_set_to_every_instance(tmp_path, ecospy, built_fmus):
    base = fig4()
    changes = {"motor": {"kv": 25.0}, "path": {"k": 1.25, "v_cruise": 0.15}}
    instances = {
        name: replace(inst, parameters={**inst.parameters, **changes.get(name, {})})
        for name, inst in base.instances.items()
    }
    scenario = replace(base, instances=instances)
    ssp = export_ssp(scenario, tmp_path / "fig4_changed.ssp")
    with ecospy.EcosSimulation(ssp_path=str(ssp), step_size=H) as sim:
        assert sim.init(parameter_set=PARAMETER_SET_NAME)
        for name, inst in scenario.instances.items():
            md = fmpy.read_model_description(str(built_fmus[inst.fmu]))
            starts = {v.name: v.start for v in md.modelVariables if v.type == "Real"}
            # the check means something: every instance has a value unlike its FMU's default
            assert any(float(starts[p]) != value for p, value in inst.parameters.items()), name
            for p, value in inst.parameters.items():
                assert sim.get_real(f"{name}::{p}") == value, f"{name}.{p}"
        # and the robot starts where the scenario says, not at the origin
        plant = scenario.instances["plant"].parameters
        assert sim.get_real("plant::y") == plant["y0"]
        assert sim.get_real("plant::theta") == plant["theta0"]
        assert sim.get_real("plant::v") == plant["v0"]
        sim.terminate()


def test_ecos_runs_fig4_as_our_jacobi_does(exports, ecospy):
    n = round(STOP / H)
    theirs = run_ecos(ecospy, exports["fig4"], RECORD, n)
    reference = ours(exports["fig4"])
    for name in STATES:  # row k: after k steps, in both
        assert max_diff(theirs[name], reference[name]) < EXACT_TOL, name  # measured: 0
    # Ecos reads the path controller's (feedthrough) outputs after setting the new inputs,
    # our master before: the same values, one row later
    for name in ("path.e_y", "path.alpha_ref"):
        assert max_diff(theirs[name][1:-1], reference[name][2:]) < EXACT_TOL, name


def test_ecos_gives_the_fig4_result_of_wmr_cosim_run(tmp_path, ecospy, built_fmus, capsys):
    """The default export of Fig. 4 (20 s) in Ecos against `wmr-cosim run` of the scenario."""
    assert cli_main(["run", str(FIG4), "--out", str(tmp_path / "run"), "--no-plot", "-q"]) == 0
    capsys.readouterr()
    reference = Result.from_csv(tmp_path / "run" / "results.csv")  # every 10 ms
    scenario = load_scenario(FIG4)
    ssp = export_ssp(scenario, tmp_path / "fig4.ssp")
    every = round(scenario.record_interval / H)
    steps = round((scenario.stop_time - scenario.start_time) / H)
    theirs = run_ecos(ecospy, ssp, STATES + ["path.e_y"], steps, every)
    assert len(theirs["plant.x"]) == len(reference) == 2001
    # it starts where the scenario says
    start = scenario.instances["plant"].parameters
    assert (theirs["plant.x"][0], theirs["plant.y"][0]) == (0.0, start["y0"])
    assert (theirs["plant.theta"][0], theirs["plant.v"][0]) == (start["theta0"], start["v0"])
    # the path loop at 1 ms (Ecos) instead of a 10 ms sample and hold (ours) acts as a delay
    # of about T/2 + h: each state differs by at most that delay times its largest rate
    delay = 0.5 * 10 * H + H
    rates = {
        "plant.y": np.max(np.abs(reference["path.e_y_dot"])),
        "plant.theta": np.max(np.abs(reference["plant.yaw_rate"])),
        "plant.alpha": np.max(np.abs(reference["plant.alpha_dot"])),
    }
    for name, rate in rates.items():
        assert max_diff(theirs[name], reference[name]) < delay * rate, name
    # along track and speed: the loops agree to 0.01 % of the distance and of v (measured
    # 1.8e-5 m and 8.5e-5 m/s, the Jacobi start of the speed loop)
    assert max_diff(theirs["plant.x"], reference["plant.x"]) < 1e-4 * reference["plant.x"][-1]
    assert max_diff(theirs["plant.v"], reference["plant.v"]) < 1e-3 * start["v0"]
    # and it is Fig. 4: eq. (12)'s triple-pole return to the line, within the acceptance bounds
    # of tests/test_paper_scenarios.py (measured 0.77 mm from eq. (12))
    k = scenario.instances["path"].parameters["k"]
    e_y_dot0 = start["v0"] * math.sin(start["theta0"])
    eq12 = np.array(
        [path_model.triple_pole_solution(t, k, start["y0"], e_y_dot0) for t in reference.time]
    )
    assert np.max(np.abs(theirs["path.e_y"] - eq12)) < 5e-3
    assert abs(theirs["path.e_y"][-1]) < 1e-3
    assert 0.074 < np.max(theirs["path.e_y"]) < 0.082


def proxy_ssp(ssp: Path, folder: Path) -> Path:
    """The SSP unpacked, each FMU run by Ecos in its own proxyfmu process."""
    with zipfile.ZipFile(ssp) as zf:
        zf.extractall(folder)
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text(encoding="utf-8")
    ssd.write_text(
        text.replace('source="resources/', 'source="proxyfmu://localhost?file=resources/'),
        encoding="utf-8",
    )
    return folder


def test_ecos_runs_our_fmus_in_proxy_processes_with_the_host_env(
    tmp_path, ecospy, exports, monkeypatch
):
    """proxyfmu is a C++ program: our FMUs need there what any non-Python host needs."""
    # ecospy 0.7.2's wheel installs proxyfmu without the execute permission: use a copy
    shipped = Path(ecospy.__file__).parent / "binaries" / "proxyfmu"
    (tmp_path / "bin").mkdir()
    proxyfmu = shutil.copy(shipped, tmp_path / "bin" / "proxyfmu")
    os.chmod(proxyfmu, os.stat(proxyfmu).st_mode | stat.S_IXUSR)
    monkeypatch.setenv("PATH", f"{tmp_path / 'bin'}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.chdir(tmp_path)  # each proxyfmu writes logs/INSTANCE.txt in the working folder
    folder = proxy_ssp(exports["fig4"], tmp_path / "proxied")
    sockets = Path(tempfile.gettempdir())
    before = set(sockets.glob("*_*-*-*-*-*"))  # proxyfmu leaves /tmp/INSTANCE_UUID behind
    steps = 500
    try:
        # without the host-env settings the child cannot load the FMU. Checked in a fresh
        # process: after a proxy that failed to start, Ecos 0.7.2 aborts the next proxy start
        # in the same process ("std::future_error: Promise already satisfied", measured)
        attempt = (
            "import os, sys, ecospy\n"
            "try:\n"
            "    ecospy.EcosSimulation(ssp_path=sys.argv[1], step_size=1e-3)\n"
            "except Exception as exc:\n"
            "    print(exc, flush=True)\n"
            "    os._exit(3)\n"
            "os._exit(0)\n"
        )
        done = subprocess.run(
            [sys.executable, "-c", attempt, str(folder)],
            env=clean_environment(),
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
        said = done.stdout + done.stderr
        # the child exits with status 1; Ecos then raises (our exit status 3) or, sometimes,
        # aborts the process itself ("std::future_error: Promise already satisfied")
        assert done.returncode != 0, said
        assert "returned with status 1. Unable to bind" in said, said
        assert done.returncode == 3 or "std::future_error" in said, said
        for name, value in hostenv.host_environment("Linux").as_dict().items():
            monkeypatch.setenv(name, value)
        theirs = run_ecos(ecospy, folder, STATES, steps)
    finally:
        for left in set(sockets.glob("*_*-*-*-*-*")) - before:
            if left.name.split("_")[0] in ("plant", "motor", "path"):
                shutil.rmtree(left, ignore_errors=True) if left.is_dir() else left.unlink()
    assert (tmp_path / "logs" / "plant.txt").is_file()  # proxyfmu's log, in the working folder
    in_process = run_ecos(ecospy, exports["fig4"], STATES, steps)
    assert theirs["plant.x"][-1] > 0.08  # it drove 0.5 s
    for name in STATES:
        assert np.array_equal(theirs[name], in_process[name]), name


# --- a C host ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def host_env_lines() -> str:
    """What `wmr-cosim host-env` prints: the lines a user runs before starting a C host."""
    done = subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", "host-env"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def clean_environment() -> dict[str, str]:
    return {
        k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH")
    }


def run_c_host(exe: Path, config: Path, env_lines: str, out: Path) -> Result:
    script = env_lines + '\nexec "$0" "$@"\n'
    done = subprocess.run(
        ["/bin/sh", "-c", script, str(exe), str(config), str(out)],
        env=clean_environment(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return Result.from_csv(out)


def assert_identical(theirs: Result, reference: Result) -> None:
    assert theirs.names == reference.names
    assert len(theirs) == len(reference)
    for name in theirs.names:
        assert np.array_equal(theirs[name], reference[name]), name


def test_c_host_runs_the_plant_under_constant_voltages(tmp_path, c_host, host_env_lines):
    base = load_scenario(FIG4)
    scenario = replace(
        base,
        stop_time=1.0,
        record_interval=0.01,
        instances={
            "plant": InstanceConfig(
                "plant", "TricyclePlant", 1, {"v0": 0.1}, unconnected_inputs=["load_force"]
            )
        },
        connections=[],
        sources={"plant.u_drive": Constant(6.0), "plant.u_steer": Constant(0.4)},
        plots=[],
    )
    config, names = write_host_config(scenario, tmp_path / "fmus")
    theirs = run_c_host(c_host, config, host_env_lines, tmp_path / "out.csv")
    reference = ours(replace(scenario, record=names))
    assert theirs["plant.x"][-1] > 0.1 and theirs["plant.alpha"][-1] > 0.03  # it moved
    assert_identical(theirs, reference)


def test_c_host_runs_the_fig4_closed_loop(tmp_path, c_host, host_env_lines):
    scenario = replace(load_scenario(FIG4), stop_time=STOP)  # Gauss-Seidel, path at 10 ms
    config, names = write_host_config(scenario, tmp_path / "fmus")
    theirs = run_c_host(c_host, config, host_env_lines, tmp_path / "out.csv")
    reference = ours(replace(scenario, record=names))
    assert_identical(theirs, reference)


def test_c_host_fails_without_the_environment(tmp_path, c_host):
    scenario = replace(fig4(), stop_time=0.01)
    config, _ = write_host_config(scenario, tmp_path / "fmus")
    done = subprocess.run(
        [str(c_host), str(config), str(tmp_path / "out.csv")],
        env=clean_environment(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode != 0
    assert "undefined symbol" in done.stderr


# --- wmr-cosim host-env --------------------------------------------------------------------------


def test_host_env_names_what_exists():
    env = hostenv.host_environment("Linux")
    assert env.ok
    values = env.as_dict()
    assert Path(values["LD_PRELOAD"]).is_file()
    assert "libpython" in Path(values["LD_PRELOAD"]).name
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    assert (Path(values["PYTHONHOME"]) / "lib" / version / "os.py").is_file()
    assert any((Path(p) / "numpy").is_dir() for p in values["PYTHONPATH"].split(os.pathsep))


def test_host_env_cli_formats(capsys):
    assert cli_main(["host-env", "--system", "Linux"]) == 0
    out = capsys.readouterr().out
    assert [line.split("=")[0] for line in out.splitlines() if not line.startswith("#")] == [
        "export LD_PRELOAD",
        "export PYTHONHOME",
        "export PYTHONPATH",
    ]
    assert cli_main(["host-env", "--system", "Windows"]) == 0
    out = capsys.readouterr().out
    # this machine's paths mean nothing on Windows: Windows syntax and layout, a placeholder
    prefix = f"C:\\Python{sys.version_info.major}{sys.version_info.minor}"
    assert f'set "PATH={prefix};%PATH%"' in out
    assert f'set "PYTHONPATH={prefix}\\Lib\\site-packages"' in out
    settings = [line for line in out.splitlines() if line.startswith("set ")]
    assert "LD_PRELOAD" not in out and sys.base_prefix not in out
    assert all("/" not in line for line in settings)  # no path of this (Linux) machine
    assert cli_main(["host-env", "--system", "Windows", "--shell", "powershell"]) == 0
    assert "$env:PATH = " in capsys.readouterr().out
    assert cli_main(["host-env", "--json"]) == 0
    assert '"LD_PRELOAD"' in capsys.readouterr().out
    assert cli_main(["host-env", "--system", "Darwin"]) == 2
    said = capsys.readouterr()
    assert said.out == "" and "no macOS binary" in said.err  # plainly, and no settings
