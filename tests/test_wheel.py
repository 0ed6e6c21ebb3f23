"""``pip install .`` (not editable): the package from a wheel in a fresh venv runs the defaults.

The wheel is built from a copy of the sources (pip's isolated build, its cache reused); it is
installed with ``--no-deps`` into a new venv that reaches the test venv's dependencies (numpy,
fmpy, pythonfmu, ...) through a ``.pth`` line, which adds that folder without running its
``.pth`` files, so the editable install of this checkout stays out of sight. HOME points at
a temporary folder: the FMUs must be built into ``~/.cache/wmr-cosim/fmus`` there.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_SKIP = {".git", ".venv", "fmus", "results", "out", "build", "dist", "tests", "bench", "docs"}


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    top = tmp_path_factory.mktemp("wheel")
    src = top / "src"
    shutil.copytree(
        ROOT,
        src,
        ignore=lambda folder, names: [
            n
            for n in names
            if (Path(folder) == ROOT and n in _SKIP)
            or n in ("__pycache__", ".pytest_cache")
            or n.endswith(".egg-info")
        ],
    )
    dist = top / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(src)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (wheel,) = dist.glob("wmr_cosim-*.whl")
    venv = top / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=600)
    python = venv / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    (Path(purelib) / "test_venv_dependencies.pth").write_text(
        sysconfig.get_paths()["purelib"] + "\n"
    )
    home = top / "home"
    work = top / "work"
    home.mkdir()
    work.mkdir()
    return {"venv": venv, "home": home, "work": work}


def run(installed: dict[str, Path], *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("WMR_COSIM_FMU_DIR", "PYTHONPATH")}
    env["HOME"] = str(installed["home"])
    return subprocess.run(
        [str(installed["venv"] / "bin" / args[0]), *args[1:]],
        capture_output=True,
        text=True,
        cwd=installed["work"],
        env=env,
        timeout=600,
    )


def test_installed_package_runs_the_default_scenario_with_fmus_in_the_cache(installed):
    where = run(installed, "python", "-c", "import wmr_cosim; print(wmr_cosim.__file__)")
    assert where.returncode == 0, where.stderr
    assert str(installed["venv"]) in where.stdout  # the wheel's copy, not this checkout
    proc = run(installed, "wmr-cosim", "run", "--no-plot", "--stop-time", "1", "-q")
    assert proc.returncode == 0, proc.stderr
    assert (installed["work"] / "results" / "paper_fig4" / "results.csv").is_file()
    cache = installed["home"] / ".cache" / "wmr-cosim" / "fmus"
    assert {"TricyclePlant.fmu", "MotorControl.fmu", "PathController.fmu"} <= {
        p.name for p in cache.glob("*.fmu")
    }
    info = run(installed, "python", "-m", "wmr_cosim", "info")
    assert info.returncode == 0, info.stderr
    assert info.stdout.startswith("scenario paper_fig4")
    sweep_file = run(
        installed,
        "python",
        "-c",
        "from wmr_cosim.scenario.bundled import scenarios_dir; d = scenarios_dir(); "
        "print((d / 'sweeps' / 'robustness.toml').is_file(), "
        "(d / 'waypoints_course.csv').is_file())",
    )
    assert sweep_file.stdout.split() == ["True", "True"], sweep_file.stderr
