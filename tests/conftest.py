"""Shared fixtures of the test suite."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

# --- built FMUs -------------------------------------------------------------------------


@pytest.fixture(scope="session")
def built_fmus() -> dict[str, Path]:
    """The component FMUs (FMI 2.0 edition), (re)built if their sources changed: model name ->
    path."""
    from wmr_cosim import build

    reports = build.build(log=None, editions=[build.PRIMARY_EDITION])
    return {r.model_name: Path(r.path) for r in reports}


@pytest.fixture(scope="session")
def built_fmus3() -> dict[str, Path]:
    """The FMI 3.0 edition of the component FMUs (pythonfmu3), (re)built if their sources
    changed: model name -> path."""
    from wmr_cosim import build

    reports = build.build(log=None, editions=[("python", "3.0")])
    return {r.model_name: Path(r.path) for r in reports}


@pytest.fixture(params=["python-fmi2", "python-fmi3", "native-fmi2", "native-fmi3"])
def edition_fmus(request: pytest.FixtureRequest) -> dict[str, Path]:
    """The component FMUs of each edition in turn (for tests cheap enough to run on all): the
    Python FMI 2.0 and 3.0 editions, and the native FMI 2.0 and 3.0 editions of the three
    paper components (skipped without a C compiler): model name -> path."""
    if request.param == "python-fmi2":
        return request.getfixturevalue("built_fmus")
    if request.param == "python-fmi3":
        return request.getfixturevalue("built_fmus3")
    from editions import native_fmu

    names = ("TricyclePlant", "MotorControl", "PathController")
    return _NativeFmus({name: native_fmu(name, request.param) for name in names})


class _NativeFmus(dict):
    """The native FMUs; asking for a component without a native edition skips the test."""

    def __missing__(self, name: str) -> Path:
        pytest.skip(f"{name} has no native edition")


# --- closed loop of the three slave classes in plain Python ------------------------------

PLANT_OUTPUTS = (
    "x",
    "y",
    "theta",
    "alpha",
    "v",
    "alpha_dot",
    "yaw_rate",
    "omega_drive",
    "omega_steer",
    "i_drive",
    "i_steer",
    "beta_1",
    "beta_2",
    "beta_3",
)
MOTOR_OUTPUTS = (
    "u_drive",
    "u_steer",
    "omega_steer_model",
    "omega_drive_model",
    "alpha_model",
    "omega_steer_target",
    "omega_drive_target",
)
PATH_OUTPUTS = ("alpha_ref", "v_ref", "e_x", "e_y", "e_theta", "e_y_dot")


def _set(slave: Any, name: str, value: float) -> None:
    """What fmi2SetReal does on a ComponentSlave: set the value, drop the output cache."""
    setattr(slave, name, value)
    slave._output_cache = None


def run_slave_loop(
    duration: float,
    h: float = 1e-3,
    plant: dict[str, float] | None = None,
    motor: dict[str, float] | None = None,
    path: dict[str, float] | None = None,
    commands: Callable[[float], dict[str, float]] | None = None,
    with_path: bool = True,
    edition: str = "python",
) -> dict[str, np.ndarray]:
    """Step TricyclePlant, MotorControl (and PathController) as plain Python objects.

    Order at each communication point t_k = k h (the order of the declared direct
    feedthrough; the plant has none): read the plant's outputs; set the path controller's
    inputs and read alpha_ref, v_ref; set the motor control's inputs (``commands(t_k)``
    overrides any of them, e.g. ``omega_steer_ref`` or ``alpha_ref`` without a path
    controller) and read the voltages; set the plant's voltages; ``do_step(t_k, h)`` on all.

    ``plant``/``motor``/``path`` are parameter values set before initialization. Returns the
    outputs of all slaves (and the motor inputs, prefixed ``in_``) at t_0 .. t_N as arrays,
    with the values seen at t_k (after get-after-set, before the step from t_k).

    ``edition``: which edition of the three components runs (``tests/editions.py``:
    "python", the slave classes the pythonfmu FMUs run, or "native-fmi2" / "native-fmi3").
    """
    from editions import make_slave

    slaves = {
        "plant": make_slave("TricyclePlant", edition, "plant"),
        "motor": make_slave("MotorControl", edition, "motor"),
    }
    if with_path:
        slaves["path"] = make_slave("PathController", edition, "path")
    for key, values in (("plant", plant), ("motor", motor), ("path", path)):
        for name, value in (values or {}).items():
            setattr(slaves[key], name, value)
    for slave in slaves.values():
        slave.exit_initialization_mode()
    p, m = slaves["plant"], slaves["motor"]
    pc = slaves.get("path")

    n_steps = int(round(duration / h))
    names = list(PLANT_OUTPUTS) + list(MOTOR_OUTPUTS)
    names += [f"in_{n}" for n in ("alpha_ref", "v_ref", "omega_steer_ref")]
    if pc is not None:
        names += list(PATH_OUTPUTS)
    rec = {n: np.empty(n_steps + 1) for n in names}
    rec["t"] = np.arange(n_steps + 1) * h
    for k in range(n_steps + 1):
        t = k * h
        plant_out = {n: p._output(n) for n in PLANT_OUTPUTS}
        motor_in = {
            "alpha": plant_out["alpha"],
            "omega_steer": plant_out["omega_steer"],
            "omega_drive": plant_out["omega_drive"],
        }
        if pc is not None:
            for n in ("x", "y", "theta", "v"):
                _set(pc, n, plant_out[n])
            path_out = {n: pc._output(n) for n in PATH_OUTPUTS}
            motor_in["alpha_ref"] = path_out["alpha_ref"]
            motor_in["v_ref"] = path_out["v_ref"]
            for n, value in path_out.items():
                rec[n][k] = value
        if commands is not None:
            motor_in.update(commands(t))
        for n, value in motor_in.items():
            _set(m, n, value)
        motor_out = {n: m._output(n) for n in MOTOR_OUTPUTS}
        _set(p, "u_drive", motor_out["u_drive"])
        _set(p, "u_steer", motor_out["u_steer"])
        for n, value in (*plant_out.items(), *motor_out.items()):
            rec[n][k] = value
        for n in ("alpha_ref", "v_ref", "omega_steer_ref"):
            rec[f"in_{n}"][k] = getattr(m, n)
        if k == n_steps:
            break
        for slave in slaves.values():
            slave.do_step(t, h)
    return rec


@pytest.fixture(scope="session")
def slave_loop() -> Callable[..., dict[str, np.ndarray]]:
    """``run_slave_loop`` (see there): the closed loop of the slave classes in plain Python."""
    return run_slave_loop


# --- small pythonfmu FMUs for the master's tests (tests/fmu_sources) ---------------------

HELPER_FMU_SOURCES = Path(__file__).parent / "fmu_sources"
# Extra modules bundled with a test FMU (script stem -> files in fmu_sources).
HELPER_FMU_PROJECT_FILES = {"tst_reexport": ["tstimpl_reexport.py"]}


@pytest.fixture(scope="session")
def helper_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The test FMUs of tests/fmu_sources built once per session: script stem -> .fmu path.

    Built in a child process: pythonfmu's builder imports each script and leaves its folder on
    sys.path, and a module imported here under the same name as an FMU's would shadow it.
    """
    import json
    import subprocess
    import sys

    dest = tmp_path_factory.mktemp("helper_fmus")
    jobs = []
    for script in sorted(HELPER_FMU_SOURCES.glob("tst_*.py")):
        extra = [str(HELPER_FMU_SOURCES / f) for f in HELPER_FMU_PROJECT_FILES.get(script.stem, [])]
        jobs.append([str(script), extra])
    code = (
        "import json, sys\n"
        "from pythonfmu.builder import FmuBuilder\n"
        "for script, extra in json.loads(sys.argv[2]):\n"
        "    print(FmuBuilder.build_FMU(script, dest=sys.argv[1], project_files=extra))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(dest), json.dumps(jobs)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    paths = [Path(line) for line in done.stdout.split()]
    return {Path(script).stem: path for (script, _), path in zip(jobs, paths, strict=True)}


# --- faulty FMUs that hang or crash the process (tests/fmu_sources/bad_*.py) -------------


@pytest.fixture(scope="session")
def bad_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The faulty test FMUs of tests/fmu_sources/bad_*.py: script stem -> .fmu path.

    Built in a child process like ``helper_fmus``. They hang or kill the process that runs
    them, so tests run them only through ``wmr_cosim.engine.isolate`` (a child process).
    """
    import subprocess
    import sys

    dest = tmp_path_factory.mktemp("bad_fmus")
    scripts = sorted(str(p) for p in HELPER_FMU_SOURCES.glob("bad_*.py"))
    code = (
        "import sys\n"
        "from pythonfmu.builder import FmuBuilder\n"
        "for script in sys.argv[2:]:\n"
        "    print(FmuBuilder.build_FMU(script, dest=sys.argv[1]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(dest), *scripts],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    paths = [Path(line) for line in done.stdout.split()]
    return {Path(s).stem: p for s, p in zip(scripts, paths, strict=True)}


# pythonfmu 0.7's FMU libraries run an unload hook at process exit, after Python has been
# finalized, which can abort a finished process with heap corruption. The test session
# loads many FMUs in-process, so once pytest has reported, it ends with its own exit status
# and skips that teardown (the same as wmr_cosim.end_process and the CLI do).
def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    session.config.stash[_EXIT_STATUS] = int(exitstatus)


def pytest_unconfigure(config: pytest.Config) -> None:
    status = config.stash.get(_EXIT_STATUS, None)
    if status is not None:
        import os
        import sys

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)


_EXIT_STATUS = pytest.StashKey[int]()


# --- FMUs in C, other builders' conventions (tests/fmu_sources/c_*/) ----------------------


def build_c_fmu(source_dir: Path, dest: Path) -> Path:
    """Compile ``source_dir/<id>.c`` with gcc and zip it with its modelDescription.xml.

    The FMU is ``dest/<id>.fmu`` with ``binaries/linux64/<id>.so`` (Linux x86-64 only; the
    caller skips elsewhere). Built against fmpy's copy of the FMI 2.0 headers.
    """
    import shutil
    import subprocess
    import zipfile

    import fmpy

    (source,) = source_dir.glob("*.c")
    model_id = source.stem
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed")
    work = dest / f"{model_id}_build"
    work.mkdir(parents=True, exist_ok=True)
    library = work / f"{model_id}.so"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [
            gcc,
            "-std=c99",
            "-O2",
            "-Wall",
            "-Werror",
            "-shared",
            "-fPIC",
            f"-I{include}",
            str(source),
            "-o",
            str(library),
        ],  # fmt: skip
        check=True,
        capture_output=True,
    )
    fmu = dest / f"{model_id}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(source_dir / "modelDescription.xml", "modelDescription.xml")
        zf.write(library, f"binaries/linux64/{model_id}.so")
        zf.write(source, f"sources/{source.name}")
    return fmu


@pytest.fixture(scope="session")
def stair_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/fmu_sources/c_stair: a C FMU that asks to terminate (like Reference-FMUs' Stair)
    and has Integer, Boolean, Enumeration and String variables."""
    import platform

    if platform.system() != "Linux" or platform.machine() != "x86_64":
        pytest.skip("the C test FMU is built for Linux x86-64 only")
    return build_c_fmu(HELPER_FMU_SOURCES / "c_stair", tmp_path_factory.mktemp("c_fmus"))


@pytest.fixture(scope="session")
def ecospy() -> Any:
    """The ``ecospy`` module (Ecos), or a skip that says why it cannot be used here.

    Its native library needs libtbb.so.12 (Debian/Ubuntu: the package ``libtbb12``); without
    it the import fails with an OSError, and the Ecos tests skip instead of failing.
    """
    try:
        import ecospy as module
    except ImportError:
        pytest.skip("ecospy (test extra) is not installed")
    except OSError as exc:
        pytest.skip(
            f"ecospy's native library cannot load here ({exc}); "
            "it needs libtbb.so.12 (Debian/Ubuntu: apt-get install libtbb12)"
        )
    module.EcosLib.set_log_level("warn")  # its default logs every instance it loads
    return module


@pytest.fixture(scope="session")
def c_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """tests/c_host/cosim_host.c compiled with gcc against fmpy's FMI 2.0 headers."""
    import shutil
    import subprocess

    import fmpy

    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc is not installed")
    exe = tmp_path_factory.mktemp("c_host") / "cosim_host"
    include = Path(fmpy.__file__).parent / "c-code"  # fmpy's copy of the FMI 2.0 headers
    source = Path(__file__).parent / "c_host" / "cosim_host.c"
    subprocess.run(
        [gcc, "-std=c99", "-O2", "-Wall", "-Werror", f"-I{include}", str(source), "-o",
         str(exe), "-ldl"],
        check=True,
    )  # fmt: skip
    return exe
