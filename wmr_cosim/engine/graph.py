"""Connection graph: direct feedthrough, algebraic loops and the Gauss-Seidel execution order.

Direct feedthrough
    Output ``o`` of an FMU depends directly on input ``i`` if ModelStructure/Outputs lists
    ``o`` with ``i`` among its dependencies, or lists ``o`` without a ``dependencies``
    attribute (the standard reads that as "depends on every input"; an output missing from
    ModelStructure is treated the same way). An empty dependency list means no input
    reaches ``o`` within a communication point.

Algebraic loops
    The variable graph has an edge ``A.o -> B.i`` for each connection and an edge
    ``B.i -> B.o`` for each direct feedthrough inside an instance. A cycle in it is an
    algebraic loop: every value on it is needed to compute itself at the same time point, so no
    order of calls is right. :func:`find_algebraic_loop` returns such a cycle, and the master
    refuses to run it unless the scenario asks for a loop solver (:mod:`wmr_cosim.engine.loops`,
    which gets every loop from :func:`algebraic_loops`).

Execution order (Gauss-Seidel)
    For every connection ``A.o -> B.i`` (``A != B``) where ``B`` has direct feedthrough from
    ``i`` to some output, ``A`` must step before ``B``, so that ``B`` sees ``A``'s new value.
    Connections into inputs without direct feedthrough (e.g. into a plant that integrates)
    impose nothing, so such instances run first. Among instances free to go, one whose other
    sources (connections without feedthrough) have all stepped goes first, so that data flows
    forward where nothing forbids it (a controller that integrates its reference still sees
    the new reference); ties go to the instance listed first. If these constraints form a
    cycle of instances without a variable-level loop (possible when one instance has
    feedthrough on some ports only), the cycle is broken at the instance listed first and a
    warning says which constraint was dropped.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = [
    "Edge",
    "algebraic_loops",
    "execution_order",
    "execution_order_with_loops",
    "find_algebraic_loop",
    "output_dependencies",
    "strongly_connected",
]

log = logging.getLogger(__name__)

#: A connection as (source instance, source output, target instance, target input).
Edge = tuple[str, str, str, str]
#: Per instance: output name -> names of the inputs it depends on directly.
Feedthrough = Mapping[str, Mapping[str, frozenset[str]]]


def output_dependencies(model_description: Any) -> dict[str, frozenset[str]]:
    """Map each output of an fmpy ModelDescription to the inputs it depends on directly."""
    inputs = frozenset(v.name for v in model_description.modelVariables if v.causality == "input")
    deps: dict[str, frozenset[str]] = {}
    for unknown in model_description.outputs:
        if unknown.dependencies is None:
            deps[unknown.variable.name] = inputs
        else:
            # Dependencies may also name states or parameters; only inputs matter here.
            deps[unknown.variable.name] = frozenset(
                v.name for v in unknown.dependencies if v.causality == "input"
            )
    for v in model_description.modelVariables:
        if v.causality == "output" and v.name not in deps:
            deps[v.name] = inputs
    return deps


def _has_feedthrough(feedthrough: Feedthrough, instance: str, input_name: str) -> bool:
    return any(input_name in ins for ins in feedthrough.get(instance, {}).values())


def _variable_graph(edges: Iterable[Edge], feedthrough: Feedthrough) -> dict[str, list[str]]:
    """Successors of each ``instance.variable`` (connections and direct feedthrough)."""
    succ: dict[str, list[str]] = {}

    def add(a: str, b: str) -> None:
        succ.setdefault(a, []).append(b)
        succ.setdefault(b, [])

    for src_inst, src_var, dst_inst, dst_var in edges:
        add(f"{src_inst}.{src_var}", f"{dst_inst}.{dst_var}")
    for inst, outs in feedthrough.items():
        for out, ins in outs.items():
            for i in sorted(ins):
                add(f"{inst}.{i}", f"{inst}.{out}")
    return succ


def strongly_connected(succ: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components of a graph with a cycle in them, each sorted.

    Tarjan's algorithm, iterative (a long chain cannot hit the recursion limit). A node is a
    component of its own only if it has an edge to itself.

    Args:
        succ: node -> its successors (every successor also a key).
    """
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    counter = 0
    for root in sorted(succ):
        if root in index:
            continue
        work = [(root, iter(sorted(succ[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(succ[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1 or node in succ[node]:
                    found.append(sorted(component))
    return sorted(found)


def algebraic_loops(edges: Iterable[Edge], feedthrough: Feedthrough) -> list[list[str]]:
    """Every algebraic loop: the ``instance.variable`` names of each strongly connected part
    of the variable graph (module docstring) that contains a cycle, each list sorted.

    Two cycles that share a variable are one part; :func:`find_algebraic_loop` gives one
    cycle in order, for messages.
    """
    return strongly_connected(_variable_graph(edges, feedthrough))


def find_algebraic_loop(edges: Iterable[Edge], feedthrough: Feedthrough) -> list[str] | None:
    """Return one algebraic loop as ``["a.y", "b.u", "b.y", "a.u"]`` or ``None`` if there is none.

    The list starts at the smallest name on the cycle so the message is reproducible.
    """
    succ = _variable_graph(edges, feedthrough)

    # Iterative DFS with colours: grey nodes are on the current path, a grey successor closes
    # a cycle. Iterative so a long chain cannot hit the recursion limit.
    white, grey, black = 0, 1, 2
    colour = dict.fromkeys(succ, white)
    for root in sorted(succ):
        if colour[root] != white:
            continue
        path = [root]
        iters = [iter(sorted(succ[root]))]
        colour[root] = grey
        while path:
            nxt = next(iters[-1], None)
            if nxt is None:
                colour[path.pop()] = black
                iters.pop()
            elif colour[nxt] == grey:
                cycle = path[path.index(nxt) :]
                start = cycle.index(min(cycle))
                return cycle[start:] + cycle[:start]
            elif colour[nxt] == white:
                colour[nxt] = grey
                path.append(nxt)
                iters.append(iter(sorted(succ[nxt])))
    return None


def execution_order(
    instances: Sequence[str], edges: Iterable[Edge], feedthrough: Feedthrough
) -> list[str]:
    """Order ``instances`` for Gauss-Seidel stepping (rule in the module docstring)."""
    index = {name: k for k, name in enumerate(instances)}
    succ: dict[str, set[str]] = {name: set() for name in instances}
    reasons: dict[tuple[str, str], str] = {}
    for src_inst, src_var, dst_inst, dst_var in edges:
        if src_inst != dst_inst and _has_feedthrough(feedthrough, dst_inst, dst_var):
            succ[src_inst].add(dst_inst)
            reasons.setdefault(
                (src_inst, dst_inst), f"{src_inst}.{src_var} -> {dst_inst}.{dst_var}"
            )
    indegree = dict.fromkeys(instances, 0)
    for targets in succ.values():
        for b in targets:
            indegree[b] += 1

    # sources whose new values an instance would also like to see (no feedthrough needed)
    soft_pred: dict[str, set[str]] = {name: set() for name in instances}
    for src_inst, _src_var, dst_inst, _dst_var in edges:
        if src_inst != dst_inst:
            soft_pred[dst_inst].add(src_inst)

    order: list[str] = []
    placed: set[str] = set()
    while len(order) < len(instances):
        ready = [n for n in instances if n not in placed and indegree[n] == 0]
        if not ready:
            # A cycle of instance constraints without an algebraic loop: break it at the
            # instance listed first, and say which constraints it overrides.
            name = min((n for n in instances if n not in placed), key=index.__getitem__)
            dropped = [reasons[(a, name)] for a in instances if a not in placed and name in succ[a]]
            log.warning(
                "no Gauss-Seidel order satisfies every feedthrough connection; %s steps before "
                "the source of %s and sees its previous value",
                name,
                ", ".join(dropped),
            )
            ready = [name]
        fed = [n for n in ready if soft_pred[n] <= placed]
        name = (fed or ready)[0]
        order.append(name)
        placed.add(name)
        for b in succ[name]:
            indegree[b] -= 1
    return order


def execution_order_with_loops(
    instances: Sequence[str],
    edges: Iterable[Edge],
    feedthrough: Feedthrough,
    loops: Sequence[Iterable[str]],
) -> list[str]:
    """The Gauss-Seidel order of a system whose algebraic loops a solver iterates.

    Each loop (its ``instance.variable`` names, :func:`algebraic_loops`) is first taken as
    one node, at the place of its first listed instance, with its members in the order they
    are listed: the loop's instances then step together and the order of the rest is what
    :func:`execution_order` gives with the loop contracted. If that contracted graph has a
    cycle (an instance both fed by the loop and feeding it, through feedthrough, such as a
    controller between a plant's state output and an amplifier in the loop), the members get
    places of their own instead: the order of :func:`execution_order` without the
    connections inside the loops, which the solver iterates anyway.

    Args:
        instances: the instance names as listed.
        edges: the connections.
        feedthrough: per instance, output -> inputs with direct feedthrough.
        loops: the algebraic loops.
    """
    edges = list(edges)
    # loops that share an instance are one group (the solver iterates them together)
    groups: list[set[str]] = []
    for loop in loops:
        group = {v.split(".", 1)[0] for v in loop}
        for other in [g for g in groups if g & group]:
            groups.remove(other)
            group |= other
        groups.append(group)
    group_of = {name: k for k, group in enumerate(groups) for name in group}
    inside = [
        e
        for e in edges
        if e[0] in group_of and e[2] in group_of and group_of[e[0]] == group_of[e[2]]
    ]
    outside = [e for e in edges if e not in inside]

    def node(name: str) -> str:
        return f"loop {group_of[name]}" if name in group_of else name

    nodes: list[str] = []
    members: dict[str, list[str]] = {}
    for name in instances:
        n = node(name)
        if n not in members:
            nodes.append(n)
            members[n] = []
        members[n].append(name)
    contracted = [(node(a), f"{a}.{o}", node(b), f"{b}.{i}") for a, o, b, i in outside]
    through: dict[str, dict[str, frozenset[str]]] = {}
    for name in instances:
        for out, ins in feedthrough.get(name, {}).items():
            through.setdefault(node(name), {})[f"{name}.{out}"] = frozenset(
                f"{name}.{i}" for i in ins
            )
    succ: dict[str, set[str]] = {n: set() for n in nodes}
    for a, _o, b, i in contracted:
        if a != b and _has_feedthrough(through, b, i):
            succ[a].add(b)
    if strongly_connected(succ):
        return execution_order(instances, outside, feedthrough)
    return [name for n in execution_order(nodes, contracted, through) for name in members[n]]
