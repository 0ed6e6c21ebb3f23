"""Adaptive communication step with rollback, on top of the fixed-step master.

:class:`AdaptiveCoSimulation` runs the same instances, connections, sources and recording as
:class:`~wmr_cosim.master.CoSimulation` (it reuses its planning, loading, initialization,
recording, CSV writer and failure handling) but chooses the communication step H of each
macro step itself:

1. At the start of a macro step every instance's state is saved (``fmi2GetFMUstate``) and a
   copy of the master's value array is kept.
2. The step is tried with the base algorithm (Gauss-Seidel or Jacobi, as in the fixed-step
   master) and its coupling error estimated:

   * ``estimator = "doubling"`` (default): one step of H, then, from the restored state, two
     steps of H/2; the error is the largest difference between the two results over the
     *exchanged signals* (the outputs that feed connections). The local coupling error of a
     zero-order hold is O(H^2), so the step controller's exponent is 1/2. The two half steps
     are the solution kept (values are exchanged every H/2). An output with direct
     feedthrough that the base algorithm computed from start-of-step inputs (every one under
     Jacobi) is compared after an extra get-after-set with the end-of-step inputs, without
     changing what is passed on (``_AdaptiveEngine.measured_signals`` says why).
   * ``estimator = "difference"``: one step of H; the error is the largest change of an
     exchanged signal (or a source feeding an input) over the step, i.e. how far the held
     input was from the value at the end of the step. It is O(H), exponent 1. Cheaper (one
     doStep per instance and step instead of three) but blind to the sensitivity of the
     coupled system.

   Each signal's difference is scaled by ``tolerance * nominal + rtol * |value|``
   (``nominal``: the scenario's ``nominal`` table, else the variable's ``nominal`` attribute
   in the model description, else 1; ``rtol`` defaults to ``tolerance``); the error is the
   largest scaled difference, and the step is accepted when it is <= 1.
3. A rejected step is rolled back (``fmi2SetFMUstate`` on every instance, the value array
   restored) and retried with a smaller step; an accepted one frees the saved states. The
   next step is ``H * clamp(safety * err^(-exponent), 0.2, 2)`` (no growth right after a
   rejection), rounded to the time quantum and kept within ``[min_step, max_step]``. A step
   already at ``min_step`` is accepted whatever its error (counted and warned about at the
   end of the run).
4. ``fmi2Discard`` from any ``fmi2DoStep`` rolls the whole system back and retries with half
   the step; a discard at ``min_step`` stops the run with :class:`~wmr_cosim.errors.FMUError`.

Time grid: all times are ``t0 + k * step_quantum`` with integer ``k`` (the quantum defaults
to ``min_step``), so they never drift; the midpoint of a doubled step lies on the half-quantum
grid. A step never crosses a record time (``record_interval``, default the scenario's
``base_step``) or the stop time: the distance to the next one is split into equal steps of
at most the proposed one, so the rows are on the same regular grid as the fixed-step
master's and no value is interpolated. (So ``record_interval`` also caps the step.)

Multi-rate (``step_multiple > 1``): with ``multirate = "synchronous"`` (default) every
instance is stepped at every adaptive macro step, as if all step multiples were 1: the step
multiple is relative to a fixed base step that the adaptive master does not have, and the
monolithic reference treats such controllers as continuous. With ``multirate = "keep"`` an
instance with ``step_multiple = m`` keeps its fixed period ``m * base_step`` (a sampled
controller whose period is part of its design): it is stepped at its own grid points only,
and no macro step crosses one.

FMUs that cannot roll back: adaptive stepping needs ``canGetAndSetFMUstate`` on every
instance (each one is rolled back together), and ``canHandleVariableCommunicationStepSize``
on every instance whose step varies. If one lacks either, the run is **refused** before
anything is loaded, with a :class:`~wmr_cosim.errors.ScenarioError` naming the instance and
the flag (``field="algorithm"``); there is no silent fall-back to a fixed step, which would
not honour the tolerance. Use ``algorithm = "gauss-seidel"`` (or ``"jacobi"``) for such
systems.

Every step tried is logged: ``sim.steps`` (a :class:`~wmr_cosim.results.Result` with the
columns ``time`` (start of the step), ``step``, ``error`` (scaled; NaN for a discard),
``accepted`` (1/0), ``discard`` (1/0) and ``signal`` (index into ``sim.exchanged_signals`` of
the signal with the largest error, -1 if none)); with ``output_csv`` it is also written to
``steps.csv`` next to it (after a failure too). :func:`plot_steps` draws it.
"""

from __future__ import annotations

