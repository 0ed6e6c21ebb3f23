"""Signal sources (wmr_cosim.engine.sources)."""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from wmr_cosim.engine.sources import Constant, Ramp, Sine, Step, Table, source_from_dict
from wmr_cosim.errors import ScenarioError


def test_constant_and_step():
    assert Constant(2.5)(-1.0) == Constant(2.5)(1e9) == 2.5
    step = Step(time=1.0, after=3.0, before=-1.0)
    assert [step(0.999), step(1.0), step(2.0)] == [-1.0, 3.0, 3.0]
    assert Step(time=0.0, after=1.0)(-0.5) == 0.0


def test_ramp_starts_rises_and_holds():
    ramp = Ramp(start_time=1.0, slope=2.0, offset=0.5, stop_time=3.0)
    assert [ramp(0.0), ramp(1.0), ramp(2.0), ramp(3.0), ramp(10.0)] == [0.5, 0.5, 2.5, 4.5, 4.5]
    assert Ramp(0.0, -1.0)(100.0) == -100.0  # no stop_time: ramps forever


def test_sine_frequency_in_hertz_and_phase_in_radians():
    sine = Sine(amplitude=2.0, frequency=0.25, offset=1.0)
    assert sine(0.0) == 1.0
    assert sine(1.0) == pytest.approx(3.0)  # a quarter period of 4 s
    assert sine(3.0) == pytest.approx(-1.0)
    assert Sine(1.0, 1.0, phase=math.pi / 2)(0.0) == pytest.approx(1.0)


def test_table_linear_hold_extrapolation_and_jumps():
    lin = Table([0.0, 1.0, 1.0, 3.0], [0.0, 2.0, 10.0, 14.0])
    assert [lin(-1.0), lin(0.5), lin(1.0), lin(2.0), lin(5.0)] == [0.0, 1.0, 10.0, 12.0, 14.0]
    hold = Table((0.0, 1.0, 2.0), (5.0, 6.0, 7.0), interpolation="hold")
    assert [hold(-1.0), hold(0.99), hold(1.0), hold(1.5), hold(9.0)] == [5.0, 5.0, 6.0, 6.0, 7.0]
    assert Table([2.0], [4.0])(0.0) == Table([2.0], [4.0])(9.0) == 4.0


def test_sources_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Constant(1.0).value = 2.0  # type: ignore[misc]


@given(
    st.lists(
        st.tuples(st.floats(-1e6, 1e6, allow_nan=False), st.floats(-1e6, 1e6, allow_nan=False)),
        min_size=1,
        max_size=20,
    ),
    st.floats(-2e6, 2e6, allow_nan=False),
)
def test_linear_table_stays_within_its_values(points, t):
    points.sort(key=lambda p: p[0])
    table = Table([p[0] for p in points], [p[1] for p in points])
    values = [p[1] for p in points]
    assert min(values) - 1e-6 <= table(t) <= max(values) + 1e-6


def test_source_from_dict_builds_each_type(tmp_path):
    assert source_from_dict({"type": "constant", "value": 1}, "s") == Constant(1.0)
    assert source_from_dict({"type": "step", "time": 1, "after": 2}, "s") == Step(
        time=1.0, after=2.0
    )
    assert source_from_dict({"type": "ramp", "start_time": 0, "slope": 1}, "s") == Ramp(0.0, 1.0)
    assert source_from_dict({"type": "sine", "amplitude": 1, "frequency": 2}, "s") == Sine(1.0, 2.0)
    table = source_from_dict({"type": "table", "times": [0, 1], "values": [1, 3]}, "s")
    assert table(0.5) == 2.0
    (tmp_path / "profile.csv").write_text("time,a,b\n0,0,10\n2,4,20\n")
    from_file = source_from_dict(
        {"type": "table", "file": "profile.csv", "column": "b"}, "s", base_dir=tmp_path
    )
    assert from_file(1.0) == 15.0


def test_table_from_csv_by_name_or_index(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("time,v,w\n0.0,1.0,5.0\n1.0,3.0,6.0\n\n")
    assert Table.from_csv(path, "w")(0.5) == 5.5
    assert Table.from_csv(path, 1, interpolation="hold")(0.5) == 1.0
    with pytest.raises(ScenarioError, match="t.csv: no column 'x'; columns: v, w"):
        Table.from_csv(path, "x")
    with pytest.raises(ScenarioError, match="column index 3 out of range"):
        Table.from_csv(path, 3)
    with pytest.raises(ScenarioError, match="missing.csv: cannot read"):
        Table.from_csv(tmp_path / "missing.csv", "v")
    (tmp_path / "bad.csv").write_text("time,v\n0,1\n1,oops\n")
    with pytest.raises(ScenarioError, match="bad.csv: line 3"):
        Table.from_csv(tmp_path / "bad.csv", "v")


@pytest.mark.parametrize(
    ("d", "pattern"),
    [
        ({"type": "stepp"}, r"sc: sources.u.type: unknown source type 'stepp'; expected one of"),
        ({"value": 1}, "sc: sources.u: missing field 'type'"),
        (
            {"type": "step", "time": 1},
            r"missing field 'after'; a step source has fields time, after",
        ),
        ({"type": "constant", "value": 1, "unit": "m"}, "unknown field 'unit'"),
        (
            {"type": "sine", "amplitude": "big", "frequency": 1},
            r"sources.u.amplitude: expected a number",
        ),
        ({"type": "constant", "value": True}, r"sources.u.value: expected a number, got True"),
        ({"type": "constant", "value": math.inf}, "expected a finite number"),
        (
            {"type": "ramp", "start_time": 2, "slope": 1, "stop_time": 1},
            r"sources.u.stop_time: .*before",
        ),
        ({"type": "table", "times": [0, 1], "values": [1]}, "2 times but 1 values"),
        (
            {"type": "table", "times": [1, 0], "values": [1, 2]},
            r"sources.u.times\[1\]: times must not",
        ),
        ({"type": "table", "times": [], "values": []}, "at least one point"),
        ({"type": "table", "times": [0], "values": [1], "interpolation": "cubic"}, "interpolation"),
        ({"type": "table", "file": "x.csv"}, "missing field 'column'"),
        ({"type": "table", "file": "x.csv", "column": "v", "times": [0]}, "unknown field 'times'"),
        ([1, 2], "expected a table"),
    ],
)
def test_source_from_dict_errors_name_where_and_field(d, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        source_from_dict(d, "sc: sources.u")
