"""Generate ``docs/api.md`` from the docstrings of the public API, and check those docstrings.

    python docs/gen_api.py            # rewrite docs/api.md
    python docs/gen_api.py --check    # exit 1 if docs/api.md is stale or a docstring is missing

Docstrings use Google style: a summary line, prose, then ``Args:``, ``Returns:``, ``Raises:``
sections; every parameter of a public function has an entry ``name: text`` under ``Args:``
(indented by four spaces). ``tests/test_docstrings.py`` runs :func:`problems` and compares
``docs/api.md`` with :func:`render`.

What counts as public: the names listed in :data:`SECTIONS` (for a module of a component,
every function and class it defines whose name does not start with ``_``, FMU slave classes
excepted: their ports are documented in the component's README); of a class, its
own methods and properties that do not start with ``_``; the parameters of its own
``__init__`` (unless a dataclass generated it) are documented under ``Args:`` in the class
docstring or in that of ``__init__``. Other dunder methods are not documented here.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
API_MD = ROOT / "docs" / "api.md"
EXAMPLES = ROOT / "examples"

# (title, module, names or None for "everything the module defines")
SECTIONS: list[tuple[str, str, list[str] | None]] = [
    (
        "Running scenarios: `wmr_cosim`",
        "wmr_cosim.api",
        [
            "load",
            "configure",
            "simulate",
            "plot",
            "summary",
            "build_fmus",
            "end_process",
            "SimulationResult",
            "PLOT_KINDS",
        ],
    ),
    ("Results: `wmr_cosim.engine.results`", "wmr_cosim.engine.results", ["Result"]),
    ("Scenarios: `wmr_cosim.scenario`", "wmr_cosim.scenario", ["Scenario", "InstanceConfig"]),
    (
        "The master: `wmr_cosim.engine.master`",
        "wmr_cosim.engine.master",
        ["CoSimulation", "InstanceSpec", "Connection"],
    ),
    (
        "Model-exchange solver settings: `wmr_cosim.engine.solver_options`",
        "wmr_cosim.engine.solver_options",
        ["SolverSettings", "SOLVER_METHODS"],
    ),
    (
        "The algorithm seam: `wmr_cosim.engine.algorithms`",
        "wmr_cosim.engine.algorithms",
        ["Algorithm", "RunContext", "FixedStep", "step_groups", "Housekeeping"],
    ),
    (
        "The fixed-step loop written out per run: `wmr_cosim.engine.unrolled`",
        "wmr_cosim.engine.unrolled",
        ["Steps"],
    ),
    (
        "Signal sources: `wmr_cosim.engine.sources`",
        "wmr_cosim.engine.sources",
        ["Source", "Constant", "Step", "Ramp", "Sine", "Table", "source_from_dict"],
    ),
    (
        "Errors: `wmr_cosim.errors`",
        "wmr_cosim.errors",
        [
            "WmrCosimError",
            "ScenarioError",
            "ConnectionSpecError",
            "AlgebraicLoopError",
            "FMUError",
            "NonFiniteValueError",
            "FMULoadError",
            "SetupError",
            "ResultsFileError",
            "BuildError",
            "IsolatedRunError",
        ],
    ),
    # every module of every component except its FMU slave (added by _component_sections)
]


FIRST_COMPONENTS = ("tricycle_plant", "motor_control", "path_controller")  # the paper's


def _component_sections() -> list[tuple[str, str, None]]:
    """The pure modules of the components (``model.py`` and the like, not ``slave.py``)."""
    import pkgutil

    import wmr_components

    found = {m.name for m in pkgutil.iter_modules(wmr_components.__path__) if m.ispkg}
    packages = [n for n in FIRST_COMPONENTS if n in found] + sorted(found - set(FIRST_COMPONENTS))
    sections = []
    for package in packages:
        sub = importlib.import_module(f"wmr_components.{package}")
        names = sorted(m.name for m in pkgutil.iter_modules(sub.__path__) if m.name != "slave")
        for name in sorted(names, key=lambda n: n != "model"):
            module = f"wmr_components.{package}.{name}"
            sections.append((f"Components: `{module}`", module, None))
    return sections


SECTIONS += _component_sections()

_ENTRY = re.compile(r"^    (\*{0,2}[A-Za-z_]\w*)(?: \([^)]*\))?:(?: (.*))?$")
_SECTION_NAMES = ("Args", "Returns", "Raises", "Yields", "Example", "Examples", "Note")
_ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc):`(~?)([\w.]+)`")


# --- what is public ---------------------------------------------------------------------------


@dataclasses.dataclass
class Item:
    """One documented object: its dotted name, the object, and its kind."""

    qualname: str  # e.g. "wmr_cosim.engine.results.Result.to_csv"
    obj: Any
    kind: str  # "function", "class", "method", "property", "data"
    owner: type | None = None  # the class of a method or property


def _is_fmu_slave(obj: Any) -> bool:
    """An FMU slave class: documented by its ports (the component's README), not here."""
    try:
        from pythonfmu import Fmi2Slave
    except ImportError:  # pragma: no cover - pythonfmu is a dependency
        return False
    return inspect.isclass(obj) and issubclass(obj, Fmi2Slave)


def _defined_here(module: Any) -> list[str]:
    names = []
    for name, obj in vars(module).items():
        if name.startswith("_") or not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        if getattr(obj, "__module__", None) == module.__name__ and not _is_fmu_slave(obj):
            names.append(name)
    return names


def _members(cls: type) -> Iterator[tuple[str, Any, str]]:
    """(name, function or property, kind) of the class's own public members."""
    for name, raw in vars(cls).items():
        if name.startswith("_"):
            continue  # __init__ is documented with the class
        if isinstance(raw, property):
            yield name, raw, "property"
        elif isinstance(raw, classmethod | staticmethod):
            yield name, getattr(cls, name), "method"
        elif inspect.isfunction(raw):
            yield name, raw, "method"


def items() -> Iterator[Item]:
    """Every public object of :data:`SECTIONS` with its members, in page order."""
    for _title, module_name, names in SECTIONS:
        module = importlib.import_module(module_name)
        for name in names if names is not None else _defined_here(module):
            obj = getattr(module, name)
            qual = f"{module_name}.{name}"
            if inspect.isclass(obj):
                yield Item(qual, obj, "class")
                for member, value, kind in _members(obj):
                    yield Item(f"{qual}.{member}", value, kind, owner=obj)
            elif callable(obj):
                yield Item(qual, obj, "function")
            else:
                yield Item(qual, obj, "data")


# --- docstrings -------------------------------------------------------------------------------


def parameters(item: Item) -> list[str]:
    """The parameter names that need an entry under ``Args:`` (``*args``, ``**kw`` style)."""
    if item.kind in ("property", "data"):
        return []
    target = item.obj
    if item.kind == "class":
        target = _own_init(target)
        if target is None:
            return []
    names = []
    params = list(inspect.signature(target).parameters.values())
    if params and params[0].name in ("self", "cls") and item.kind in ("method", "class"):
        params = params[1:]
    for p in params:
        prefix = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "")
        names.append(prefix + p.name)
    return names


