"""Loop solvers (wmr_cosim.engine.loops): known answers with small FMUs of our own.

Every expected value is computed here independently (closed forms, scipy's brentq), never
taken from a previous run.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from wmr_cosim.engine.loops import LoopCoSimulation
from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
from wmr_cosim.engine.options import LoopSettings
from wmr_cosim.engine.results import Result
from wmr_cosim.engine.sources import Ramp, Step
from wmr_cosim.errors import (
    AlgebraicLoopError,
    LoopConvergenceError,
    ScenarioError,
    SetupError,
)

SOURCES = Path(__file__).parent / "fmu_sources"


@pytest.fixture(scope="module")
def loop_fmus(tmp_path_factory) -> dict[str, Path]:
    """LoopFn and LoopIntegrator with get/set state, LoopFnNoState without.

    Built in a child process, as tests/conftest.py's helper_fmus, so that the build does not
    import the scripts into this process (module names are global per process).
    """
    src = tmp_path_factory.mktemp("loop_fmu_sources")
    dest = tmp_path_factory.mktemp("loop_fmus")
    fn = (SOURCES / "loop_fn.py").read_text()
    jobs = []
    for stem, text, options in (
        ("loop_fn", fn, {"canGetAndSetFMUstate": True}),
        ("loop_fn_nostate", fn.replace("class LoopFn(", "class LoopFnNoState("), {}),
        (  # the master tests' integrator, with FMU state (another module name: see above)
            "loop_integrator",
            (SOURCES / "tst_integrator.py")
            .read_text()
            .replace("class TstIntegrator(", "class LoopIntegrator("),
            {"canGetAndSetFMUstate": True},
        ),
        ("loop_latch", (SOURCES / "loop_latch.py").read_text(), {"canGetAndSetFMUstate": True}),
    ):
        (src / f"{stem}.py").write_text(text)
        jobs.append([str(src / f"{stem}.py"), options])
    code = (
        "import json, sys\n"
        "from pythonfmu.builder import FmuBuilder\n"
        "for script, options in json.loads(sys.argv[2]):\n"
        "    print(FmuBuilder.build_FMU(script, dest=sys.argv[1], **options))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(dest), json.dumps(jobs)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    paths = [Path(line) for line in done.stdout.split()]
    return {Path(script).stem: path for (script, _), path in zip(jobs, paths, strict=True)}


def two_fn_loop(
    fmus,
    first: dict,
    second: dict,
    *,
    loops: LoopSettings | None,
    algorithm: str = "gauss-seidel",
    sources=None,
    stop_time: float = 0.05,
    first_fmu: str = "loop_fn",
    **kwargs,
):
    """a.y -> b.u, b.y -> a.u: an algebraic loop of two LoopFn instances.

    Their second input ``w`` keeps its start value 0 unless a source feeds it (``a.w``).
    """
    a_spec = {"unconnected_inputs": () if "a.w" in (sources or {}) else ("w",)}
    a_spec.update(kwargs.pop("a_spec", {}))
    instances = [
        InstanceSpec("a", fmus[first_fmu], parameters=first, **a_spec),
        InstanceSpec("b", fmus["loop_fn"], parameters=second, unconnected_inputs=("w",)),
    ]
    connections = [Connection("a.y", "b.u"), Connection("b.y", "a.u")]
    common = dict(
        sources=sources or {},
        stop_time=stop_time,
        base_step=0.01,
        algorithm=algorithm,
        record=["a.y", "b.y", "a.u", "b.u"],
        **kwargs,
    )
    if loops is None:
        return CoSimulation(instances, connections, **common)
    return LoopCoSimulation(instances, connections, loops=loops, **common)


NEWTON = LoopSettings(solver="newton", tolerance=1e-13)
FIXED = LoopSettings(solver="fixed-point", tolerance=1e-13, max_iterations=200)


def test_default_still_refuses_the_loop(loop_fmus):
    sim = two_fn_loop(loop_fmus, {"a": 0.5}, {"a": 0.5}, loops=None)
    with pytest.raises(AlgebraicLoopError):
        sim.check()
    refuse = two_fn_loop(loop_fmus, {"a": 0.5}, {"a": 0.5}, loops=LoopSettings())
    with pytest.raises(SetupError, match="loops.solver"):
        refuse.check()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("settings", [NEWTON, FIXED], ids=["newton", "fixed-point"])
def test_linear_loop_has_the_closed_form_fixed_point_at_every_point(loop_fmus, algorithm, settings):
    # y_a = a1 u_a + b1 + w(t), y_b = a2 u_b + b2: x_a = (a1 b2 + b1 + w) / (1 - a1 a2)
    a1, b1, a2, b2 = 0.5, 1.0, -0.8, 2.0
    w = Ramp(start_time=0.0, slope=10.0)
    sim = two_fn_loop(
        loop_fmus,
        {"a": a1, "b": b1},
        {"a": a2, "b": b2},
        loops=settings,
        algorithm=algorithm,
        sources={"a.w": w},
    )
    result = sim.run()
    t = result["time"]
    x_a = (a1 * b2 + b1 + np.array([w(ti) for ti in t])) / (1 - a1 * a2)
    x_b = a2 * x_a + b2
    assert len(t) == 6
    np.testing.assert_allclose(result["a.y"], x_a, rtol=0, atol=1e-10)
    np.testing.assert_allclose(result["b.y"], x_b, rtol=0, atol=1e-10)
    np.testing.assert_allclose(result["b.u"], result["a.y"], rtol=0, atol=1e-10)
    solves = sim.loop_log
    assert set(solves["converged"]) == {1.0}
    assert len(solves) == 6  # t0 and every communication point after a step
    if settings.solver == "newton":  # linear: the finite-difference Jacobian is right to
        # ~1e-9, so the first Newton step leaves ~1e-9 and a second one reaches 1e-13
        assert max(solves["iterations"]) <= 3
    else:  # contraction factor |a1 a2| = 0.4 per sweep: many iterations
        assert min(solves["iterations"][1:]) > 5
        # at t0 the loop was solved in initialization mode: one evaluation confirms it
        assert solves["iterations"][0] == 1


@pytest.mark.parametrize("settings", [NEWTON, FIXED], ids=["newton", "fixed-point"])
def test_nonlinear_loop_is_solved_to_1e_10(loop_fmus, settings):
    # y1 = u1/2 + 1, y2 = cos(u2): x = cos(x)/2 + 1
    expected = brentq(lambda x: math.cos(x) / 2 + 1 - x, 0.0, 2.0, xtol=1e-15)
    sim = two_fn_loop(loop_fmus, {"a": 0.5, "b": 1.0}, {"kind": 1}, loops=settings)
    result = sim.run()
    assert np.max(np.abs(result["a.y"] - expected)) < 1e-10
    assert np.max(np.abs(result["b.y"] - math.cos(expected))) < 1e-10


def test_gain_above_one_defeats_fixed_point_but_not_newton(loop_fmus):
    # y1 = 2 u1 + 1, y2 = 1.5 u2 - 1: x1 = 3 x1 - 1, x1 = 0.5; loop gain 3 > 1
    first, second = {"a": 2.0, "b": 1.0}, {"a": 1.5, "b": -1.0}
    fixed = two_fn_loop(loop_fmus, first, second, loops=FIXED)
    with pytest.raises(LoopConvergenceError) as info:
        fixed.run()
    assert info.value.loop == "loop 1 (a, b)" and info.value.time == 0.0
    newton = two_fn_loop(loop_fmus, first, second, loops=NEWTON).run()
    np.testing.assert_allclose(newton["a.y"], 0.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(newton["b.y"], -0.25, rtol=0, atol=1e-12)
    # Aitken's relaxation is the secant method on a scalar linear loop: it finds it too
    aitken = LoopSettings(solver="fixed-point", aitken=True, tolerance=1e-13)
    solved = two_fn_loop(loop_fmus, first, second, loops=aitken).run()
    np.testing.assert_allclose(solved["a.y"], 0.5, rtol=0, atol=1e-12)


@pytest.mark.parametrize("solver", ["newton", "fixed-point"])
def test_loop_without_a_real_solution_fails_cleanly_with_the_rows_before(
    loop_fmus, solver, tmp_path
):
    # y1 = u1^2 + w, y2 = u2: x = x^2 + w has real roots for w <= 1/4 only; w steps from
    # -1 to +1 at t = 0.03 s
    settings = LoopSettings(solver=solver, max_iterations=100, relaxation=0.3)
    sim = two_fn_loop(
        loop_fmus,
        {"kind": 2},
        {},
        loops=settings,
        sources={"a.w": Step(time=0.03, before=-1.0, after=1.0)},
        output_csv=tmp_path / "results.csv",
    )
    with pytest.raises(LoopConvergenceError) as info:
        sim.run()
    err = info.value
    message = str(err)
    assert err.loop == "loop 1 (a, b)" and "loop 1 (a, b)" in message
    assert err.time == pytest.approx(0.03) and "t=0.03" in message
    # (fixed point diverges here and stops as soon as the residual is not finite)
    assert 1 <= err.iterations <= 100 and f"after {err.iterations} iterations" in message
    assert not err.residual <= 1e-8 and "scaled residual" in message
    rows = err.result
    assert list(rows["time"]) == pytest.approx([0.0, 0.01, 0.02])
    root = (1 - math.sqrt(5)) / 2  # of x = x^2 - 1; Newton finds it, fixed point (relaxed) too
    np.testing.assert_allclose(rows["a.y"], root, atol=1e-7)
    saved = Result.from_csv(tmp_path / "results.csv")
    assert len(saved) == 3
    log = Result.from_csv(tmp_path / "loops.csv")
    assert list(log["converged"]) == [1, 1, 1, 0]


def test_on_failure_warn_goes_on(loop_fmus, caplog):
    settings = LoopSettings(solver="newton", max_iterations=20, on_failure="warn")
    sim = two_fn_loop(
        loop_fmus,
        {"kind": 2},
        {},
        loops=settings,
        sources={"a.w": Step(time=0.03, before=-1.0, after=1.0)},
    )
    result = sim.run()
    assert len(result) == 6
    assert list(sim.loop_log["converged"]) == [1, 1, 1, 0, 0, 0]
    assert "did not converge" in caplog.text


def test_loop_through_a_slow_instance_is_refused_naming_it(loop_fmus):
    sim = two_fn_loop(loop_fmus, {"a": 0.5}, {"a": 0.5}, loops=NEWTON, a_spec={"step_multiple": 5})
    with pytest.raises(SetupError) as info:
        sim.check()
    assert "loop 1 (a, b)" in str(info.value) and "instance 'a'" in str(info.value)
    assert "step_multiple 5" in str(info.value)


def test_iterating_an_fmu_without_state_is_refused_naming_it(loop_fmus):
    settings = LoopSettings(solver="newton", iterate=True)
    sim = two_fn_loop(
        loop_fmus, {"a": 0.5}, {"a": 0.5}, loops=settings, first_fmu="loop_fn_nostate"
    )
    with pytest.raises(SetupError) as info:
        sim.check()
    message = str(info.value)
    assert "loop 1 (a, b)" in message and "instance 'a'" in message
    assert "canGetAndSetFMUstate=false" in message
    # solved at the communication points only, the same FMU needs no state
    point = two_fn_loop(
        loop_fmus,
        {"a": 0.5},
        {"a": 0.5},
        loops=NEWTON,
        first_fmu="loop_fn_nostate",
    )
    np.testing.assert_allclose(point.run()["a.y"], 0.0, atol=1e-12)


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_loop_inside_a_larger_system_keeps_the_rest_of_the_order(loop_fmus, algorithm):
    # pre (y = u + 1, fed by a ramp) -> a.w; a <-> b loop; b.y -> post.u (y = 2 u);
    # post.y -> integ.u (x' = u, no feedthrough)
    fn, integ = loop_fmus["loop_fn"], loop_fmus["loop_integrator"]
    instances = [
        InstanceSpec("integ", integ),
        InstanceSpec("post", fn, parameters={"a": 2.0}, unconnected_inputs=("w",)),
        InstanceSpec("b", fn, parameters={"a": -0.8, "b": 2.0}, unconnected_inputs=("w",)),
        InstanceSpec("a", fn, parameters={"a": 0.5, "b": 1.0}),
        InstanceSpec("pre", fn, parameters={"a": 1.0, "b": 1.0}, unconnected_inputs=("w",)),
    ]
    connections = [
        Connection("pre.y", "a.w"),
        Connection("a.y", "b.u"),
        Connection("b.y", "a.u"),
        Connection("b.y", "post.u"),
        Connection("post.y", "integ.u"),
    ]
    ramp = Ramp(start_time=0.0, slope=10.0)
    sim = LoopCoSimulation(
        instances,
        connections,
        loops=NEWTON,
        sources={"pre.u": ramp},
        stop_time=0.05,
        base_step=0.01,
        algorithm=algorithm,
    )
    # the same order as the acyclic system with the loop's feedback cut
    cut = CoSimulation(
        [
            replace(i, unconnected_inputs={"a": ("u",), "pre": ("u", "w")}.get(i.name, ()))
            if i.name in ("a", "pre")
            else i
            for i in instances
        ],
        connections[:2] + connections[3:],
        stop_time=0.05,
        base_step=0.01,
    )
    order = sim.execution_order()
    assert order == ["pre", "b", "a", "post", "integ"]  # the loop's members as listed
    rest = [n for n in order if n not in ("a", "b")]
    assert rest == [n for n in cut.execution_order() if n not in ("a", "b")]
    (loop,) = sim.found_loops()
    assert loop.instances == ("b", "a") and loop.variables == ("a.y", "b.y")
    result = sim.run()
    t = result["time"]
    # sources are sampled at t_n and held: pre.y at t_n+1 is ramp(t_n) + 1
    pre = np.array([ramp(ti) for ti in np.concatenate([[0.0], t[:-1]])]) + 1.0
    np.testing.assert_allclose(result["pre.y"], pre, atol=1e-12)
    x_a = (0.5 * 2.0 + 1.0 + pre) / (1 + 0.5 * 0.8)
    x_b = -0.8 * x_a + 2.0
    np.testing.assert_allclose(result["a.y"], x_a, atol=1e-10)
    np.testing.assert_allclose(result["b.y"], x_b, atol=1e-10)
    # downstream of the loop through feedthrough: consistent with the solved loop
    np.testing.assert_allclose(result["post.y"], 2.0 * x_b, atol=1e-10)
    # the integrator, last, holds post.y of t_n+1 (Gauss-Seidel) or of t_n (Jacobi)
    held = result["post.y"][1:] if algorithm == "gauss-seidel" else result["post.y"][:-1]
    expected = np.concatenate([[0.0], np.cumsum(held * 0.01)])
    np.testing.assert_allclose(result["integ.x"], expected, atol=1e-10)
    assert set(sim.loop_log["loop"]) == {1.0}


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("settings", [NEWTON, FIXED], ids=["newton", "fixed-point"])
def test_iterate_gives_implicit_coupling_of_a_feedback_loop(loop_fmus, settings, algorithm):
    # integ: x' = u; gain: y = lam x, y -> u. Gauss-Seidel (integ first) is forward Euler,
    # x_n = (1 + lam h)^n; the macro step iterated to convergence holds the end value,
    # x_n+1 = x_n + h lam x_n+1: backward Euler, x_n = (1 - lam h)^-n.
    lam, h = -20.0, 0.01
    instances = [
        InstanceSpec("integ", loop_fmus["loop_integrator"], parameters={"x0": 1.0}),
        InstanceSpec(
            "gain", loop_fmus["loop_fn"], parameters={"a": lam}, unconnected_inputs=("w",)
        ),
    ]
    connections = [Connection("integ.x", "gain.u"), Connection("gain.y", "integ.u")]
    common = dict(stop_time=0.2, base_step=h, record=["integ.x"], algorithm=algorithm)
    n = np.arange(21)
    if algorithm == "gauss-seidel":
        plain = CoSimulation(instances, connections, **common).run()
        np.testing.assert_allclose(plain["integ.x"], (1 + lam * h) ** n, rtol=1e-12)
    strong = LoopCoSimulation(
        instances,
        connections,
        loops=LoopSettings(**{**settings.__dict__, "iterate": True}),
        **common,
    )
    (loop,) = strong.found_loops()
    assert loop.mode == "step" and not loop.algebraic
    result = strong.run()
    np.testing.assert_allclose(result["integ.x"], (1 - lam * h) ** -n, rtol=1e-10)
    assert set(strong.loop_log["converged"]) == {1.0}


# --- [scenario.loops] in scenario files --------------------------------------------------------


@pytest.mark.parametrize(
    "table, message",
    [
        ({"solver": "broyden"}, "scenario.loops.solver: expected one of"),
        ({"solver": "newton", "tolerance": 0}, "scenario.loops.tolerance"),
        ({"solver": "newton", "max_iterations": 0}, "scenario.loops.max_iterations"),
        ({"solver": "newton", "aitken": 1}, "scenario.loops.aitken: expected true or false"),
        ({"solver": "newton", "on_failure": "ignore"}, "scenario.loops.on_failure"),
        ({"iterate": True}, "scenario.loops.iterate: iterating needs a solver"),
        ({"solver": "newton", "damping": 0.5}, "unknown field 'damping'"),
        ({"solver": "newton", "nominal": {"y": 1.0}}, "expected 'instance.variable' names"),
    ],
)
def test_bad_loop_fields_are_named(table, message):
    from wmr_cosim.scenario.toml import parse_loops

    with pytest.raises(ScenarioError, match=message):
        parse_loops(table)


def test_parse_loops_reads_every_field():
    from wmr_cosim.scenario.toml import parse_loops

    settings = parse_loops(
        {
            "solver": "fixed-point",
            "tolerance": 1e-9,
            "max_iterations": 7,
            "relaxation": 0.5,
            "aitken": True,
            "iterate": True,
            "on_failure": "warn",
            "nominal": {"a.y": 2.0},
        }
    )
    assert settings == LoopSettings(
        solver="fixed-point",
        tolerance=1e-9,
        max_iterations=7,
        relaxation=0.5,
        aitken=True,
        iterate=True,
        on_failure="warn",
        nominal={"a.y": 2.0},
    )
    assert LoopSettings().solver == "refuse" and not LoopSettings().active


def _loop_scenario(tmp_path, loop_fmus, extra: str = "") -> Path:
    path = tmp_path / "loop.toml"
    path.write_text(
        f"""
