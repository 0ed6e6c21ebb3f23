"""The package's layers (docs/architecture.md): imports point down, never up, and never in a circle.

::

    errors  <-  engine  <-  build  <-  scenario  <-  robot  <-  studies  <-  api  <-  cli

Every import of every module of ``wmr_cosim`` counts: top-level ones, those inside functions,
and module names given to ``importlib`` as strings (a string constant that names a module of
the package, as in the build's edition registry and the CLI's command modules). The checks
read the source with ``ast``; nothing is imported.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "wmr_cosim"
COMPONENTS = ROOT / "components"

# low to high: a module may import from its own layer and the ones before it
LAYERS = ("errors", "engine", "build", "scenario", "robot", "studies", "api", "cli", "package")
# top-level modules of the package that are not a folder of their own
MODULE_LAYERS = {
    "wmr_cosim.errors": "errors",
    "wmr_cosim.version": "errors",
    # thin re-exports of documented paths that moved into the engine
    "wmr_cosim.master": "engine",
    "wmr_cosim.results": "engine",
    "wmr_cosim.sources": "engine",
    "wmr_cosim.api": "api",
    "wmr_cosim": "package",
    "wmr_cosim.__main__": "package",  # python -m wmr_cosim
}
# the tricycle components may be imported from this layer up: the engine knows no robot
COMPONENTS_FROM = "build"
_MODULE_STRING = re.compile(r"^(wmr_cosim(?:\.\w+)*)(?::\w+)?$")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer_of(module: str) -> str:
    if module in MODULE_LAYERS:
        return MODULE_LAYERS[module]
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in LAYERS:
        return parts[1]
    raise AssertionError(f"{module}: no layer; give it one in tests/test_layers.py")


def _resolve_relative(module: str, is_package: bool, level: int, target: str | None) -> str:
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports_of(module: str, path: Path) -> list[tuple[int, str, str | None]]:
    """``(line, imported module, imported name or None)`` for every import in ``path``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    found: list[tuple[int, str, str | None]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, None) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = node.module
            if node.level:
                target = _resolve_relative(module, is_package, node.level, node.module)
            for alias in node.names:
                found.append((node.lineno, target, alias.name))
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            match = _MODULE_STRING.match(node.value)
            if match and match.group(1) in MODULES:
                found.append((node.lineno, match.group(1), None))
    return found


def edges() -> list[tuple[str, int, str, str | None]]:
    """``(importer, line, imported module of the package or components, name)``."""
    out = []
    for module, path in MODULES.items():
        for line, target, name in imports_of(module, path):
            if target == "__future__":
                continue
            if name is not None and f"{target}.{name}" in MODULES:
                target, name = f"{target}.{name}", None  # `from pkg import submodule`
            if target.split(".")[0] in ("wmr_cosim", "wmr_components"):
                out.append((module, line, target, name))
    return out


def where(module: str, line: int) -> str:
    return f"{MODULES[module].relative_to(ROOT)}:{line}"


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


def test_no_import_points_up():
    bad = []
    for module, line, target, _name in edges():
        own = LAYERS.index(layer_of(module))
        if target.split(".")[0] == "wmr_components":
            if own < LAYERS.index(COMPONENTS_FROM):
                bad.append(f"{where(module, line)}: the {layer_of(module)} layer imports {target}")
            continue
        if target not in MODULES:
            bad.append(f"{where(module, line)}: {target} is not a module of the package")
            continue
        theirs = LAYERS.index(layer_of(target))
        if theirs > own:
            bad.append(
                f"{where(module, line)}: {module} ({LAYERS[own]}) imports {target} "
                f"({LAYERS[theirs]}), a layer above it"
            )
    assert not bad, "\n".join(bad)


def test_no_private_name_of_another_module_is_imported():
    bad = [
        f"{where(module, line)}: imports {name} from {target}"
        for module, line, target, name in edges()
        if name and name.startswith("_") and not name.startswith("__") and target != module
    ]
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    lines: dict[tuple[str, str], int] = {}
    for module, line, target, _name in edges():
        if target in MODULES and target != module:
            graph[module].add(target)
            lines.setdefault((module, target), line)
    # Tarjan's strongly connected components
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    described = []
    for cycle in cycles:
        members = set(cycle)
        arrows = [
            f"{where(a, lines[(a, b)])}: {a} -> {b}"
            for a in cycle
            for b in sorted(graph[a] & members)
        ]
        described.append("cycle of " + ", ".join(cycle) + ":\n  " + "\n  ".join(arrows))
    assert not cycles, "\n".join(described)


def test_components_do_not_import_the_package():
    """The components are bundled into FMUs, where the package does not exist."""
    bad = []
    for path in sorted(COMPONENTS.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
            bad += [
                f"{path.relative_to(ROOT)}:{node.lineno}: imports {n}"
                for n in names
                if n.split(".")[0] == "wmr_cosim"
            ]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("from wmr_cosim.cli import main\n", "up"),
        ("def f():\n    import wmr_cosim.studies.sweep\n", "up"),
        ("import importlib\nimportlib.import_module('wmr_cosim.api')\n", "up"),
        ("from wmr_cosim.engine.master import _Private\n", "private"),
        ("from wmr_cosim.errors import ScenarioError\n", None),
    ],
)
def test_the_checks_see_each_kind_of_import(tmp_path, monkeypatch, source, expected):
    """The rule's own test: an engine module with each kind of import is caught (or not)."""
    fake = PACKAGE / "engine" / "_layer_probe.py"
    probe = "wmr_cosim.engine._layer_probe"
    monkeypatch.setitem(MODULES, probe, tmp_path / "probe.py")
    (tmp_path / "probe.py").write_text(source)
    real_where = where
    monkeypatch.setattr(
        sys.modules[__name__],
        "where",
        lambda module, line: f"{fake.name}:{line}" if module == probe else real_where(module, line),
    )
    failures = {}
    checks = (
        ("up", test_no_import_points_up),
        ("private", test_no_private_name_of_another_module_is_imported),
    )
    for name, check in checks:
        try:
            check()
        except AssertionError as exc:
            failures[name] = str(exc)
    if expected is None:
        assert not any(fake.name in text for text in failures.values()), failures
    else:
        assert fake.name in failures.get(expected, ""), failures
