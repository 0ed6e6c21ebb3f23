"""The engine's algorithm seam: how the master advances the coupled instances in time.

An :class:`Algorithm` gets the checked :class:`~wmr_cosim.engine.plan.Plan` before anything
is loaded (:meth:`Algorithm.check`: refuse what it cannot run) and, once every instance is
initialized, a :class:`RunContext` to run the macro steps in (:meth:`Algorithm.run`). It
drives the instances through their :class:`~wmr_cosim.engine.instance.HotCalls` and
:func:`step_groups`, records rows with :meth:`RunContext.record` and leaves the progress bar
and CSV flushes to :class:`Housekeeping`. The master does everything before (planning,
loading, initialization) and after (termination, freeing, keeping the rows of a failed run).

The fixed-step algorithms (:class:`FixedStep`: ``"gauss-seidel"`` and ``"jacobi"``):
macro step ``n`` covers ``[t_n, t_n+1]`` with ``t_n = t0 + n * base_step`` (an integer step
count, so the grid does not drift). An instance with ``step_multiple = m`` is stepped when
``n % m == 0`` with ``doStep(t_n, m * base_step)``; between its communication points its
inputs are not set and its outputs keep the values read at its last one.

* Gauss-Seidel: instances in execution order each set inputs from the current values
  (instances earlier in the order have already stepped, so theirs are at ``t_n+m``), step,
  and read outputs.
* Jacobi: all due instances set inputs from the values held at ``t_n``, then all step, then
  all outputs are read.

Both are one loop over *groups*: within a group every instance sets its inputs, then every
one steps, then every one reads; Gauss-Seidel has one group per instance, Jacobi one group.
Sources are sampled at ``t_n`` and held over the step. A row is recorded every
``record_interval`` and at the last step; it holds the latest values read.
"""

from __future__ import annotations

import ctypes
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from fmpy.fmi2 import fmi2True

from wmr_cosim.engine import interrupts
from wmr_cosim.engine.instance import DISCARD, HotCalls, Instance, get_outputs, set_inputs
from wmr_cosim.engine.options import FIXED_STEP_ALGORITHMS
from wmr_cosim.engine.plan import Plan
from wmr_cosim.engine.results import Recorder, RowWriter

PROGRESS_PERIOD = 0.1  # s of wall time between progress-bar updates
FLUSH_PERIOD = 1.0  # s of wall time between CSV flushes (the promise is at most 2 s)
_MAX_SCHEDULE = 10_000  # longest common period of the step multiples given a per-phase list


@dataclass
class RunContext:
    """What an algorithm runs the macro steps in, made by the master after initialization.

    ``instances`` are in execution order (:mod:`wmr_cosim.engine.graph`); ``state`` is the
    master's value array (slot 0 time, then every value read from the FMUs, whose output
    buffers are views into it) and ``state_c`` the same memory as a ctypes array (cheaper to
    index per element). ``recorder`` already holds the row of ``t0``.
    """

    plan: Plan
    instances: list[Instance]
    state: np.ndarray
    state_c: Any
    recorder: Recorder
    writer: RowWriter | None
    start_time: float
    base_step: float
    progress: bool
    _contiguous: bool = field(init=False, default=False)

    def __post_init__(self) -> None:
        # When the recorded columns are the first slots of the state in order (the default:
        # all outputs, all Real), a row is one memmove instead of a gather.
        slots = self.plan.record_slots
        self._contiguous = bool(np.array_equal(slots, np.arange(len(slots))))

    def record(self, t: float) -> None:
        """Record the current values as the row of time ``t``.

        Args:
            t: the time of the row [s].
        """
        recorder, state = self.recorder, self.state
        count = recorder.count
        rows = recorder.rows
        if count >= len(rows):  # the recorder grows as the rows come; memmove can't check
            rows = recorder.grow()
        state[0] = t
        if self._contiguous:
            ctypes.memmove(
                rows.ctypes.data + count * rows.strides[0], state.ctypes.data, 8 * rows.shape[1]
            )
        else:
            np.take(state, self.plan.record_slots, out=rows[count], mode="clip")
        recorder.count = count + 1


class Housekeeping:
    """The progress bar and the periodic CSV flushes of a run, at most every 0.1 s of wall time.

    Args:
        ctx: the run.
        total: the progress bar's total (steps, or simulated seconds).
        unit: its unit.
        desc: its label.
        bar_format: a tqdm bar format (None: tqdm's).
    """

    def __init__(
        self,
        ctx: RunContext,
        total: float,
        unit: str,
        desc: str,
        bar_format: str | None = None,
    ):
        self.writer = ctx.writer
        self.recorder = ctx.recorder
        self.bar: Any = None
        if ctx.progress:
            from tqdm import tqdm

            extra = {"bar_format": bar_format} if bar_format else {}
            self.bar = tqdm(total=total, unit=unit, desc=desc, leave=True, **extra)
        self.active = self.bar is not None or self.writer is not None
        self.next_progress = self.next_flush = _time.monotonic()
        self.shown = 0.0

    def tick(self, done: float) -> None:
        """Called after each macro step: update the bar, flush the CSV if it is time.

        Args:
            done: the progress so far, in the bar's unit.
        """
        now = _time.monotonic()
        if now < self.next_progress:
            return
        self.next_progress = now + PROGRESS_PERIOD
        if self.bar is not None:
            self.bar.update(done - self.shown)
            self.shown = done
        if self.writer is not None and now >= self.next_flush:
            self.next_flush = now + FLUSH_PERIOD
            self.writer.write(self.recorder.rows[self.writer.rows_written : self.recorder.count])
            self.writer.flush()

    def close(self, done: float) -> None:
        """Show the final progress and close the bar (the master writes the last rows).

        Args:
            done: the progress reached, in the bar's unit.
        """
        if self.bar is not None:
            self.bar.update(done - self.shown)
            self.bar.close()


