"""The co-simulation master on small pythonfmu test FMUs (tests/fmu_sources).

FMUs (built once per session by the ``helper_fmus`` fixture):
    TstIntegrator  x <- x + h * (k * u), x(0) = x0; no direct feedthrough
    TstGain        y = k * u, with direct feedthrough from u
    TstClock       reports how it was stepped: t_start, h_last, t_end, n_steps, odd
    TstFail        misbehaves at fail_time (raise, discard, fail in init, warn, NaN output)
    TstUnits       outputs/inputs with units and a declared type

Expected values are computed with the same floating-point operations as the FMUs, so most
comparisons are exact.
"""

from __future__ import annotations

import logging
import math
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Constant, Step
from wmr_cosim.errors import (
    AlgebraicLoopError,
    ConnectionSpecError,
    FMUError,
    FMULoadError,
    NonFiniteValueError,
    ScenarioError,
    WmrCosimError,
)


@pytest.fixture()
def fmus(helper_fmus: dict[str, Path]) -> dict[str, Path]:
    return {
        "integrator": helper_fmus["tst_integrator"],
        "gain": helper_fmus["tst_gain"],
        "clock": helper_fmus["tst_clock"],
        "fail": helper_fmus["tst_fail"],
        "units": helper_fmus["tst_units"],
    }


