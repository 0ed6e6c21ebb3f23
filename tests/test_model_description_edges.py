"""What importers show of our FMUs (issue 19): display units, nominal, tunable, clean starts,
the wmr-cosim version that built them."""

from __future__ import annotations

import math
import re
import zipfile
from xml.etree import ElementTree as ET

import fmpy

from wmr_cosim import __version__
from wmr_cosim.build.model_description import finish_model_description


def _md_text(fmu) -> str:
    with zipfile.ZipFile(fmu) as zf:
        return zf.read("modelDescription.xml").decode()


def test_display_units_and_generation_tool(built_fmus):
    md = fmpy.read_model_description(str(built_fmus["TricyclePlant"]))
    assert md.generationTool.startswith(f"wmr-cosim {__version__} (PythonFMU ")
    variables = {v.name: v for v in md.modelVariables}
    assert variables["theta"].displayUnit == "deg"
    assert variables["alpha"].displayUnit == "deg"
    assert variables["omega_drive"].displayUnit == "rpm"
    assert variables["yaw_rate"].displayUnit == "deg/s"
    units = {u.name: u for u in md.unitDefinitions}
    deg = {d.name: d for d in units["rad"].displayUnits}["deg"]
    assert math.isclose(deg.factor * math.pi, 180.0)
    rpm = {d.name: d for d in units["rad/s"].displayUnits}["rpm"]
    assert math.isclose(rpm.factor * 2 * math.pi, 60.0)
    motor = fmpy.read_model_description(str(built_fmus["MotorControl"]))
    assert {v.name: v.displayUnit for v in motor.modelVariables}["omega_drive_target"] == "rpm"


def test_start_values_are_written_in_their_shortest_exact_form(built_fmus):
    for name, fmu in built_fmus.items():
        text = _md_text(fmu)
        for start in re.findall(r'<Real[^>]* start="([^"]+)"', text):
            assert start == repr(float(start)), (name, start)
    assert '<Real start="0.07" unit="m"' in _md_text(built_fmus["TricyclePlant"])


class _Port:  # the fields finish_model_description reads, as in components.fmi_support.Port
    def __init__(self, name, causality, unit, start=0.0, **kw):
        self.name, self.causality, self.unit, self.start = name, causality, unit, start
        self.min = self.max = None
        self.integer = False
        self.depends_on = ()
        self.display_unit = kw.get("display_unit", "")
        self.nominal = kw.get("nominal")
        self.tunable = kw.get("tunable", False)


def test_nominal_and_tunable_are_written_from_the_port_table():
    xml = (
        b'<fmiModelDescription fmiVersion="2.0" generationTool="PythonFMU 0.7.0">'
        b'<CoSimulation modelIdentifier="m"/><ModelVariables>'
        b'<ScalarVariable name="k" causality="parameter" variability="fixed">'
        b'<Real start="1.2"/></ScalarVariable>'
        b'<ScalarVariable name="y" causality="output" variability="continuous">'
        b"<Real/></ScalarVariable>"
        b"</ModelVariables><ModelStructure/></fmiModelDescription>"
    )
    ports = [
        _Port("k", "parameter", "1/s", 1.2, tunable=True),
        _Port("y", "output", "m", nominal=0.5),
    ]
    root = ET.fromstring(finish_model_description(xml, ports))
    k, y = root.find("ModelVariables")
    assert k.get("variability") == "tunable"
    assert y.find("Real").get("nominal") == "0.5"
    assert root.get("generationTool") == f"wmr-cosim {__version__} (PythonFMU 0.7.0)"