import ctypes
import logging
import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi2 import fmi2False, fmi2FMUstate

from wmr_cosim.errors import ScenarioError
from wmr_cosim.master import (
    ALGORITHMS,
    Connection,
    CoSimulation,
    InstanceSpec,
    _grid_count,
    _Plan,
    _raw_function,
    _Slave,
)
from wmr_cosim.results import Recorder, Result, RowWriter

__all__ = [
    "ESTIMATORS",
    "MULTIRATE",
    "AdaptiveCoSimulation",
    "AdaptiveSettings",
    "parse_adaptive",
    "plot_steps",
    "step_statistics",
]

log = logging.getLogger(__name__)

ESTIMATORS = ("doubling", "difference")
MULTIRATE = ("synchronous", "keep")
STEP_COLUMNS = ("time", "step", "error", "accepted", "discard", "signal")

_DISCARD = 2  # fmi2Discard
_FAC_MIN, _FAC_MAX = 0.2, 2.0  # bounds of the step change per step (the brief's controller)
_FLUSH_PERIOD = 1.0  # s of wall time between CSV flushes, as the fixed-step master
_PROGRESS_PERIOD = 0.1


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


_NUMBER_FIELDS = ("tolerance", "rtol", "min_step", "max_step", "initial_step", "step_quantum")
_CHOICES = {"base_algorithm": ALGORITHMS, "estimator": ESTIMATORS, "multirate": MULTIRATE}


def parse_adaptive(table: Any, where: str = "scenario.adaptive") -> AdaptiveSettings:
    """Check a ``[scenario.adaptive]`` table (as read from TOML) and return the settings.

    Args:
        table: the table: field name -> value (fields of :class:`AdaptiveSettings`).
        where: where the table came from (file and table), for messages.

    Raises:
        ScenarioError: an unknown field, a wrong type or an impossible value, naming it.
    """
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where}: expected a table, got {table!r}")
    known = {f.name for f in fields(AdaptiveSettings)}
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key not in known:
            raise ScenarioError(f"{where}: unknown field {key!r}; expected one of {sorted(known)}")
        if key in _NUMBER_FIELDS or key == "safety":
            values[key] = _positive(value, f"{where}.{key}", zero_ok=key == "rtol")
        elif key in _CHOICES:
            if value not in _CHOICES[key]:
                raise ScenarioError(
                    f"{where}.{key}: expected one of {_CHOICES[key]}, got {value!r}"
                )
            values[key] = value
        else:  # nominal
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{where}.nominal: expected a table 'instance.variable' = x")
            nominal = {}
            for name, x in value.items():
                if "." not in name:
                    raise ScenarioError(
                        f"{where}.nominal: expected 'instance.variable' names, got {name!r}"
                    )
                nominal[name] = _positive(x, f"{where}.nominal.{name!r}")
            values[key] = nominal
    settings = AdaptiveSettings(**values)
    if not settings.safety < 1.0:
        raise ScenarioError(f"{where}.safety: must be below 1, got {settings.safety!r}")
    return settings


