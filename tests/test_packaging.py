"""Every package folder of the source tree is declared in pyproject.toml (else a wheel lacks it)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_package_folder_is_declared():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    declared = set(config["packages"])
    roots = {name: ROOT / folder for name, folder in config["package-dir"].items()}
    found = set()
    for name, folder in roots.items():
        for init in folder.rglob("__init__.py"):
            parts = init.parent.relative_to(folder).parts
            found.add(".".join((name, *parts)))
    # a data-only package (a folder of files, no __init__.py) is declared with its data
    data_only = {
        name
        for name, folder in roots.items()
        if name in config.get("package-data", {}) and not (folder / "__init__.py").exists()
    }
    assert found | data_only == declared, (
        f"missing: {sorted(found - declared)}, extra: {sorted(declared - found - data_only)}"
    )


def test_declared_package_data_exists():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    for name, patterns in config.get("package-data", {}).items():
        folder = ROOT / config["package-dir"][name]
        for pattern in patterns:
            assert list(folder.glob(pattern)), f"package data {name}: {pattern} matches no file"
