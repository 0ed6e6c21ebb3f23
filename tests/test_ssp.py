"""SSP 1.0 export and import (wmr_cosim.scenario.ssp) and `wmr-cosim run FILE.ssp`.

- the exported SystemStructure.ssd (and .ssv files) validate against the SSP 1.0 schemas that
  fmpy ships, and carry components, connectors with units, connections, parameter values and
  the default experiment;
- export, re-import and run gives the TOML scenario's results exactly (Fig. 4, Fig. 3 with a
  signal source);
- a hand-written SSP with a nested system, system-level parameter bindings (.ssv file, prefix,
  parameter mapping with a linear transformation, a value in mm) imports to the same system;
- unsafe, malformed and unsupported archives are refused with a message naming the file.
"""

from __future__ import annotations

import stat
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from wmr_cosim.cli import main as cli_main
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Step
from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario import load_scenario
from wmr_cosim.scenario.ssp import (
    NS,
    PARAMETER_SET_NAME,
    export_ssp,
    load_ssp,
    schema_errors,
    validate_ssd,
)

REPO = Path(__file__).resolve().parent.parent
FIG3 = REPO / "scenarios" / "paper_fig3.toml"
FIG4 = REPO / "scenarios" / "paper_fig4.toml"


@pytest.fixture(scope="module")
def fig4_ssp(tmp_path_factory, built_fmus) -> Path:
    return export_ssp(load_scenario(FIG4), tmp_path_factory.mktemp("ssp") / "fig4.ssp")


def ssd_root(ssp: Path) -> etree._Element:
    with zipfile.ZipFile(ssp) as zf:
        return etree.fromstring(zf.read("SystemStructure.ssd"))


# --- export ---------------------------------------------------------------------------------


def test_exported_ssd_validates_and_describes_the_system(fig4_ssp):
    assert validate_ssd(fig4_ssp) == []
    from fmpy.ssp.ssd import read_ssd

    read_ssd(str(fig4_ssp), validate=True)  # fmpy's own reader and schema check accept it

    root = ssd_root(fig4_ssp)
    components = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in components] == ["plant", "motor", "path"]
    with zipfile.ZipFile(fig4_ssp) as zf:
        names = set(zf.namelist())
    for c in components:
        assert c.get("source") in names
        assert c.get("type") == "application/x-fmu-sharedlibrary"
    plant = components[0]
    unit = plant.find("ssd:Connectors/ssd:Connector[@name='x']/ssc:Real", NS).get("unit")
    assert unit == "m"
    units = {u.get("name") for u in root.findall("ssd:Units/ssc:Unit", NS)}
    for real in root.iterfind(".//ssd:Connector/ssc:Real", NS):
        assert real.get("unit") in units
    values = {
        p.get("name"): p.find("ssv:Real", NS).get("value")
        for p in plant.iterfind(".//ssv:Parameter", NS)
    }
    assert values == {"y0": "0.05", "theta0": "0.26041856868257235", "v0": "0.167"}
    # every component's bindings carry one set name: importers that collect sets by name
    # (Ecos, libcosim) see one set for the whole system
    sets = root.findall(".//ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS)
    assert len(sets) == 3 and {s.get("name") for s in sets} == {PARAMETER_SET_NAME}
    assert len(root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)) == 11
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert (experiment.get("startTime"), experiment.get("stopTime")) == ("0.0", "20.0")
    # libcosim's step size annotations: base step and the path controller's 10 ms
    assert root.find(".//{*}FixedStepAlgorithm").get("baseStepSize") == "0.001"
    assert components[2].find(".//{*}StepSizeHint").get("value") == "0.01"


def test_parameter_files_variant_validates(tmp_path, built_fmus):
    ssp = export_ssp(load_scenario(FIG4), tmp_path / "fig4.ssp", parameter_files=True)
    assert validate_ssd(ssp) == []
    with zipfile.ZipFile(ssp) as zf:
        ssv = etree.fromstring(zf.read("resources/plant.ssv"))
    assert schema_errors(ssv) == []
    assert ssv.get("name") == PARAMETER_SET_NAME  # the one set name, in every file too
    binding = ssd_root(ssp).find(".//ssd:Component[@name='plant']//ssd:ParameterBinding", NS)
    assert binding.get("source") == "resources/plant.ssv"
    assert load_ssp(ssp, extract_dir=tmp_path / "x").instances["plant"].parameters["y0"] == 0.05