def documented(doc: str) -> dict[str, str]:
    """Entries of the ``Args:`` section of a (cleaned) docstring: name -> text."""
    entries: dict[str, str] = {}
    lines = doc.splitlines()
    try:
        start = lines.index("Args:")
    except ValueError:
        return entries
    current = None
    for line in lines[start + 1 :]:
        if line and not line.startswith(" "):
            break  # the next section or prose
        match = _ENTRY.match(line)
        if match:
            current = match.group(1)
            entries[current] = (match.group(2) or "").strip()
        elif current is not None and line.strip():
            entries[current] += " " + line.strip()
    return entries


def _own_init(cls: type) -> Any:
    """The class's own ``__init__`` (not inherited, not generated by dataclass), or None."""
    if "__init__" not in vars(cls) or dataclasses.is_dataclass(cls):
        return None
    return vars(cls)["__init__"]


def _doc(item: Item) -> str:
    """The cleaned docstring; of a class, followed by that of its own ``__init__``."""
    if item.kind == "data":
        return ""
    doc = inspect.cleandoc(item.obj.__doc__ or "")
    init = _own_init(item.obj) if item.kind == "class" else None
    if init is not None and init.__doc__:
        doc += "\n\n" + inspect.cleandoc(init.__doc__)
    return doc


def check(item: Item) -> list[str]:
    """What is wrong with one item's docstring: missing, undocumented or stale parameters."""
    if item.kind == "data":
        return []
    doc = _doc(item)
    if not doc.strip():
        return [f"{item.qualname}: no docstring"]
    found = []
    need = parameters(item)
    have = documented(doc)
    if item.kind == "class" and _own_init(item.obj) is not None:
        # Args may sit in the class docstring or in that of __init__
        have.update(documented(inspect.cleandoc(item.obj.__init__.__doc__ or "")))
    for name in need:
        if name not in have:
            found.append(f"{item.qualname}: parameter '{name}' is not documented under Args:")
        elif not have[name]:
            found.append(f"{item.qualname}: parameter '{name}' has an empty description")
    for name in have:
        if name not in need:
            found.append(f"{item.qualname}: Args: lists '{name}', which is not a parameter")
    return found


