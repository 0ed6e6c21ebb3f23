"""The FMI 3.0 binding of the components (pythonfmu3): a thin base over :mod:`.component_core`.

The FMI 3.0 build bundles this module together with a two-line ``fmi_support.py`` that
re-exports it, so the component slave classes (``from ..fmi_support import ComponentSlave``)
are the same source in both editions; only the binding differs. It registers the ports as
pythonfmu3 variables (Float64, Int32, String, with units), routes pythonfmu3's callbacks to the
core and, for a component with continuous states, offers Model Exchange
(:class:`ModelExchangeSupport`, mixed in by the generated FMU entry script).

pythonfmu3 0.3.4 writes no min/max, no output dependencies and wrong capability flags; the
build (``wmr_cosim.build.model_description3``) completes modelDescription.xml from the same
``Port`` tables.
"""

from __future__ import annotations

import math
from typing import Any

from pythonfmu3 import (
    DefaultExperiment,
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3Slave,
    Fmi3SlaveBase,
    Fmi3Status,
    Fmi3UpdateDiscreteStatesResult,
    Fmi3Variability,
    Int32,
    ModelExchange,
    String,
)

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
    "ModelExchangeSupport",
    "Port",
    "port_table_markdown",
    "_MAX_PLANS",
    "_getter",
    "_setter",
    "with_nominals",
]

FMI_VERSION = "3.0"

_CAUSALITY = {
    "input": Fmi3Causality.input,
    "output": Fmi3Causality.output,
    "parameter": Fmi3Causality.parameter,
    "local": Fmi3Causality.local,
}


# units of the time derivatives of the state units the components use
_DERIVATIVE_UNITS = {"m": "m/s", "rad": "rad/s", "m/s": "m/s2", "rad/s": "rad/s2", "A": "A/s"}


def derivative_unit(unit: str) -> str:
    """The unit of a state's time derivative (``m`` -> ``m/s``, ``m/s`` -> ``m/s2``)."""
    return _DERIVATIVE_UNITS.get(unit, f"{unit}/s" if unit not in ("", "1") else "1/s")


class ComponentSlave(ComponentCore, Fmi3Slave):
    """Base class of the project's pythonfmu3 (FMI 3.0) slaves."""

    def __init__(self, **kwargs: Any) -> None:
        # FMI 3.0 Model Exchange: the importer's fmi3SetTime. Set first: pythonfmu3's
        # ModelExchange metaclass checks it after every __init__ of the chain.
        self.time = 0.0
        # pythonfmu3's base directly: with ModelExchange mixed in, the next __init__ of the
        # chain would be ModelExchange's (object's, which takes no arguments)
        Fmi3SlaveBase.__init__(self, **kwargs)
        self._init_component(DefaultExperiment)
        # FMI 3.0 requires the independent variable
        self.register_variable(
            Float64(
                "time",
                causality=Fmi3Causality.independent,
                variability=Fmi3Variability.continuous,
                description="simulation time",
                unit="s",
                getter=lambda: self.time,
            )
        )
        if isinstance(self, ModelExchangeSupport):
            self._register_model_exchange()

    def _register(self, port: Port) -> None:
        kind = String if port.string else (Int32 if port.integer else Float64)
        extra = {} if kind is not Float64 or not port.unit else {"unit": port.unit}
        if port.causality == "output":
            self.register_variable(
                kind(
                    port.name,
                    causality=Fmi3Causality.output,
                    variability=Fmi3Variability.discrete
                    if port.integer
                    else Fmi3Variability.continuous,
                    initial=Fmi3Initial.calculated,
                    description=port.description,
                    getter=lambda name=port.name: self._output(name),
                    **extra,
                )
            )
            return
        variability = (
            Fmi3Variability.fixed
            if port.causality == "parameter"
            else (
                Fmi3Variability.discrete
                if port.integer or port.string
                else Fmi3Variability.continuous
            )
        )
        self.register_variable(
            kind(
                port.name,
                causality=_CAUSALITY[port.causality],
                variability=variability,
                initial=Fmi3Initial.exact if port.causality == "parameter" else None,
                description=port.description,
                start=port.start,
                getter=lambda name=port.name: getattr(self, name),
                setter=lambda value, name=port.name: self._set_port(name, value),
                **extra,
            )
        )

    def do_step(self, current_time: float, step_size: float) -> bool:
        ok = ComponentCore.do_step(self, current_time, step_size)
        self.time = current_time + step_size  # the independent variable, for a host reading it
        return ok

    def _get_fmu_state(self) -> dict[str, Any]:
        return {**ComponentCore._get_fmu_state(self), "time": self.time}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        ComponentCore._set_fmu_state(self, state)
        self.time = float(state["time"])

    # pythonfmu3's names of the hot calls
    def get_float64(self, vrs: list[int]) -> list[float]:
        return self._get_floats(vrs)

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        self._set_floats(vrs, values)

    def _generic_get_floats(self, vrs: list[int]) -> list[float]:
        return Fmi3Slave.get_float64(self, vrs)

    def _generic_set_floats(self, vrs: list[int], values: list[float]) -> None:
        Fmi3Slave.set_float64(self, vrs, values)

    def _warn(self, message: str) -> None:
        self.log(message, status=Fmi3Status.warning)


