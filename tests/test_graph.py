"""Direct feedthrough, algebraic loops and the Gauss-Seidel order (wmr_cosim.engine.graph)."""

from __future__ import annotations

import logging
from types import SimpleNamespace

from hypothesis import given, settings
from hypothesis import strategies as st

from wmr_cosim.engine.graph import execution_order, find_algebraic_loop, output_dependencies


def var(name: str, causality: str) -> SimpleNamespace:
    return SimpleNamespace(name=name, causality=causality)


def test_output_dependencies_reads_model_structure():
    u1, u2, p, x = var("u1", "input"), var("u2", "input"), var("p", "parameter"), var("x", "local")
    y_all, y_none, y_u2, y_missing = (
        var(n, "output") for n in ("y_all", "y_none", "y_u2", "y_mis")
    )
    md = SimpleNamespace(
        modelVariables=[u1, u2, p, x, y_all, y_none, y_u2, y_missing],
        outputs=[
            SimpleNamespace(variable=y_all, dependencies=None),  # not given: depends on all
            SimpleNamespace(variable=y_none, dependencies=[]),  # empty: on no input
            SimpleNamespace(variable=y_u2, dependencies=[u2, x, p]),  # states/params ignored
        ],
    )
    assert output_dependencies(md) == {
        "y_all": {"u1", "u2"},
        "y_none": frozenset(),
        "y_u2": {"u2"},
        "y_mis": {"u1", "u2"},  # missing from ModelStructure: assume the worst
    }


GAIN = {"y": frozenset({"u"})}
INTEGRATOR = {"x": frozenset()}


def test_two_gains_in_a_loop_are_an_algebraic_loop_starting_at_the_smallest_name():
    edges = [("g2", "y", "g1", "u"), ("g1", "y", "g2", "u")]
    assert find_algebraic_loop(edges, {"g1": GAIN, "g2": GAIN}) == ["g1.u", "g1.y", "g2.u", "g2.y"]


def test_an_instance_without_feedthrough_breaks_the_loop():
    edges = [("integ", "x", "gain", "u"), ("gain", "y", "integ", "u")]
    assert find_algebraic_loop(edges, {"gain": GAIN, "integ": INTEGRATOR}) is None
    assert find_algebraic_loop([("g", "y", "g", "u")], {"g": GAIN}) == ["g.u", "g.y"]


def test_loop_only_through_ports_with_feedthrough():
    # b has feedthrough u1 -> y1 only; a.y -> b.u2 and b.y1 -> a.u is no loop, b.y2 -> ... none.
    ft = {"a": {"y": frozenset({"u"})}, "b": {"y1": frozenset({"u1"}), "y2": frozenset({"u2"})}}
    assert find_algebraic_loop([("a", "y", "b", "u2"), ("b", "y1", "a", "u")], ft) is None
    assert find_algebraic_loop([("a", "y", "b", "u2"), ("b", "y2", "a", "u")], ft) == [
        "a.u",
        "a.y",
        "b.u2",
        "b.y2",
    ]


def test_order_puts_feedthrough_after_its_sources_and_keeps_listed_order_otherwise():
    # plant -> controller (feedthrough) -> motor (feedthrough) -> plant (no feedthrough).
    ft = {"motor": GAIN, "controller": GAIN, "plant": INTEGRATOR}
    edges = [
        ("plant", "x", "controller", "u"),
        ("controller", "y", "motor", "u"),
        ("motor", "y", "plant", "u"),
    ]
    assert execution_order(["motor", "controller", "plant"], edges, ft) == [
        "plant",
        "controller",
        "motor",
    ]
    # Unconnected instances keep their listed order.
    assert execution_order(["c", "a", "b"], [], {}) == ["c", "a", "b"]


def test_instance_level_cycle_without_algebraic_loop_is_broken_with_a_warning(caplog):
    # a.y1 -> b.u1 (b feeds u1 through to y1) and b.y2 -> a.u2 (a feeds u2 through to y2):
    # no variable-level loop, but no order satisfies both constraints.
    ft = {
        "a": {"y1": frozenset(), "y2": frozenset({"u2"})},
        "b": {"y1": frozenset({"u1"}), "y2": frozenset()},
    }
    edges = [("a", "y1", "b", "u1"), ("b", "y2", "a", "u2")]
    assert find_algebraic_loop(edges, ft) is None
    with caplog.at_level(logging.WARNING, logger="wmr_cosim.engine.graph"):
        assert execution_order(["a", "b"], edges, ft) == ["a", "b"]
    assert "b.y2 -> a.u2" in caplog.text


@st.composite
def systems(draw):
    n = draw(st.integers(min_value=1, max_value=7))
    names = [f"i{k}" for k in range(n)]
    feedthrough = {
        name: {"y": frozenset({"u"}) if draw(st.booleans()) else frozenset()} for name in names
    }
    pairs = draw(st.lists(st.tuples(st.sampled_from(names), st.sampled_from(names)), max_size=12))
    edges = [(a, "y", b, "u") for a, b in pairs]
    return names, edges, feedthrough


@settings(max_examples=200, deadline=None)
@given(systems())
def test_order_satisfies_every_feedthrough_constraint_when_there_is_no_loop(system):
    names, edges, feedthrough = system
    order = execution_order(names, edges, feedthrough)
    assert sorted(order) == sorted(names)
    if find_algebraic_loop(edges, feedthrough) is None:
        # With one port per instance an instance-level cycle is a variable-level loop, so
        # every constraint must hold.
        position = {name: k for k, name in enumerate(order)}
        for a, _, b, _ in edges:
            if a != b and feedthrough[b]["y"]:
                assert position[a] < position[b]
    else:
        loop = find_algebraic_loop(edges, feedthrough)
        instances = {v.split(".")[0] for v in loop}
        assert all(feedthrough[name]["y"] for name in instances)