def problems() -> list[str]:
    """Missing docstrings, undocumented parameters and stale ``Args:`` entries, all items."""
    return [problem for item in items() for problem in check(item)]


# --- rendering --------------------------------------------------------------------------------


def _markdown(doc: str) -> str:
    """A Google-style docstring as Markdown: sections become lists, ``x`` becomes `x`."""
    out: list[str] = []
    lines = doc.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        name = line[:-1] if line.endswith(":") else None
        if name in _SECTION_NAMES:
            out.append(f"**{ {'Args': 'Parameters'}.get(name, name) }**")
            out.append("")
            i += 1
            block: list[str] = []
            while i < len(lines) and (not lines[i] or lines[i].startswith(" ")):
                block.append(lines[i])
                i += 1
            out.extend(_inline(text) for text in _section(name, block))
            continue
        if line.endswith("::") and i + 1 < len(lines):
            out.append(_inline(line[:-3] + ":" if line.endswith(" ::") else line[:-1]))
            i += 1
            while i < len(lines) and not lines[i].strip():
                i += 1
            code = []
            while i < len(lines) and (not lines[i].strip() or lines[i].startswith("    ")):
                code.append(lines[i][4:])
                i += 1
            while code and not code[-1].strip():
                code.pop()
            out.extend(["", "```", *code, "```", ""])  # code is left as written
            continue
        out.append(_inline(line))
        i += 1
    return re.sub(r"\n{3,}", "\n\n", "\n".join(out)).strip()


def _inline(text: str) -> str:
    """Sphinx roles and ``literals`` of one line of prose as Markdown code spans."""
    text = _ROLE.sub(
        lambda m: f"``{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}``", text
    )
    return text.replace("``", "`")


def _section(name: str, block: list[str]) -> list[str]:
    entries: list[tuple[str, str]] = []
    prose: list[str] = []
    for line in block:
        match = _ENTRY.match(line) if name in ("Args", "Raises") else None
        if match:
            entries.append((match.group(1), (match.group(2) or "").strip()))
        elif line.strip():
            if entries:
                head, text = entries[-1]
                entries[-1] = (head, f"{text} {line.strip()}")
            else:
                prose.append(line.strip())
    if entries:
        return [f"- `{head}`: {text}" for head, text in entries] + [""]
    return [" ".join(prose), ""]


def _annotation(value: Any) -> str:
    if value is inspect.Parameter.empty:
        return ""
    return value if isinstance(value, str) else inspect.formatannotation(value)


def signature(name: str, obj: Any, *, drop_first: bool = False) -> str:
    """``name(params) -> return`` with string annotations unquoted, wrapped if long."""
    sig = inspect.signature(obj)
    parts = []
    params = list(sig.parameters.values())
    if drop_first and params and params[0].name in ("self", "cls"):
        params = params[1:]
    seen_kw_only = False
    for p in params:
        if p.kind == p.KEYWORD_ONLY and not seen_kw_only:
            parts.append("*")
            seen_kw_only = True
        if p.kind == p.VAR_POSITIONAL:
            seen_kw_only = True
        text = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name
        ann = _annotation(p.annotation)
        if ann:
            text += f": {ann}"
        if p.default is not p.empty:
            text += f" = {p.default!r}" if ann else f"={p.default!r}"
        parts.append(text)
    ret = _annotation(sig.return_annotation)
    tail = f" -> {ret}" if ret and ret != "None" else ""
    one_line = f"{name}({', '.join(parts)}){tail}"
    if len(one_line) <= 90:
        return one_line
    return f"{name}(\n" + "".join(f"    {p},\n" for p in parts) + f"){tail}"


