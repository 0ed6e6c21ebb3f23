"""SSP 1.0 types of FMI 2.0 and 3.0 variables, and the interface an SSD component names.

SSP 1.0 knows Real, Integer, Boolean, String, Enumeration and Binary connectors, all scalar.
FMI 3.0's Float64 and Float32 are written as Real, its integer types as Integer; an FMI 3.0
array variable has no SSP 1.0 connector (the export leaves it out and refuses a connection or
a parameter value of one).
"""

from __future__ import annotations

from typing import Any

from wmr_cosim.engine.model_description import FLOAT_TYPES, INTEGER_TYPES

# SSD ssd:Component/@implementation <-> the scenario field ``interface``
IMPLEMENTATIONS = {"CoSimulation": "co-simulation", "ModelExchange": "model-exchange"}
INTERFACE_IMPLEMENTATION = {v: k for k, v in IMPLEMENTATIONS.items()}


def ssp_type(mv: Any) -> str | None:
    """The ssc/ssv type name of an FMU variable, or None (Binary, Clock)."""
    if mv.type in FLOAT_TYPES:
        return "Real"
    if mv.type == "Enumeration":
        return "Enumeration"
    if mv.type in INTEGER_TYPES:
        return "Integer"
    if mv.type in ("Boolean", "String"):
        return mv.type
    return None


def is_array(mv: Any) -> bool:
    """An FMI 3.0 array variable (no SSP 1.0 connector can stand for it)."""
    return bool(getattr(mv, "shape", None))
