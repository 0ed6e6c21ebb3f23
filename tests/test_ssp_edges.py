"""SSP exports other tools read (issue 19): connectors they understand, Enumeration values,
bundled files, diagram geometry, the adaptive settings.

The system: the C FMU of tests/fmu_sources/c_stair (Integer, Boolean, Enumeration and String
variables; another builder's conventions) feeding the pythonfmu TstGain, exported here and run
in fmpy's simulate_ssp, in libcosim and back in our master.
"""

from __future__ import annotations

import shutil
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from wmr_cosim.scenario import InstanceConfig, Scenario, load_scenario
from wmr_cosim.scenario.ssp import NS, SSD_NAME, export_ssp, load_ssp

ROOT = Path(__file__).resolve().parent.parent
STOP, H = 1.0, 0.1  # s


def stair_system(stair_fmu: Path, gain_fmu: Path) -> Scenario:
    return Scenario(
        path=None,
        name="stair_gain",
        description="C stair feeding a pythonfmu gain",
        instances={
            "stair": InstanceConfig(
                "stair",
                str(stair_fmu),
                parameters={"mode": 2, "offset": 5, "may_terminate": False},
            ),
            "gain": InstanceConfig("gain", str(gain_fmu), parameters={"k": 2.0}),
        },
        connections=[("stair.y", "gain.u")],
        sources={},
        stop_time=STOP,
        base_step=H,
    )