def test_schema_check_catches_an_invalid_ssd(fig4_ssp):
    root = ssd_root(fig4_ssp)
    del root.find("ssd:System", NS).attrib["name"]
    assert any("name" in e for e in schema_errors(root))


# --- round trips ----------------------------------------------------------------------------


def test_round_trip_runs_exactly_like_the_toml_scenario(fig4_ssp, tmp_path):
    toml = load_scenario(FIG4)
    again = load_ssp(fig4_ssp, extract_dir=tmp_path / "x")
    assert again.name == toml.name and again.description == toml.description
    assert (again.start_time, again.stop_time, again.base_step) == (0.0, 20.0, 0.001)
    assert (again.algorithm, again.record_interval, again.plots) == (
        toml.algorithm,
        toml.record_interval,
        toml.plots,
    )
    assert sorted(again.connections) == sorted(toml.connections)
    for name, inst in toml.instances.items():
        assert again.instances[name].step_multiple == inst.step_multiple
        assert again.instances[name].parameters == pytest.approx(inst.parameters)
        assert Path(again.instances[name].fmu).is_file()
    a, b = toml.cosimulation().run(), again.cosimulation().run()
    assert a.names == b.names
    assert np.array_equal(a.data.view(np.float64), b.data.view(np.float64))


def test_round_trip_keeps_signal_sources(tmp_path, built_fmus):
    toml = load_scenario(FIG3)
    ssp = export_ssp(toml, tmp_path / "fig3.ssp")
    again = load_ssp(ssp, extract_dir=tmp_path / "x")
    assert again.sources == {"motor.omega_steer_ref": Step(time=0.05, after=0.5, before=0.0)}
    a, b = toml.cosimulation().run(), again.cosimulation().run()
    assert np.array_equal(a.data.view(np.float64), b.data.view(np.float64))


def test_cli_export_and_run(tmp_path, built_fmus, capsys):
    ssp = tmp_path / "fig3.ssp"
    assert cli_main(["export-ssp", str(FIG3), "-o", str(ssp), "--ssv"]) == 0
    assert "SSP 1.0 with 2 components" in capsys.readouterr().out
    out = tmp_path / "out"
    assert cli_main(["run", str(ssp), "--out", str(out), "--no-plot", "-q"]) == 0
    ran = Result.from_csv(out / "results.csv")
    expected = load_scenario(FIG3).cosimulation().run()
    assert ran.names == expected.names
    assert np.array_equal(ran.data.view(np.float64), expected.data.view(np.float64))


def test_cli_reports_a_bad_ssp_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.ssp"
    bad.write_bytes(b"not a zip")
    assert cli_main(["run", str(bad), "--no-plot", "-q"]) == 2
    err = capsys.readouterr().err
    assert "bad.ssp" in err and "Traceback" not in err


# --- a hand-written SSP: nested system, system-level bindings --------------------------------