def _positive(value: Any, where: str, zero_ok: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{where}: expected a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:
        raise ScenarioError(f"{where}: expected a finite number, got a huge integer") from None
    if not (math.isfinite(value) and (value > 0.0 or zero_ok and value == 0.0)):
        bound = ">= 0" if zero_ok else "> 0"
        raise ScenarioError(f"{where}: expected a finite number {bound}, got {value!r}")
    return value


# --------------------------------------------------------------------------------------------
# The resolved grid: every step setting as an integer number of quanta.


@dataclass(frozen=True)
class _Grid:
    quantum: float
    n_min: int
    n_max: int
    n_init: int
    periods: dict[str, int]  # instance -> fixed period in quanta (multirate "keep", m > 1)


def _resolve(
    settings: AdaptiveSettings,
    base_step: float,
    instances: Sequence[InstanceSpec],
    duration: float,
    record_interval: float | None,
) -> _Grid:
    """The step settings on the quantum grid; raise ScenarioError naming the field."""
    for name, value in (("base_step", base_step), ("stop_time", duration)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ScenarioError(f"must be a positive number, got {value!r}", field=name)
    min_step = settings.min_step or base_step / 10
    max_step = settings.max_step or 10 * base_step
    quantum = settings.step_quantum or min_step
    if max_step < min_step:
        raise ScenarioError(
            f"max_step {max_step!r} is below min_step {min_step!r}", field="adaptive.max_step"
        )
    initial = min(max(settings.initial_step or base_step, min_step), max_step)

    def quanta(value: float, name: str) -> int:
        count = _grid_count(value, quantum)
        if count is None:
            raise ScenarioError(
                f"{value!r} s is not an integer multiple of the step quantum {quantum!r} s",
                field=f"adaptive.{name}",
            )
        return count

    n_min, n_max = quanta(min_step, "min_step"), quanta(max_step, "max_step")
    # (the fixed-step checks would name base_step, which here is the quantum)
    quanta(duration, "step_quantum (stop_time - start_time)")
    quanta(record_interval or base_step, "step_quantum (record_interval)")
    # the initial step may fall between grid points: take the one below
    n_init = min(max(int(initial / quantum * (1 + 1e-9)), n_min), n_max)
    periods = {}
    if settings.multirate == "keep":
        for spec in instances:
            if spec.step_multiple > 1:
                periods[spec.name] = quanta(
                    spec.step_multiple * base_step, f"multirate (period of instance {spec.name!r})"
                )
    return _Grid(quantum, n_min, n_max, n_init, periods)


# --------------------------------------------------------------------------------------------


class AdaptiveCoSimulation(CoSimulation):
    """A co-simulation whose communication step adapts to a tolerance (module docstring).

    Takes the arguments of :class:`~wmr_cosim.master.CoSimulation` plus ``adaptive``;
    ``algorithm`` is the base algorithm of each macro step (``settings.base_algorithm``
    wins if ``adaptive`` is given) and ``base_step`` the step the defaults of
    :class:`AdaptiveSettings` derive from. After :meth:`run` (also after a failed one),
    ``steps`` holds every step tried, ``exchanged_signals`` the names of the signals the
    error is measured on (what its ``signal`` column indexes), ``unmeasured_signals`` the
    connected outputs left out (name -> why) and ``reevaluated`` the instances whose
    feedthrough outputs are evaluated again before they are compared. (With
    :func:`~wmr_cosim.isolate.run_isolated` the run happens in a child process: read
    ``steps.csv`` instead.)

    Args:
        instances: the FMU instances (as for ``CoSimulation``).
        connections: output -> input couplings.
        adaptive: the step settings (None: all defaults).
        steps_csv: where to write the step log (None: ``steps.csv`` next to ``output_csv``,
            or nowhere without one).
        **kwargs: the other keyword arguments of ``CoSimulation`` (``sources``,
            ``start_time``, ``stop_time``, ``base_step``, ``record``, ``record_interval``,
            ``output_csv``, ``progress``, ``fmu_logging``, ``algorithm``).
    """

    def __init__(
        self,
        instances: Sequence[InstanceSpec],
        connections: Sequence[Connection],
        *,
        adaptive: AdaptiveSettings | None = None,
        steps_csv: str | Path | None = None,
        **kwargs: Any,
    ):
        base = kwargs.get("algorithm")
        settings = adaptive or AdaptiveSettings(
            base_algorithm=base if base in ALGORITHMS else "gauss-seidel"
        )
        kwargs["algorithm"] = "adaptive"
        super().__init__(instances, connections, **kwargs)
        self.settings = settings
        self.steps_csv = None if steps_csv is None else Path(steps_csv)
        self.steps: Result | None = None
        self.exchanged_signals: list[str] = []
        self.unmeasured_signals: dict[str, str] = {}
        self.reevaluated: list[str] = []

    @property
    def base_algorithm(self) -> str:
        """How one macro step is taken: ``"gauss-seidel"`` or ``"jacobi"``."""
        return self.settings.base_algorithm

    def _engine(self) -> _AdaptiveEngine:
        """The fixed-step master on the quantum grid, with the adaptive loop."""
        grid = _resolve(
            self.settings,
            self.base_step,
            self.instances,
            self.stop_time - self.start_time,
            self.record_interval,
        )
        specs = [
            replace(s, step_multiple=grid.periods.get(s.name, 1), parameters=dict(s.parameters))
            for s in self.instances
        ]
        engine = _AdaptiveEngine(
            specs,
            self.connections,
            sources=self.sources,
            start_time=self.start_time,
            stop_time=self.stop_time,
            base_step=grid.quantum,
            algorithm=self.settings.base_algorithm,
            record=self.record,
            # the fixed-step default (one row per base step), not one row per quantum
            record_interval=self.record_interval or self.base_step,
            output_csv=self.output_csv,
            progress=self.progress,
            fmu_logging=self.fmu_logging,
        )
        engine.grid = grid
        engine.settings = self.settings
        return engine

    def _plan(self) -> _Plan:
        engine = self._engine()
        plan = engine._plan()
        engine.check_capabilities(plan)
        engine.measured_signals(plan)  # checks the nominal table
        return plan

    def run(self) -> Result:
        """Run with adaptive steps and return the recorded :class:`Result`.

        As :meth:`CoSimulation.run <wmr_cosim.master.CoSimulation.run>`; in addition
        ``self.steps`` gets the step log (also after a failure) and, with ``output_csv``,
        ``steps.csv`` is written next to it.
        """
        self.steps = None
        engine = self._engine()
        plan = engine._plan()
        engine.check_capabilities(plan)
        engine.measured_signals(plan)
        try:
            with engine:
                return engine.run()
        finally:
            self.steps = engine.step_log()
            self.exchanged_signals = list(engine.signal_names)
            self.unmeasured_signals = dict(engine.unmeasured)
            self.reevaluated = list(engine.reevaluate)
            target = self.steps_csv
            if target is None and self.output_csv is not None:
                target = self.output_csv.with_name("steps.csv")
            if target is not None and len(self.steps):
                try:
                    target.parent.mkdir(parents=True, exist_ok=True)
                    self.steps.to_csv(target)
                except OSError as exc:  # the results matter more than the step log
                    log.error("could not write the step log %s: %s", target, exc)


class _AdaptiveEngine(CoSimulation):
    """CoSimulation on the quantum grid whose macro-step loop is the adaptive one."""

    grid: _Grid
    settings: AdaptiveSettings

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.signal_names: list[str] = []
        self.unmeasured: dict[str, str] = {}
        self.reevaluate: list[str] = []
        self._log: list[tuple[float, float, float, int, int, int]] = []

    def step_log(self) -> Result:
        """The steps tried so far, as a Result with :data:`STEP_COLUMNS`."""
        data = np.array(self._log, dtype=float).reshape(-1, len(STEP_COLUMNS))
        return Result.from_columns({n: data[:, i] for i, n in enumerate(STEP_COLUMNS)})

    def check_capabilities(self, plan: _Plan) -> None:
        """Refuse instances that cannot be rolled back or stepped with a varying step."""
        for ip in plan.instances:
            cs = ip.md.coSimulation
            what = f"instance '{ip.name}' ({ip.spec.fmu.name})"
            if not cs.canGetAndSetFMUstate:
                raise ScenarioError(
                    f"adaptive stepping rolls rejected steps back with fmi2GetFMUstate/"
                    f"fmi2SetFMUstate, but {what} declares canGetAndSetFMUstate=false; "
                    "run this system with a fixed step (algorithm 'gauss-seidel' or 'jacobi')",
                    field="algorithm",
                )
            if ip.name not in self.grid.periods and not cs.canHandleVariableCommunicationStepSize:
                raise ScenarioError(
                    f"adaptive stepping varies the communication step, but {what} declares "
                    "canHandleVariableCommunicationStepSize=false; run this system with a "
                    "fixed step (algorithm 'gauss-seidel' or 'jacobi')",
                    field="algorithm",
                )

    # -- the signals the error is measured on ------------------------------------------------

    def measured_signals(self, plan: _Plan) -> None:
        """Choose the signals the error is measured on, with their nominal scales.

        Sets ``signal_names``, ``unmeasured`` (name -> why not), ``reevaluate`` (instances
        whose outputs are evaluated again before measuring) and the arrays the loop uses.

        Step doubling compares the connected outputs *consistent* at the end of the macro
        step, i.e. computed from the end-of-step values of everything they depend on
        directly. An output without direct feedthrough is; under Gauss-Seidel, so is one whose
        feedthrough inputs all come from instances stepped before its own. Any other output
        was computed from inputs of the start of the step (Jacobi, a source sampled at t_n, an
        instance later in the order): one step and two half steps then give values that
        differ by O(H) whatever the coupling error, which would drive the step to min_step.
        Such an instance is *re-evaluated* before measuring: its inputs are set from the
        end-of-step values (sources at the end time) and its connected outputs read again;
        then the master's value array is put back, so the values passed on, recorded and
        rolled back are those of the base algorithm. (The next macro step sets those inputs
        again anyway.) Outputs of an instance that keeps its own period (multirate "keep")
        are held between its points by design and are not measured.

        The "difference" estimator measures the change over the step of every connected
        output and of every source-fed input, as passed on (what the zero-order hold misses).
        """
        owner: dict[int, tuple[Any, Any]] = {}  # slot -> (instance plan, variable)
        for ip in plan.instances:
            slot = ip.first_slot
            for kind in ("Real", "Integer", "Boolean"):
                for v in ip.reads[kind]:
                    owner[slot] = (ip, v)
                    slot += 1
        position = {name: i for i, name in enumerate(plan.order)}
        doubling = self.settings.estimator == "doubling"
        jacobi = self.settings.base_algorithm == "jacobi"
        feeds_of = {
            ip.name: {f.var.name: f for feeds in ip.inputs.values() for f in feeds}
            for ip in plan.instances
        }

        def consistent(ip: Any, v: Any) -> bool:
            for name in ip.feedthrough.get(v.name, ()):
                feed = feeds_of[ip.name].get(name)
                if feed is None:  # an unconnected input keeps its start value
                    continue
                if jacobi or feed.source is not None:
                    return False
                if position[owner[feed.slot][0].name] >= position[ip.name]:
                    return False
            return True

        slots: list[int] = []
        names: list[str] = []
        nominal: list[float] = []
        sources: list[tuple[str, Any]] = []  # (name, source)
        given = dict(self.settings.nominal)
        self.unmeasured: dict[str, str] = {}
        reevaluate: set[str] = set()
        for ip in plan.instances:
            for feeds in ip.inputs.values():
                for feed in feeds:
                    if feed.slot is not None and feed.slot not in slots:
                        src_ip, v = owner[feed.slot]
                        name = f"{src_ip.name}.{v.name}"
                        if doubling and src_ip.name in self.grid.periods:
                            self.unmeasured[name] = "its instance keeps its own period"
                            continue
                        if doubling and not consistent(src_ip, v):
                            reevaluate.add(src_ip.name)
                        slots.append(feed.slot)
                        names.append(name)
                        nominal.append(given.get(name, _nominal(v)))
                    elif feed.source is not None and not doubling:
                        name = f"{ip.name}.{feed.var.name}"
                        sources.append((name, feed.source))
                        nominal.append(given.get(name, _nominal(feed.var)))
        self.signal_names = names + [name for name, _src in sources]
        unknown = sorted(set(given) - set(self.signal_names) - set(self.unmeasured))
        if unknown:
            raise ScenarioError(
                f"{', '.join(unknown)}: not a signal the error is measured on; they are "
                f"{', '.join(self.signal_names)}",
                field="adaptive.nominal",
            )
        self.reevaluate = [name for name in plan.order if name in reevaluate]
        self._exch = np.array(slots, dtype=np.intp)
        self._nominal = np.array(nominal, dtype=float)
        self._source_signals = [(len(slots) + i, src) for i, (_n, src) in enumerate(sources)]

    # -- the loop ----------------------------------------------------------------------------

    def _loop(
        self,
        plan: _Plan,
        slaves: list[_Slave],
        state: np.ndarray,
        recorder: Recorder,
        writer: RowWriter | None,
    ) -> None:
        settings, grid = self.settings, self.grid
        by_name = {s.name: s for s in slaves}
        ordered = [by_name[name] for name in plan.order]
        # The master's per-instance tuple, with the period in half-quanta (0: variable step)
        # and, for variable-step instances, the read of the connected outputs only (used when
        # no row is recorded at the end of the step: the error needs only those). An
        # instance with its own period reads everything, as in the fixed-step master.
        fast = []
        for slave in ordered:
            rec = list(slave.fast_record())
            period = 2 * grid.periods.get(slave.name, 0)
            rec[1] = period
            rec.append(None if period else _connected_reads(slave))
            fast.append(tuple(rec))
        state_fns = [
            (
                slave,
                slave.component,
                _raw_function(slave.fmu, "fmi2GetFMUstate"),
                _raw_function(slave.fmu, "fmi2SetFMUstate"),
                _raw_function(slave.fmu, "fmi2FreeFMUstate"),
            )
            for slave in slaves
        ]
        state_c = slaves[0].state_c
        doubling = settings.estimator == "doubling"
        self.measured_signals(plan)
        exch, nominal, source_signals = self._exch, self._nominal, self._source_signals
        tol = settings.tolerance
        rtol = settings.rtol if settings.rtol is not None else tol
        atol = tol * nominal
        atol_exch = atol[: len(exch)]
        exponent = 0.5 if doubling else 1.0  # local error O(H^2) vs signal change O(H)
        safety = settings.safety
        jacobi = settings.base_algorithm == "jacobi"

        t0, q = float(self.start_time), float(grid.quantum)
        hq = q / 2  # exact: the midpoints of doubled steps lie on the half-quantum grid
        n_stop, every = plan.n_steps, plan.record_every
        n_min, n_max = grid.n_min, grid.n_max
        periods = sorted(set(grid.periods.values()))
        rows, rec_slots = recorder.rows, plan.record_slots
        snapshot = state.copy()
        y_big, y_half = np.empty(len(exch)), np.empty(len(exch))
        # instances whose feedthrough outputs are evaluated again before measuring
        again = [rec for rec in fast if rec[0].name in set(self.reevaluate)]
        again_slots = np.array(
            [
                slot
                for rec in again
                for slot in range(
                    rec[0].plan.first_slot,
                    rec[0].plan.first_slot + sum(map(len, rec[0].plan.reads.values())),
                )
            ],
            dtype=np.intp,
        )
        kept = np.empty(len(again_slots))
        log_append = self._log.append
        take = np.take

        def advance(j: int, m: int, full: bool) -> _Slave | None:
            """One macro step from t0 + j hq over m hq; the instance that discarded, if any.

            ``full``: read every output (a row is recorded at the end of the step).
            """
            t, h = t0 + j * hq, m * hq
            if jacobi:
                due = [rec for rec in fast if not rec[1] or j % rec[1] == 0]
                for rec in due:
                    _set_inputs(rec, t, state_c)
                for rec in due:
                    status = rec[9](rec[2], t, rec[10] if rec[1] else h, fmi2False)
                    if status:
                        if status == _DISCARD:
                            return rec[0]
                        rec[0].check(status, "fmi2DoStep", t)
                for rec in due:
                    _get_outputs(rec, t, full)
                return None
            for rec in fast:
                if rec[1] and j % rec[1]:
                    continue
                _set_inputs(rec, t, state_c)
                # noSetFMUStatePriorToCurrentPoint = false: this step may be rolled back
                status = rec[9](rec[2], t, rec[10] if rec[1] else h, fmi2False)
                if status:
                    if status == _DISCARD:
                        return rec[0]
                    rec[0].check(status, "fmi2DoStep", t)
                _get_outputs(rec, t, full)
            return None

        def measure(t_end: float, out: np.ndarray) -> None:
            """The measured signals at the end of a trial into ``out`` (measured_signals)."""
            if again:
                take(state, again_slots, out=kept)
                for rec in again:  # in execution order, so feedthrough chains settle
                    _set_inputs(rec, t_end, state_c)
                    _get_outputs(rec, t_end, False)
                take(state, exch, out=out)
                state[again_slots] = kept  # pass on what the base algorithm computed
            else:
                take(state, exch, out=out)

        held: list[Any] | None = None  # the FMU states saved at the start of this step

        def save(t: float) -> list[Any]:
            saved: list[Any] = []
            nonlocal held
            held = saved
            for slave, c, get, _set, _free in state_fns:
                fmu_state = fmi2FMUstate()
                status = get(c, ctypes.byref(fmu_state))
                if status:
                    slave.check(status, "fmi2GetFMUstate", t)
                saved.append(fmu_state)
            return saved

        def restore(saved: list[Any], t: float) -> None:
            for (slave, c, _get, set_state, _free), fmu_state in zip(state_fns, saved, strict=True):
                status = set_state(c, fmu_state)
                if status:
                    slave.check(status, "fmi2SetFMUstate", t)
            state[:] = snapshot

        def release(saved: list[Any], t: float) -> None:
            nonlocal held
            held = None
            for (slave, c, _get, _set, free), fmu_state in zip(state_fns, saved, strict=True):
                if slave.failed:  # never call an instance again after error/fatal
                    continue
                status = free(c, ctypes.byref(fmu_state))
                if status:
                    slave.check(status, "fmi2FreeFMUstate", t)

        def scaled_error(before: np.ndarray, after: np.ndarray, t: float, h: float):
            diff = np.abs(after - before)
            scale = atol_exch + rtol * np.maximum(np.abs(after), np.abs(before))
            ratios = diff / scale
            if source_signals:
                extra = []
                for index, src in source_signals:
                    # the change over [t, t+h): a step exactly at t+h belongs to the next step
                    a, b = src(t), src(math.nextafter(t + h, -math.inf))
                    extra.append(abs(b - a) / (atol[index] + rtol * max(abs(a), abs(b))))
                ratios = np.concatenate([ratios, extra])
            if not len(ratios):
                return 0.0, -1
            i = int(np.argmax(ratios))
            err = float(ratios[i])
            if not math.isfinite(err):  # NaN or overflow in a trial step: reject it
                return math.inf, i
            return err, i

        bar = None
        if self.progress:
            from tqdm import tqdm

            # in simulated seconds: the steps vary, so a step count says nothing
            bar = tqdm(
                total=round(n_stop * q, 12),
                unit="s",
                desc="co-simulation (adaptive)",
                leave=True,
                bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated [{elapsed}<{remaining}]",
            )
        monotonic = _time.monotonic
        next_flush = next_progress = monotonic()

        k = 0  # the time is t0 + k q
        count = recorder.count
        next_record = min(every, n_stop)
        n_prop = grid.n_init
        after_reject = False
        saved: list[Any] | None = None
        forced, worst_forced = 0, (0.0, 0.0)
        try:
            while k < n_stop:
                boundary = next_record
                for p in periods:  # keep mode: never step across a slow instance's point
                    boundary = min(boundary, (k // p + 1) * p)
                remaining = boundary - k
                # split the distance to the boundary into equal steps of at most n_prop
                pieces = -(-remaining // n_prop)
                n_h = -(-remaining // pieces)
                clipped = n_h < n_prop
                t, h, t_end = t0 + k * q, n_h * q, t0 + (k + n_h) * q
                if saved is None:
                    saved = save(t)
                    snapshot[:] = state
                j = 2 * k
                full = k + n_h == next_record  # a row is recorded at the end of this step
                if doubling:
                    bad = advance(j, 2 * n_h, False)
                    if bad is None:
                        measure(t_end, y_big)
                        restore(saved, t)
                        bad = advance(j, n_h, False) or advance(j + n_h, n_h, full)
                        if bad is None:
                            measure(t_end, y_half)
                            err, signal = scaled_error(y_big, y_half, t, h)
                else:
                    bad = advance(j, 2 * n_h, full)
                    if bad is None:
                        err, signal = scaled_error(snapshot[exch], state[exch], t, h)

                if bad is not None:
                    log_append((t, h, math.nan, 0, 1, -1))
                    if n_h <= n_min:
                        raise bad.error(
                            f"fmi2DoStep returned discard with the step {h!r} s, not above "
                            f"min_step {n_min * q!r} s (the adaptive master halves the step "
                            "on a discard down to min_step)",
                            "fmi2DoStep",
                            t,
                            status="discard",
                        )
                    restore(saved, t)
                    n_prop = max(n_min, n_h // 2)
                    after_reject = True
                    continue

                if err <= 1.0 or n_h <= n_min:
                    log_append((t, h, err, 1, 0, signal))
                    if not err <= 1.0:
                        forced += 1
                        worst_forced = max(worst_forced, (err, t))
                    release(saved, t)
                    saved = None
                    k += n_h
                    wanted = math.inf if err == 0.0 else n_h * safety * err ** (-exponent)
                    basis = n_prop if clipped else n_h  # a boundary, not the error, cut it
                    new = min(wanted, _FAC_MAX * basis)
                    new = max(new, _FAC_MIN * n_h)
                    if after_reject:
                        new = min(new, n_h)
                    n_prop = min(max(int(new + 0.5), n_min), n_max)
                    after_reject = False
                    if k == next_record:
                        state[0] = t0 + k * q
                        if count >= len(rows):  # the recorder grows as rows come
                            rows = recorder.grow()
                        take(state, rec_slots, out=rows[count], mode="clip")
                        count += 1
                        recorder.count = count
                        next_record = min(k + every, n_stop)
                    if writer is not None or bar is not None:
                        now = monotonic()
                        if now >= next_progress:
                            next_progress = now + _PROGRESS_PERIOD
                            if bar is not None:
                                bar.update(round(k * q, 12) - bar.n)
                            if writer is not None and now >= next_flush:
                                next_flush = now + _FLUSH_PERIOD
                                writer.write(rows[writer.rows_written : count])
                                writer.flush()
                else:
                    log_append((t, h, err, 0, 0, signal))
                    restore(saved, t)
                    factor = _FAC_MIN  # also for an error that is not finite
                    if math.isfinite(err):
                        factor = max(_FAC_MIN, safety * err**-exponent)
                    n_prop = max(n_min, min(n_h - 1, int(n_h * factor + 0.5)))
                    after_reject = True
        finally:
            if held is not None:
                try:
                    release(held, t0 + k * q)
                except Exception as exc:  # the first failure is the one reported
                    log.warning("while freeing saved FMU states: %s", exc)
            if bar is not None:
                bar.update(round(k * q, 12) - bar.n)
                bar.close()
        if forced:
            log.warning(
                "%d step(s) at min_step %g s exceeded the tolerance (largest scaled error %.3g "
                "at t=%.12g s); lower min_step or raise the tolerance",
                forced,
                n_min * q,
                worst_forced[0],
                worst_forced[1],
            )


def _set_inputs(rec: tuple[Any, ...], t: float, state_c: Any) -> None:
    """Set one instance's inputs from the value array and its sources (as the master)."""
    slave, nin, ibuf = rec[0], rec[5], rec[6]
    if nin:
        bad = 0.0  # v - v is 0.0 for finite v, NaN for NaN and inf
        for j, k in rec[7]:
            v = state_c[k]
            ibuf[j] = v
            bad += v - v
        for j, src in rec[8]:
            v = src(t)
            ibuf[j] = v
            bad += v - v
        if bad != 0.0:
            slave.check_finite(t)
        status = rec[3](rec[2], rec[4], nin, ibuf)
        if status:
            slave.check(status, "fmi2SetReal", t)
    if rec[15]:
        slave.set_generic_inputs(t)


def _connected_reads(slave: _Slave) -> tuple[Any, int] | None:
    """The master's read of the connected outputs only, if this master version has one."""
    reads = getattr(slave, "connected_reads", None)
    return reads() if reads is not None else None


def _get_outputs(rec: tuple[Any, ...], t: float, full: bool) -> None:
    """Read one instance's outputs into the value array: all, or the connected ones."""
    vr, n = (rec[12], rec[13]) if full or rec[17] is None else rec[17]
    if n:
        status = rec[11](rec[2], vr, n, rec[14])
        if status:
            rec[0].check(status, "fmi2GetReal", t)
    if rec[16]:
        rec[0].read_generic_outputs(t)


def _nominal(var: Any) -> float:
    """The nominal attribute of a variable (or of its declared type), else 1."""
    for text in (getattr(var, "nominal", None), getattr(var.declaredType, "nominal", None)):
        try:
            value = abs(float(text))
        except (TypeError, ValueError):
            continue
        if math.isfinite(value) and value > 0:
            return value
    return 1.0


# --------------------------------------------------------------------------------------------
# The step log: numbers and a plot (robot-agnostic).


def step_statistics(steps: Result) -> dict[str, float]:
    """Counts and sizes of a step log (``AdaptiveCoSimulation.steps`` or ``steps.csv``).

    Args:
        steps: the step log (columns of :data:`STEP_COLUMNS`).

    Returns:
        ``accepted``, ``rejected`` (on the error), ``discarded``, ``min_step``,
        ``max_step`` and ``mean_step`` [s] of the accepted steps, and ``forced`` (accepted at
        an error above 1, i.e. at ``min_step``).
    """
    accepted = steps["accepted"] == 1
    discarded = steps["discard"] == 1
    h = steps["step"][accepted]
    err = steps["error"][accepted]
    return {
        "accepted": int(accepted.sum()),
        "rejected": int((~accepted & ~discarded).sum()),
        "discarded": int(discarded.sum()),
        "forced": int((err > 1.0).sum()),
        "min_step": float(h.min()) if len(h) else math.nan,
        "max_step": float(h.max()) if len(h) else math.nan,
        "mean_step": float(h.mean()) if len(h) else math.nan,
    }


def plot_steps(steps: Result | str | Path, path: str | Path, title: str | None = None) -> Path:
    """Draw the chosen steps and the rejections against time, and the error estimates.

    Args:
        steps: the step log, or the path of a ``steps.csv``.
        path: the PNG file to write.
        title: the figure title (None: a summary of the counts).

    Returns:
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not isinstance(steps, Result):
        steps = Result.from_csv(steps)
    path = Path(path)
    stats = step_statistics(steps)
    t, h, err = steps["time"], steps["step"], steps["error"]
    acc, disc = steps["accepted"] == 1, steps["discard"] == 1
    rej = ~acc & ~disc
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    ax.step(t[acc], h[acc] * 1e3, where="post", lw=1.0, label="accepted step")
    if rej.any():
        ax.plot(t[rej], h[rej] * 1e3, "x", color="tab:red", ms=4, label="rejected (error)")
    if disc.any():
        ax.plot(t[disc], h[disc] * 1e3, "v", color="tab:purple", ms=4, label="rejected (discard)")
    ax.set_yscale("log")
    ax.set_ylabel("communication step [ms]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax2.semilogy(t[acc], np.maximum(err[acc], 1e-6), ".", ms=2, label="accepted")
    if rej.any():
        ax2.semilogy(t[rej], err[rej], "x", color="tab:red", ms=4, label="rejected")
    ax2.axhline(1.0, color="k", lw=0.8, ls="--")
    ax2.set_ylabel("scaled error estimate")
    ax2.set_xlabel("time [s]")
    ax2.grid(True, which="both", alpha=0.3)
    ax.set_title(
        title
        or (
            f"{stats['accepted']} steps accepted, {stats['rejected']} rejected, "
            f"{stats['discarded']} discarded"
        ),
        fontsize=10,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
