"""Adaptive communication step with rollback: an algorithm of the engine (docs/scenarios.md).

:class:`AdaptiveCoSimulation` runs the same instances, connections, sources and recording as
:class:`~wmr_cosim.engine.master.CoSimulation`, on a fine time grid (the *quantum*), with the
:class:`Adaptive` algorithm choosing each macro step H:

1. every instance's state is saved (``fmi2GetFMUstate``) and the step is tried with the base
   algorithm (Gauss-Seidel or Jacobi);
2. its coupling error is estimated on the exchanged signals, by step doubling (one step of H
   against two of H/2, local error O(H^2)) or by their change over the step (O(H)), each
   difference scaled by ``tolerance * nominal + rtol * |value|``;
3. an error above 1 rolls every instance back (``fmi2SetFMUstate``) and retries smaller; the
   next step is ``H * clamp(safety * err^(-exponent), 0.2, 2)`` on the quantum grid within
   ``[min_step, max_step]``; ``fmi2Discard`` rolls back and halves the step.

Times are ``t0 + k * quantum`` with integer ``k``; a step never crosses a record time, the
stop time or (``multirate = "keep"``) a slow instance's own point, so the rows lie on the
fixed-step master's grid. FMUs that cannot roll back or vary their step are refused before
anything is loaded. Every step tried is logged (:data:`STEP_COLUMNS`, ``steps.csv``).
"""

from __future__ import annotations

import ctypes
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi2 import fmi2False, fmi2FMUstate

from wmr_cosim.engine.algorithms import (
    Algorithm,
    FixedStep,
    Housekeeping,
    RunContext,
    exchange,
    step_groups,
)
from wmr_cosim.engine.instance import HotCalls, Instance
from wmr_cosim.engine.master import CoSimulation
from wmr_cosim.engine.model_description import element_count, interface_type, nominal_of
from wmr_cosim.engine.options import (
    ESTIMATORS,
    FIXED_STEP_ALGORITHMS,
    MULTIRATE,
    AdaptiveSettings,
)
from wmr_cosim.engine.plan import Connection, InstanceSpec, Plan, grid_count
from wmr_cosim.engine.results import Result
from wmr_cosim.errors import SetupError

__all__ = [
    "ESTIMATORS",
    "MULTIRATE",
    "AdaptiveCoSimulation",
    "AdaptiveSettings",
    "plot_steps",
    "step_statistics",
]

log = logging.getLogger(__name__)

STEP_COLUMNS = ("time", "step", "error", "accepted", "discard", "signal")

_FAC_MIN, _FAC_MAX = 0.2, 2.0  # bounds of the step change per step (common in step controllers)


# --------------------------------------------------------------------------------------------
# The resolved grid: every step setting as an integer number of quanta.


