"""``wmr-cosim finish-fmu``: a user's pythonfmu FMU made valid and explicit (issue 19)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import fmpy
import pytest
from fmpy.validation import validate_fmu

from wmr_cosim.build.fmu_finish import finish_fmu
from wmr_cosim.cli import main as cli_main
from wmr_cosim.errors import ScenarioError

SCRIPT = Path(__file__).resolve().parent.parent / "examples" / "my_path_controller.py"


@pytest.fixture(scope="module")
def raw_fmu(tmp_path_factory) -> Path:
    dest = tmp_path_factory.mktemp("finish")
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(SCRIPT), "-d", str(dest)],
        check=True,
        capture_output=True,
    )
    return dest / "MyPathController.fmu"


def test_finished_fmu_validates_with_units_and_dependencies(raw_fmu, tmp_path):
    assert validate_fmu(str(raw_fmu))  # pythonfmu's own build is rejected
    out = finish_fmu(
        raw_fmu,
        tmp_path / "Finished.fmu",
        units={"x": "m", "theta": "rad", "alpha_ref": "rad"},
        dependencies={"alpha_ref": ["x", "y", "theta"], "v_ref": []},
    )
    assert validate_fmu(str(out)) == []
    md = fmpy.read_model_description(str(out))
    variables = {v.name: v for v in md.modelVariables}
    assert (variables["x"].unit, variables["alpha_ref"].unit) == ("m", "rad")
    assert {u.name for u in md.unitDefinitions} == {"m", "rad"}
    deps = {o.variable.name: o.dependencies for o in md.outputs}
    assert [d.name for d in deps["alpha_ref"]] == ["x", "y", "theta"]
    assert deps["v_ref"] == []
    assert deps["e_y"] is None  # not stated: depends on all inputs, as before
    assert {u.variable.name for u in md.initialUnknowns} == {"alpha_ref", "v_ref", "e_y"}
    # the binaries and resources are the same files
    import zipfile

    with zipfile.ZipFile(raw_fmu) as a, zipfile.ZipFile(out) as b:
        assert sorted(a.namelist()) == sorted(b.namelist())
        for name in a.namelist():
            if name != "modelDescription.xml":
                assert a.read(name) == b.read(name), name


def test_wrong_names_and_kinds_are_refused(raw_fmu, tmp_path):
    with pytest.raises(ScenarioError, match="no variable 'nosuch'"):
        finish_fmu(raw_fmu, tmp_path / "a.fmu", units={"nosuch": "m"})
    with pytest.raises(ScenarioError, match="x is not an output"):
        finish_fmu(raw_fmu, tmp_path / "a.fmu", dependencies={"x": []})
    with pytest.raises(ScenarioError, match="lookahead is not an input"):
        finish_fmu(raw_fmu, tmp_path / "a.fmu", dependencies={"alpha_ref": ["lookahead"]})
    assert cli_main(["finish-fmu", str(raw_fmu), "-o", str(tmp_path / "b.fmu"),
                     "--depends", "nosuch=x"]) == 2  # fmt: skip