NESTED_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="nested"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">
  <ssd:System name="top">
    <ssd:ParameterBindings>
      <ssd:ParameterBinding source="resources/top.ssv">
        <ssd:ParameterMapping source="resources/top.ssm"/>
      </ssd:ParameterBinding>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:System name="vehicle">
        <ssd:Connectors>
          <ssd:Connector name="alpha_ref" kind="input"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="v_ref" kind="input"/>
          <ssd:Connector name="x" kind="output"/>
          <ssd:Connector name="y" kind="output"/>
          <ssd:Connector name="theta" kind="output"/>
          <ssd:Connector name="v" kind="output"/>
          <ssd:Connector name="start_y" kind="parameter"><ssc:Real unit="m"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding prefix="plant.">
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="start">
                <ssv:Parameters>
                  <ssv:Parameter name="theta0">
                    <ssv:Real value="0.26041856868257235"/>
                  </ssv:Parameter>
                  <ssv:Parameter name="v0"><ssv:Real value="0.167"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
        <ssd:Elements>
          <ssd:Component name="plant" source="resources/TricyclePlant.fmu">
            <ssd:Connectors>
              <ssd:Connector name="u_drive" kind="input"><ssc:Real unit="V"/></ssd:Connector>
              <ssd:Connector name="u_steer" kind="input"/>
              <ssd:Connector name="x" kind="output"/>
              <ssd:Connector name="y" kind="output"/>
              <ssd:Connector name="theta" kind="output"/>
              <ssd:Connector name="v" kind="output"/>
              <ssd:Connector name="alpha" kind="output"/>
              <ssd:Connector name="omega_steer" kind="output"/>
              <ssd:Connector name="omega_drive" kind="output"/>
              <ssd:Connector name="y0" kind="parameter"/>
            </ssd:Connectors>
            <ssd:ParameterBindings>
              <ssd:ParameterBinding>
                <ssd:ParameterValues>
                  <ssv:ParameterSet version="1.0" name="low-level">
                    <ssv:Parameters>
                      <ssv:Parameter name="y0"><ssv:Real value="0.01"/></ssv:Parameter>
                      <ssv:Parameter name="no_such_parameter"><ssv:Real value="1"/></ssv:Parameter>
                    </ssv:Parameters>
                  </ssv:ParameterSet>
                </ssd:ParameterValues>
              </ssd:ParameterBinding>
            </ssd:ParameterBindings>
          </ssd:Component>
          <ssd:Component name="motor" source="resources/MotorControl.fmu">
            <ssd:Connectors>
              <ssd:Connector name="alpha_ref" kind="input"/>
              <ssd:Connector name="v_ref" kind="input"/>
              <ssd:Connector name="alpha" kind="input"/>
              <ssd:Connector name="omega_steer" kind="input"/>
              <ssd:Connector name="omega_drive" kind="input"/>
              <ssd:Connector name="u_drive" kind="output"/>
              <ssd:Connector name="u_steer" kind="output"/>
            </ssd:Connectors>
          </ssd:Component>
        </ssd:Elements>
        <ssd:Connections>
          <ssd:Connection startConnector="alpha_ref" endElement="motor" endConnector="alpha_ref"/>
          <ssd:Connection startElement="motor" startConnector="v_ref" endConnector="v_ref"/>
          <ssd:Connection startElement="plant" startConnector="alpha"
                          endElement="motor" endConnector="alpha"/>
          <ssd:Connection startElement="plant" startConnector="omega_steer"
                          endElement="motor" endConnector="omega_steer"/>
          <ssd:Connection startElement="plant" startConnector="omega_drive"
                          endElement="motor" endConnector="omega_drive"/>
          <ssd:Connection startElement="motor" startConnector="u_drive"
                          endElement="plant" endConnector="u_drive"/>
          <ssd:Connection startElement="motor" startConnector="u_steer"
                          endElement="plant" endConnector="u_steer"/>
          <ssd:Connection startElement="plant" startConnector="x" endConnector="x"/>
          <ssd:Connection startElement="plant" startConnector="y" endConnector="y"/>
          <ssd:Connection startElement="plant" startConnector="theta" endConnector="theta"/>
          <ssd:Connection startElement="plant" startConnector="v" endConnector="v"/>
          <ssd:Connection startConnector="start_y" endElement="plant" endConnector="y0"/>
        </ssd:Connections>
      </ssd:System>
      <ssd:Component name="path" source="resources/PathController.fmu">
        <ssd:Connectors>
          <ssd:Connector name="x" kind="input"/>
          <ssd:Connector name="y" kind="input"/>
          <ssd:Connector name="theta" kind="input"/>
          <ssd:Connector name="v" kind="input"/>
          <ssd:Connector name="alpha_ref" kind="output"/>
          <ssd:Connector name="v_ref" kind="output"/>
        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="vehicle" startConnector="x" endElement="path" endConnector="x"/>
      <ssd:Connection startElement="vehicle" startConnector="y" endElement="path" endConnector="y"/>
      <ssd:Connection startElement="vehicle" startConnector="theta"
                      endElement="path" endConnector="theta"/>
      <ssd:Connection startElement="vehicle" startConnector="v" endElement="path" endConnector="v"/>
      <ssd:Connection startElement="path" startConnector="alpha_ref"
                      endElement="vehicle" endConnector="alpha_ref"/>
      <ssd:Connection startElement="path" startConnector="v_ref"
                      endElement="vehicle" endConnector="v_ref"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="1"/>
</ssd:SystemStructureDescription>
"""

TOP_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet version="1.0" name="top"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssv:Parameters>
    <ssv:Parameter name="vehicle.start_y"><ssv:Real value="50" unit="mm"/></ssv:Parameter>
    <ssv:Parameter name="path.speed"><ssv:Real value="167"/></ssv:Parameter>
  </ssv:Parameters>
  <ssv:Units>
    <ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>
  </ssv:Units>
</ssv:ParameterSet>
"""