@pytest.fixture()
def private_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Point tempfile at an empty folder, so a test can see what the master leaves behind."""
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def spec(name: str, fmu: Path, step_multiple: int = 1, **parameters: object) -> InstanceSpec:
    return InstanceSpec(name, fmu, step_multiple=step_multiple, parameters=dict(parameters))


def conn(source: str, target: str) -> Connection:
    return Connection(source, target)


# --- results of simple systems ---------------------------------------------------------------


def test_integrator_fed_by_constant_source_gives_x_equal_t_at_grid_points(fmus):
    # h = 1/8 is exact in binary, so x_n = n*h holds to the last bit.
    sim = CoSimulation(
        [spec("integ", fmus["integrator"])],
        [],
        sources={"integ.u": Constant(1.0)},
        stop_time=2.0,
        base_step=0.125,
    )
    result = sim.run()
    assert len(result) == 17
    np.testing.assert_array_equal(result["integ.x"], result["time"])
    np.testing.assert_array_equal(result["time"], np.arange(17) * 0.125)


def test_feedback_integrator_and_gain_gauss_seidel_and_jacobi_recursions(fmus):
    # x' = -k x, integrator then gain. Gauss-Seidel: the gain steps with the integrator's new
    # x_{n+1}, so y_{n+1} = -k x_{n+1} and x_{n+1} = x_n + h * (1 * (-k * x_n)) = (1 - k h) x_n.
    # Jacobi: the gain steps with the x_n it saw at t_n, so y_{n+1} = -k x_n and
    # x_{n+1} = x_n + h * y_n: a two-step recursion (y_0 = -k x_0 from the initial propagation).
    k, h, n = 2.0, 0.05, 40
    gs_x, gs_y = [1.0], [-k * 1.0]
    ja_x, ja_y = [1.0], [-k * 1.0]
    for _ in range(n):
        gs_x.append(gs_x[-1] + h * (1.0 * gs_y[-1]))
        gs_y.append(-k * gs_x[-1])
        ja_x.append(ja_x[-1] + h * (1.0 * ja_y[-1]))
        ja_y.append(-k * ja_x[-2])
    expected = {"gauss-seidel": (gs_x, gs_y), "jacobi": (ja_x, ja_y)}
    for algorithm, (x, y) in expected.items():
        sim = CoSimulation(
            [spec("integ", fmus["integrator"], x0=1.0), spec("gain", fmus["gain"], k=-k)],
            [conn("integ.x", "gain.u"), conn("gain.y", "integ.u")],
            stop_time=n * h,
            base_step=h,
            algorithm=algorithm,
        )
        assert sim.execution_order() == ["integ", "gain"]
        result = sim.run()
        np.testing.assert_array_equal(result["integ.x"], x)
        np.testing.assert_array_equal(result["gain.y"], y)
    np.testing.assert_allclose(gs_x, (1 - k * h) ** np.arange(n + 1), rtol=1e-12)
    assert not np.array_equal(gs_x, ja_x)


def test_two_integrator_oscillator_gauss_seidel_is_symplectic_euler_jacobi_explicit(fmus):
    # a' = b, b' = -a. Gauss-Seidel (a first): b sees the new a -> symplectic Euler.
    # Jacobi: both see the values at t_n -> explicit Euler, whose a^2 + b^2 grows by (1 + h^2).
    h, n = 0.1, 50

    def expected(gauss_seidel: bool) -> tuple[list[float], list[float]]:
        a, b = [1.0], [0.0]
        for _ in range(n):
            a_new = a[-1] + h * (1.0 * b[-1])
            b.append(b[-1] + h * (-1.0 * (a_new if gauss_seidel else a[-1])))
            a.append(a_new)
        return a, b

    results = {}
    for algorithm in ("gauss-seidel", "jacobi"):
        sim = CoSimulation(
            [
                spec("a", fmus["integrator"], k=1.0, x0=1.0),
                spec("b", fmus["integrator"], k=-1.0),
            ],
            [conn("b.x", "a.u"), conn("a.x", "b.u")],
            stop_time=n * h,
            base_step=h,
            algorithm=algorithm,
        )
        results[algorithm] = sim.run()
        a, b = expected(algorithm == "gauss-seidel")
        np.testing.assert_array_equal(results[algorithm]["a.x"], a)
        np.testing.assert_array_equal(results[algorithm]["b.x"], b)
    jac = results["jacobi"]
    energy = jac["a.x"] ** 2 + jac["b.x"] ** 2
    np.testing.assert_allclose(energy, (1 + h * h) ** np.arange(n + 1), rtol=1e-12)
    assert not np.array_equal(results["gauss-seidel"]["b.x"], jac["b.x"])


def test_execution_order_puts_feedthrough_after_its_source_and_uses_new_values(fmus):
    # Listed integ, gain, clock; gain has feedthrough from u, so clock must precede it. The
    # integrator (no feedthrough) is free to go anywhere; it goes after the gain that feeds
    # it, so the chain is stepped in data-flow order and the integrator sees the new value.
    k, h, n = 3.0, 0.25, 12
    sim = CoSimulation(
        [
            spec("integ", fmus["integrator"]),
            spec("gain", fmus["gain"], k=k),
            spec("clock", fmus["clock"]),
        ],
        [conn("clock.t_start", "gain.u"), conn("gain.y", "integ.u")],
        stop_time=n * h,
        base_step=h,
    )
    assert sim.execution_order() == ["clock", "gain", "integ"]
    result = sim.run()
    # After step n the gain holds k * t_n (clock.t_start is the last communication point),
    # and the integrator stepping after it integrates that value over [t_n, t_n+1].
    x = [0.0]
    for step in range(n):
        x.append(x[-1] + h * (k * (step * h)))
    np.testing.assert_array_equal(result["integ.x"], x)
    np.testing.assert_array_equal(result["gain.y"][1:], k * (np.arange(n) * h))


def test_self_connection_without_feedthrough_is_allowed(fmus):
    # x' = x: the integrator's own output fed back is fine, x_{n+1} = x_n + h x_n.
    h, n = 0.125, 16
    sim = CoSimulation(
        [spec("integ", fmus["integrator"], x0=1.0)],
        [conn("integ.x", "integ.u")],
        stop_time=n * h,
        base_step=h,
    )
    x = [1.0]
    for _ in range(n):
        x.append(x[-1] + h * (1.0 * x[-1]))
    np.testing.assert_array_equal(sim.run()["integ.x"], x)


# --- time grid and multi-rate -----------------------------------------------------------------


def test_time_grid_is_t0_plus_n_h_exactly_and_passed_to_do_step(fmus):
    # 0.3 + 10 * 0.1 is not 1.3 in binary; the grid must still be t0 + n*h, never a sum.
    t0, h, n = 0.3, 0.1, 10
    sim = CoSimulation(
        [spec("clock", fmus["clock"])], [], start_time=t0, stop_time=1.3, base_step=h
    )
    result = sim.run()
    grid = t0 + np.arange(n + 1) * h
    np.testing.assert_array_equal(result["time"], grid)
    # The communication point of the step that ended at row k is the grid time of row k-1.
    np.testing.assert_array_equal(result["clock.t_start"][1:], grid[:-1])
    np.testing.assert_array_equal(result["clock.h_last"][1:], np.full(n, h))


def test_record_interval_rows_and_final_row(fmus):
    sim = CoSimulation(
        [spec("clock", fmus["clock"])],
        [],
        stop_time=1.0,
        base_step=0.1,
        record_interval=0.3,
        record=["clock.n_steps"],
    )
    result = sim.run()
    # Every 3rd step plus the last one, which is off the record grid.
    assert result["clock.n_steps"].tolist() == [0, 3, 6, 9, 10]
    np.testing.assert_array_equal(result["time"], np.array([0, 3, 6, 9, 10]) * 0.1)
    assert result.variables == ["clock.n_steps"]


def test_multi_rate_instance_steps_every_m_base_steps_and_holds_its_outputs(fmus):
    h, m, n = 0.01, 10, 50
    sim = CoSimulation(
        [spec("clock", fmus["clock"], step_multiple=m), spec("integ", fmus["integrator"])],
        [conn("clock.t_end", "integ.u")],
        stop_time=n * h,
        base_step=h,
    )
    result = sim.run()
    rows = np.arange(n + 1)
    calls = -(-rows // m)  # ceil(k / m): doStep calls completed by row k
    np.testing.assert_array_equal(result["clock.n_steps"], calls)
    assert set(result["clock.h_last"][1:]) == {m * h}
    # The slow clock's last communication point, as the master computed it.
    starts = np.array([0.0] + [0.0 + (m * (c - 1)) * h for c in calls[1:]])
    np.testing.assert_array_equal(result["clock.t_start"], starts)
    # The fast integrator sees the clock's value held between the clock's steps.
    x = [0.0]
    for step in range(n):
        t_comm = 0.0 + (m * (step // m)) * h
        x.append(x[-1] + h * (1.0 * (t_comm + m * h)))
    np.testing.assert_array_equal(result["integ.x"], x)


def test_integer_and_boolean_outputs_are_recorded_as_floats(fmus):
    sim = CoSimulation([spec("clock", fmus["clock"])], [], stop_time=0.5, base_step=0.1)
    result = sim.run()
    assert result.variables == [
        "clock.t_start",
        "clock.h_last",
        "clock.t_end",
        "clock.n_steps",
        "clock.odd",
    ]
    assert result.data.dtype["clock.odd"] == np.float64
    assert result["clock.odd"].tolist() == [0.0, 1.0, 0.0, 1.0, 0.0, 1.0]


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(stop_time=1.05, base_step=0.1), "stop_time"),
        (dict(stop_time=1.0, base_step=0.1, record_interval=0.25), "record_interval"),
        (dict(stop_time=1.0, base_step=0.0), "base_step"),
        (dict(stop_time=0.0, base_step=0.1), "stop_time"),
        (dict(stop_time=1.0, base_step=0.1, algorithm="newton"), "algorithm"),
        (dict(stop_time=1.0, base_step=0.1, fmu_logging="loud"), "fmu_logging"),
    ],
)
def test_bad_time_grid_or_options_raise_scenario_error_naming_the_field(fmus, kwargs, field):
    sim = CoSimulation([spec("clock", fmus["clock"])], [], **kwargs)
    with pytest.raises(ScenarioError, match=field):
        sim.check()


def test_step_multiple_must_divide_the_run(fmus):
    sim = CoSimulation(
        [spec("clock", fmus["clock"], step_multiple=3)], [], stop_time=1.0, base_step=0.1
    )
    with pytest.raises(ScenarioError, match=r"instance 'clock'.step_multiple.*3"):
        sim.check()


# --- validation ---------------------------------------------------------------------------


def test_algebraic_loop_of_two_gains_names_both(fmus):
    sim = CoSimulation(
        [spec("g1", fmus["gain"]), spec("g2", fmus["gain"])],
        [conn("g1.y", "g2.u"), conn("g2.y", "g1.u")],
        stop_time=1.0,
        base_step=0.1,
    )
    with pytest.raises(AlgebraicLoopError) as info:
        sim.check()
    message = str(info.value)
    assert "g1" in message and "g2" in message
    assert info.value.loop == ["g1.u", "g1.y", "g2.u", "g2.y"]
    assert isinstance(info.value, ConnectionSpecError)


@pytest.mark.parametrize(
    ("connections", "sources", "pattern"),
    [
        ([("nope.y", "gain.u")], {}, "unknown instance 'nope'"),
        ([("gain.yy", "integ.u")], {}, r"has no variable 'yy'; did you mean 'y'"),
        ([("integ.x", "gain.y")], {}, "target 'gain.y' has causality output; it must be an input"),
        ([("gain.u", "integ.u")], {}, "source 'gain.u' has causality input; it must be an output"),
        ([("gain.y", "integ.u"), ("clock.t_end", "integ.u")], {}, "already fed by"),
        ([("gain.y", "integ.u")], {"integ.u": Constant(1.0)}, "already fed by"),
        ([("clock.n_steps", "gain.u")], {}, "type mismatch.*Integer.*Real"),
        ([("units.pos", "units.vel")], {}, r"unit mismatch.*in m but.*expects m/s"),
        ([("units.len_typed", "units.vel")], {}, r"unit mismatch.*in m but"),
        ([("gain", "integ.u")], {}, "expected 'instance.variable'"),
        ([], {"gain.y": Constant(1.0)}, "a source feeds an input"),
        ([], {"clock.t_end": Constant(1.0)}, "a source feeds an input"),
    ],
)
def test_connection_errors(fmus, connections, sources, pattern):
    sim = CoSimulation(
        [
            spec("integ", fmus["integrator"]),
            spec("gain", fmus["gain"]),
            spec("clock", fmus["clock"]),
            spec("units", fmus["units"]),
        ],
        [conn(s, t) for s, t in connections],
        sources=sources,
        stop_time=1.0,
        base_step=0.1,
    )
    with pytest.raises(ConnectionSpecError, match=pattern):
        sim.check()


def test_units_that_agree_through_a_declared_type_connect(fmus):
    sim = CoSimulation(
        [InstanceSpec("units", fmus["units"], unconnected_inputs=("vel",))],
        [conn("units.pos", "units.pos_in")],
        stop_time=1.0,
        base_step=0.1,
    )
    sim.check()


@pytest.mark.parametrize(
    ("instance", "parameters", "pattern"),
    [
        ("gain", {"kk": 1.0}, r"parameter gain.kk: .*no variable 'kk'; did you mean 'k'"),
        ("gain", {"answer": 1}, "parameter gain.answer: is a constant"),
        ("gain", {"two_k": 1.0}, "parameter gain.two_k: has causality local .* cannot be set"),
        ("gain", {"k": "2"}, "parameter gain.k: is Real, expected a finite number, got '2'"),
        ("gain", {"k": True}, "parameter gain.k: is Real"),
        ("gain", {"k": math.nan}, "parameter gain.k: is Real"),
        ("fail", {"mode": 1.0}, "parameter fail.mode: is Integer, expected a 32-bit integer"),
        ("fail", {"label": 3}, "parameter fail.label: is String, expected a string"),
        ("fail", {"mode": 2**31}, "parameter fail.mode: is Integer, expected a 32-bit integer"),
    ],
)
def test_parameter_errors_name_instance_and_variable(fmus, instance, parameters, pattern):
    sim = CoSimulation(
        [spec(instance, fmus[instance], **parameters)], [], stop_time=1.0, base_step=0.1
    )
    with pytest.raises(ScenarioError, match=pattern):
        sim.check()


@pytest.mark.parametrize("name", ["", "a.b", "gain"])
def test_instance_names_must_be_unique_and_dot_free(fmus, name):
    instances = [spec(name, fmus["gain"])]
    if name == "gain":
        instances.append(spec("gain", fmus["gain"]))
    with pytest.raises(ScenarioError, match="instances"):
        CoSimulation(instances, [], stop_time=1.0, base_step=0.1).check()


def test_record_errors(fmus):
    def sim(record: list[str]) -> CoSimulation:
        return CoSimulation(
            [spec("fail", fmus["fail"])], [], stop_time=1.0, base_step=0.1, record=record
        )

    with pytest.raises(ConnectionSpecError, match="record: .*no variable 'z'"):
        sim(["fail.z"]).check()
    with pytest.raises(ConnectionSpecError, match="listed twice"):
        sim(["fail.y", "fail.y"]).check()
    with pytest.raises(ConnectionSpecError, match="String"):
        sim(["fail.label"]).check()


def test_recording_parameters_and_inputs_is_allowed(fmus):
    sim = CoSimulation(
        [spec("gain", fmus["gain"], k=2.5)],
        [],
        sources={"gain.u": Step(time=0.25, after=4.0)},
        stop_time=0.5,
        base_step=0.125,
        record=["gain.u", "gain.k", "gain.y"],
    )
    result = sim.run()
    assert result.variables == ["gain.u", "gain.k", "gain.y"]
    # Sources are sampled at the start of each step and held over it.
    assert result["gain.u"].tolist() == [0.0, 0.0, 0.0, 4.0, 4.0]
    assert result["gain.k"].tolist() == [2.5] * 5
    assert result["gain.y"].tolist() == [0.0, 0.0, 0.0, 10.0, 10.0]


def test_load_errors_name_the_path(fmus, tmp_path):
    missing = tmp_path / "missing.fmu"
    with pytest.raises(FMULoadError, match="missing.fmu: FMU of instance 'x' not found"):
        CoSimulation([spec("x", missing)], [], stop_time=1.0, base_step=0.1).check()

    not_zip = tmp_path / "text.fmu"
    not_zip.write_text("not a zip")
    with pytest.raises(FMULoadError, match="text.fmu: cannot read the FMU"):
        CoSimulation([spec("x", not_zip)], [], stop_time=1.0, base_step=0.1).check()

    def rewrite(name: str, edit) -> Path:
        target = tmp_path / name
        with zipfile.ZipFile(fmus["gain"]) as src, zipfile.ZipFile(target, "w") as dst:
            for item in src.infolist():
                data = edit(item.filename, src.read(item.filename))
                if data is not None:
                    dst.writestr(item, data)
        return target

    def me_only(filename: str, data: bytes) -> bytes:
        if filename == "modelDescription.xml":
            data = data.replace(b"<CoSimulation ", b"<ModelExchange ")
        return data

    def fmi3(filename: str, data: bytes) -> bytes:
        if filename == "modelDescription.xml":
            data = (
                b'<fmiModelDescription fmiVersion="3.0" modelName="TstGain" '
                b'instantiationToken="{0}"><CoSimulation modelIdentifier="TstGain"/>'
                b"<ModelVariables/><ModelStructure/></fmiModelDescription>"
            )
        return data

    def no_binary(filename: str, data: bytes) -> bytes | None:
        return None if filename.startswith("binaries/linux") else data

    cases = [
        (
            "me.fmu",
            me_only,
            "asks for interface 'co-simulation', but the FMU offers only model-exchange",
        ),
        ("v3.fmu", fmi3, r"no binary for this platform \(binaries/x86_64-linux/TstGain.so missing"),
        ("nobin.fmu", no_binary, "no binary for this platform"),
    ]
    for name, edit, pattern in cases:
        path = rewrite(name, edit)
        with pytest.raises(FMULoadError, match=f"{name}: .*{pattern}") as info:
            x = spec("x", path)
            x.interface = "co-simulation"
            CoSimulation([x], [], stop_time=1.0, base_step=0.1).check()
        assert info.value.path == path


# --- failures while running -----------------------------------------------------------------


def failing_system(fmus, mode: int, **kwargs) -> CoSimulation:
    return CoSimulation(
        [spec("integ", fmus["integrator"]), spec("fail", fmus["fail"], mode=mode, label="lbl-77")],
        [],
        sources={"integ.u": Constant(1.0)},
        stop_time=1.0,
        base_step=0.1,
        **kwargs,
    )


def test_fmu_raising_in_do_step_stops_with_fmu_error_and_keeps_partial_results(
    fmus, tmp_path, private_tmp
):
    csv_path = tmp_path / "out" / "run.csv"
    sim = failing_system(fmus, mode=0, output_csv=csv_path)
    with pytest.raises(FMUError) as info:
        sim.run()
    err = info.value
    assert (err.instance, err.time, err.call, err.status) == ("fail", 0.5, "fmi2DoStep", "fatal")
    message = str(err)
    for part in ("'fail'", "t=0.5", "fmi2DoStep", "fatal", "lbl-77: boom at t=0.5", str(csv_path)):
        assert part in message
    # Rows up to and including t = 0.5 were computed (the step from 0.5 failed).
    assert isinstance(err.result, Result)
    np.testing.assert_array_equal(err.result["time"], np.arange(6) * 0.1)
    on_disk = Result.from_csv(csv_path)
    np.testing.assert_array_equal(on_disk.data, err.result.data)
    assert not csv_path.with_name("run.csv.partial").exists()
    assert list(private_tmp.iterdir()) == []  # extraction folder removed after the failure

    # The process is healthy: the same FMUs run again (the failed instance was never touched).
    again = failing_system(fmus, mode=3, fmu_logging="off").run()
    assert again["integ.x"][-1] == pytest.approx(1.0)
    assert list(private_tmp.iterdir()) == []  # and after a successful run


def test_do_step_false_ends_the_run_at_the_step_start(fmus):
    # pythonfmu answers do_step -> False with fmi2Discard, fmi2Terminated true and the step's
    # start as the last successful time: a request to end (tests/test_terminate.py), not an
    # error. A discard without fmi2Terminated is still an FMUError (also there).
    sim = failing_system(fmus, mode=1)
    result = sim.run()
    assert result["time"][-1] == 0.5
    assert sim.termination is not None and sim.termination.instance == "fail"


def test_failure_in_initialization_names_the_call_and_keeps_an_older_csv(fmus, tmp_path):
    csv_path = tmp_path / "run.csv"
    csv_path.write_text("time,old\n0.0,1.0\n")
    with pytest.raises(FMUError) as info:
        failing_system(fmus, mode=2, output_csv=csv_path, start_time=0.0).run()
    err = info.value
    assert (err.call, err.time, err.instance) == ("fmi2ExitInitializationMode", 0.0, "fail")
    assert "lbl-77: refusing to initialize" in str(err)
    assert len(err.result) == 0
    assert csv_path.read_text() == "time,old\n0.0,1.0\n"  # nothing computed, nothing replaced
    assert not csv_path.with_name("run.csv.partial").exists()


def test_non_finite_fmu_output_is_not_passed_on(fmus):
    sim = CoSimulation(
        [spec("fail", fmus["fail"], mode=4), spec("gain", fmus["gain"])],
        [conn("fail.y", "gain.u")],
        stop_time=1.0,
        base_step=0.1,
    )
    with pytest.raises(NonFiniteValueError) as info:
        sim.run()
    message = str(info.value)
    # fail.y turns NaN after the step from 0.5; the gain would receive it at t = 0.5 (it steps
    # after fail in the Gauss-Seidel order).
    assert "gain.u (from fail.y)" in message and "nan" in message and "t=0.5" in message
    assert isinstance(info.value, FMUError)
    assert info.value.result["time"][-1] == pytest.approx(0.5)


def test_non_finite_source_value_is_not_passed_on(fmus):
    sim = CoSimulation(
        [spec("gain", fmus["gain"])],
        [],
        sources={"gain.u": lambda t: math.inf if t >= 0.25 else 1.0},
        stop_time=1.0,
        base_step=0.125,
    )
    with pytest.raises(NonFiniteValueError, match=r"inf for input gain.u \(from source .*t=0.25"):
        sim.run()


def test_huge_finite_inputs_are_not_mistaken_for_non_finite(fmus):
    # Large finite values (1e308 + 1e308 would overflow) must pass the inner loop's NaN test.
    sim = CoSimulation(
        [spec("units", fmus["units"])],
        [],
        sources={"units.vel": Constant(1e308), "units.pos_in": Constant(1e308)},
        stop_time=0.2,
        base_step=0.1,
        record=["units.vel"],
    )
    assert sim.run()["units.vel"].tolist() == [1e308] * 3


def test_fmu_warnings_are_forwarded_to_python_logging(fmus, caplog):
    caplog.set_level(logging.DEBUG, logger="wmr_cosim.fmu")
    failing_system(fmus, mode=3).run()
    warnings = [r for r in caplog.records if r.name == "wmr_cosim.fmu"]
    assert len(warnings) == 5  # t = 0.5 .. 0.9
    assert all(r.levelno == logging.WARNING for r in warnings)
    assert (
        "fail" in warnings[0].getMessage()
        and "lbl-77: careful at t=0.5" in warnings[0].getMessage()
    )

    caplog.clear()
    failing_system(fmus, mode=3, fmu_logging="error").run()
    assert [r for r in caplog.records if r.name == "wmr_cosim.fmu"] == []


def test_log_messages_go_to_the_instance_that_sent_them(fmus):
    # fmpy's logger proxy is process-global; the master must still attribute messages right.
    sim = CoSimulation(
        [
            spec("first", fmus["fail"], mode=0, label="from-first", fail_time=0.3),
            spec("second", fmus["fail"], mode=3, label="from-second", fail_time=0.0),
        ],
        [],
        stop_time=1.0,
        base_step=0.1,
    )
    with pytest.raises(FMUError) as info:
        sim.run()
    assert info.value.instance == "first"
    assert "from-first: boom" in str(info.value)
    assert "from-second" not in str(info.value)


# --- output ---------------------------------------------------------------------------------


def test_output_csv_matches_the_result_exactly(fmus, tmp_path, private_tmp):
    csv_path = tmp_path / "res.csv"
    with CoSimulation(
        [spec("a", fmus["integrator"], x0=1.0), spec("b", fmus["integrator"], k=-1.0)],
        [conn("b.x", "a.u"), conn("a.x", "b.u")],
        stop_time=3.0,
        base_step=0.1,
        output_csv=csv_path,
    ) as sim:
        result = sim.run()
    assert csv_path.read_text().splitlines()[0] == "time,a.x,b.x"
    np.testing.assert_array_equal(Result.from_csv(csv_path).data, result.data)
    assert not csv_path.with_name("res.csv.partial").exists()
    assert list(private_tmp.iterdir()) == []


def test_rows_reach_the_partial_file_while_running(fmus, tmp_path, monkeypatch):
    import wmr_cosim.engine.algorithms as algorithms

    # Flush at every step instead of every second, then look at the file from inside the run.
    monkeypatch.setattr(algorithms, "FLUSH_PERIOD", 0.0)
    monkeypatch.setattr(algorithms, "PROGRESS_PERIOD", 0.0)
    csv_path = tmp_path / "live.csv"
    seen: dict[float, list[str]] = {}

    def probe(t: float) -> float:
        if abs(t - 0.5) < 1e-9:
            seen[t] = csv_path.with_name("live.csv.partial").read_text().splitlines()
        return 1.0

    CoSimulation(
        [spec("integ", fmus["integrator"])],
        [],
        sources={"integ.u": probe},
        stop_time=1.0,
        base_step=0.1,
        output_csv=csv_path,
    ).run()
    (lines,) = seen.values()
    assert lines[0] == "time,integ.x"
    assert [float(line.split(",")[0]) for line in lines[1:]] == pytest.approx(
        [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    )
    assert not csv_path.with_name("live.csv.partial").exists() and csv_path.exists()


def test_any_exception_still_cleans_up_and_saves_rows(fmus, tmp_path, private_tmp):
    def broken(t: float) -> float:
        if t > 0.25:
            raise ZeroDivisionError("source broke")
        return 1.0

    csv_path = tmp_path / "r.csv"
    sim = CoSimulation(
        [spec("integ", fmus["integrator"]), spec("clock", fmus["clock"])],
        [],
        sources={"integ.u": broken},
        stop_time=1.0,
        base_step=0.125,
        output_csv=csv_path,
    )
    with pytest.raises(ZeroDivisionError):
        sim.run()
    assert list(private_tmp.iterdir()) == []
    assert Result.from_csv(csv_path)["time"].tolist() == [0.0, 0.125, 0.25, 0.375]


def test_progress_bar_goes_to_stderr(fmus, capsys):
    CoSimulation(
        [spec("clock", fmus["clock"])], [], stop_time=1.0, base_step=0.1, progress=True
    ).run()
    assert "co-simulation" in capsys.readouterr().err


def test_errors_are_wmr_cosim_errors():
    for cls in (ScenarioError, ConnectionSpecError, AlgebraicLoopError, FMUError, FMULoadError):
        assert issubclass(cls, WmrCosimError)


def test_pythonfmu_script_that_only_reexports_survives_many_instantiations(helper_fmus):
    # Without the master's guard against pythonfmu 0.7.0's stray Py_DECREF, the second run
    # fails to instantiate ("bad argument to internal function") and the process crashes later.
    import gc

    for _ in range(5):
        sim = CoSimulation(
            [spec("a", helper_fmus["tst_reexport"]), spec("b", helper_fmus["tst_reexport"])],
            [],
            stop_time=0.25,
            base_step=0.125,
        )
        assert sim.run()["a.y"].tolist() == [1.0, 0.125, 0.25]
        gc.collect()


def test_helper_fmus_pass_fmpy_validation(helper_fmus):
    from fmpy.validation import validate_fmu

    for name, path in helper_fmus.items():
        assert validate_fmu(str(path)) == [], name


# --- the inner loop's two call paths and its schedule ----------------------------------------


def _two_rate_system(fmus, stop: float = 1.2) -> CoSimulation:
    """Clocks at periods 3 h and 4 h (common period 12 h) feeding integrators."""
    return CoSimulation(
        [
            spec("slow", fmus["clock"], step_multiple=3),
            spec("slower", fmus["clock"], step_multiple=4),
            spec("a", fmus["integrator"]),
            spec("b", fmus["integrator"], step_multiple=2),
        ],
        [conn("slow.t_end", "a.u"), conn("slower.t_end", "b.u")],
        stop_time=stop,
        base_step=0.01,
    )


def test_schedule_over_the_common_period_steps_each_instance_on_its_own_grid(fmus):
    result = _two_rate_system(fmus).run()
    rows = np.arange(len(result["time"]))
    for name, m in (("slow", 3), ("slower", 4)):
        np.testing.assert_array_equal(result[f"{name}.n_steps"], -(-rows // m))
        assert set(result[f"{name}.h_last"][1:]) == {m * 0.01}


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_cffi_and_ctypes_calls_give_bit_identical_runs(fmus, monkeypatch, algorithm):
    import wmr_cosim.engine.instance as instance

    def system() -> CoSimulation:
        return CoSimulation(
            [spec("integ", fmus["integrator"], x0=1.0), spec("gain", fmus["gain"], k=-2.0)],
            [conn("integ.x", "gain.u"), conn("gain.y", "integ.u")],
            stop_time=1.0,
            base_step=0.01,
            algorithm=algorithm,
        )

    assert instance._ffi() is not None  # cffi is a dependency: the fast path is the tested one
    fast = system().run()
    monkeypatch.setattr(instance, "_ffi", lambda: None)
    slow = system().run()
    assert fast.variables == slow.variables
    for name in fast.variables:
        np.testing.assert_array_equal(fast[name], slow[name], err_msg=name)
    if algorithm == "gauss-seidel":  # and it is the recursion of the test above
        np.testing.assert_allclose(fast["integ.x"], (1 - 2.0 * 0.01) ** np.arange(101), rtol=1e-12)


def test_a_run_whose_rows_would_not_fit_in_memory_says_so_before_it_starts(
    fmus, monkeypatch, caplog
):
    """Every row is kept (docs/reliability.md, Memory): a long run says what that costs."""
    import wmr_cosim.engine.master as master

    def system(stop_time: float) -> CoSimulation:
        return CoSimulation(
            [spec("integ", fmus["integrator"], x0=1.0), spec("gain", fmus["gain"], k=-2.0)],
            [conn("integ.x", "gain.u"), conn("gain.y", "integ.u")],
            stop_time=stop_time,
            base_step=0.01,
        )

    # 101 rows of time and the 2 outputs: 2424 bytes; a threshold just below it warns
    assert master.recorded_bytes(system(1.0)._plan()[0]) == 101 * 3 * 8
    monkeypatch.setattr(master, "MEMORY_WARNING_BYTES", 101 * 3 * 8 - 1)
    with caplog.at_level(logging.WARNING, logger="wmr_cosim.engine.master"):
        system(1.0).run()
    assert any("GiB by the end" in r.getMessage() for r in caplog.records)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="wmr_cosim.engine.master"):
        system(0.5).run()  # 51 rows: below the threshold, nothing said
    assert not any("GiB by the end" in r.getMessage() for r in caplog.records)
