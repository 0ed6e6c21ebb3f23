"""Each FMU checks the Python it runs in at instantiation (issue 19).

The generated entry script of a component FMU (wmr_cosim.build.python_fmi2) refuses a Python
older than 3.10 or one without NumPy with one message, instead of failing later on a line of
the component's code. Checked in-process by running the generated check with the version or
NumPy taken away, and in a C host that loads the plant FMU with an older or bare Python of this
machine (pyenv's 3.9 and 3.10, which have no NumPy), when they are there.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from wmr_cosim.build.python_fmi2 import _host_python_check
from wmr_cosim.scenario import InstanceConfig, Scenario
from wmr_cosim.scenario.importer_recipes import write_host_config

NEED = "the FMU TricyclePlant needs Python >= 3.10 with numpy; found Python "


def test_the_check_refuses_an_old_python(monkeypatch):
    monkeypatch.setattr(sys, "version_info", (3, 9, 18, "final", 0))
    with pytest.raises(RuntimeError, match="needs Python >= 3.10 with numpy; found Python "):
        exec(_host_python_check("TricyclePlant"), {})


def test_the_check_refuses_a_python_without_numpy(monkeypatch):
    monkeypatch.setitem(sys.modules, "numpy", None)  # import numpy raises ImportError
    with pytest.raises(RuntimeError, match="without numpy"):
        exec(_host_python_check("TricyclePlant"), {})


def test_the_check_passes_here():
    namespace: dict = {}
    exec(_host_python_check("TricyclePlant"), namespace)
    assert "_numpy" in namespace


def _pyenv_python(version: str) -> tuple[Path, Path] | None:
    """(prefix, libpython) of pyenv's Python ``version`` (e.g. "3.9") if it is installed."""
    root = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    for prefix in sorted(root.glob(f"{version}.*")):
        lib = prefix / "lib" / f"libpython{version}.so.1.0"
        if lib.is_file():
            return prefix, lib
    return None


@pytest.mark.parametrize(("version", "says"), [("3.9", "3.9."), ("3.10", "3.10.")])
def test_a_c_host_with_an_unfit_python_gets_one_clear_line(
    version, says, c_host, built_fmus, tmp_path
):
    found = _pyenv_python(version)
    if found is None:
        pytest.skip(f"no shared Python {version} (pyenv) on this machine")
    prefix, lib = found
    probe = subprocess.run([str(prefix / "bin" / "python3"), "-c", "import numpy"],
                           capture_output=True)  # fmt: skip
    if probe.returncode == 0 and version != "3.9":
        pytest.skip(f"Python {version} here has NumPy: nothing to refuse")
    scenario = Scenario(
        path=None,
        name="plant_alone",
        description="",
        instances={
            "plant": InstanceConfig(
                "plant",
                "TricyclePlant",
                unconnected_inputs=["u_drive", "u_steer", "load_force"],  # alone, at rest
            )
        },
        connections=[],
        sources={},
        stop_time=0.01,
        base_step=0.001,
    )
    config, _names = write_host_config(scenario, tmp_path / "fmus")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(LD_PRELOAD=str(lib), PYTHONHOME=str(prefix))
    done = subprocess.run(
        [str(c_host), str(config), str(tmp_path / "out.csv")],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode != 0
    assert NEED + says in done.stderr, done.stderr[-2000:]
    if version == "3.10":
        assert "without numpy" in done.stderr
