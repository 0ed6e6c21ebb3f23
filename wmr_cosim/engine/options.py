"""What a run of the engine can be asked for: algorithms, FMU logging, adaptive step settings.

Kept free of fmpy and NumPy, so that the scenario layer and the command line can check and
offer these choices without loading the engine.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

#: The algorithms a scenario can name (``[scenario] algorithm``, ``--algorithm``).
ALGORITHMS = ("gauss-seidel", "jacobi", "adaptive")
#: The fixed-step ones, which are also the base algorithms of an adaptive step.
FIXED_STEP_ALGORITHMS = ("gauss-seidel", "jacobi")
#: Which FMU log messages reach Python logging (``fmu_logging``, ``--log-level``).
FMU_LOGGING = ("off", "error", "warning", "info", "debug")
#: How the adaptive master estimates the error of a step.
ESTIMATORS = ("doubling", "difference")
#: How the adaptive master treats instances with ``step_multiple > 1``.
MULTIRATE = ("synchronous", "keep")


@dataclass(frozen=True)
class AdaptiveSettings:
    """How the adaptive master chooses its steps (``[scenario.adaptive]``, docs/scenarios.md).

    Step fields left ``None`` are derived from the scenario's ``base_step`` when the run is
    planned: ``min_step = base_step / 10``, ``max_step = 10 * base_step``, ``initial_step =
    base_step``, ``step_quantum = min_step``. All times must be integer multiples of the
    quantum.

    Attributes:
        tolerance: the local error allowed per macro step: each signal's difference is
            divided by ``tolerance * nominal + rtol * |value|``, and the largest quotient must
            be <= 1.
        rtol: relative part of that scale (None: ``tolerance``; 0: absolute only).
        min_step: smallest step [s]; a step there is accepted whatever its error.
        max_step: largest step [s].
        initial_step: first step tried [s].
        step_quantum: the time grid [s]: every step and time is an integer multiple of it.
        base_algorithm: ``"gauss-seidel"`` or ``"jacobi"``: how one macro step is taken.
        estimator: ``"doubling"`` or ``"difference"`` (module docstring).
        multirate: ``"synchronous"`` or ``"keep"`` (module docstring).
        safety: factor < 1 on the step the error estimate allows.
        nominal: ``"instance.variable"`` -> nominal magnitude of an exchanged signal (or of
            an input fed by a source), the absolute scale of its error.
    """

    tolerance: float = 1e-4
    rtol: float | None = None
    min_step: float | None = None
    max_step: float | None = None
    initial_step: float | None = None
    step_quantum: float | None = None
    base_algorithm: str = "gauss-seidel"
    estimator: str = "doubling"
    multirate: str = "synchronous"
    safety: float = 0.9
    nominal: Mapping[str, float] = field(default_factory=dict)
