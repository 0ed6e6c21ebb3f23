"""Scenarios: the formats (TOML, SSP) in and out, one :func:`load`, and :class:`Scenario`."""

from __future__ import annotations

from pathlib import Path

from wmr_cosim.engine.options import ALGORITHMS
from wmr_cosim.errors import ScenarioError
from wmr_cosim.scenario.model import (
    COMPONENT_NAMES,
    EDITIONS,
    FMI_VERSIONS,
    InstanceConfig,
    Scenario,
)
from wmr_cosim.scenario.toml import (
    PLOT_KINDS,
    load_scenario,
    parse_adaptive,
    parse_override,
    parse_scenario,
)

__all__ = [
    "ALGORITHMS",
    "COMPONENT_NAMES",
    "EDITIONS",
    "FMI_VERSIONS",
    "PLOT_KINDS",
    "InstanceConfig",
    "Scenario",
    "default_scenario",
    "load",
    "load_scenario",
    "parse_adaptive",
    "parse_override",
    "parse_scenario",
]


def default_scenario() -> Path:
    """``paper_fig4.toml`` of the shipped scenarios (the main job).

    The checkout's ``scenarios/``, or in a regular install the same files shipped as
    package data (:mod:`wmr_cosim.scenario.bundled`).
    """
    from wmr_cosim.scenario.bundled import default_scenario as shipped

    return shipped()


def load(path: str | Path) -> Scenario:
    """Load a scenario from a TOML file, an SSP 1.0 archive/``.ssd`` or one FMU, by its suffix.

    The one loader of the package: every command and API call that takes a scenario file
    comes here. A ``.fmu`` is run alone with its default experiment
    (:mod:`wmr_cosim.scenario.fmu`), as ``fmpy simulate`` and ``cosim run`` do.

    Args:
        path: a ``.toml`` scenario, an ``.ssp`` archive, an ``.ssd`` file or an ``.fmu``.

    Raises:
        ScenarioError: the file cannot be read or is not a valid scenario (the message names
            the file and the field), or its suffix is none of ``.toml``, ``.ssp``, ``.ssd``,
            ``.fmu``.
        FMULoadError: a ``.fmu`` that is not a readable FMU.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".toml":
        return load_scenario(path)
    if suffix in (".ssp", ".ssd"):
        from wmr_cosim.scenario.ssp import load_ssp

        return load_ssp(path)
    if suffix == ".fmu":
        from wmr_cosim.scenario.fmu import fmu_scenario

        return fmu_scenario(path)
    raise ScenarioError(
        f"unknown scenario file type {path.suffix or '(no suffix)'!r}; expected a .toml "
        "scenario, an SSP file (.ssp, .ssd) or an FMU (.fmu)",
        file=path,
    )
