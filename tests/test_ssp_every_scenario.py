"""Every FMI 2.0 scenario in scenarios/ exported as SSP runs in fmpy's simulate_ssp and in libcosim
(issue 19, "done when"). Short runs (50 ms: five steps of the 10 ms path loop).

fmpy's simulate_ssp cannot set String parameters ("Unsupported type: String"), so the
waypoints course, whose path controller reads its waypoint file from a String parameter,
cannot run there: that case is an expected failure, checked to fail. libcosim sets String
parameters; the file reference is relative to the SSP's root (docs/importing.md), so libcosim
runs in the unpacked archive's folder.
"""

from __future__ import annotations

import tomllib
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.scenario import load
from wmr_cosim.scenario.importer_recipes import fmpy_parameter_set
from wmr_cosim.scenario.ssp import export_ssp

ROOT = Path(__file__).resolve().parent.parent


# The FMI 3.0 scenarios (paper_fig4_fmi3, paper_fig4_me) are left out: libcosim reads FMI
# 1.0/2.0 only (their SSP export and re-import: tests/test_fig4_fmi3_master.py). Every
# FMI 2.0 scenario is here.
def _fmi2_only(path: Path) -> bool:
    instances = tomllib.loads(path.read_text()).get("instances", {})
    return all(table.get("fmi_version", "2.0") == "2.0" for table in instances.values())


SCENARIOS = [p for p in sorted((ROOT / "scenarios").glob("*.toml")) if _fmi2_only(p)]
STOP = 0.05  # s
NEEDS_STRING_PARAMETER = {"waypoints"}


@pytest.fixture(scope="module")
def exported(tmp_path_factory, built_fmus) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("every_ssp")
    out = {}
    for path in SCENARIOS:
        scenario = replace(load(path), stop_time=STOP)
        out[path.stem] = export_ssp(scenario, folder / f"{path.stem}.ssp")
    return out


def _fmpy_case(stem: str):
    if stem in NEEDS_STRING_PARAMETER:
        return pytest.param(
            stem,
            marks=pytest.mark.xfail(
                strict=True, reason="fmpy's simulate_ssp cannot set String parameters"
            ),
        )
    return stem


@pytest.mark.parametrize("stem", [_fmpy_case(p.stem) for p in SCENARIOS])
def test_fmpy_simulate_ssp_runs_every_export(stem, exported):
    from fmpy.ssp.simulation import simulate_ssp

    ssp = exported[stem]
    if stem in NEEDS_STRING_PARAMETER:
        # what fmpy would need: the String parameter, which its setter refuses
        from fmpy.ssp.ssd import Parameter

        parameters = fmpy_parameter_set(ssp)
        parameters.parameters.append(
            Parameter(name="path.waypoints_file", type="String", value="x")
        )
    else:
        parameters = fmpy_parameter_set(ssp)
    step = load(ssp).base_step
    rows = simulate_ssp(str(ssp), stop_time=STOP, step_size=step, parameter_set=parameters)
    assert len(rows) >= round(STOP / step)
    assert np.all(np.isfinite(rows["plant.x"]))


@pytest.mark.parametrize("stem", [p.stem for p in SCENARIOS])
def test_libcosim_runs_every_export(stem, exported, tmp_path, monkeypatch):
    pytest.importorskip("libcosimpy", reason="libcosimpy (test extra) is not installed")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ssp = exported[stem]
    with zipfile.ZipFile(ssp) as zf:
        zf.extractall(tmp_path)
    monkeypatch.chdir(tmp_path)  # file references are relative to the SSP's root
    execution = CosimExecution.from_ssp_file(str(ssp))
    assert execution is not None
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    assert execution.simulate_until(target_time=round(STOP * 1e9))
    plant = execution.slave_index_from_instance_name("plant")
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
    (x,) = observer.last_real_values(plant, [refs["x"]])
    assert np.isfinite(x)