@pytest.fixture(scope="module")
def exported(stair_fmu, helper_fmus, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ssp_edges") / "stair.ssp"
    return export_ssp(stair_system(stair_fmu, helper_fmus["tst_gain"]), out)


@pytest.fixture(scope="module")
def exported_for_libcosim(stair_fmu, helper_fmus, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ssp_edges") / "stair_int.ssp"
    system = stair_system(stair_fmu, helper_fmus["tst_gain"])
    return export_ssp(system, out, enumerations="integers")


def ssd_of(ssp: Path) -> etree._Element:
    with zipfile.ZipFile(ssp) as zf:
        return etree.fromstring(zf.read(SSD_NAME))


def test_connectors_are_ones_importers_understand(exported):
    root = ssd_of(exported)
    stair = root.find("ssd:System/ssd:Elements/ssd:Component[@name='stair']", NS)
    connectors = {c.get("name"): c for c in stair.findall("ssd:Connectors/ssd:Connector", NS)}
    assert "label" not in connectors  # an unconnected String output: fmpy refuses those
    for name in ("phase", "mode"):  # Enumerations name their type, defined in the SSD
        (typed,) = list(connectors[name])
        assert etree.QName(typed).localname == "Enumeration"
        type_name = typed.get("name")
        items = root.findall(f"ssd:Enumerations/ssc:Enumeration[@name='{type_name}']/ssc:Item", NS)
        assert items, type_name
    mode_items = root.findall("ssd:Enumerations/ssc:Enumeration[@name='Mode']/ssc:Item", NS)
    assert {i.get("name"): i.get("value") for i in mode_items} == {"up": "1", "down": "2"}
    mode = stair.find(".//ssv:Parameter[@name='mode']/ssv:Enumeration", NS)
    assert (mode.get("value"), mode.get("name")) == ("down", "Mode")
    # every component has a place in a diagram, and no two share it
    boxes = [
        tuple(g.get(k) for k in ("x1", "y1", "x2", "y2"))
        for g in root.findall("ssd:System/ssd:Elements/ssd:Component/ssd:ElementGeometry", NS)
    ]
    assert len(boxes) == 2 and len(set(boxes)) == 2


def test_our_master_reads_the_export_back_with_the_enumeration_applied(exported):
    scenario = load_ssp(exported)
    assert scenario.instances["stair"].parameters["mode"] == 2
    with scenario.cosimulation() as sim:
        result = sim.run()
    # mode = down: the counter falls from the offset by one per step
    np.testing.assert_array_equal(result["stair.counter"], 5 - np.arange(11))
    # the gain has direct feedthrough: y = k u at every row
    np.testing.assert_allclose(result["gain.y"], 2.0 * result["stair.y"], atol=1e-12)


def test_fmpy_simulate_ssp_runs_the_export(exported):
    from fmpy.ssp.simulation import simulate_ssp

    from wmr_cosim.scenario.importer_recipes import fmpy_parameter_set

    parameters = fmpy_parameter_set(exported)
    values = {p.name: p.value for p in parameters.parameters}
    assert values["stair.mode"] == 2 and values["stair.may_terminate"] == 0.0
    assert values["gain.k"] == 2.0
    rows = simulate_ssp(str(exported), stop_time=STOP, step_size=H, parameter_set=parameters)
    # fmpy labels the values after the step from t_k with t_k; y is the FMU's time
    np.testing.assert_allclose(rows["stair.y"][:10], (np.arange(10) + 1) * H, atol=1e-9)
    np.testing.assert_allclose(rows["gain.y"][1:10], 2.0 * rows["stair.y"][:9], atol=1e-9)


def test_integer_enumerations_leave_out_what_libcosim_cannot_read(exported_for_libcosim):
    root = ssd_of(exported_for_libcosim)
    assert not root.findall(".//ssc:Enumeration", NS) and not root.findall(".//ssv:Enumeration", NS)
    mode = root.find(".//ssv:Parameter[@name='mode']/ssv:Integer", NS)
    assert mode.get("value") == "2"
    scenario = load_ssp(exported_for_libcosim)  # our importer reads it back the same
    assert scenario.instances["stair"].parameters["mode"] == 2


def test_libcosim_loads_and_runs_the_export_with_the_parameters(exported_for_libcosim, stair_fmu):
    exported = exported_for_libcosim
    pytest.importorskip("libcosimpy", reason="libcosimpy (test extra) is not installed")
    import fmpy
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(exported))
    assert execution is not None
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    refs = {
        v.name: v.valueReference for v in fmpy.read_model_description(str(stair_fmu)).modelVariables
    }
    index = execution.slave_index_from_instance_name("stair")
    counters = []
    for _ in range(5):
        assert execution.step()
        counters.append(observer.last_integer_values(index, [refs["counter"]])[0])
    # offset = 5 applied; libcosim 0.0.6 cannot set an Enumeration variable at all (not from
    # ssv:Integer, nor with an Integer connector of that name: measured), so mode stays "up"
    assert counters == [6, 7, 8, 9, 10]


def test_referenced_files_travel_in_the_archive(tmp_path):
    # a copy of the waypoints scenario whose CSV is deleted after the export
    work = tmp_path / "src"
    work.mkdir()
    shutil.copy(ROOT / "scenarios" / "waypoints.toml", work)
    shutil.copy(ROOT / "scenarios" / "waypoints_course.csv", work)
    scenario = replace(load_scenario(work / "waypoints.toml"), stop_time=0.05)
    ssp = export_ssp(scenario, tmp_path / "waypoints.ssp")
    with zipfile.ZipFile(ssp) as zf:
        names = zf.namelist()
        ssd = zf.read(SSD_NAME).decode()
    assert "resources/files/waypoints_course.csv" in names
    assert str(work) not in ssd  # no path of the exporting machine
    assert 'value="resources/files/waypoints_course.csv"' in ssd  # relative to the SSP root
    shutil.rmtree(work)
    loaded = load_ssp(ssp)
    assert Path(loaded.instances["path"].parameters["waypoints_file"]).is_file()
    with loaded.cosimulation() as sim:
        result = sim.run()
    assert result["time"][-1] == pytest.approx(0.05)
    assert np.all(np.isfinite(result["path.e_y"]))


def test_adaptive_settings_are_carried(tmp_path):
    from wmr_cosim.scenario import parse_adaptive

    settings = parse_adaptive({"tolerance": 1e-3, "estimator": "difference",
                               "nominal": {"plant.v": 0.2}})  # fmt: skip
    scenario = replace(load_scenario(ROOT / "scenarios" / "paper_fig3.toml"), adaptive=settings)
    back = load_ssp(export_ssp(scenario, tmp_path / "fig3.ssp"))
    assert back.adaptive == settings
