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

An FMU's request to end the run (``fmi2Discard`` with ``fmi2Terminated`` true,
:meth:`~wmr_cosim.engine.instance.Instance.accept_termination`) ends a fixed-step run
normally at its ``fmi2LastSuccessfulTime`` t_s: the other instances complete the macro step;
when t_s is a later communication point the run goes on up to it (the instance is not due
before it) and a complete row is recorded there; when t_s falls inside the step, the run ends
at the last row recorded (the others have moved on, so no row at t_s would be consistent),
except that a lone instance gets its last row at t_s, as ``fmpy.simulate_fmu`` records it.

With ``real_time`` the loop is paced against the wall clock (:class:`Housekeeping`).

:class:`FixedStep` runs its macro steps through a loop written out for the run's instances
(:class:`~wmr_cosim.engine.unrolled.Steps`): the calls of :func:`advance` for each instance
in turn, with its slots and counts as constants, tested bit-identical against
:func:`step_groups`. It returns to :meth:`FixedStep.run` after a span of steps sized to the
wall time (at most :data:`MAX_SPAN`), for the progress bar, the flushes and the pacing; a
signal or an FMU's request to end the run brings it back after the current step.
"""

from __future__ import annotations

import ctypes
import logging
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from fmpy.fmi2 import fmi2True

from wmr_cosim.engine import interrupts
from wmr_cosim.engine.instance import DISCARD, HotCalls, Instance
from wmr_cosim.engine.options import FIXED_STEP_ALGORITHMS
from wmr_cosim.engine.plan import Plan
from wmr_cosim.engine.results import Recorder, RowWriter
from wmr_cosim.engine.unrolled import Steps

log = logging.getLogger(__name__)

PROGRESS_PERIOD = 0.1  # s of wall time between progress-bar updates
REAL_TIME_SLACK = 0.05  # s of wall time a paced run may lag before it says it fell behind
FLUSH_PERIOD = 1.0  # s of wall time between CSV flushes (the promise is at most 2 s)
MAX_SPAN = 256  # most macro steps FixedStep runs before it looks at progress and flushes
SPAN_WALL_TIME = 0.02  # s of wall time FixedStep aims to spend in one span of macro steps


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
    real_time: float | None = None  # simulated s per wall-clock s (None: as fast as possible)
    #: the recorded columns are the first slots of the state in order (a row is one memmove)
    contiguous: bool = field(init=False, default=False)
    # addresses of the memmove of a row, read once per recorder buffer (``.ctypes.data``
    # costs about a microsecond, on the path of every recorded row)
    _rows: Any = field(init=False, default=None)
    _rows_addr: int = field(init=False, default=0)
    _state_addr: int = field(init=False, default=0)
    _row_bytes: int = field(init=False, default=0)
    _rec_bytes: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        # When the recorded columns are the first slots of the state in order (the default:
        # all outputs, all Real), a row is one memmove instead of a gather.
        slots = self.plan.record_slots
        self.contiguous = bool(np.array_equal(slots, np.arange(len(slots))))
        self._state_addr = self.state.ctypes.data

    def _remember(self, rows: np.ndarray) -> None:
        self._rows = rows
        self._rows_addr = rows.ctypes.data
        self._row_bytes = rows.strides[0]
        self._rec_bytes = 8 * rows.shape[1]

    def record(self, t: float) -> None:
        """Record the current values as the row of time ``t``.

        Args:
            t: the time of the row [s].
        """
        recorder = self.recorder
        count = recorder.count
        rows = recorder.rows
        if count >= len(rows):  # the recorder grows as the rows come; memmove can't check
            rows = recorder.grow()
        self.state[0] = t
        if self.contiguous:
            if rows is not self._rows:
                self._remember(rows)
            ctypes.memmove(
                self._rows_addr + count * self._row_bytes, self._state_addr, self._rec_bytes
            )
        else:
            # the method, not np.take: its wrapper costs twice the gather
            self.state.take(self.plan.record_slots, out=rows[count], mode="clip")
        recorder.count = count + 1


class Housekeeping:
    """The progress bar and the periodic CSV flushes of a run, at most every 0.1 s of wall time,
    and with ``ctx.real_time`` the pacing against the wall clock: before a macro step would run
    ahead of ``t0 + real_time * wall time`` it sleeps; when it falls behind by more than
    :data:`REAL_TIME_SLACK` it logs a warning once, and the largest lag when it closes.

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
        self.pace = ctx.real_time
        self.t0 = float(ctx.start_time)
        self.active = self.bar is not None or self.writer is not None or self.pace is not None
        self.next_progress = self.next_flush = self.wall0 = _time.monotonic()
        self.shown = 0.0
        self.lag_max, self.lag_time = 0.0, self.t0

    def tick(self, done: float, t: float | None = None) -> None:
        """Called after each macro step: pace, update the bar, flush the CSV if it is time.

        Args:
            done: the progress so far, in the bar's unit.
            t: the simulated time reached [s] (for the pacing; None: not paced).
        """
        now = _time.monotonic()
        if self.pace is not None and t is not None:
            now = self._keep_pace(now, t)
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

    def _keep_pace(self, now: float, t: float) -> float:
        due = self.wall0 + (t - self.t0) / self.pace
        if now < due:
            _time.sleep(due - now)
            return _time.monotonic()
        lag = now - due
        if lag > self.lag_max:
            if self.lag_max <= REAL_TIME_SLACK < lag:
                log.warning(
                    "real time: the run fell behind the wall clock by %.3g s at t=%.12g "
                    "(it cannot keep %g x real time)",
                    lag,
                    t,
                    self.pace,
                )
            self.lag_max, self.lag_time = lag, t
        return now

    def close(self, done: float) -> None:
        """Show the final progress and close the bar (the master writes the last rows).

        Args:
            done: the progress reached, in the bar's unit.
        """
        if self.bar is not None:
            self.bar.update(done - self.shown)
            self.bar.close()
        if self.pace is not None and self.lag_max > REAL_TIME_SLACK:
            log.warning(
                "real time: the largest lag behind the wall clock was %.3g s (at t=%.12g)",
                self.lag_max,
                self.lag_time,
            )