TOP_SSM = """<?xml version="1.0" encoding="UTF-8"?>
<ssm:ParameterMapping version="1.0"
    xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">
  <ssm:MappingEntry source="path.speed" target="path.v_cruise">
    <ssc:LinearTransformation factor="0.001"/>
  </ssm:MappingEntry>
</ssm:ParameterMapping>
"""


def make_ssp(path: Path, ssd: str, fmus: dict[str, Path], extra: dict[str, str] | None = None):
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for name, fmu in fmus.items():
            zf.write(fmu, f"resources/{name}.fmu")
        for name, text in (extra or {}).items():
            zf.writestr(name, text)
    return path


def test_nested_system_with_system_level_bindings(tmp_path, built_fmus, caplog):
    ssp = make_ssp(
        tmp_path / "nested.ssp",
        NESTED_SSD,
        built_fmus,
        {"resources/top.ssv": TOP_SSV, "resources/top.ssm": TOP_SSM},
    )
    scenario = load_ssp(ssp, extract_dir=tmp_path / "x")
    assert list(scenario.instances) == ["vehicle_plant", "vehicle_motor", "path"]
    assert scenario.base_step == 0.001  # the smallest FMU default step (no step annotation)
    assert scenario.stop_time == 1.0
    # the top level binding (50 mm) beats the component's own (0.01 m); prefix; mapping
    assert scenario.instances["vehicle_plant"].parameters == {
        "y0": 0.05,
        "theta0": 0.26041856868257235,
        "v0": 0.167,
    }
    assert scenario.instances["path"].parameters == {"v_cruise": 0.167}
    assert "no_such_parameter" in caplog.text  # ignored, as SSP says, with a warning
    assert ("path.alpha_ref", "vehicle_motor.alpha_ref") in scenario.connections
    assert ("vehicle_plant.x", "path.x") in scenario.connections
    assert ("path.v_ref", "vehicle_motor.v_ref") in scenario.connections  # reversed in the SSD
    assert len(scenario.connections) == 11

    flat = load_scenario(FIG4)
    names = {"plant": "vehicle_plant", "motor": "vehicle_motor", "path": "path"}
    flat = replace(
        flat,
        stop_time=1.0,
        record_interval=None,
        instances={
            names[k]: replace(v, name=names[k], step_multiple=1) for k, v in flat.instances.items()
        },
        connections=[
            tuple(f"{names[e.split('.')[0]]}.{e.split('.')[1]}" for e in c)
            for c in flat.connections
        ],
    )
    a, b = flat.cosimulation().run(), scenario.cosimulation().run()
    for name in ("vehicle_plant.y", "vehicle_plant.theta", "path.e_y", "vehicle_motor.u_steer"):
        assert np.array_equal(a[name], b[name]), name


def test_an_unpacked_ssd_file_loads_too(tmp_path, built_fmus):
    folder = tmp_path / "unpacked"
    (folder / "resources").mkdir(parents=True)
    for name, fmu in built_fmus.items():
        (folder / "resources" / f"{name}.fmu").write_bytes(fmu.read_bytes())
    (folder / "resources" / "top.ssv").write_text(TOP_SSV)
    (folder / "resources" / "top.ssm").write_text(TOP_SSM)
    (folder / "SystemStructure.ssd").write_text(NESTED_SSD)
    scenario = load_ssp(folder / "SystemStructure.ssd")
    assert Path(scenario.instances["path"].fmu) == folder / "resources" / "PathController.fmu"


# --- refused input -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "entry",
    ["../evil.txt", "/tmp/evil.txt", "C:/evil.txt", "resources/../../evil.txt", "..\\evil.txt"],
)
def test_entries_escaping_the_folder_refuse_the_archive(tmp_path, fig4_ssp, entry):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(fig4_ssp) as src, zipfile.ZipFile(bad, "w") as zf:
        for info in src.infolist():
            zf.writestr(info, src.read(info))
        zf.writestr(zipfile.ZipInfo(entry), b"owned")
    dest = tmp_path / "x" / "y"
    with pytest.raises(ScenarioError, match="unsafe archive entry"):
        load_ssp(bad, extract_dir=dest)
    assert not any(dest.iterdir())
    assert not (tmp_path / "x" / "evil.txt").exists() and not (tmp_path / "evil.txt").exists()