class Algorithm:
    """How the master advances the instances from t0 to the stop time (the engine's seam).

    Subclasses set :attr:`name` and implement :meth:`run`; :meth:`check` refuses what they
    cannot run. One object serves one :class:`~wmr_cosim.engine.master.CoSimulation`.
    """

    name = ""

    def check(self, plan: Plan) -> None:
        """Refuse (raise a WmrCosimError) what this algorithm cannot run; called before loading.

        Args:
            plan: the checked plan of the co-simulation.
        """

    def run(self, ctx: RunContext) -> None:
        """Run every macro step, recording rows into ``ctx.recorder``.

        Args:
            ctx: the initialized instances, the value array and the recorder.
        """
        raise NotImplementedError


def step_groups(
    groups: Sequence[Sequence[HotCalls]],
    t: float,
    state_c: Any,
    full: bool,
    h: float = 0.0,
    no_set_prior: int = fmi2True,
) -> HotCalls | None:
    """One macro step from ``t``: per group, set every input, step every one, read every one.

    Args:
        groups: the due instances in groups (Gauss-Seidel: one per instance; Jacobi: one).
        t: the start of the step [s].
        state_c: the value array (ctypes view).
        full: read every output (a row is recorded after this step), not only connected ones.
        h: the step [s] of instances whose ``step_size`` is 0 (a variable step).
        no_set_prior: ``noSetFMUStatePriorToCurrentPoint`` (fmi2False: may be rolled back).

    Returns:
        The instance whose ``fmi2DoStep`` returned discard (None if none did); other statuses
        above warning raise through :meth:`Instance.check`.
    """
    for group in groups:
        for hot in group:
            set_inputs(hot, t, state_c)
        for hot in group:
            status = hot.do_step(hot.component, t, hot.step_size or h, no_set_prior)
            if status:
                if status == DISCARD:
                    return hot
                hot.instance.check(status, "fmi2DoStep", t)
        for hot in group:
            get_outputs(hot, t, full)
    return None


class FixedStep(Algorithm):
    """Gauss-Seidel or Jacobi with a fixed base step (see the module docstring).

    Args:
        name: ``"gauss-seidel"`` or ``"jacobi"``.
    """

    def __init__(self, name: str = "gauss-seidel"):
        if name not in FIXED_STEP_ALGORITHMS:
            raise ValueError(f"not a fixed-step algorithm: {name!r}")
        self.name = name

    def groups(self, due: list[HotCalls]) -> list[list[HotCalls]]:
        """The groups of one macro step: one per instance (Gauss-Seidel), or one (Jacobi).

        Args:
            due: the instances due at this step, in execution order.
        """
        if self.name == "jacobi":
            return [due] if due else []
        return [[hot] for hot in due]

    def run(self, ctx: RunContext) -> None:
        """Every macro step of the run (see the module docstring).

        Args:
            ctx: the initialized instances, the value array and the recorder.
        """
        ordered = ctx.instances
        # On steps that record no row an instance stepping every base step reads only its
        # connected outputs; one with a longer period always reads everything (its reads must
        # cover rows recorded between its points).
        hots = [
            s.hot
            if s.step_multiple == 1
            else s.hot._replace(conn_vr=s.hot.out_vr, n_conn=s.hot.n_out)
            for s in ordered
        ]
        multiples = [s.step_multiple for s in ordered]
        # The groups due at each phase of the common period, so the loop needs no
        # per-instance modulo test. Periods with no short common multiple fall back to
        # groups built at each step.
        period = math.lcm(*multiples)
        schedule = None
        if period <= _MAX_SCHEDULE:
            schedule = [
                self.groups([h for h, m in zip(hots, multiples, strict=True) if k % m == 0])
                for k in range(period)
            ]
        plan = ctx.plan
        t0, h = float(ctx.start_time), float(ctx.base_step)
        n_steps, every = plan.n_steps, plan.record_every
        state_c = ctx.state_c
        record = ctx.record
        next_record = min(every, n_steps)
        chores = Housekeeping(ctx, n_steps, "step", "co-simulation")
        busy = chores.active
        pending = interrupts.PENDING  # a SIGINT/SIGTERM noted during the step (interrupts.py)
        n1 = 0
        try:
            for n in range(n_steps):
                t = t0 + n * h
                recording = n + 1 == next_record
                if schedule is not None:
                    groups = schedule[n % period]
                else:
                    groups = self.groups(
                        [hot for hot, m in zip(hots, multiples, strict=True) if n % m == 0]
                    )
                bad = step_groups(groups, t, state_c, recording)
                if bad is not None:
                    bad.instance.check(DISCARD, "fmi2DoStep", t)
                n1 = n + 1
                if recording:
                    record(t0 + n1 * h)
                    next_record = n1 + every if n1 + every <= n_steps else n_steps
                if busy:
                    chores.tick(n1)
                if pending:
                    interrupts.raise_pending()
        finally:
            chores.close(n1)  # n1: the last macro step completed


def algorithm_named(name: str) -> Algorithm:
    """The fixed-step algorithm of that name (the adaptive one needs its settings).

    Args:
        name: one of :data:`FIXED_STEP_ALGORITHMS`.
    """
    return FixedStep(name)
