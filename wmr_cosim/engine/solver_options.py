"""How the master integrates a Model Exchange instance between communication points.

Kept free of fmpy and NumPy (like :mod:`wmr_cosim.engine.options`), so that the scenario layer
can check ``[instances.NAME.solver]`` without loading the engine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The integrators a Model Exchange instance can use. ``"cvode"`` is the CVode BDF solver
#: bundled with fmpy (SUNDIALS), driven as fmpy's own ``simulate_fmu`` drives it.
SOLVER_METHODS = ("cvode",)


@dataclass(frozen=True)
class SolverSettings:
    """The integrator of one Model Exchange instance (``[instances.NAME.solver]``).

    Attributes:
        method: one of :data:`SOLVER_METHODS`.
        rtol: CVode's relative tolerance; the absolute tolerance of each state
            is this times the state's nominal value (as in fmpy's ``simulate_fmu``).
        max_step: the largest internal step [s] (None: (stop_time - start_time) / 50, fmpy's
            choice, so that a run agrees with ``simulate_fmu`` on the same FMU).
        max_num_steps: internal steps allowed per communication step before CVode gives up.
    """

    method: str = "cvode"
    rtol: float = 1e-5
    max_step: float | None = None
    max_num_steps: int = 500

    def problems(self) -> list[tuple[str, str]]:
        """(field, what is wrong) for every bad setting; empty if all are fine."""
        found = []
        if self.method not in SOLVER_METHODS:
            found.append(
                ("method", f"expected one of {', '.join(SOLVER_METHODS)}, got {self.method!r}")
            )
        rtol = self.rtol
        if not _positive(rtol) or rtol >= 1:
            found.append(("rtol", f"expected a number in (0, 1), got {rtol!r}"))
        if self.max_step is not None and not _positive(self.max_step):
            found.append(("max_step", f"expected a positive number [s], got {self.max_step!r}"))
        n = self.max_num_steps
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            found.append(("max_num_steps", f"expected a positive integer, got {n!r}"))
        return found


def _positive(value: object) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value > 0
    )
