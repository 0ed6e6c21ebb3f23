"""Which instance class runs an instance: by FMI version and interface (the plan's choice)."""

from __future__ import annotations

from wmr_cosim.engine.fmi3 import Instance3
from wmr_cosim.engine.instance import Instance
from wmr_cosim.engine.model_exchange import ModelExchange2, ModelExchange3
from wmr_cosim.engine.plan import InstancePlan


def make_instance(plan: InstancePlan, base_step: float, duration: float) -> Instance:
    """A new (not yet loaded) instance of the right kind.

    Args:
        plan: the instance as planned (its FMI version and interface are known).
        base_step: the master's base step [s].
        duration: stop_time - start_time [s] (a model-exchange solver's default max step).
    """
    if plan.interface == "model-exchange":
        cls = ModelExchange3 if plan.fmi3 else ModelExchange2
        return cls(plan, base_step, duration)
    if plan.fmi3:
        return Instance3(plan, base_step)
    return Instance(plan, base_step)
