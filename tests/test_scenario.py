"""Scenario files: the paper's scenarios load, and bad fields are reported by name."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario import load_scenario, parse_override, parse_scenario

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def base() -> dict:
    return tomllib.loads((SCENARIOS / "paper_fig4.toml").read_text())


@pytest.mark.parametrize("name", ["paper_fig3", "paper_fig4", "paper_fig5"])
def test_paper_scenarios_load(name):
    s = load_scenario(SCENARIOS / f"{name}.toml")
    assert s.name == name
    assert set(s.instances) <= {"plant", "motor", "path"}
    assert {"plant", "motor"} <= set(s.instances)
    # every connection joins known instances; each input fed once
    targets = [dst for _, dst in s.connections] + list(s.sources)
    assert len(targets) == len(set(targets))


def test_fig4_start_matches_the_paper():
    s = load_scenario(SCENARIOS / "paper_fig4.toml")
    p = s.instances["plant"].parameters
    assert p["y0"] == 0.05
    assert p["v0"] * math.sin(p["theta0"]) == pytest.approx(0.043, abs=1e-12)
    assert s.stop_time == 20.0
    assert s.instances["path"].parameters["k"] == 1.0


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d["scenario"].update(stopp_time=3.0), "unknown field 'stopp_time'"),
        (lambda d: d["scenario"].pop("stop_time"), "missing field 'stop_time'"),
        (lambda d: d["scenario"].update(stop_time=-1.0), "scenario.stop_time"),
        (lambda d: d["scenario"].update(base_step=0.0), "scenario.base_step"),
        (lambda d: d["scenario"].update(base_step="1ms"), "expected a number"),
        (lambda d: d["scenario"].update(algorithm="newton"), "scenario.algorithm"),
        (lambda d: d["instances"]["plant"].update(fmu="Plant"), "instances.plant.fmu"),
        (lambda d: d["instances"]["path"].update(step_multiple=0), "step_multiple"),
        (lambda d: d["instances"]["plant"].update(colour="red"), "unknown field 'colour'"),
        (lambda d: d["instances"]["plant"]["parameters"].update(y0=math.nan), "parameters.y0"),
        (lambda d: d["connections"].update({"path.x": "robot.x"}), "unknown instance"),
        (lambda d: d["connections"].update({"path.x": 3}), "connections"),
        (lambda d: d.update(sources={"motor.omega_steer_ref": {"type": "pulse"}}), "pulse"),
        (lambda d: d.update(plots={"kinds": ["polar"]}), "unknown plot 'polar'"),
        (lambda d: d.update(extras={}), "unknown field 'extras'"),
    ],
)
def test_bad_fields_are_named(mutate, expected):
    data = base()
    mutate(data)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, Path("bad.toml"))
    assert expected in str(info.value)
    assert "bad.toml" in str(info.value)


def test_toml_syntax_error_names_file_and_line(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[scenario]\nstop_time = 1.0\nbase_step = = 0.001\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    assert "broken.toml" in str(info.value) and "line 3" in str(info.value)


def test_missing_file():
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario("no/such/scenario.toml")


def test_overrides():
    s = load_scenario(SCENARIOS / "paper_fig4.toml")
    t = s.with_overrides({"path.k": 2.0, "plant.v0": 0.2})
    assert t.instances["path"].parameters["k"] == 2.0
    assert s.instances["path"].parameters["k"] == 1.0  # the original is unchanged
    with pytest.raises(ScenarioError, match="robot.k"):
        s.with_overrides({"robot.k": 1.0})


@pytest.mark.parametrize(
    ("text", "key", "value"),
    [("path.k=2", "path.k", 2), ("plant.v0=0.2", "plant.v0", 0.2), ("a.b=true", "a.b", True)],
)
def test_parse_override(text, key, value):
    assert parse_override(text) == (key, value)


@pytest.mark.parametrize("text", ["path.k", "k=2", "path.k=", "path.k=nan"])
def test_parse_override_rejects(text):
    with pytest.raises(ScenarioError):
        parse_override(text)
