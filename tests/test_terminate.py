"""An FMU's request to end the simulation (fmi2Discard + fmi2Terminated) ends the run normally.

The FMU is tests/fmu_sources/c_stair (C, built by the ``stair_fmu`` fixture): like the
Reference-FMUs' Stair it stops at ``stop_at`` and reports that time as its last successful one.
The reference for a lone FMU is ``fmpy.simulate_fmu``, which records a last row at that time.
"""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest

from wmr_cosim.engine.master import CoSimulation, InstanceSpec
from wmr_cosim.engine.results import Result
from wmr_cosim.errors import FMUError

H = 0.1  # s


def stair_alone(fmu: Path, **parameters: object) -> CoSimulation:
    return CoSimulation(
        [InstanceSpec("stair", fmu, parameters=dict(parameters))],
        [],
        stop_time=2.0,
        base_step=H,
    )


@pytest.mark.parametrize("stop_at", [0.9, 0.95])
def test_lone_fmu_ends_where_it_asks_with_every_row_as_fmpy_records_them(stair_fmu, stop_at):
    sim = stair_alone(stair_fmu, stop_at=stop_at)
    result = sim.run()
    reference = fmpy.simulate_fmu(
        str(stair_fmu), stop_time=2.0, output_interval=H, start_values={"stop_at": stop_at}
    )
    assert result["time"][-1] == stop_at  # the row at the requested time is kept
    assert len(result) == len(reference)
    # fmpy advances time with t += h; our grid is t0 + n h: the same times to rounding
    np.testing.assert_allclose(result["time"], reference["time"], rtol=0, atol=1e-12)
    for name in ("y", "counter", "phase", "odd"):
        np.testing.assert_allclose(result[f"stair.{name}"], reference[name], atol=1e-12)
    assert result["stair.phase"][-1] == 2  # finished
    assert sim.termination is not None
    assert sim.termination.instance == "stair"
    assert sim.termination.requested_time == stop_at
    assert sim.termination.end_time == stop_at
    assert "asked to end the simulation at t=" + f"{stop_at:g}" in str(sim.termination)


def test_fmu_that_never_asks_runs_to_the_stop_time(stair_fmu):
    sim = stair_alone(stair_fmu, may_terminate=False)
    result = sim.run()
    assert result["time"][-1] == pytest.approx(2.0)
    assert len(result) == 21
    assert sim.termination is None


def test_others_complete_the_step_and_the_last_row_is_complete(stair_fmu, helper_fmus, tmp_path):
    # The clock records how it was stepped: it must have reached t = 0.9 with the stair, and
    # the last row (at a step that records no row otherwise) must hold its fresh outputs.
    csv_path = tmp_path / "run.csv"
    sim = CoSimulation(
        [
            InstanceSpec("clock", helper_fmus["tst_clock"]),
            InstanceSpec("stair", stair_fmu, parameters={"stop_at": 0.9}),
        ],
        [],
        stop_time=2.0,
        base_step=H,
        record_interval=0.4,
        output_csv=csv_path,
    )
    result = sim.run()
    np.testing.assert_allclose(result["time"], [0.0, 0.4, 0.8, 0.9], atol=1e-12)
    assert result["clock.n_steps"][-1] == 9
    assert result["clock.t_end"][-1] == pytest.approx(0.9, abs=1e-12)
    assert result["stair.counter"][-1] == 9
    assert sim.termination is not None and sim.termination.end_time == pytest.approx(0.9)
    np.testing.assert_array_equal(Result.from_csv(csv_path).data, result.data)


def test_request_inside_a_step_of_several_instances_ends_at_the_last_common_point(
    stair_fmu, helper_fmus
):
    sim = CoSimulation(
        [
            InstanceSpec("stair", stair_fmu, parameters={"stop_at": 0.95}),
            InstanceSpec("clock", helper_fmus["tst_clock"]),
        ],
        [],
        stop_time=2.0,
        base_step=H,
    )
    result = sim.run()
    assert result["time"][-1] == pytest.approx(0.9, abs=1e-12)
    assert result["clock.n_steps"][-1] == 9  # no row mixes times
    assert sim.termination is not None
    assert sim.termination.requested_time == 0.95
    assert sim.termination.end_time == pytest.approx(0.9, abs=1e-12)
    assert "inside a communication step" in str(sim.termination)


def test_pythonfmu_do_step_false_is_a_request_to_end_at_the_step_start(helper_fmus):
    # pythonfmu answers fmi2Discard with fmi2Terminated true and the step's start time
    sim = CoSimulation(
        [InstanceSpec("fail", helper_fmus["tst_fail"], parameters={"mode": 1})],
        [],
        stop_time=1.0,
        base_step=H,
    )
    result = sim.run()
    assert result["time"][-1] == pytest.approx(0.5, abs=1e-12)
    assert sim.termination is not None and sim.termination.requested_time == pytest.approx(0.5)


def test_discard_without_terminated_is_still_a_failure_with_the_rows_kept(stair_fmu):
    sim = stair_alone(stair_fmu, stop_at=0.9, report_terminated=False)
    with pytest.raises(FMUError) as info:
        sim.run()
    assert (info.value.status, info.value.call) == ("discard", "fmi2DoStep")
    assert "discarded the step" in str(info.value)
    assert info.value.result["time"][-1] == pytest.approx(0.8, abs=1e-12)
    assert sim.termination is None
