"""The FMI 2.0 binding of the components (pythonfmu): a thin base over :mod:`.component_core`.

Everything FMI-version-neutral (the ``Port`` table, lazy outputs, the checks, the fast
get/set paths, state save/restore) is in ``component_core.py``; this module only registers
the ports as pythonfmu variables and routes pythonfmu's callbacks to the core. The FMI 3.0
binding is ``fmi3_support.py``; the FMI 3.0 build bundles a two-line ``fmi_support.py`` that
re-exports it, so the component slave classes (``from ..fmi_support import ComponentSlave``)
are written once for both editions.

Units, min/max and output dependencies are not expressible through pythonfmu; the build
(``wmr_cosim.build``) writes them into modelDescription.xml from the same ``Port`` table.
"""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path
from typing import Any

from pythonfmu import (
    DefaultExperiment,
    Fmi2Causality,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from .component_core import (
    _MAX_PLANS,
    ComponentCore,
    Port,
    _getter,
    _setter,
    port_table_markdown,
    with_nominals,
)

__all__ = [
    "ComponentSlave",
    "Port",
    "port_table_markdown",
    "with_nominals",
    "_MAX_PLANS",
    "_getter",
    "_setter",
]

FMI_VERSION = "2.0"

_CAUSALITY = {
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "parameter": Fmi2Causality.parameter,
}


def _compensate_pythonfmu_decref(resources: str | None) -> None:
    """Give the FMU's script module dict the reference pythonfmu 0.7 takes away.

    pythonfmu's fmi2Instantiate calls Py_DECREF on the script module's ``__dict__``, a
    reference it only borrowed. Our scripts merely re-export the slave class, so after the
    first instantiation the dict is freed and the next instantiation in the same process
    fails or crashes, whatever the host. The slave's ``__init__`` runs once per
    instantiation (and per reset, where the extra reference just leaks), so one increment
    here balances the books for every host. Not needed when not loaded by pythonfmu.
    """
    if not resources:
        return
    try:
        name = (Path(resources) / "slavemodule.txt").read_text().strip()
    except OSError:
        return  # not inside an FMU (plain Python use, or the build)
    module = sys.modules.get(name)
    if module is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(module.__dict__))


class ComponentSlave(ComponentCore, Fmi2Slave):
    """Base class of the project's pythonfmu (FMI 2.0) slaves."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        _compensate_pythonfmu_decref(self.resources)
        self._init_component(DefaultExperiment)

    def _register(self, port: Port) -> None:
        kind = String if port.string else (Integer if port.integer else Real)
        if port.causality == "output":
            self.register_variable(
                kind(
                    port.name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.discrete
                    if port.integer
                    else Fmi2Variability.continuous,
                    initial=Fmi2Initial.exact,
                    description=port.description,
                    getter=lambda name=port.name: self._output(name),
                )
            )
            return
        variability = (
            Fmi2Variability.fixed
            if port.causality == "parameter"
            else (
                Fmi2Variability.discrete
                if port.integer or port.string
                else Fmi2Variability.continuous
            )
        )
        self.register_variable(
            kind(
                port.name,
                causality=_CAUSALITY[port.causality],
                variability=variability,
                initial=Fmi2Initial.exact,
                description=port.description,
                start=port.start,
                getter=lambda name=port.name: getattr(self, name),
                setter=lambda value, name=port.name: self._set_port(name, value),
            )
        )

    # pythonfmu's names of the hot calls
    def get_real(self, vrs: list[int]) -> list[float]:
        return self._get_floats(vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._set_floats(vrs, values)

    def _generic_get_floats(self, vrs: list[int]) -> list[float]:
        return Fmi2Slave.get_real(self, vrs)

    def _generic_set_floats(self, vrs: list[int], values: list[float]) -> None:
        Fmi2Slave.set_real(self, vrs, values)

    def _warn(self, message: str) -> None:
        self.log(message, status=Fmi2Status.warning)
