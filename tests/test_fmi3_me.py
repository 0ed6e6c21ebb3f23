"""FMI 3.0 co-simulation and Model Exchange (FMI 2.0 and 3.0) instances in the master.

The references are fmpy's own ``simulate_fmu`` on the same FMU and output grid (same CVode,
same tolerance and max step, so the rows agree to rounding), and analytic recursions for the
mixed FMI 2.0 / 3.0 system. FMUs (built once per module):

* ``Tst3Types`` (pythonfmu3, FMI 3.0 CS): Float64, Int32, Boolean, String, arrays;
* ``Tst3Ball`` (pythonfmu3, FMI 3.0 ME + CS): a bouncing ball, state events;
* ``Tst2Oscillator`` (C, compiled here with gcc against fmpy's FMI 2.0 headers; FMI 2.0 ME
  only): a damped oscillator with an input and a time event.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
from wmr_cosim.engine.solver_options import SolverSettings
from wmr_cosim.errors import ConnectionSpecError, FMULoadError, SetupError

SOURCES3 = Path(__file__).parent / "fmu_sources3"
SOURCES_C = Path(__file__).parent / "fmu_sources_c"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory, helper_fmus: dict[str, Path]) -> dict[str, Path]:
    """The FMI 3.0 test FMUs (built in a child process: their modules must not be imported
    here), the C FMI 2.0 ME FMU and the FMI 2.0 helper FMUs."""
    dest = tmp_path_factory.mktemp("fmi3_fmus")
    code = (
        "import sys\n"
        "from pythonfmu3.builder import FmuBuilder\n"
        "for script in sys.argv[2:]:\n"
        "    print(FmuBuilder.build_FMU(script, dest=sys.argv[1], needsExecutionTool='false',\n"
        "                               canGetAndSetFMUState='true',\n"
        "                               canHandleVariableCommunicationStepSize='true'))\n"
    )
    scripts = [str(SOURCES3 / "tst3_types.py"), str(SOURCES3 / "tst3_ball.py")]
    done = subprocess.run(
        [sys.executable, "-c", code, str(dest), *scripts],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    built = {Path(line).stem: Path(line) for line in done.stdout.split()}
    if shutil.which("gcc"):
        c_fmus = load_c_fmu_builder()
        built["Tst2Oscillator"] = c_fmus.build_fmi2_oscillator(dest)
        built["Tst3Typed"] = c_fmus.build_fmi3_typed(dest)
    return {**helper_fmus, **built}


def load_c_fmu_builder():
    """tests/fmu_sources_c/build_c_fmus.py (shared with bench/bench_fmi3.py)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("build_c_fmus", SOURCES_C / "build_c_fmus.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def column(result, name: str) -> np.ndarray:
    return np.asarray(result[name], dtype=float)


# --- agreement with fmpy's simulate_fmu ----------------------------------------------------


def test_fmi3_cs_types_and_arrays_give_fmpy_rows(fmus):
    values = {"u": 0.75, "k": 2.0, "n": 4, "flip": True, "label": "abc", "w": [1.0, 0.25, -2.0]}
    ref = fmpy.simulate_fmu(
        str(fmus["Tst3Types"]), stop_time=1.0, output_interval=0.05, start_values=values
    )
    res = CoSimulation(
        [InstanceSpec("t", fmus["Tst3Types"], parameters=values)], [], stop_time=1.0, base_step=0.05
    ).run()
    assert res.names == [
        "time", "t.x", "t.y", "t.a[1]", "t.a[2]", "t.a[3]", "t.count", "t.positive",
    ]  # fmt: skip
    assert len(ref) == len(column(res, "time")) == 21
    np.testing.assert_allclose(column(res, "time"), ref["time"], rtol=0, atol=1e-12)
    for name in ("x", "y", "count", "positive"):
        np.testing.assert_allclose(column(res, f"t.{name}"), ref[name], rtol=0, atol=1e-9)
    for i in range(3):
        np.testing.assert_allclose(column(res, f"t.a[{i + 1}]"), ref["a"][:, i], rtol=0, atol=1e-9)
    # and the values mean what the FMU says: y = -gain x (flip), x = k u t
    np.testing.assert_allclose(column(res, "t.x")[-1], 2.0 * 0.75 * 1.0, rtol=1e-12)
    np.testing.assert_allclose(column(res, "t.y")[-1], -2.0 * 1.5, rtol=1e-12)


@pytest.mark.skipif(not shutil.which("gcc"), reason="needs gcc for the C test FMU")
def test_fmi3_float32_and_integer_widths_give_fmpy_rows_and_connect(fmus):
    values = {"u": 0.5, "f": 1.25, "i8": -7, "w": 300, "b": True, "k": 3.0}
    ref = fmpy.simulate_fmu(
        str(fmus["Tst3Typed"]), stop_time=1.0, output_interval=0.1, start_values=values
    )
    res = CoSimulation(
        [
            InstanceSpec("a", fmus["Tst3Typed"], parameters=values),
            InstanceSpec("b", fmus["Tst3Typed"]),
        ],
        [
            Connection("a.f2", "b.f"),  # Float32 -> Float32
            Connection("a.i8p", "b.i8"),  # Int8 -> Int8
            Connection("a.w2", "b.w"),  # UInt16 -> UInt16
            Connection("a.nb", "b.b"),  # Boolean -> Boolean
            Connection("a.x", "b.u"),  # Float64 -> Float64
        ],
        stop_time=1.0,
        base_step=0.1,
    ).run()
    for name in ("x", "f2", "i8p", "w2", "steps", "nb"):
        np.testing.assert_allclose(column(res, f"a.{name}"), ref[name], rtol=0, atol=1e-12)
    # b sees a's outputs: f2 = 2 * 2.5, i8p = -6 + 1, w2 = 2 * 600, nb = not False
    assert column(res, "b.f2")[-1] == 5.0
    assert column(res, "b.i8p")[-1] == -5
    assert column(res, "b.w2")[-1] == 1200
    assert column(res, "b.nb")[-1] == 1.0
    assert column(res, "b.steps")[-1] == 10
    with pytest.raises(
        SetupError, match=r"parameter a.i8: is Int8, expected an integer in \[-128, 127\]"
    ):
        CoSimulation(
            [InstanceSpec("a", fmus["Tst3Typed"], parameters={"i8": 200})],
            [], stop_time=1.0, base_step=0.1,
        ).check()  # fmt: skip
    with pytest.raises(
        ConnectionSpecError, match="type mismatch, 'a.steps' is Int64 but 'b.u' is Float64"
    ):
        CoSimulation(
            [InstanceSpec("a", fmus["Tst3Typed"]), InstanceSpec("b", fmus["Tst3Typed"])],
            [Connection("a.steps", "b.u")], stop_time=1.0, base_step=0.1,
        ).check()  # fmt: skip


def test_fmi3_me_bouncing_ball_gives_fmpy_rows_and_bounces(fmus):
    ref = fmpy.simulate_fmu(
        str(fmus["Tst3Ball"]),
        fmi_type="ModelExchange",
        stop_time=2.0,
        output_interval=0.01,
        record_events=False,
    )
    res = CoSimulation(
        [InstanceSpec("ball", fmus["Tst3Ball"], interface="model-exchange")],
        [],
        stop_time=2.0,
        base_step=0.01,
    ).run()
    assert len(column(res, "ball.h")) == len(ref) == 201
    np.testing.assert_allclose(column(res, "ball.h"), ref["h"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(column(res, "ball.v"), ref["v"], rtol=0, atol=1e-9)
    # independent check: the bounces come where the analytic ball bounces, and it stays up
    v, t = column(res, "ball.v"), column(res, "time")
    bounces = t[1:][np.diff(v) > 0]
    t1 = np.sqrt(2 / 9.81)
    expected = [t1, t1 * (1 + 2 * 0.7), t1 * (1 + 2 * 0.7 + 2 * 0.49)]
    for when in expected:
        assert np.min(np.abs(bounces - when)) <= 0.01
    assert column(res, "ball.h").min() > -1e-9


@pytest.mark.skipif(not shutil.which("gcc"), reason="needs gcc for the C test FMU")
def test_fmi2_me_oscillator_with_time_event_gives_fmpy_rows(fmus):
    ref = fmpy.simulate_fmu(
        str(fmus["Tst2Oscillator"]),
        stop_time=2.0,
        output_interval=0.01,
        record_events=False,
        start_values={"u": 0.3, "c": 0.8},
    )
    res = CoSimulation(
        [InstanceSpec("osc", fmus["Tst2Oscillator"], parameters={"u": 0.3, "c": 0.8})],
        [],
        stop_time=2.0,
        base_step=0.01,
    ).run()
    for name in ("x", "v"):
        np.testing.assert_allclose(column(res, f"osc.{name}"), ref[name], rtol=0, atol=1e-9)


@pytest.mark.skipif(not shutil.which("gcc"), reason="needs gcc for the C test FMU")
def test_me_input_is_held_over_the_step_and_solver_settings_apply(fmus):
    # u fed by a source that jumps at t = 1: the ME plant must see it from the point it is
    # sampled at; compare with fmpy's run of the two halves glued at t = 1 (same solver).
    from wmr_cosim.engine.sources import Step

    tight = SolverSettings(rtol=1e-9, max_step=0.01)
    res = CoSimulation(
        [InstanceSpec("osc", fmus["Tst2Oscillator"], parameters={"t_switch": 5.0}, solver=tight)],
        [],
        sources={"osc.u": Step(time=1.0, before=0.0, after=2.0)},
        stop_time=2.0,
        base_step=0.01,
    ).run()
    # analytic: x'' + c x' + k x = u, k = 4, c = 0.5, x(0) = 1, v(0) = 0, u = 2 H(t - 1)
    from scipy.integrate import solve_ivp

    def rhs(t, y, u):
        return [y[1], -4.0 * y[0] - 0.5 * y[1] + u]

    first = solve_ivp(
        rhs, (0, 1), [1.0, 0.0], args=(0.0,), rtol=1e-11, atol=1e-12, dense_output=True
    )
    second = solve_ivp(
        rhs, (1, 2), first.y[:, -1], args=(2.0,), rtol=1e-11, atol=1e-12, dense_output=True
    )
    t = column(res, "time")
    exact = np.where(t <= 1.0, first.sol(np.minimum(t, 1.0))[0], second.sol(np.maximum(t, 1.0))[0])
    np.testing.assert_allclose(column(res, "osc.x"), exact, rtol=0, atol=1e-6)


# --- one system of FMI 2.0 and 3.0 instances -----------------------------------------------


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_mixed_fmi2_and_fmi3_system_follows_the_analytic_recursion(fmus, algorithm):
    h, n = 0.1, 10
    res = CoSimulation(
        [
            InstanceSpec("integ", fmus["tst_integrator"]),  # FMI 2.0: x' = u, u = 1
            InstanceSpec("t3", fmus["Tst3Types"], parameters={"gain": 3.0}),  # FMI 3.0
            InstanceSpec("t3b", fmus["Tst3Types"], parameters={"n": 2}),  # FMI 3.0, arrays in
            InstanceSpec("gain", fmus["tst_gain"], parameters={"k": 0.5}),  # FMI 2.0
        ],
        [
            Connection("integ.x", "t3.u"),  # FMI 2.0 Real -> FMI 3.0 Float64
            Connection("t3.y", "gain.u"),  # FMI 3.0 Float64 -> FMI 2.0 Real (feedthrough)
            Connection("t3.a", "t3b.w"),  # a whole Float64[3] array
        ],
        sources={"integ.u": lambda t: 1.0},
        stop_time=n * h,
        base_step=h,
        algorithm=algorithm,
    ).run()
    steps = np.arange(n + 1)
    # integ.x_k = k h; t3 integrates the integrator's output: Gauss-Seidel sees the new
    # value (x_{k+1} = x_k + h (k+1) h), Jacobi the old one (x_k + h k h)
    lag = 0 if algorithm == "gauss-seidel" else 1
    expected_x = h * h * (steps * (steps + 1) / 2 - lag * steps)
    np.testing.assert_allclose(column(res, "integ.x"), steps * h, atol=1e-12)
    np.testing.assert_allclose(column(res, "t3.x"), expected_x, atol=1e-12)
    np.testing.assert_allclose(column(res, "t3.y"), 3.0 * expected_x, atol=1e-12)
    # gain (feedthrough) sees t3.y of the same point (Gauss-Seidel) or of the one before
    seen = expected_x[1:] if lag == 0 else expected_x[:-1]
    np.testing.assert_allclose(column(res, "gain.y")[1:], 0.5 * 3.0 * seen, atol=1e-12)
    # t3b's input array is t3's output array: a3 = n x + w3 with x = 0 (u = 0) -> t3.a[3]
    # (held over t3b's step: Gauss-Seidel the new value, Jacobi the one before)
    np.testing.assert_allclose(column(res, "t3b.a[3]")[1:], column(res, "t3.a[3]")[1:] if lag == 0
                               else column(res, "t3.a[3]")[:-1], atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(column(res, "t3.count"), steps)


# --- refusals with a clear message ---------------------------------------------------------


def test_interface_choice_and_its_errors(fmus):
    def check(*specs, connections=()):
        CoSimulation(list(specs), list(connections), stop_time=1.0, base_step=0.1).check()

    with pytest.raises(
        FMULoadError,
        match="asks for interface 'model-exchange', but the FMU offers only co-simulation",
    ):
        check(InstanceSpec("t", fmus["Tst3Types"], interface="model-exchange"))
    with pytest.raises(FMULoadError, match="interface must be one of"):
        check(InstanceSpec("t", fmus["Tst3Types"], interface="modelexchange"))
    with pytest.raises(SetupError, match="solver settings apply to model exchange only"):
        check(InstanceSpec("b", fmus["Tst3Ball"], solver=SolverSettings()))
    with pytest.raises(SetupError, match="rtol"):
        check(
            InstanceSpec("b", fmus["Tst3Ball"], interface="model-exchange",
                         solver=SolverSettings(rtol=2.0))
        )  # fmt: skip
    with pytest.raises(ConnectionSpecError, match=r"shape mismatch.*Float64\[3\].*Float64"):
        check(
            InstanceSpec("a", fmus["Tst3Types"]),
            InstanceSpec("b", fmus["Tst3Types"]),
            connections=[Connection("a.a", "b.u")],
        )
    with pytest.raises(SetupError, match="expected a list of 3 values"):
        check(InstanceSpec("t", fmus["Tst3Types"], parameters={"w": 1.0}))
    with pytest.raises(SetupError, match=r"is Int32, expected an integer in \[-2147483648"):
        check(InstanceSpec("t", fmus["Tst3Types"], parameters={"n": 2**40}))


def test_fmi3_clocks_are_refused_naming_the_instance(fmus, tmp_path):
    source = fmus["Tst3Types"]
    target = tmp_path / "clocked.fmu"
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(
                    b"</ModelVariables>",
                    b'<Clock name="tick" valueReference="999" causality="input" '
                    b'variability="discrete"/></ModelVariables>',
                )
            dst.writestr(item, data)
    with pytest.raises(SetupError, match="instance 'c' \\(clocked.fmu\\) has clocks \\(tick\\)"):
        CoSimulation([InstanceSpec("c", target)], [], stop_time=1.0, base_step=0.1).check()


# --- scenario files: interface and solver fields, info ---------------------------------------


def write_ball_scenario(folder: Path, fmu: Path, extra: str) -> Path:
    path = folder / "ball.toml"
    path.write_text(
        f"""
[scenario]
name = "ball"
stop_time = 1.5
base_step = 0.01

[instances.ball]
fmu = "{fmu}"
{extra}
"""
    )
    return path


def test_toml_interface_and_solver_fields_run_the_me_instance(fmus, tmp_path):
    from wmr_cosim.scenario import load

    extra = 'interface = "model-exchange"\n[instances.ball.solver]\nrtol = 1e-7\n'
    scenario = load(write_ball_scenario(tmp_path, fmus["Tst3Ball"], extra))
    inst = scenario.instances["ball"]
    assert inst.interface == "model-exchange"
    assert inst.solver == SolverSettings(rtol=1e-7)
    with scenario.cosimulation() as sim:
        assert sim.instance_kinds() == {"ball": ("3.0", "model-exchange")}
        res = sim.run()
    ref = fmpy.simulate_fmu(
        str(fmus["Tst3Ball"]), fmi_type="ModelExchange", stop_time=1.5, output_interval=0.01,
        relative_tolerance=1e-7, record_events=False,
    )  # fmt: skip
    np.testing.assert_allclose(column(res, "ball.h"), ref["h"], rtol=0, atol=1e-9)
    # without the field the FMU's co-simulation interface is the default
    plain = load(write_ball_scenario(tmp_path, fmus["Tst3Ball"], ""))
    assert plain.cosimulation().instance_kinds() == {"ball": ("3.0", "co-simulation")}


@pytest.mark.parametrize(
    "extra, pattern",
    [
        (
            'interface = "me"',
            r"instances.ball.interface: expected one of co-simulation, model-exchange",
        ),
        (
            'interface = "co-simulation"\n[instances.ball.solver]\nmethod = "cvode"',
            "apply to interface",
        ),
        (
            "[instances.ball.solver]\nrelative_tolerance = 1e-3",
            r"unknown field .relative_tolerance.",
        ),
        ('[instances.ball.solver]\nmethod = "euler"', r"solver.method: expected one of cvode"),
        ("[instances.ball.solver]\nmax_step = -1", r"solver.max_step: expected a positive"),
    ],
)
def test_toml_interface_and_solver_errors_name_the_field(fmus, tmp_path, extra, pattern):
    from wmr_cosim.errors import ScenarioError
    from wmr_cosim.scenario import load

    with pytest.raises(ScenarioError, match=pattern):
        load(write_ball_scenario(tmp_path, fmus["Tst3Ball"], extra))


def test_info_shows_fmi_version_and_interface(fmus, tmp_path):
    extra = 'interface = "model-exchange"\n[instances.ball.solver]\nmax_step = 0.01\n'
    path = write_ball_scenario(tmp_path, fmus["Tst3Ball"], extra)
    proc = subprocess.run(
        [sys.executable, "-m", "wmr_cosim.cli", "info", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "FMI 3.0 model-exchange" in proc.stdout
    assert "solver cvode, relative tolerance 1e-05, max step 0.01 s" in proc.stdout


# --- the other run paths: adaptive steps (rollback of an ME instance), isolation ------------


@pytest.mark.skipif(not shutil.which("gcc"), reason="needs gcc for the C test FMU")
def test_adaptive_master_rolls_back_an_me_instance_and_stays_on_the_solution(fmus):
    from scipy.integrate import solve_ivp

    from wmr_cosim.engine.adaptive import AdaptiveCoSimulation, AdaptiveSettings

    # a loop of an FMI 3.0 CS integrator and the FMI 2.0 ME oscillator: x3' = x, u = x3
    sim = AdaptiveCoSimulation(
        [
            InstanceSpec("t3", fmus["Tst3Types"]),
            InstanceSpec(
                "osc",
                fmus["Tst2Oscillator"],
                parameters={"t_switch": 5.0},
                solver=SolverSettings(rtol=1e-9, max_step=0.01),
            ),
        ],  # fmt: skip
        [Connection("t3.x", "osc.u"), Connection("osc.x", "t3.u")],
        stop_time=1.0,
        base_step=0.01,
        record_interval=0.1,
        adaptive=AdaptiveSettings(tolerance=1e-6, min_step=0.001, max_step=0.1, initial_step=0.1),
    )
    res = sim.run()
    steps = sim.steps
    assert steps is not None and (np.asarray(steps["accepted"]) == 0).any()  # rolled back
    exact = solve_ivp(
        lambda t, y: [y[1], -4.0 * y[0] - 0.5 * y[1] + y[2], y[0]], (0, 1), [1.0, 0.0, 0.0],
        rtol=1e-11, atol=1e-12, dense_output=True,
    ).sol(column(res, "time"))  # fmt: skip
    # the coupling holds each input over a macro step, a global error of about 0.16 H here
    # (fixed steps: 1.6e-3 at H = 0.01, 1.5e-4 at 0.001); the steps this tolerance takes are
    # about 0.002 s, and a broken rollback would leave the rejected steps' error in the rows
    np.testing.assert_allclose(column(res, "osc.x"), exact[0], rtol=0, atol=3e-4)
    np.testing.assert_allclose(column(res, "t3.x"), exact[2], rtol=0, atol=1e-3)  # its integral


def test_isolated_run_of_fmi3_cs_and_me_instances_gives_the_same_rows(fmus):
    from wmr_cosim.engine.isolate import run_isolated

    def sim() -> CoSimulation:
        return CoSimulation(
            [
                InstanceSpec("ball", fmus["Tst3Ball"], interface="model-exchange"),
                InstanceSpec("t", fmus["Tst3Types"]),
            ],
            [Connection("ball.h", "t.u")],
            stop_time=1.0,
            base_step=0.01,
        )

    here, there = sim().run(), run_isolated(sim(), timeout=300)
    assert here.names == there.names
    for name in here.names:
        np.testing.assert_array_equal(column(here, name), column(there, name))


# --- SSP: FMI 3.0 components and the interface choice survive export and import ------------


def test_ssp_round_trip_carries_fmi3_components_interface_and_solver(fmus, tmp_path):
    from wmr_cosim.scenario import load
    from wmr_cosim.scenario.ssp import export_ssp, load_ssp

    path = tmp_path / "mixed.toml"
    path.write_text(
        f"""
[scenario]
name = "mixed"
stop_time = 1.0
base_step = 0.01

[instances.ball]
fmu = "{fmus["Tst3Ball"]}"
interface = "model-exchange"
[instances.ball.solver]
rtol = 1e-6
max_step = 0.02

[instances.t]
fmu = "{fmus["Tst3Types"]}"
parameters = {{ n = 5, label = "x", flip = true }}

[instances.integ]
fmu = "{fmus["tst_integrator"]}"

[connections]
"t.u" = "ball.h"
"integ.u" = "t.y"
"""
    )
    original = load(path)
    ssp = export_ssp(original, tmp_path / "mixed.ssp")
    back = load_ssp(ssp, extract_dir=tmp_path / "x")
    assert back.instances["ball"].interface == "model-exchange"
    assert back.instances["ball"].solver == SolverSettings(rtol=1e-6, max_step=0.02)
    assert back.instances["t"].interface == "co-simulation"
    assert back.instances["t"].parameters == {"n": 5, "label": "x", "flip": True}
    a, b = original.cosimulation().run(), back.cosimulation().run()
    assert a.names == b.names
    for name in a.names:
        np.testing.assert_array_equal(column(a, name), column(b, name))


def test_ssp_export_refuses_an_array_connection_naming_it(fmus, tmp_path):
    from wmr_cosim.errors import ScenarioError
    from wmr_cosim.scenario import load
    from wmr_cosim.scenario.ssp import export_ssp

    path = tmp_path / "arrays.toml"
    path.write_text(
        f"""
[scenario]
name = "arrays"
stop_time = 1.0
base_step = 0.1

[instances.a]
fmu = "{fmus["Tst3Types"]}"
[instances.b]
fmu = "{fmus["Tst3Types"]}"

[connections]
"b.w" = "a.a"
"""
    )
    with pytest.raises(
        ScenarioError, match="a.a is an FMI 3.0 array; SSP 1.0 connectors are scalar"
    ):
        export_ssp(load(path), tmp_path / "arrays.ssp")


def test_solver_failure_stops_a_fixed_step_run_naming_the_instance_and_keeps_rows(fmus):
    from wmr_cosim.errors import FMUError

    sim = CoSimulation(
        [InstanceSpec("ball", fmus["Tst3Ball"], interface="model-exchange",
                      solver=SolverSettings(max_num_steps=1, max_step=1e-4))],
        [],
        stop_time=1.0,
        base_step=0.01,
    )  # fmt: skip
    with pytest.raises(
        FMUError, match=r"instance 'ball' .*integration \(CVode\) returned discard"
    ) as info:
        sim.run()
    assert "CVode failed between t=0.0" in str(info.value)
    assert info.value.call == "integration (CVode)"
    assert info.value.result is not None and len(info.value.result["time"]) == 1  # the t0 row


@pytest.mark.skipif(not shutil.which("gcc"), reason="needs gcc for the C test FMU")
@pytest.mark.parametrize("step_multiple", [1, 2])
def test_recorded_only_fmi3_outputs_are_current_in_every_row(fmus, step_multiple):
    # Int64/Float32/... outputs that feed nothing are read only when a row is recorded (or,
    # for a slow instance, at each of its points): the rows must still hold current values
    res = CoSimulation(
        [
            InstanceSpec("a", fmus["Tst3Typed"], parameters={"u": 1.0, "f": 0.5}),
            InstanceSpec("b", fmus["Tst3Typed"], step_multiple=step_multiple),
        ],
        [Connection("a.i8p", "b.i8")],  # a connected Int8 output, the rest only recorded
        stop_time=1.2,
        base_step=0.1,
        record_interval=0.4,
    ).run()
    t = column(res, "time")
    np.testing.assert_allclose(t, [0.0, 0.4, 0.8, 1.2], atol=1e-12)
    np.testing.assert_array_equal(column(res, "a.steps"), [0, 4, 8, 12])
    np.testing.assert_array_equal(column(res, "b.steps"), np.array([0, 4, 8, 12]) // step_multiple)
    np.testing.assert_allclose(column(res, "a.x"), t, atol=1e-12)
    np.testing.assert_array_equal(column(res, "a.f2"), [1.0] * 4)
    np.testing.assert_array_equal(column(res, "b.i8p"), [2] * 4)  # b.i8 = a.i8p = 1, fed through


@pytest.mark.skipif(not shutil.which("gcc"), reason="needs gcc for the C test FMU")
def test_fmi3_terminate_simulation_ends_the_run_at_the_fmus_time(fmus):
    res = CoSimulation(
        [InstanceSpec("a", fmus["Tst3Typed"], parameters={"u": 1.0, "t_end": 0.5})],
        [],
        stop_time=1.0,
        base_step=0.1,
    ).run()  # no error: the FMU's request ends the run
    np.testing.assert_allclose(column(res, "time"), np.arange(6) * 0.1, atol=1e-12)
    np.testing.assert_allclose(column(res, "a.x"), np.arange(6) * 0.1, atol=1e-12)
    # inside a step (t_end = 0.45): a lone instance gets its last row at t_end, as fmpy does
    res = CoSimulation(
        [InstanceSpec("a", fmus["Tst3Typed"], parameters={"u": 1.0, "t_end": 0.45})],
        [],
        stop_time=1.0,
        base_step=0.1,
    ).run()
    np.testing.assert_allclose(column(res, "time")[-2:], [0.4, 0.45], atol=1e-12)
    np.testing.assert_allclose(column(res, "a.x")[-1], 0.45, atol=1e-12)


def test_me_terminate_request_at_an_event_ends_the_run_there(fmus):
    res = CoSimulation(
        [InstanceSpec("ball", fmus["Tst3Ball"], interface="model-exchange",
                      parameters={"stop_after": 2})],
        [],
        stop_time=2.0,
        base_step=0.01,
    ).run()  # fmt: skip
    t1 = np.sqrt(2 / 9.81)
    t2 = t1 * (1 + 2 * 0.7)  # the second bounce, inside a step: the last row is there
    t = column(res, "time")
    assert abs(t[-1] - t2) < 1e-4  # the located root of a solution computed to rtol 1e-5
    assert t[-2] < t2 < t[-2] + 0.01
    assert column(res, "ball.v")[-1] > 0  # after the bounce


def test_sweep_runs_an_fmi3_me_instance_over_a_grid(fmus, tmp_path):
    import csv

    from wmr_cosim.studies.sweep import run_sweep

    base = write_ball_scenario(
        tmp_path,
        fmus["Tst3Ball"],
        'interface = "model-exchange"\n[instances.ball.solver]\nrtol = 1e-7\n',
    )
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(f'base = "{base.name}"\n[grid]\n"ball.e" = [0.5, 0.9]\n')
    out = tmp_path / "out"
    outcome = run_sweep(sweep, out, workers=1, progress=False, plots=False)
    assert outcome.counts["ok"] == 2 and sum(outcome.counts.values()) == 2
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert [float(r["ball.e"]) for r in rows] == [0.5, 0.9]
    assert all(float(r["t_end"]) == pytest.approx(1.5) for r in rows)