class Algorithm:
    """How the master advances the instances from t0 to the stop time (the engine's seam).

    Subclasses set :attr:`name` and implement :meth:`run`; :meth:`check` refuses what they
    cannot run. One object serves one :class:`~wmr_cosim.engine.master.CoSimulation`.
    """

    name = ""
    #: True for an algorithm that solves algebraic loops (:mod:`wmr_cosim.engine.loops`):
    #: the plan then keeps them (``plan.loops``) instead of refusing the system.
    solves_loops = False

    def check(self, plan: Plan) -> None:
        """Refuse (raise a WmrCosimError) what this algorithm cannot run; called before loading.

        Args:
            plan: the checked plan of the co-simulation.
        """

    def initialize(self, ctx: RunContext) -> None:
        """Called while every instance is in initialization mode, its parameters set.

        Inputs set and outputs read here take part in the FMUs' initialization (FMI 2.0,
        section 3.2.3): an algorithm that must make the initial values consistent (an
        algebraic loop's) does it here. The master propagates all values again when the
        instances have left initialization mode. The default does nothing.

        Args:
            ctx: the instances and the value array (``ctx.recorder`` holds no row yet).
        """

    def run(self, ctx: RunContext) -> None:
        """Run every macro step, recording rows into ``ctx.recorder``.

        Args:
            ctx: the initialized instances, the value array and the recorder.
        """
        raise NotImplementedError


