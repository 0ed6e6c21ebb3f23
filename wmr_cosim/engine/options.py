"""What a run of the engine can be asked for: algorithms, FMU logging, adaptive step and loop
settings.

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


#: How algebraic loops are handled (``[scenario.loops] solver``).
LOOP_SOLVERS = ("refuse", "fixed-point", "newton")
#: What a loop that does not converge does (``[scenario.loops] on_failure``).
LOOP_FAILURE = ("stop", "warn")


@dataclass(frozen=True)
class LoopSettings:
    """How algebraic loops (and, with ``iterate``, feedback loops) are solved
    (``[scenario.loops]``, docs/scenarios.md, :mod:`wmr_cosim.engine.loops`).

    Attributes:
        solver: ``"refuse"`` (the default: a scenario with an algebraic loop is refused),
            ``"fixed-point"`` (relaxed successive substitution, optionally Aitken) or
            ``"newton"`` (Newton's method with a finite-difference Jacobian).
        tolerance: convergence when every coupling residual ``|G(x) - x|`` is at most
            ``tolerance * max(nominal, |x|)`` (the residual scaled by the signal's size).
        max_iterations: most solver iterations per loop and communication point (Newton:
            Jacobian evaluations not counted).
        relaxation: fixed point: ``x <- x + relaxation * (G(x) - x)`` (> 0; below 1
            damps, the first factor when ``aitken`` is on).
        aitken: fixed point: adapt the relaxation each iteration (Aitken's delta-squared,
            as in Kuettler and Wall, Comput. Mech. 43, 2008).
        iterate: also iterate every feedback loop of instances that step every base step,
            the whole macro step (strong coupling), not only the algebraic loops.
        on_failure: ``"stop"`` (error naming the loop, time, residual and iterations; the
            rows up to then are kept) or ``"warn"`` (go on with the last iterate, warn).
        nominal: ``"instance.variable"`` -> the nominal size of a coupled output (default:
            the variable's ``nominal`` attribute, else 1).
    """

    solver: str = "refuse"
    tolerance: float = 1e-8
    max_iterations: int = 50
    relaxation: float = 1.0
    aitken: bool = False
    iterate: bool = False
    on_failure: str = "stop"
    nominal: Mapping[str, float] = field(default_factory=dict)

    @property
    def active(self) -> bool:
        """A solver is chosen (anything but ``"refuse"``)."""
        return self.solver != "refuse"