def test_a_symbolic_link_entry_refuses_the_archive(tmp_path, fig4_ssp):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(fig4_ssp) as src, zipfile.ZipFile(bad, "w") as zf:
        for info in src.infolist():
            zf.writestr(info, src.read(info))
        link = zipfile.ZipInfo("resources/link")
        link.external_attr = (stat.S_IFLNK | 0o777) << 16
        zf.writestr(link, "/etc")
    with pytest.raises(ScenarioError, match="symbolic link"):
        load_ssp(bad, extract_dir=tmp_path / "x")


def _with_ssd(tmp_path: Path, fig4_ssp: Path, edit) -> Path:
    root = ssd_root(fig4_ssp)
    edit(root)
    bad = tmp_path / "edited.ssp"
    with zipfile.ZipFile(fig4_ssp) as src, zipfile.ZipFile(bad, "w") as zf:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "SystemStructure.ssd":
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            zf.writestr(info, data)
    return bad


def _component(root, name):
    return root.find(f"ssd:System/ssd:Elements/ssd:Component[@name='{name}']", NS)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda r: _component(r, "path").set("source", "../PathController.fmu"),
            "points outside the SSP",
        ),
        (
            lambda r: _component(r, "path").set("source", "http://example.org/x.fmu"),
            "only relative references",
        ),
        (lambda r: _component(r, "path").set("source", "resources/none.fmu"), "no such file"),
        (
            lambda r: _component(r, "path").set("implementation", "ModelExchange"),
            "implementation ModelExchange, but the FMU PathController.fmu has no ModelExchange",
        ),
        (
            lambda r: _component(r, "path").set("type", "application/x-ssp-definition"),
            "not supported",
        ),
        (
            lambda r: (
                _component(r, "plant")
                .find("ssd:Connectors/ssd:Connector[@name='theta']/ssc:Real", NS)
                .set("unit", "deg")
            ),
            "connector unit 'deg' differs from the FMU variable's unit 'rad'",
        ),
        (
            lambda r: (
                _component(r, "plant")
                .find("ssd:Connectors/ssd:Connector[@name='theta']", NS)
                .set("name", "heading")
            ),
            "has no variable 'heading'",
        ),
        (
            lambda r: (
                _component(r, "plant")
                .find("ssd:Connectors/ssd:Connector[@name='theta']", NS)
                .set("kind", "input")
            ),
            "does not match the FMU variable's causality 'output'",
        ),
        (
            lambda r: etree.SubElement(
                r.find("ssd:System/ssd:Connections/ssd:Connection", NS),
                f"{{{NS['ssc']}}}LinearTransformation",
                {"factor": "2"},
            ),
            "linear transformation are not supported",
        ),
        (lambda r: r.find("ssd:System", NS).attrib.pop("name"), "does not validate"),
        (lambda r: r.set("version", "2.0"), "SSP version '2.0' is not supported"),
    ],
)
def test_malformed_or_unsupported_ssps_are_refused(tmp_path, fig4_ssp, edit, message):
    bad = _with_ssd(tmp_path, fig4_ssp, edit)
    with pytest.raises(ScenarioError) as err:
        load_ssp(bad, extract_dir=tmp_path / "x")
    assert message in str(err.value)
    assert str(bad) in str(err.value)


def test_entities_are_not_expanded(tmp_path, fig4_ssp):
    secret = tmp_path / "secret.txt"
    secret.write_text("top secret")
    with zipfile.ZipFile(fig4_ssp) as zf:
        text = zf.read("SystemStructure.ssd").decode()
    doctype = f'<!DOCTYPE x [<!ENTITY xxe SYSTEM "{secret.as_uri()}">]>\n'
    text = text.replace("?>\n", "?>\n" + doctype, 1).replace('name="paper_fig4"', 'name="&xxe;"')
    bad = make_ssp(tmp_path / "xxe.ssp", text, {})
    try:
        scenario = load_ssp(bad, extract_dir=tmp_path / "x", validate=False)
    except ScenarioError as err:
        assert "top secret" not in str(err)
    else:
        assert "top secret" not in scenario.name


def test_names_from_the_ssp_cannot_escape_the_output_folder(tmp_path, fig4_ssp):
    def rename(root):
        root.set("name", "../../evil")
        root.find(".//{*}Scenario").set("name", "../../evil")

    scenario = load_ssp(_with_ssd(tmp_path, fig4_ssp, rename), extract_dir=tmp_path / "x")
    assert "/" not in scenario.name and not scenario.name.startswith(".")