def advance(
    hots: Sequence[HotCalls],
    t: float,
    state_c: Any,
    full: bool,
    h: float = 0.0,
    no_set_prior: int = fmi2True,
    inputs: bool = True,
    step: bool = True,
    outputs: bool = True,
    ends: bool = False,
) -> HotCalls | None:
    """Instance after instance: set its inputs, step it, read its outputs (each as asked).

    The one place where inputs are set (with the NaN check) and outputs read: the algorithms
    come here, directly or through :func:`step_groups`, and :class:`FixedStep`'s written-out
    loop (:mod:`wmr_cosim.engine.unrolled`) does the same, checked against it. Gauss-Seidel is
    one call over the due instances in order; Jacobi is one call that only sets inputs, then
    one that steps and reads. Each record is unpacked once into locals (cheaper than
    attribute access, on the path every instance takes every step).

    Args:
        hots: the instances, in the order they are treated.
        t: the start of the step [s] (sources are sampled at it).
        state_c: the value array (ctypes view).
        full: read every output (a row is recorded after this step), not only connected ones.
        h: the step [s] of instances whose ``step_size`` is 0 (a variable step).
        no_set_prior: ``noSetFMUStatePriorToCurrentPoint`` (fmi2False: may be rolled back).
        inputs: set the inputs.
        step: call ``fmi2DoStep`` (False: set and read at ``t``, as at initialization or to
            evaluate direct feedthrough again).
        outputs: read the outputs.
        ends: an ``fmi2Discard`` with which an FMU asks to end the run (``fmi2Terminated``)
            is accepted: the others go on, and that instance is returned at the end.

    Returns:
        The instance whose ``fmi2DoStep`` returned discard, at once (None if none did); with
        ``ends``, an instance that asked to end the run (its ``terminated_at`` set), after the
        others. Other statuses above warning raise through :meth:`Instance.check`.
    """
    ended = None
    for (inst, c, sr, ivr, nin, ibuf, copies, sources, gin,
         ds, hh, gr, ovr, nout, obuf, cvr, cn, gout) in hots:  # fmt: skip
        if inputs:
            if nin:
                bad = 0.0  # v - v is 0.0 for finite v, NaN for NaN and inf
                for j, k in copies:
                    v = state_c[k]
                    ibuf[j] = v
                    bad += v - v
                for j, src in sources:
                    v = src(t)
                    ibuf[j] = v
                    bad += v - v
                if bad != 0.0:
                    inst.check_finite(t)
                status = sr(c, ivr, nin, ibuf)
                if status:
                    inst.check(status, "fmi2SetReal", t)
            if gin:
                inst.set_generic_inputs(t)
        if step:
            status = ds(c, t, hh or h, no_set_prior)
            if status:
                if status != DISCARD:
                    inst.check(status, "fmi2DoStep", t)
                elif ends and inst.accept_termination(t):
                    ended = _record_of(hots, inst)
                else:
                    return _record_of(hots, inst)
        if outputs:
            if not full:
                ovr, nout = cvr, cn
            if nout:
                status = gr(c, ovr, nout, obuf)
                if status:
                    inst.check(status, "fmi2GetReal", t)
            if gout:
                inst.read_generic_outputs(t)
    return ended


def _record_of(hots: Sequence[HotCalls], inst: Instance) -> HotCalls:
    """The record of ``inst`` among ``hots`` (off the hot path: a discard or an end)."""
    return next(hot for hot in hots if hot.instance is inst)


def step_groups(
    groups: Sequence[Sequence[HotCalls]],
    t: float,
    state_c: Any,
    full: bool,
    h: float = 0.0,
    no_set_prior: int = fmi2True,
    step: bool = True,
    inputs: bool = True,
    ends: bool = False,
) -> HotCalls | None:
    """One macro step from ``t``: per group, set every input, then step and read every one.

    A group of one instance is Gauss-Seidel's unit; a group of several is Jacobi's (all
    inputs from the values before the step). Built on :func:`advance`.

    Args:
        groups: the due instances in groups (Gauss-Seidel: one per instance; Jacobi: one).
        t: the start of the step [s].
        state_c: the value array (ctypes view).
        full: read every output (a row is recorded after this step), not only connected ones.
        h: the step [s] of instances whose ``step_size`` is 0 (a variable step).
        no_set_prior: ``noSetFMUStatePriorToCurrentPoint`` (fmi2False: may be rolled back).
        step: False: only set the inputs and read the outputs at ``t`` (no ``fmi2DoStep``),
            as at initialization or to evaluate direct feedthrough again.
        inputs: False: set no inputs (only step and read).
        ends: accept an FMU's request to end the run (see :func:`advance`).

    Returns:
        As :func:`advance`: the instance that discarded (at once), or with ``ends`` one that
        asked to end the run.
    """
    ended = None
    for group in groups:
        if len(group) > 1 and inputs and step:  # Jacobi: every input first
            advance(group, t, state_c, full, h, no_set_prior, True, False, False)
            bad = advance(group, t, state_c, full, h, no_set_prior, False, True, True, ends)
        else:
            bad = advance(group, t, state_c, full, h, no_set_prior, inputs, step, True, ends)
        if bad is not None:
            if not (ends and bad.instance.terminated_at is not None):
                return bad
            ended = bad
    return ended


