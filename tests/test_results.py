"""Results, their CSV form and the incremental writer (wmr_cosim.engine.results)."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from wmr_cosim.engine.results import Recorder, Result, RowWriter, partial_path
from wmr_cosim.errors import ResultsFileError, WmrCosimError


def make(n: int = 3) -> Result:
    return Result.from_columns(
        {"time": np.arange(n) * 0.1, "a.x": np.arange(n) ** 2, "b.y[1,2]": -np.arange(n)}
    )


@settings(max_examples=50, deadline=None)
@given(
    hnp.arrays(
        np.float64, st.tuples(st.integers(0, 20), st.just(3)), elements=st.floats(allow_nan=True)
    )
)
def test_csv_round_trip_is_exact(tmp_path_factory, values):
    path = tmp_path_factory.mktemp("csv") / "r.csv"
    data = np.empty(len(values), dtype=[("time", "f8"), ("p.v", "f8"), ("q.w", "f8")])
    data.view(np.float64).reshape(len(values), 3)[:] = values
    Result(data).to_csv(path)
    back = Result.from_csv(path)
    assert back.variables == ["p.v", "q.w"]
    got, want = back.data.view(np.float64), data.view(np.float64)
    nan = np.isnan(want)
    np.testing.assert_array_equal(np.isnan(got), nan)
    # Bit for bit (so -0.0 stays -0.0); NaN only as NaN, its sign and payload are not kept.
    np.testing.assert_array_equal(got[~nan].view(np.int64), want[~nan].view(np.int64))


def test_csv_header_and_names_with_commas(tmp_path):
    result = make()
    path = result.to_csv(tmp_path / "r.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == 'time,a.x,"b.y[1,2]"'
    assert lines[2] == "0.1,1.0,-1.0"
    back = Result.from_csv(path)
    assert back.variables == ["a.x", "b.y[1,2]"]
    np.testing.assert_array_equal(back["b.y[1,2]"], [0.0, -1.0, -2.0])


def test_result_access():
    result = make(4)
    assert len(result) == 4 and "a.x" in result and "time" in result and "z" not in result
    assert result.names == ["time", "a.x", "b.y[1,2]"]
    assert result.variables == ["a.x", "b.y[1,2]"]
    np.testing.assert_array_equal(result.time, result["time"])
    with pytest.raises(KeyError, match="no recorded variable 'z'; recorded: a.x"):
        result["z"]
    with pytest.raises(ValueError, match="first field is 'time'"):
        Result(np.zeros(2, dtype=[("a", "f8")]))
    assert "4 rows" in repr(result)


def test_from_csv_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,a\n0,1\n")
    with pytest.raises(ResultsFileError, match="must start with 'time'"):
        Result.from_csv(bad)
    bad.write_text("time,a\n0,1,2\n")
    with pytest.raises(ResultsFileError, match="line 2: 3 values for 2 columns"):
        Result.from_csv(bad)
    with pytest.raises(ResultsFileError, match="cannot read"):
        Result.from_csv(tmp_path / "missing.csv")


def test_to_pandas_without_pandas_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # makes "import pandas" fail
    with pytest.raises(WmrCosimError, match="needs pandas"):
        make().to_pandas()


def test_to_pandas_with_pandas():
    pd = pytest.importorskip("pandas")
    frame = make().to_pandas()
    assert isinstance(frame, pd.DataFrame) and list(frame.columns) == ["a.x", "b.y[1,2]"]


def test_row_writer_writes_partial_then_renames(tmp_path):
    path = tmp_path / "sub" / "out.csv"
    writer = RowWriter(path, ["a.x"])
    writer.write(np.array([[0.0, 1.0], [0.5, 2.0]]))
    writer.flush()
    # While running, rows are on disk in FILE.partial and FILE does not exist yet.
    assert partial_path(path).read_text() == "time,a.x\n0.0,1.0\n0.5,2.0\n"
    assert not path.exists()
    writer.write(np.array([[1.0, 3.0]]))
    assert writer.close() == path
    assert path.read_text() == "time,a.x\n0.0,1.0\n0.5,2.0\n1.0,3.0\n"
    assert not partial_path(path).exists()
    assert writer.rows_written == 3


def test_row_writer_writes_long_blocks_exactly_across_its_slices(tmp_path):
    rng = np.random.default_rng(7)
    rows = np.column_stack([np.arange(2503) * 1e-3, rng.normal(size=(2503, 3))])
    rows[17, 2] = np.nan
    path = tmp_path / "out.csv"
    writer = RowWriter(path, ["a", "b", "c"])
    writer.write(rows[:5])
    writer.write(rows[5:])  # one call longer than the writer's slice of rows
    writer.close()
    back = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(back, rows)  # shortest repr round-trips exactly
    assert writer.rows_written == len(rows)


def test_row_writer_discard_keeps_the_old_file(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old")
    writer = RowWriter(path, ["a.x"])
    writer.discard()
    assert path.read_text() == "old" and not partial_path(path).exists()


def test_recorder_result_is_truncated_copy_until_full():
    recorder = Recorder(["a.x"], 3)
    recorder.rows[0] = [0.0, 1.0]
    recorder.count = 1
    partial = recorder.result()
    assert len(partial) == 1 and partial.variables == ["a.x"]
    recorder.rows[0, 1] = 5.0
    assert partial["a.x"][0] == 1.0  # a copy, not a view of the buffer
    recorder.count = 3
    assert recorder.result().data is recorder.data


# --- integer columns and the units sidecar -------------------------------------------------


def test_integer_columns_are_written_as_integers_and_units_go_to_a_sidecar(tmp_path):
    data = Result.from_columns(
        {"time": [0.0, 0.5], "a.n": [97.0, -3.0], "a.flag": [1.0, 0.0], "a.x": [0.1, 2.0]}
    ).data
    result = Result(data, units={"time": "s", "a.x": "m"}, integer_names=["a.n", "a.flag"])
    path = result.to_csv(tmp_path / "results.csv")
    assert path.read_text() == "time,a.n,a.flag,a.x\n0.0,97,1,0.1\n0.5,-3,0,2.0\n"
    sidecar = tmp_path / "results.units.json"
    assert json.loads(sidecar.read_text()) == {
        "time": "s",
        "a.n": None,
        "a.flag": None,
        "a.x": "m",
    }
    back = Result.from_csv(path)
    np.testing.assert_array_equal(back.data, result.data)
    assert back.integer_names == {"a.n", "a.flag"}
    assert back.units["a.x"] == "m"
    assert back.to_csv(tmp_path / "again.csv").read_text() == path.read_text()


def test_row_writer_writes_the_units_when_the_csv_appears_and_not_on_discard(tmp_path):
    rows = np.array([[0.0, 5.0, 0.25]])
    units = {"time": "s", "a.n": None, "a.x": "rad"}
    writer = RowWriter(tmp_path / "kept.csv", ["a.n", "a.x"], units=units, integer_names=["a.n"])
    writer.write(rows)
    assert not (tmp_path / "kept.units.json").exists()  # not before the CSV exists
    writer.close()
    assert (tmp_path / "kept.csv").read_text() == "time,a.n,a.x\n0.0,5,0.25\n"
    assert json.loads((tmp_path / "kept.units.json").read_text()) == units
    dropped = RowWriter(tmp_path / "dropped.csv", ["a.n", "a.x"], units=units)
    dropped.discard()
    assert not (tmp_path / "dropped.units.json").exists()


def test_master_records_integer_boolean_enumeration_as_integers_with_units(stair_fmu, tmp_path):
    from wmr_cosim.engine.master import CoSimulation, InstanceSpec

    csv_path = tmp_path / "results.csv"
    sim = CoSimulation(
        [InstanceSpec("stair", stair_fmu, parameters={"stop_at": 0.3, "offset": 95})],
        [],
        stop_time=1.0,
        base_step=0.1,
        output_csv=csv_path,
    )
    result = sim.run()
    lines = csv_path.read_text().splitlines()
    # the C FMU's outputs in model-description order: y (Real), counter, odd, phase
    assert lines[0] == "time,stair.y,stair.counter,stair.odd,stair.phase"
    # time is t0 + n h (3 * 0.1 is 0.30000000000000004); y is the FMU's own stop_at
    assert lines[1:] == [
        "0.0,0.0,95,1,1",
        "0.1,0.1,96,0,1",
        "0.2,0.2,97,1,1",
        "0.30000000000000004,0.3,98,0,2",
    ]
    assert json.loads((tmp_path / "results.units.json").read_text()) == {
        "time": "s",
        "stair.y": "s",
        "stair.counter": None,
        "stair.odd": None,
        "stair.phase": None,
    }
    assert result.integer_names == {"stair.counter", "stair.odd", "stair.phase"}


def test_a_run_too_long_for_memory_records_into_a_memory_mapped_file(monkeypatch):
    """Rows beyond the in-memory limit move to a memory-mapped file, exact and still growing."""
    from wmr_cosim.engine import results

    monkeypatch.setattr(results, "IN_MEMORY_ROWS_BYTES", 1024**2)  # 1 MiB instead of 256
    recorder = results.Recorder(["a.x", "a.y", "a.z"], 10**9)  # 32 bytes a row
    assert not isinstance(recorder.data, np.memmap)  # a run starts in memory
    rows = recorder.rows
    for k in range(100_000):  # 3.2 MB: past the limit
        if k >= len(rows):
            rows = recorder.grow()
        rows[k] = (k * 0.1, k, 2 * k, 3 * k)
        recorder.count = k + 1
    assert isinstance(recorder.data, np.memmap)
    assert len(recorder.data) < 2 * 100_000 + 4096  # it grows with the rows, not the run
    result = recorder.result()
    assert len(result) == 100_000
    np.testing.assert_array_equal(result["a.z"], 3 * np.arange(100_000))
    np.testing.assert_array_equal(result.time, np.arange(100_000) * 0.1)