[scenario]
stop_time = 0.05
base_step = 0.01
{extra}
[scenario.loops]
solver = "newton"
tolerance = 1e-12

[instances.a]
fmu = "{loop_fmus["loop_fn"].as_posix()}"
parameters = {{ a = 0.5, b = 1.0 }}
unconnected_inputs = ["w"]
[instances.b]
fmu = "{loop_fmus["loop_fn"].as_posix()}"
parameters = {{ kind = 1 }}
unconnected_inputs = ["w"]

[connections]
"b.u" = "a.y"
"a.u" = "b.y"
"""
    )
    return path


def test_cli_run_writes_loops_csv_and_info_lists_the_loop(loop_fmus, tmp_path, capsys):
    from wmr_cosim.cli.main import main

    path = _loop_scenario(tmp_path, loop_fmus)
    assert main(["info", str(path)]) == 0
    text = capsys.readouterr().out
    assert "loop 1 (a, b): algebraic loop a.u -> a.y -> b.u -> b.y" in text
    assert "by newton" in text
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plot", "-q"]) == 0
    log = Result.from_csv(out / "loops.csv")
    assert list(log.variables) == ["loop", "iterations", "evaluations", "residual", "converged"]
    assert len(log) == 6 and set(log["converged"]) == {1.0}
    rows = Result.from_csv(out / "results.csv")
    expected = brentq(lambda x: math.cos(x) / 2 + 1 - x, 0.0, 2.0, xtol=1e-15)
    assert np.max(np.abs(rows["a.y"] - expected)) < 1e-10


def test_loops_with_the_adaptive_algorithm_are_refused(loop_fmus, tmp_path):
    from wmr_cosim.scenario import load

    with pytest.raises(ScenarioError, match="fixed-step algorithm"):
        load(_loop_scenario(tmp_path, loop_fmus, 'algorithm = "adaptive"'))


def test_info_lists_a_refused_loop_and_fails_as_before(loop_fmus, tmp_path, capsys):
    from wmr_cosim.cli.main import main

    path = _loop_scenario(tmp_path, loop_fmus)
    path.write_text(path.read_text().replace('solver = "newton"', 'solver = "refuse"'))
    assert main(["info", str(path)]) == 2
    captured = capsys.readouterr()
    assert "algebraic loop a.u -> a.y -> b.u -> b.y refused" in captured.out
    assert "algebraic loop through direct feedthrough" in captured.err


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_loop_is_solved_in_initialization_mode_too(loop_fmus, algorithm):
    """An FMU that takes its initial state from an input sees the loop's solution.

    latch: y = 0.5 u + 1 and u0 = u when it leaves initialization mode; fn: y = 0.5 u; the
    loop latch.y -> fn.u, fn.y -> latch.u has the fixed point u = 0.5 (0.5 u + 1) = 2/3.
    """
    sim = LoopCoSimulation(
        [
            InstanceSpec("latch", loop_fmus["loop_latch"], parameters={"a": 0.5, "b": 1.0}),
            InstanceSpec(
                "fn", loop_fmus["loop_fn"], parameters={"a": 0.5}, unconnected_inputs=("w",)
            ),
        ],
        [Connection("latch.y", "fn.u"), Connection("fn.y", "latch.u")],
        loops=NEWTON,
        stop_time=0.03,
        base_step=0.01,
        algorithm=algorithm,
        record=["latch.u0", "latch.u", "fn.y"],
    )
    result = sim.run()
    np.testing.assert_allclose(result["latch.u"], 2 / 3, rtol=1e-12)
    np.testing.assert_allclose(result["latch.u0"], 2 / 3, rtol=1e-12)