def exchange(hot: HotCalls, t: float, state_c: Any, full: bool = True, inputs: bool = True) -> None:
    """Set one instance's inputs and read its outputs at ``t``, without stepping it.

    Args:
        hot: the instance's hot calls.
        t: the time [s] (sources are sampled at it).
        state_c: the value array (ctypes view).
        full: read every output, not only the connected ones.
        inputs: False: only read the outputs.
    """
    step_groups(((hot,),), t, state_c, full, step=False, inputs=inputs)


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
        plan = ctx.plan
        t0, h = float(ctx.start_time), float(ctx.base_step)
        n_steps, every = plan.n_steps, plan.record_every
        steps = Steps(
            hots,
            [s.step_multiple for s in ordered],
            self.name == "jacobi",
            start_time=t0,
            base_step=h,
            state=ctx.state,
            state_c=ctx.state_c,
            recorder=ctx.recorder,
            record_slots=plan.record_slots,
            contiguous=ctx.contiguous,
            record_every=every,
        )
        state_c = ctx.state_c
        next_record = min(every, n_steps)
        stop_after = n_steps  # earlier when an FMU asks to end the run
        chores = Housekeeping(ctx, n_steps, "step", "co-simulation")
        busy = chores.active
        # Macro steps run between two returns to this loop (progress, flushes, pacing): from
        # one, doubled while a span takes less than a quarter of its target wall time and
        # halved when it takes more, so that the bar and the CSV flushes keep their periods
        # when an FMU's steps are slow; always one when paced against the wall clock.
        span = 1 if busy else MAX_SPAN
        adapt = busy and ctx.real_time is None
        target = min(SPAN_WALL_TIME, PROGRESS_PERIOD)
        pending = interrupts.PENDING  # a SIGINT/SIGTERM noted during a step (interrupts.py)
        wall = _time.monotonic()
        n1 = 0
        try:
            while n1 < stop_after:
                n_end = min(n1 + span, stop_after)
                n1, next_record = steps.run(n1, n_end, next_record, stop_after)
                if steps.ended:  # an FMU asked to end the run in step n1 - 1
                    n = n1 - 1
                    recording = n1 == next_record  # the row of t_n1 is due (not yet recorded)
                    for instance in steps.ended:
                        stop_after = _stop_step(ctx, instance, n, stop_after)
                    if stop_after == n:  # inside this step: no later common point
                        _last_row(ctx, steps.ended[-1], hots)
                        break
                    if stop_after == n1 and not recording:  # the last row: read it all
                        for hot in hots:
                            exchange(hot, t0 + n * h, state_c, full=True, inputs=False)
                        recording = True
                    next_record = min(next_record, stop_after)
                    if recording:
                        ctx.record(t0 + n1 * h)
                        next_record = n1 + every if n1 + every <= stop_after else stop_after
                if busy:
                    chores.tick(n1, t0 + n1 * h)
                    if adapt:
                        now = _time.monotonic()
                        if now - wall > target and span > 1:
                            span //= 2
                        elif now - wall < target / 4 and span < MAX_SPAN:
                            span *= 2
                        wall = now
                if pending and n1 < stop_after:
                    interrupts.raise_pending()
        finally:
            chores.close(n1)  # n1: the last macro step completed


def _stop_step(ctx: RunContext, instance: Instance, n: int, stop_after: int) -> int:
    """The macro step after which the run ends, for ``instance``'s request during step ``n``.

    Its time t_s lies in ``[t_n, t_n + m h]``: the last grid point ``<= t_s`` (``n`` when t_s
    is inside step n), never past an earlier request or the stop.
    """
    assert instance.terminated_at is not None
    steps = (instance.terminated_at - ctx.start_time) / ctx.base_step
    n_end = round(steps)
    if abs(steps - n_end) > 1e-9 * max(1.0, abs(steps)):
        n_end = math.floor(steps)
    return max(n, min(stop_after, n_end))


def _last_row(ctx: RunContext, instance: Instance, hots: Sequence[HotCalls]) -> None:
    """A request to end inside a step: a last row at t_s for a lone instance (see the module)."""
    t_s = instance.terminated_at
    rows, count = ctx.recorder.rows, ctx.recorder.count
    last = float(rows[count - 1, 0])
    if len(hots) == 1 and t_s is not None and t_s > last + 1e-9 * max(1.0, abs(last)):
        exchange(hots[0], t_s, ctx.state_c, full=True, inputs=False)
        ctx.record(t_s)


def algorithm_named(name: str) -> Algorithm:
    """The fixed-step algorithm of that name (the adaptive one needs its settings).

    Args:
        name: one of :data:`FIXED_STEP_ALGORITHMS`.
    """
    return FixedStep(name)
