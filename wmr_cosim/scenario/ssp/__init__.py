"""SSP 1.0 (System Structure and Parameterization): export a scenario, import any SSP system.

Export (:func:`export_ssp`, ``wmr-cosim export-ssp SCENARIO -o FILE.ssp``) writes an SSP
archive::

    SystemStructure.ssd     components, connectors with types and units, connections,
                            parameter bindings (inline parameter sets, or .ssv files),
                            unit definitions, the default experiment
    resources/NAME.fmu      the FMUs of the scenario (ours are built first if stale)
    resources/INSTANCE.ssv  parameter values, with ``parameter_files=True``

The ``.ssd`` validates against the SSP 1.0 schema (fmpy ships it; every export is checked).
What SSP 1.0 cannot say is kept in annotations:

- ``com.opensimulationplatform``: the base step (``osp:FixedStepAlgorithm baseStepSize``) and
  each multi-rate instance's step (``osp:StepSizeHint``), which libcosim reads;
- ``org.wmr-cosim.scenario``: the algorithm, step multiples, recording, plots and signal
  sources of the scenario, so that an export re-imports to the same scenario. Constant sources
  are also written as start values of their inputs, which every importer applies; other
  sources exist only in this annotation (other tools keep such an input at its start value).

Every component's parameter bindings are one parameter set named ``PARAMETER_SET_NAME``
(``"scenario"``): importers that collect sets by name across components see one set that
configures the whole system (Ecos applies bindings only through a named set,
``EcosSimulation.init(parameter_set="scenario")``; libcosim merges them the same way).

Connectors are written for every output and parameter and for the inputs that are connected
(fmpy's ``simulate_ssp`` sets every input connector each step, to 0 when nothing feeds it, so
an unconnected input must not be a connector there).

Import (:func:`load_ssp`; ``wmr-cosim run FILE.ssp``) reads any SSP 1.0 system of
FMI 2.0 or 3.0 FMUs into a :class:`~wmr_cosim.scenario.Scenario`: nested systems are
flattened (instance ``sub_comp`` for component ``comp`` in system ``sub``, connections traced
through the system connectors), parameter bindings are applied at component and system level
(inline, ``.ssv``, ``prefix``, parameter mappings with linear transformations, unit
conversion of parameter values, higher levels taking precedence as the standard says), the
default experiment gives start and stop time. The base step comes from our annotation, else
from the OSP annotation, else from the smallest FMU default step size. Not supported (a
:class:`~wmr_cosim.errors.ScenarioError` says so): signal dictionaries, components that are
SSDs or SSPs, connections that transform values or convert units, FMI 3.0 array connectors
(SSP 1.0 connectors are scalar).

FMI 2.0 and 3.0 components alike: FMI 3.0 Float64/Float32 connectors are written and read as
``ssc:Real``, its integer types as ``ssc:Integer``. A component's ``implementation``
(``CoSimulation``, ``ModelExchange``; ``any`` for the default) is the scenario's
``interface``; a model-exchange instance's solver settings are in our annotation.

An SSP archive is untrusted input: an archive with an entry that would be written outside the
extraction folder (absolute path, ``..``, a drive letter, a symbolic link) is rejected whole;
XML entities are not expanded and nothing is fetched over the network; only the FMUs the
system references are extracted."""

from __future__ import annotations

from wmr_cosim.scenario.ssp.export import export_ssp
from wmr_cosim.scenario.ssp.read import load_ssp
from wmr_cosim.scenario.ssp.schema import (
    NS,
    PARAMETER_SET_NAME,
    SSD_NAME,
    schema_errors,
    validate_ssd,
)

__all__ = [
    "NS",
    "PARAMETER_SET_NAME",
    "SSD_NAME",
    "export_ssp",
    "load_ssp",
    "schema_errors",
    "validate_ssd",
]
