"""Where the scenario files that ship with the package are, in a checkout and installed.

In a source checkout (and an editable install) they are the checkout's ``scenarios/``; a
regular install (``pip install .``, a wheel) carries the same files as package data in
``wmr_cosim/bundled_scenarios/`` (``pyproject.toml`` maps the folder there).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["default_scenario", "scenarios_dir"]

_PACKAGE_DIR = Path(__file__).resolve().parent.parent  # wmr_cosim/


def scenarios_dir() -> Path:
    """The folder of the shipped scenarios (``paper_fig4.toml``, ..., ``sweeps/``)."""
    checkout = _PACKAGE_DIR.parent / "scenarios"
    if (_PACKAGE_DIR.parent / "pyproject.toml").is_file() and checkout.is_dir():
        return checkout
    return _PACKAGE_DIR / "bundled_scenarios"


def default_scenario() -> Path:
    """The scenario commands run when given none: the paper's Fig. 4 (the main job)."""
    return scenarios_dir() / "paper_fig4.toml"