@dataclass(frozen=True)
class Grid:
    """The step settings as integer numbers of quanta (made by :func:`_resolve`)."""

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
) -> Grid:
    """The step settings on the quantum grid; raise ScenarioError naming the field."""
    for name, value in (("base_step", base_step), ("stop_time", duration)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise SetupError(f"must be a positive number, got {value!r}", field=name)
    min_step = settings.min_step or base_step / 10
    max_step = settings.max_step or 10 * base_step
    quantum = settings.step_quantum or min_step
    if max_step < min_step:
        raise SetupError(
            f"max_step {max_step!r} is below min_step {min_step!r}", field="adaptive.max_step"
        )
    initial = min(max(settings.initial_step or base_step, min_step), max_step)

    def quanta(value: float, name: str) -> int:
        count = grid_count(value, quantum)
        if count is None:
            raise SetupError(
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
    return Grid(quantum, n_min, n_max, n_init, periods)


# --------------------------------------------------------------------------------------------


class AdaptiveCoSimulation(CoSimulation):
    """A co-simulation whose communication step adapts to a tolerance (module docstring).

    Takes the arguments of :class:`~wmr_cosim.engine.master.CoSimulation` plus ``adaptive``;
    ``algorithm`` is the base algorithm of each macro step (``settings.base_algorithm``
    wins if ``adaptive`` is given) and ``base_step`` the step the defaults of
    :class:`AdaptiveSettings` derive from. After :meth:`run` (also after a failed one),
    ``steps`` holds every step tried, ``exchanged_signals`` the names of the signals the
    error is measured on (what its ``signal`` column indexes), ``unmeasured_signals`` the
    connected outputs left out (name -> why) and ``reevaluated`` the instances whose
    feedthrough outputs are evaluated again before they are compared. (With
    :func:`~wmr_cosim.engine.isolate.run_isolated` the run happens in a child process: read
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
            base_algorithm=base if base in FIXED_STEP_ALGORITHMS else "gauss-seidel"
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

    def _engine(self) -> tuple[CoSimulation, Adaptive]:
        """The fixed-grid master on the quantum grid, driven by the adaptive algorithm."""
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
        algorithm = Adaptive(self.settings, grid)
        engine = CoSimulation(
            specs,
            self.connections,
            sources=self.sources,
            start_time=self.start_time,
            stop_time=self.stop_time,
            base_step=grid.quantum,
            algorithm=algorithm,
            record=self.record,
            # the fixed-step default (one row per base step), not one row per quantum
            record_interval=self.record_interval or self.base_step,
            output_csv=self.output_csv,
            progress=self.progress,
            fmu_logging=self.fmu_logging,
        )
        return engine, algorithm

    def _plan(self) -> tuple[Plan, Algorithm]:
        engine, _algorithm = self._engine()
        return engine._plan()

    def run(self) -> Result:
        """Run with adaptive steps and return the recorded :class:`Result`.

        As :meth:`CoSimulation.run <wmr_cosim.engine.master.CoSimulation.run>`; in addition
        ``self.steps`` gets the step log (also after a failure) and, with ``output_csv``,
        ``steps.csv`` is written next to it.
        """
        self.steps = None
        engine, algorithm = self._engine()
        engine.check()  # refuses before anything is loaded
        try:
            with engine:
                return engine.run()
        finally:
            self.steps = algorithm.step_log()
            self.exchanged_signals = list(algorithm.signal_names)
            self.unmeasured_signals = dict(algorithm.unmeasured)
            self.reevaluated = list(algorithm.reevaluate)
            target = self.steps_csv
            if target is None and self.output_csv is not None:
                target = self.output_csv.with_name("steps.csv")
            if target is not None and len(self.steps):
                try:
                    target.parent.mkdir(parents=True, exist_ok=True)
                    self.steps.to_csv(target)
                except OSError as exc:  # the results matter more than the step log
                    log.error("could not write the step log %s: %s", target, exc)


class Adaptive(Algorithm):
    """The adaptive macro-step loop on the quantum grid (module docstring).

    Args:
        settings: the step settings.
        grid: the settings resolved on the quantum grid.
    """

    name = "adaptive"

    def __init__(self, settings: AdaptiveSettings, grid: Grid):
        self.settings = settings
        self.grid = grid
        self.signal_names: list[str] = []
        self.unmeasured: dict[str, str] = {}
        self.reevaluate: list[str] = []
        self._log: list[tuple[float, float, float, int, int, int]] = []
        self._exch = np.zeros(0, dtype=np.intp)
        self._nominal = np.zeros(0)
        self._source_signals: list[tuple[int, Any]] = []

    def step_log(self) -> Result:
        """The steps tried so far, as a Result with :data:`STEP_COLUMNS`."""
        data = np.array(self._log, dtype=float).reshape(-1, len(STEP_COLUMNS))
        return Result.from_columns({n: data[:, i] for i, n in enumerate(STEP_COLUMNS)})

    def check(self, plan: Plan) -> None:
        """Refuse instances that cannot roll back or vary their step; choose the signals."""
        self.check_capabilities(plan)
        self.measured_signals(plan)

    def check_capabilities(self, plan: Plan) -> None:
        """Refuse instances that cannot be rolled back or stepped with a varying step."""
        for ip in plan.instances:
            # a model-exchange instance is integrated by the master: any step will do, but
            # its FMU must still be able to roll back
            cs = interface_type(ip.md, ip.interface)
            what = f"instance '{ip.name}' ({ip.spec.fmu.name})"
            get_set = (
                "fmi3GetFMUState/fmi3SetFMUState" if ip.fmi3 else "fmi2GetFMUstate/fmi2SetFMUstate"
            )
            variable_step = ip.interface == "model-exchange" or bool(
                cs.canHandleVariableCommunicationStepSize
            )
            if not cs.canGetAndSetFMUstate:
                raise SetupError(
                    f"adaptive stepping rolls rejected steps back with {get_set}, but {what} "
                    "declares canGetAndSetFMUstate=false; "
                    "run this system with a fixed step (algorithm 'gauss-seidel' or 'jacobi')",
                    field="algorithm",
                )
            if ip.name not in self.grid.periods and not variable_step:
                raise SetupError(
                    f"adaptive stepping varies the communication step, but {what} declares "
                    "canHandleVariableCommunicationStepSize=false; run this system with a "
                    "fixed step (algorithm 'gauss-seidel' or 'jacobi')",
                    field="algorithm",
                )

    def measured_signals(self, plan: Plan) -> None:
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
            for kind in ip.reads:  # the plan's layout: one slot per element
                for v in ip.reads[kind]:
                    for _ in range(element_count(v)):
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
        self.unmeasured = {}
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
                        nominal.append(given.get(name, nominal_of(v)))
                    elif feed.source is not None and not doubling:
                        name = f"{ip.name}.{feed.var.name}"
                        sources.append((name, feed.source))
                        nominal.append(given.get(name, nominal_of(feed.var)))
        self.signal_names = names + [name for name, _src in sources]
        unknown = sorted(set(given) - set(self.signal_names) - set(self.unmeasured))
        if unknown:
            raise SetupError(
                f"{', '.join(unknown)}: not a signal the error is measured on; they are "
                f"{', '.join(self.signal_names)}",
                field="adaptive.nominal",
            )
        self.reevaluate = [name for name in plan.order if name in reevaluate]
        self._exch = np.array(slots, dtype=np.intp)
        self._nominal = np.array(nominal, dtype=float)
        self._source_signals = [(len(slots) + i, src) for i, (_n, src) in enumerate(sources)]

    # -- the loop ----------------------------------------------------------------------------

    def run(self, ctx: RunContext) -> None:
        """The adaptive steps from t0 to the stop time (module docstring)."""
        settings, grid = self.settings, self.grid
        ordered = ctx.instances
        # Per instance, its hot calls with its period in half-quanta (0: variable step, the
        # step_size 0 makes step_groups use the macro step). An instance with its own period
        # reads everything, as in the fixed-step master; the others read only their
        # connected outputs when no row is recorded at the end of the step (the error needs
        # only those).
        hots: list[HotCalls] = []
        periods2: list[int] = []
        for slave in ordered:
            period = 2 * grid.periods.get(slave.name, 0)
            hot = slave.hot
            if period:
                hot = hot._replace(conn_vr=hot.out_vr, n_conn=hot.n_out)
            else:
                hot = hot._replace(step_size=0.0)
            hots.append(hot)
            periods2.append(period)
        state_fns = [(slave, slave.component, *slave.state_functions()) for slave in ctx.instances]
        groups_of = FixedStep(settings.base_algorithm).groups
        state_c = ctx.state_c
        state = ctx.state
        plan = ctx.plan
        doubling = settings.estimator == "doubling"
        exch, nominal, source_signals = self._exch, self._nominal, self._source_signals
        tol = settings.tolerance
        rtol = settings.rtol if settings.rtol is not None else tol
        atol = tol * nominal
        atol_exch = atol[: len(exch)]
        exponent = 0.5 if doubling else 1.0  # local error O(H^2) vs signal change O(H)
        safety = settings.safety

        t0, q = float(ctx.start_time), float(grid.quantum)
        hq = q / 2  # exact: the midpoints of doubled steps lie on the half-quantum grid
        n_stop, every = plan.n_steps, plan.record_every
        n_min, n_max = grid.n_min, grid.n_max
        periods = sorted(set(grid.periods.values()))
        snapshot = state.copy()
        y_big, y_half = np.empty(len(exch)), np.empty(len(exch))
        # instances whose feedthrough outputs are evaluated again before measuring
        again = [hot for hot in hots if hot.instance.name in set(self.reevaluate)]
        again_slots = np.array(
            [
                slot
                for hot in again
                for slot in range(
                    hot.instance.plan.first_slot,
                    hot.instance.plan.first_slot + hot.instance.plan.n_slots,
                )
            ],
            dtype=np.intp,
        )
        kept = np.empty(len(again_slots))
        log_append = self._log.append
        take = np.take

        def advance(j: int, m: int, full: bool) -> Instance | None:
            """One macro step from t0 + j hq over m hq; the instance that discarded, if any.

            ``full``: read every output (a row is recorded at the end of the step).
            """
            due = [hot for hot, p in zip(hots, periods2, strict=True) if not p or j % p == 0]
            # noSetFMUStatePriorToCurrentPoint = false: this step may be rolled back
            bad = step_groups(groups_of(due), t0 + j * hq, state_c, full, m * hq, fmi2False)
            return None if bad is None else bad.instance

        def measure(t_end: float, out: np.ndarray) -> None:
            """The measured signals at the end of a trial into ``out`` (measured_signals)."""
            if again:
                take(state, again_slots, out=kept)
                for hot in again:  # in execution order, so feedthrough chains settle
                    exchange(hot, t_end, state_c, full=False)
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

        # in simulated seconds: the steps vary, so a step count says nothing
        chores = Housekeeping(
            ctx,
            round(n_stop * q, 12),
            "s",
            "co-simulation (adaptive)",
            "{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated [{elapsed}<{remaining}]",
        )

        k = 0  # the time is t0 + k q
        next_record = min(every, n_stop)
        n_prop = grid.n_init
        after_reject = False
        saved: list[Any] | None = None
        forced, worst_forced = 0, (0.0, 0.0)
        jumps, worst_jump = 0, (0.0, 0.0)
        tried: list[tuple[int, float]] = []  # (n_h, err) of the rejected tries from this k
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
                        if _is_jump(tried, n_h, err, exponent):
                            jumps += 1
                            worst_jump = max(worst_jump, (err, t))
                        else:
                            forced += 1
                            worst_forced = max(worst_forced, (err, t))
                    tried = []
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
                        ctx.record(t0 + k * q)
                        next_record = min(k + every, n_stop)
                    if chores.active:
                        chores.tick(round(k * q, 12))
                else:
                    log_append((t, h, err, 0, 0, signal))
                    if math.isfinite(err):
                        tried.append((n_h, err))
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
            chores.close(round(k * q, 12))
        if jumps:
            # a jump of the exchanged signals within the step (a controller latching its
            # first measurement at t0, a step change): smaller steps do not reduce it, so a
            # step at min_step is the best there is, not a tolerance the settings miss
            log.info(
                "%d step(s) at min_step %g s contain a jump of the exchanged signals (the "
                "error fell only in proportion to the step, largest scaled error %.3g at "
                "t=%.12g s); accepted",
                jumps,
                n_min * q,
                worst_jump[0],
                worst_jump[1],
            )
        if forced:
            log.warning(
                "%d step(s) at min_step %g s exceeded the tolerance (largest scaled error %.3g "
                "at t=%.12g s); lower min_step or raise the tolerance",
                forced,
                n_min * q,
                worst_forced[0],
                worst_forced[1],
            )


def _is_jump(tried: list[tuple[int, float]], n_h: int, err: float, exponent: float) -> bool:
    """Does the error of the tries from one time fall as a jump's (not a coupling error's)?

    A coupling error of the estimator falls as ``H^(1/exponent)`` (H^2 for step doubling, H
    for the difference); a jump of the exchanged signals within the step falls at most in
    proportion to the step (it is sampled by one step of H or two of H/2 alike). The measured
    order between the last rejected try and the step at min_step tells them apart, with the
    threshold halfway between the two orders.
    """
    if not tried or err <= 0.0:
        return False
    n_prev, err_prev = tried[-1]
    if n_prev <= n_h or err_prev <= 0.0:
        return False
    order = math.log(err_prev / err) / math.log(n_prev / n_h)
    expected = 1.0 / exponent
    return order < 0.5 * (1.0 + expected) if expected > 1.0 else False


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
