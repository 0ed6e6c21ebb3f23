"""The fixed-step loop written out per run (wmr_cosim.engine.unrolled) against the loop it
replaces: macro steps through step_groups(), the engine's one set/step/get block, with the
due instances found by a modulo test at every step. Both must give bit-identical rows."""

from __future__ import annotations

import dataclasses
import keyword
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from wmr_cosim.engine import unrolled
from wmr_cosim.engine.algorithms import Algorithm, FixedStep, RunContext, step_groups
from wmr_cosim.engine.master import Connection, CoSimulation, InstanceSpec
from wmr_cosim.engine.sources import Step
from wmr_cosim.engine.unrolled import Steps
from wmr_cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture()
def written_sources(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The source of every loop written while the test runs, in order."""
    sources: list[str] = []
    original = Steps.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        sources.append(self.source)

    monkeypatch.setattr(Steps, "__init__", spy)
    return sources


class StepGroupsReference(Algorithm):
    """Gauss-Seidel or Jacobi the plain way: every macro step through step_groups()."""

    def __init__(self, name: str):
        self.name = name

    def run(self, ctx: RunContext) -> None:
        hots = [
            s.hot
            if s.step_multiple == 1
            else s.hot._replace(conn_vr=s.hot.out_vr, n_conn=s.hot.n_out)
            for s in ctx.instances
        ]
        multiples = [s.step_multiple for s in ctx.instances]
        n_steps, every = ctx.plan.n_steps, ctx.plan.record_every
        t0, h = ctx.start_time, ctx.base_step
        for n in range(n_steps):
            due = [hot for hot, m in zip(hots, multiples, strict=True) if n % m == 0]
            groups = [due] if self.name == "jacobi" else [[hot] for hot in due]
            recording = (n + 1) % every == 0 or n + 1 == n_steps
            assert step_groups(groups, t0 + n * h, ctx.state_c, recording, ends=True) is None
            if recording:
                ctx.record(t0 + (n + 1) * h)


def _both(make: Callable[[], CoSimulation], algorithm: str) -> tuple:
    """The same system run by FixedStep and by the reference."""
    results = []
    for chosen in (FixedStep(algorithm), StepGroupsReference(algorithm)):
        sim = make()
        sim.algorithm = chosen
        results.append(sim.run())
    return results[0], results[1]


def _assert_identical(fast, reference) -> None:
    assert fast.variables == reference.variables
    assert len(fast["time"]) == len(reference["time"])
    for name in fast.variables:
        np.testing.assert_array_equal(fast[name], reference[name], err_msg=name)


def _spec(name: str, fmu: Path, step_multiple: int = 1, **parameters: object) -> InstanceSpec:
    return InstanceSpec(name, fmu, step_multiple=step_multiple, parameters=dict(parameters))


@pytest.mark.parametrize("chunk", [32, 2], ids=["one function", "chunks of 2"])
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_multi_rate_system_with_integer_and_boolean_outputs_and_a_source(
    helper_fmus, algorithm, chunk, monkeypatch
):
    """Step multiples 3, 4, 2 and 1 (common period 12), Integer and Boolean outputs, an input
    fed by a source, a record interval that is not a multiple of the periods; written as one
    function and, as for large systems, as functions of two instances each."""
    monkeypatch.setattr(unrolled, "CHUNK", chunk)

    def system() -> CoSimulation:
        return CoSimulation(
            [
                _spec("slow", helper_fmus["tst_clock"], step_multiple=3),
                _spec("slower", helper_fmus["tst_clock"], step_multiple=4),
                _spec("a", helper_fmus["tst_integrator"]),
                _spec("b", helper_fmus["tst_integrator"], step_multiple=2),
                _spec("c", helper_fmus["tst_integrator"]),
            ],
            [
                Connection("slow.t_end", "a.u"),
                Connection("slower.t_end", "b.u"),
            ],
            sources={"c.u": Step(time=0.37, after=2.5)},
            stop_time=1.2,
            base_step=0.01,
            record_interval=0.07,
        )

    fast, reference = _both(system, algorithm)
    _assert_identical(fast, reference)
    assert fast["c.x"][-1] == pytest.approx(2.5 * (1.2 - 0.37), abs=0.03)  # the source was read


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("record_interval", [0.01, 1.0])
def test_fig4_native_editions(algorithm, record_interval):
    """Fig. 4 on the native FMUs (path controller at 10 ms): a row every 10 steps, and a row
    every 1,000 steps (spans of 64 steps between the master's returns to its loop)."""
    from wmr_cosim.build import native

    if native.find_compiler() is None:
        pytest.skip("no C compiler: the native editions are not built")
    scenario = load_scenario(ROOT / "scenarios" / "paper_fig4_native.toml")
    scenario = dataclasses.replace(scenario, record_interval=record_interval, stop_time=5.0)
    fast, reference = _both(lambda: scenario.cosimulation(), algorithm)
    _assert_identical(fast, reference)
    assert len(fast["time"]) == round(5.0 / record_interval) + 1


@pytest.mark.parametrize("chunk", [32, 1], ids=["one function", "chunks of 1"])
def test_the_source_is_made_of_the_loops_own_names_only(
    helper_fmus, chunk, monkeypatch, written_sources
):
    """No name or text from a scenario or an FMU gets into the generated source."""
    monkeypatch.setattr(unrolled, "CHUNK", chunk)
    sim = CoSimulation(
        [
            _spec("clock_with_a_long_name", helper_fmus["tst_clock"], step_multiple=3),
            _spec("integrator", helper_fmus["tst_integrator"]),
        ],
        [Connection("clock_with_a_long_name.t_end", "integrator.u")],
        stop_time=0.12,
        base_step=0.01,
    )
    sim.run()
    (source,) = written_sources
    assert "clock" not in source and "integrator" not in source
    allowed = re.compile(
        r"(t0|h|S|E|P|R|n|n0|n_end|next_record|stop|t|x|st|make|steps|range|len|rows|base|"
        r"stride|count|cap|state|take|slots|mm|sa|nb|out|mode|clip|ctypes|data|strides)$"
    )
    bound = re.compile(
        r"(c|sr|ivr|ib|ds|hh|gr|ovr|ob|cvr|fin|chk|sgi|rgo|end)\d+$|v\d+_\d+$"
        r"|(make|inputs|plain|full)_\d+$"
    )
    for name in re.findall(r"[A-Za-z_][A-Za-z_0-9]*", source.replace("'fmi2", "' fmi2")):
        if name.startswith("fmi2"):  # the call names in the status checks
            assert name in ("fmi2SetReal", "fmi2GetReal"), name
            continue
        assert keyword.iskeyword(name) or allowed.match(name) or bound.match(name), name


@pytest.mark.parametrize("gather", ["take", "memmove"])
def test_the_recorder_grows_between_rows_of_a_span(
    helper_fmus, monkeypatch, gather, written_sources
):
    """A recorder of 8 rows to begin with: it fills inside a span of steps, and the loop comes
    back to have it grown, then goes on (every row kept, the same rows as the reference).
    With the clock the recorded columns are not the first slots in order (one gather per
    row); a lone integrator's are (one memmove per row, which cannot check its bounds)."""
    from wmr_cosim.engine import results

    monkeypatch.setattr(results, "_FIRST_ROWS", 8)

    def system() -> CoSimulation:
        if gather == "memmove":
            return CoSimulation(
                [_spec("a", helper_fmus["tst_integrator"])],
                [],
                sources={"a.u": Step(time=0.5, after=2.0)},
                stop_time=1.0,
                base_step=0.01,
            )
        return CoSimulation(
            [_spec("clock", helper_fmus["tst_clock"]), _spec("a", helper_fmus["tst_integrator"])],
            [Connection("clock.t_end", "a.u")],
            stop_time=1.0,
            base_step=0.01,
        )

    fast, reference = _both(system, "gauss-seidel")
    _assert_identical(fast, reference)
    assert ("mm(base" in written_sources[0]) == (gather == "memmove")
    np.testing.assert_allclose(fast["time"], np.arange(101) * 0.01, rtol=0, atol=1e-12)
    if gather == "memmove":
        assert fast["a.x"][-1] == pytest.approx(1.0)  # u = 2 from t = 0.5 on
    else:
        np.testing.assert_array_equal(fast["clock.n_steps"], np.arange(101))
