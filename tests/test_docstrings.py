"""The public API is documented: a docstring everywhere, every parameter under ``Args:``,
and ``docs/api.md`` generated from exactly those docstrings (``docs/gen_api.py``)."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODEL_MODULES = (
    "wmr_components.tricycle_plant.model",
    "wmr_components.motor_control.model",
    "wmr_components.path_controller.model",
)


@pytest.fixture(scope="module")
def gen_api():
    spec = importlib.util.spec_from_file_location("gen_api", ROOT / "docs" / "gen_api.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["gen_api"] = module  # dataclasses look the module up by name
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop("gen_api", None)


def test_every_public_function_has_a_docstring_and_documents_each_parameter(gen_api):
    problems = gen_api.problems()
    assert not problems, "\n".join(problems)


def test_api_md_is_generated_from_the_current_docstrings(gen_api):
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    assert text == gen_api.render(), "docs/api.md is stale: run python docs/gen_api.py"


def test_everything_the_package_exports_is_on_the_page(gen_api):
    import wmr_cosim

    documented = {item.qualname.rsplit(".", 1)[-1] for item in gen_api.items()}
    missing = [name for name in wmr_cosim.__all__ if name != "__version__"]
    missing = [name for name in missing if name not in documented]
    assert not missing, f"exported by wmr_cosim but not in docs/gen_api.py SECTIONS: {missing}"


def test_every_pure_module_of_every_component_is_on_the_page(gen_api):
    """All of components/*/*.py except the FMU slaves (model functions, path geometry...)."""
    from pythonfmu import Fmi2Slave

    def is_slave(obj):
        return issubclass(obj, Fmi2Slave)

    on_page = {module for _title, module, _names in gen_api.SECTIONS}
    expected = {
        f"wmr_components.{path.parent.name}.{path.stem}"
        for path in (ROOT / "components").glob("*/*.py")
        if path.stem not in ("slave", "__init__")
    }
    assert set(MODEL_MODULES) <= expected
    assert expected <= on_page, f"not documented: {sorted(expected - on_page)}"
    covered = {item.qualname for item in gen_api.items()}
    for module_name in sorted(expected):
        module = importlib.import_module(module_name)
        public = [
            name
            for name, obj in vars(module).items()
            if not name.startswith("_")
            and (inspect.isfunction(obj) or (inspect.isclass(obj) and not is_slave(obj)))
            and obj.__module__ == module_name
        ]
        assert {f"{module_name}.{name}" for name in public} <= covered, module_name


def test_the_checker_catches_what_it_should(gen_api):
    def good(a: int, *rest: int, b: str = "", **extra: float) -> None:
        """Summary.

        Args:
            a: the first.
            *rest: more of them,
                on two lines.
            b: a keyword.
            **extra: anything else.
        """

    def undocumented(a: int, b: int) -> None:
        """Summary mentioning a and b in prose only."""

    def stale(a: int) -> None:
        """Summary.

        Args:
            a: the first.
            c: gone.
        """

    def empty(a: int) -> None:
        """Summary.

        Args:
            a:
        """

    def bare(a: int) -> None:
        pass

    def check(func):
        return gen_api.check(gen_api.Item(func.__name__, func, "function"))

    assert check(good) == []
    assert gen_api.documented(inspect.getdoc(good))["*rest"] == "more of them, on two lines."
    assert len(check(undocumented)) == 2 and "'a' is not documented" in check(undocumented)[0]
    assert check(stale) == ["stale: Args: lists 'c', which is not a parameter"]
    assert check(empty) == ["empty: parameter 'a' has an empty description"]
    assert check(bare) == ["bare: no docstring"]

    class Thing:
        """A class whose __init__ parameters are documented in the class docstring.

        Args:
            size: how big.
        """

        def __init__(self, size: int):
            self.size = size

        def grow(self, by: int) -> None:
            """Grow (``by`` is mentioned, but not under Args)."""

    found = [p for item in [gen_api.Item("Thing", Thing, "class")] for p in gen_api.check(item)]
    assert found == []
    members = {name: kind for name, _obj, kind in gen_api._members(Thing)}
    assert members == {"grow": "method"}  # __init__ is documented with the class
    grow = gen_api.Item("Thing.grow", Thing.grow, "method", owner=Thing)
    assert gen_api.check(grow) == ["Thing.grow: parameter 'by' is not documented under Args:"]


def test_rendering_turns_sections_and_literals_into_markdown(gen_api):
    doc = inspect.cleandoc(
        """Summary with ``code`` and :func:`~wmr_cosim.api.simulate`.

        An example::

            x = ``not converted``

        Args:
            a: the first, see :class:`wmr_cosim.engine.results.Result`.

        Returns:
            A number.
        """
    )
    text = gen_api._markdown(doc)
    assert "`code`" in text and "`simulate`" in text and "`wmr_cosim.engine.results.Result`" in text
    assert "```\nx = ``not converted``\n```" in text  # code blocks are left as written
    assert "**Parameters**\n\n- `a`: the first" in text
    assert "**Returns**\n\nA number." in text