def _render_item(item: Item) -> list[str]:
    short = item.qualname.rsplit(".", 2 if item.owner else 1)
    short_name = ".".join(short[-2:]) if item.owner else short[-1]
    if item.qualname.startswith("wmr_cosim.api."):
        short_name = "wmr_cosim." + short_name  # re-exported by the package
    level = "####" if item.owner else "###"
    out = [f"{level} `{short_name}`", ""]
    if item.kind == "data":
        # double quotes, as ruff format writes Python code blocks in Markdown
        value = repr(item.obj).replace("'", '"') if '"' not in repr(item.obj) else repr(item.obj)
        out += ["```python", f"{short_name} = {value}", "```", ""]
        comment = _data_comment(item)
        if comment:
            out += [comment, ""]
        return out
    if item.kind == "property":
        out += ["```python", f"{short_name}  # property", "```", ""]
    elif item.kind == "class":
        cls = item.obj
        if dataclasses.is_dataclass(cls):
            out += [
                "```python",
                f"@dataclass\n{signature('class ' + cls.__name__, cls)}",
                "```",
                "",
            ]
        elif _own_init(cls) is not None:
            out += ["```python", signature("class " + cls.__name__, cls.__init__, drop_first=True)]
            out += ["```", ""]
        else:
            bases = ", ".join(b.__name__ for b in cls.__bases__)
            out += ["```python", f"class {cls.__name__}({bases})", "```", ""]
    else:
        method = item.kind == "method" and inspect.isfunction(item.obj)
        name = item.qualname.rsplit(".", 1)[-1]
        out += ["```python", signature(name, item.obj, drop_first=method), "```", ""]
    out += [_markdown(_doc(item)), ""]
    if item.kind == "class" and dataclasses.is_dataclass(item.obj):
        out += _field_comments(item.obj)
    return out


_FIELD = re.compile(r"^    (\w+): [^=#]+?(?: = [^#]+?)?\s+#\s*(.+)$")


def _field_comments(cls: type) -> list[str]:
    """The fields of a dataclass with the comments written beside them in the source."""
    try:
        source = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return []
    names = {f.name for f in dataclasses.fields(cls)}
    rows = []
    for line in source:
        match = _FIELD.match(line)
        if match and match.group(1) in names:
            rows.append(f"- `{match.group(1)}`: {_inline(match.group(2).strip())}")
    return ["**Fields**", "", *rows, ""] if rows else []


def _data_comment(item: Item) -> str:
    """The ``#:`` comment above a module constant, if any."""
    module_name, _, name = item.qualname.rpartition(".")
    source = inspect.getsource(importlib.import_module(module_name)).splitlines()
    for k, line in enumerate(source):
        defines = line.startswith((f"{name}:", f"{name} ="))
        if defines and k and source[k - 1].startswith("#:"):
            return _markdown(source[k - 1][2:].strip())
    return ""


def _examples() -> list[str]:
    out = [
        "## Examples",
        "",
        "Scripts in `examples/`, each answering one question; every one runs in the test suite",
        "(`tests/test_examples.py`). Run them from the repository root, e.g.",
        "`python examples/fig4.py --out results/examples/fig4`.",
        "",
        "| script | question |",
        "|---|---|",
    ]
    for path in sorted(EXAMPLES.glob("*.py")):
        doc = _module_doc(path)
        first = doc.strip().splitlines()[0] if doc.strip() else ""
        out.append(f"| [`examples/{path.name}`](../examples/{path.name}) | {first} |")
    return [*out, ""]


def _module_doc(path: Path) -> str:
    import ast

    return ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""


def render() -> str:
    """The text of ``docs/api.md``."""
    api = importlib.import_module("wmr_cosim.api")
    out = [
        "# Python API",
        "",
        "<!-- Generated by docs/gen_api.py from the docstrings; edit those, then run",
        "     `python docs/gen_api.py`. tests/test_docstrings.py fails if this file is stale -->",
        "",
        _markdown(inspect.cleandoc(api.__doc__ or "")),
        "",
        *_examples(),
    ]
    groups: dict[str, list[Item]] = {}
    titles = {module: title for title, module, _ in SECTIONS}
    for item in items():
        module = next(m for m in titles if item.qualname.startswith(m + "."))
        groups.setdefault(module, []).append(item)
    for _title, module_name, names in SECTIONS:
        out += [f"## {titles[module_name]}", ""]
        if names is None:
            module_doc = inspect.cleandoc(importlib.import_module(module_name).__doc__ or "")
            out += [_markdown(module_doc), ""]
        for item in groups.get(module_name, []):
            out += _render_item(item)
    return re.sub(r"\n{3,}", "\n\n", "\n".join(out)).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write ``docs/api.md`` (or only check it with ``--check``); returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="check only, write nothing")
    args = parser.parse_args(argv)
    found = problems()
    for problem in found:
        print(f"docstring: {problem}", file=sys.stderr)
    text = render()
    if args.check:
        stale = not API_MD.is_file() or API_MD.read_text(encoding="utf-8") != text
        if stale:
            print(f"{API_MD} is stale; run python docs/gen_api.py", file=sys.stderr)
        return 1 if stale or found else 0
    API_MD.write_text(text, encoding="utf-8")
    print(f"wrote {API_MD}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
