"""Former home of the signal sources; they live in :mod:`wmr_cosim.engine.sources` now."""

from wmr_cosim.engine.sources import (
    Constant,
    Ramp,
    Sine,
    Source,
    Step,
    Table,
    source_from_dict,
)

__all__ = ["Constant", "Ramp", "Sine", "Source", "Step", "Table", "source_from_dict"]