class ModelExchangeSupport(ModelExchange):
    """FMI 3.0 Model Exchange for a component with ``CONTINUOUS_STATES`` (a mixin).

    The continuous states are output ports; each gets a local ``der(<name>)`` variable (the
    ``derivative`` of FMI 3.0), and every entry of ``EVENT_INDICATORS`` a local variable
    listed as an event indicator. The callbacks go to the component's hooks
    (``_continuous_states``, ``_set_continuous_states``, ``_state_derivatives``,
    ``_event_indicators``, ``_update_discrete_states``).
    """

    def _register_model_exchange(self: Any) -> None:
        units = {p.name: p.unit for p in self.PORTS}
        vr_of = {v.name: vr for vr, v in self.vars.items()}
        self._n_states = len(self.CONTINUOUS_STATES)
        for i, name in enumerate(self.CONTINUOUS_STATES):
            self.register_variable(
                Float64(
                    f"der({name})",
                    causality=Fmi3Causality.local,
                    variability=Fmi3Variability.continuous,
                    initial=Fmi3Initial.calculated,
                    description=f"time derivative of {name}",
                    derivative=vr_of[name],
                    unit=derivative_unit(units[name]),
                    getter=lambda i=i: self._derivatives_now()[i],
                )
            )
        for i, port in enumerate(self.EVENT_INDICATORS):
            self.register_variable(
                Float64(
                    port.name,
                    causality=Fmi3Causality.local,
                    variability=Fmi3Variability.continuous,
                    initial=Fmi3Initial.calculated,
                    description=port.description,
                    unit=port.unit or None,
                    getter=lambda i=i: self._event_indicators()[i],
                ),
                has_event_indicator=True,
            )

    def _derivatives_now(self: Any) -> list[float]:
        derivatives = self._state_derivatives()
        for name, value in zip(self.CONTINUOUS_STATES, derivatives, strict=True):
            if not math.isfinite(value):
                raise ValueError(
                    f"{self.modelName}: der({name}) = {value!r} is not finite at t = "
                    f"{self.time!r} s"
                )
        return derivatives

    # -- pythonfmu3's Model Exchange callbacks --------------------------------------------
    def get_number_of_continuous_states(self: Any) -> int:
        return self._n_states

    def get_continuous_states(self: Any) -> list[float]:
        return self._continuous_states()

    def set_continuous_states(self: Any, values: list[float]) -> None:
        if len(values) != self._n_states:
            raise ValueError(
                f"{self.modelName}: {len(values)} continuous states given, "
                f"expected {self._n_states}"
            )
        self._set_continuous_states(list(values))
        self._output_cache = None  # the outputs follow the states

    def get_continuous_state_derivatives(self: Any) -> list[float]:
        return self._derivatives_now()

    def get_event_indicators(self: Any) -> list[float]:
        return self._event_indicators()

    def update_discrete_states(self: Any) -> Fmi3UpdateDiscreteStatesResult:
        self._update_discrete_states()
        self._output_cache = None
        return Fmi3UpdateDiscreteStatesResult()
