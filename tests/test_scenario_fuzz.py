"""Property-based tests of the scenario parser: whatever it is fed, it never crashes.

Every input either loads or raises :class:`ScenarioError` (which the CLI prints as one line,
exit status 2): no ``TypeError``, ``KeyError``, ``OverflowError`` or the like escapes. The
inputs are arbitrary TOML-like data, the paper's Fig. 4 scenario with random parts replaced
or removed, arbitrary text and damaged TOML text, and ``--set`` strings.
"""

from __future__ import annotations

import copy
import datetime as dt
import tomllib
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario import Scenario, load_scenario, parse_override, parse_scenario

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
FIG4_TEXT = (SCENARIOS / "paper_fig4.toml").read_text()
FIG4 = tomllib.loads(FIG4_TEXT)

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Everything tomllib can return: strings, integers of any size, floats (nan, inf), booleans,
# dates and times, arrays and tables.
scalars = st.one_of(
    st.text(max_size=12),
    st.sampled_from(["plant.x", "path.alpha_ref", "motor.u_drive", "TricyclePlant", "a.fmu"]),
    st.integers(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.datetimes(),
    st.dates(),
    st.times(),
)
keys = st.one_of(
    st.text(max_size=8),
    st.sampled_from(
        [
            "scenario", "instances", "connections", "sources", "record", "plots", "fmu",
            "parameters", "ports", "step_multiple", "type", "value", "times", "values", "file",
            "column", "variables", "kinds", "stop_time", "base_step", "start_time", "name",
        ]
    ),
)  # fmt: skip
toml_values = st.recursive(
    scalars,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(keys, children, max_size=4),
    max_leaves=20,
)


def _parse_or_refuse(data: Any, path: Path | None = None) -> None:
    try:
        scenario = parse_scenario(data, path)
    except ScenarioError as err:
        assert str(err)  # a message to print
        return
    assert isinstance(scenario, Scenario)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key/index path into the nested data."""
    found = [prefix] if prefix else []
    if isinstance(node, dict):
        for key, value in node.items():
            found += _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            found += _paths(value, (*prefix, i))
    return found


FIG4_PATHS = _paths(FIG4)


@FUZZ
@given(st.dictionaries(keys, toml_values, max_size=6))
def test_arbitrary_data_loads_or_raises_scenario_error(data):
    _parse_or_refuse(data, Path("fuzz.toml"))


@FUZZ
@given(
    st.lists(
        st.tuples(st.sampled_from(FIG4_PATHS), st.one_of(st.just("<delete>"), toml_values)),
        min_size=1,
        max_size=4,
    ),
    st.sampled_from(FIG4_PATHS),
    keys,
    toml_values,
)
@example([(("record",), {"variables": 3})], ("plots",), "kinds", 7)  # not lists
@example([(("scenario", "stop_time"), 10**400)], ("scenario",), "base_step", 2**1100)
@example(
    [(("sources",), {"motor.v_ref": {"type": "constant", "value": 10**400}})],
    ("instances", "plant", "parameters"),
    "y0",
    10**400,
)
def test_fig4_with_random_parts_replaced_loads_or_raises_scenario_error(
    edits, table_path, new_key, new_value
):
    data = copy.deepcopy(FIG4)
    for path, value in edits:
        parent = data
        try:
            for key in path[:-1]:
                parent = parent[key]
            if value == "<delete>":
                del parent[path[-1]]
            else:
                parent[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit replaced that part
    # and one field added somewhere (an unknown or a known name)
    parent = data
    try:
        for key in table_path:
            parent = parent[key]
        if isinstance(parent, dict):
            parent[new_key] = new_value
    except (KeyError, IndexError, TypeError):
        pass
    _parse_or_refuse(data, SCENARIOS / "fuzz.toml")


@FUZZ
@given(st.text(max_size=200))
@example("[scenario]\nstop_time = 1e400\nbase_step = 1\n")
@example('[instances.a]\nfmu = "a.fmu"\nparameters = { x = 1979-05-27 }\n')
def test_arbitrary_text_loads_or_raises_scenario_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_scenario(path)
    except ScenarioError as err:
        assert str(path) in str(err)


@FUZZ
@given(st.integers(0, len(FIG4_TEXT)), st.integers(0, 40), st.text(max_size=20))
def test_damaged_fig4_text_loads_or_raises_scenario_error_naming_the_file(
    tmp_path_factory, start, length, insert
):
    text = FIG4_TEXT[:start] + insert + FIG4_TEXT[start + length :]
    path = tmp_path_factory.mktemp("fuzz") / "damaged.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_scenario(path)
    except ScenarioError as err:
        assert "damaged.toml" in str(err)


@FUZZ
@given(st.text(max_size=40))
@example("a.b=1e400")
@example("a.b=" + "9" * 5000)
def test_set_overrides_parse_or_raise_scenario_error(text):
    try:
        key, value = parse_override(text)
    except ScenarioError:
        return
    assert "." in key and isinstance(value, bool | int | float | str)


def test_binary_table_file_is_a_scenario_error(tmp_path):
    """A source table pointing at a file that is not text (found by the fuzzing above)."""
    (tmp_path / "blob.csv").write_bytes(b"time,v\n\xff\xfe\x00\x01\n")
    data = copy.deepcopy(FIG4)
    data["sources"] = {"motor.v_ref": {"type": "table", "file": "blob.csv", "column": "v"}}
    del data["connections"]["motor.v_ref"]
    _parse_or_refuse(data, tmp_path / "s.toml")


def test_dates_and_times_are_refused_as_numbers():
    data = copy.deepcopy(FIG4)
    data["scenario"]["stop_time"] = dt.datetime(2020, 1, 1)
    try:
        parse_scenario(data, Path("d.toml"))
    except ScenarioError as err:
        assert "scenario.stop_time" in str(err)
    else:
        raise AssertionError("a datetime was accepted as stop_time")
