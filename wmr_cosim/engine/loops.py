"""Algebraic loops solved, not refused: an algorithm of the engine (``[scenario.loops]``).

A *loop* here is a group of instances whose coupling the master iterates to convergence
instead of passing values on once per step. Its unknowns ``x`` are the Real outputs of its
instances that feed inputs of its instances (the *coupled outputs*); one evaluation ``G(x)``
sets every member's coupled inputs from ``x`` (all at once, the other inputs as the base
algorithm sets them) and reads the members' outputs back. The solver drives the scaled
residual ``max |G(x) - x| / max(nominal, |x|)`` below ``tolerance``.

Two kinds of loop:

* **Algebraic loops** (a cycle of direct feedthrough, :func:`wmr_cosim.engine.graph.
  algebraic_loops`): solved at every communication point, t0 included (after
  ``fmi2ExitInitializationMode``, before the first step, where the master computes the
  initial values), by setting inputs and reading outputs at that time point, which FMI 2.0
  allows between steps. No FMU state is saved: the instances do not step while the loop is
  solved. Then the instances that depend on the loop's outputs through direct feedthrough
  are evaluated again, so every recorded row is consistent.
* **Feedback loops iterated over the macro step** (``iterate = true``): every strongly
  connected group of instances that step every base step (and every algebraic loop) is
  iterated the whole step: the members' FMU states are saved (``fmi2GetFMUstate``), the
  members step from t_n with the coupled inputs held at ``x``, their outputs at t_n+1 are
  ``G(x)``; unless converged the states are restored (``fmi2SetFMUstate``) and the step is
  taken again. At convergence the inputs held over the step equal the outputs at its end
  (implicit, "strong" coupling). Members need ``canGetAndSetFMUstate``.

The base algorithm (Gauss-Seidel or Jacobi) sets everything else: under Gauss-Seidel a loop
runs at its place in the execution order and sees the new values of instances before it;
under Jacobi it sees the values of t_n. Instances outside loops run exactly as in
:class:`~wmr_cosim.engine.algorithms.FixedStep`, in the same order.

Solvers: ``"fixed-point"`` (``x <- x + w (G(x) - x)``, ``w = relaxation``, or adapted each
iteration by Aitken's delta-squared rule) and ``"newton"`` (a finite-difference Jacobian of
the same evaluations, one per unknown, kept while the residual falls at least tenfold per
iteration and computed again otherwise; each step is halved until the scaled residual
decreases, up to 12 times, so that a kink such as a limiter's knee does not throw the
iteration off, and a difference that sees no change is taken again on the other side, for a
saturation's knee). A point solve starts from the solution of the previous point. A loop
through an instance with ``step_multiple > 1`` is refused (its inputs are not set between
its own points), and so is a coupled connection
that is not Real. Every solve is logged (:data:`LOOP_COLUMNS`, ``loops.csv``).
"""

from __future__ import annotations

import ctypes
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.fmi2 import fmi2FMUstate, fmi2True

from wmr_cosim.engine import graph
from wmr_cosim.engine.algorithms import (
    Algorithm,
    FixedStep,
    Housekeeping,
    RunContext,
    exchange,
    step_groups,
)
from wmr_cosim.engine.instance import DISCARD, HotCalls, format_time
from wmr_cosim.engine.master import CoSimulation
from wmr_cosim.engine.model_description import nominal_of
from wmr_cosim.engine.options import (
    FIXED_STEP_ALGORITHMS,
    LOOP_FAILURE,
    LOOP_SOLVERS,
    LoopSettings,
)
from wmr_cosim.engine.plan import Connection, InstanceSpec, Plan
from wmr_cosim.engine.results import Result
from wmr_cosim.errors import LoopConvergenceError, SetupError

__all__ = ["LOOP_COLUMNS", "Loop", "LoopCoSimulation", "LoopSolving", "find_loops"]

log = logging.getLogger(__name__)

#: Columns of the loop log: per loop and communication point, the iterations (evaluations
#: at iterates), all evaluations (Newton: Jacobian columns too), the final scaled residual and
#: whether it converged (1) or went on with a warning (0).
LOOP_COLUMNS = ("time", "loop", "iterations", "evaluations", "residual", "converged")

_MAX_SCHEDULE = 10_000  # the longest period of step multiples precomputed
_FD_STEP = 1e-7  # relative finite-difference step of Newton's Jacobian (~ sqrt(eps))
_MAX_HALVINGS = 12  # Newton's backtracking: at most 12 halvings of a step (to 1/4096)


@dataclass(frozen=True)
class Loop:
    """One group of instances whose coupling is iterated (module docstring).

    Attributes:
        index: 1, 2, ... (in the order of the loops' first instance in the execution order).
        instances: the member instances, in execution order.
        variables: the coupled outputs (``"instance.variable"``), the solver's unknowns.
        cycle: one algebraic cycle through it, in order (empty for a feedback loop).
        mode: ``"point"`` (solved at each communication point) or ``"step"`` (the whole
            macro step iterated).
    """

    index: int
    instances: tuple[str, ...]
    variables: tuple[str, ...]
    cycle: tuple[str, ...]
    mode: str

    @property
    def label(self) -> str:
        """``"loop 1 (amp, plant)"``, how messages name it."""
        return f"loop {self.index} ({', '.join(self.instances)})"

    @property
    def algebraic(self) -> bool:
        """It contains a cycle of direct feedthrough."""
        return bool(self.cycle)

    def describe(self, solver: str) -> str:
        """One line for ``wmr-cosim info``: the loop, its unknowns and how it is solved.

        Args:
            solver: the solver's name (``[scenario.loops] solver``).
        """
        how = (
            "solved at each communication point"
            if self.mode == "point"
            else "iterated over each macro step (FMU states saved and restored)"
        )
        kind = "algebraic loop " + " -> ".join(self.cycle) if self.cycle else "feedback loop"
        return f"{self.label}: {kind}; unknowns {', '.join(self.variables)}; {how} by {solver}"


def _merge(groups: list[set[str]]) -> list[set[str]]:
    """Union of the groups that share an instance (each instance in one loop)."""
    merged: list[set[str]] = []
    for group in groups:
        touching = [m for m in merged if m & group]
        for m in touching:
            merged.remove(m)
            group = group | m
        merged.append(set(group))
    return merged


def find_loops(plan: Plan, settings: LoopSettings) -> list[Loop]:
    """The loops of a planned system the solver iterates (module docstring).

    Args:
        plan: the plan (made with ``allow_loops``: ``plan.loops`` holds the algebraic loops).
        settings: the loop settings (``iterate`` adds the feedback loops).
    """
    by_name = {ip.name: ip for ip in plan.instances}
    groups = [{v.split(".", 1)[0] for v in members} for members in plan.loops]
    if settings.iterate:
        fast = {n for n, ip in by_name.items() if ip.spec.step_multiple == 1}
        succ: dict[str, set[str]] = {n: set() for n in fast}
        for a, _o, b, _i in plan.edges:
            if a in fast and b in fast:
                succ[a].add(b)
        groups += [set(c) for c in graph.strongly_connected(succ)]
    position = {name: k for k, name in enumerate(plan.order)}
    merged = sorted(_merge(groups), key=lambda g: min(position[n] for n in g))
    feedthrough = {n: ip.feedthrough for n, ip in by_name.items()}
    loops = []
    for k, group in enumerate(merged, start=1):
        members = tuple(sorted(group, key=position.__getitem__))
        inside = [e for e in plan.edges if e[0] in group and e[2] in group]
        variables = tuple(sorted({f"{a}.{o}" for a, o, _b, _i in inside}))
        cycle = graph.find_algebraic_loop(inside, {n: feedthrough[n] for n in members}) or []
        loops.append(
            Loop(k, members, variables, tuple(cycle), "step" if settings.iterate else "point")
        )
    return loops


def check_loops(plan: Plan, loops: Sequence[Loop]) -> None:
    """Refuse what cannot be iterated, naming the instance and the loop.

    Args:
        plan: the plan.
        loops: its loops (:func:`find_loops`).

    Raises:
        SetupError: an instance with ``step_multiple > 1`` in a loop, one without
            ``canGetAndSetFMUstate`` in a loop iterated over the macro step, or a coupled
            connection that is not Real.
    """
    by_name = {ip.name: ip for ip in plan.instances}
    for loop in loops:
        for name in loop.instances:
            ip = by_name[name]
            what = f"{loop.label}: instance '{name}' ({ip.spec.fmu.name})"
            if ip.spec.step_multiple != 1:
                raise SetupError(
                    f"{what} has step_multiple {ip.spec.step_multiple}; a loop is solved at "
                    "every base step, so every instance in it must step every base step "
                    "(step_multiple = 1)",
                    field="loops",
                )
            if loop.mode == "step" and not ip.md.coSimulation.canGetAndSetFMUstate:
                raise SetupError(
                    f"{what} declares canGetAndSetFMUstate=false; iterating a macro step "
                    "restores the FMU states (fmi2GetFMUstate/fmi2SetFMUstate). Leave out "
                    "'iterate' (algebraic loops are then solved at each communication point "
                    "without FMU states)",
                    field="loops.iterate",
                )
        for variable in loop.variables:
            inst, name = variable.split(".", 1)
            v = by_name[inst].variables[name]
            if v.type != "Real":
                raise SetupError(
                    f"{loop.label}: the coupled output '{variable}' is {v.type}; the loop "
                    "solvers iterate Real values only",
                    field="loops",
                )


def _settle_instances(plan: Plan, loops: Sequence[Loop]) -> dict[int, list[str]]:
    """Per point loop: the instances outside loops that depend on its outputs through direct
    feedthrough (transitively), in execution order: evaluated again after it is solved."""
    in_loop = {n for loop in loops for n in loop.instances}
    feedthrough = {ip.name: ip.feedthrough for ip in plan.instances}
    result = {}
    for loop in loops:
        if loop.mode != "point":
            continue
        reached = set(loop.instances)
        downstream: set[str] = set()
        changed = True
        while changed:
            changed = False
            for a, _o, b, i in plan.edges:
                fresh = a in reached and b not in reached and b not in in_loop
                if fresh and any(i in ins for ins in feedthrough[b].values()):
                    reached.add(b)
                    downstream.add(b)
                    changed = True
        result[loop.index] = [n for n in plan.order if n in downstream]
    return result


class _LoopRun:
    """What one loop needs during a run: its hot calls, slots, scales and saved states."""

    def __init__(self, loop: Loop, hots: list[HotCalls], slots: np.ndarray, nominal: np.ndarray):
        self.loop = loop
        self.hots = hots
        self.slots = slots
        self.nominal = nominal
        # instances outside loops fed by it through feedthrough, evaluated again after a
        # solve: all of them (t0), and those that have stepped when it is solved
        self.settle_all: list[HotCalls] = []
        self.settle: list[HotCalls] = []
        self.state_fns = [
            (h.instance, h.instance.component, *h.instance.state_functions()) for h in hots
        ]
        self.held: list[Any] | None = None
        self.last: np.ndarray | None = None  # the coupled values of the last point solve


class _Prepared:
    """The loops of one run, prepared once (at initialization) for all its solves."""

    def __init__(self, ctx: RunContext, hot_of: dict[str, HotCalls]):
        self.ctx = ctx
        self.hot_of = hot_of
        self.runs: list[_LoopRun] = []
        self.member_of: dict[str, _LoopRun] = {}
        self.work = np.zeros_like(ctx.state)  # the inputs a loop evaluation sets (x in its slots)
        self.work_c = (ctypes.c_double * len(self.work)).from_buffer(self.work)


class LoopSolving(Algorithm):
    """Gauss-Seidel or Jacobi with loops solved (module docstring).

    Args:
        base: ``"gauss-seidel"`` or ``"jacobi"``: how everything outside the loops steps.
        settings: the loop settings (a solver other than ``"refuse"``).
    """

    solves_loops = True

    def __init__(self, base: str, settings: LoopSettings):
        if base not in FIXED_STEP_ALGORITHMS:
            raise SetupError(
                "loops are solved within a fixed-step algorithm "
                f"({', '.join(FIXED_STEP_ALGORITHMS)}), got {base!r}",
                field="algorithm",
            )
        _check_settings(settings)
        self.name = base
        self.base = FixedStep(base)
        self.settings = settings
        self.loops: list[Loop] = []
        self._log: list[tuple[float, int, int, int, float, int]] = []
        self._prep: _Prepared | None = None
        self.failures = 0  # solves that went on without converging (on_failure = "warn")

    def loop_log(self) -> Result:
        """Every solve so far, as a Result with :data:`LOOP_COLUMNS`."""
        data = np.array(self._log, dtype=float).reshape(-1, len(LOOP_COLUMNS))
        return Result.from_columns({n: data[:, i] for i, n in enumerate(LOOP_COLUMNS)})

    def check(self, plan: Plan) -> None:
        """Find the loops and refuse what cannot be iterated (:func:`check_loops`)."""
        self.loops = find_loops(plan, self.settings)
        check_loops(plan, self.loops)

    # -- one solve -----------------------------------------------------------------------------

    def _solve(
        self,
        run: _LoopRun,
        t: float,
        evaluate: Callable[[np.ndarray], np.ndarray],
        x0: np.ndarray,
        logged: bool = True,
    ) -> None:
        """Drive ``G(x) - x`` to the tolerance; the last evaluation is the one kept.

        ``logged``: write the solve into the loop log (``loops.csv``); the solve made in
        initialization mode is not, the one at t0 after it is.
        """
        settings = self.settings
        tol, max_it = settings.tolerance, settings.max_iterations
        nominal = run.nominal
        evaluations = 0

        def residual(x: np.ndarray) -> tuple[np.ndarray, float]:
            nonlocal evaluations
            evaluations += 1
            r = evaluate(x) - x
            with np.errstate(invalid="ignore", over="ignore"):  # inf/inf: not converged
                err = float(np.max(np.abs(r) / np.maximum(nominal, np.abs(x)))) if len(x) else 0.0
            return r, err if math.isfinite(err) else math.inf

        x = x0.copy()
        r, err = residual(x)
        best = (err, x.copy())
        iterations = 1
        if settings.solver == "newton":
            jac: np.ndarray | None = None
            while err > tol and iterations < max_it:
                if jac is None:
                    jac = np.empty((len(x), len(x)))
                    for j in range(len(x)):
                        d = _FD_STEP * max(nominal[j], abs(x[j]))
                        for step in (d, -d):
                            xp = x.copy()
                            xp[j] += step
                            rp, _ = residual(xp)
                            jac[:, j] = (rp - r) / step
                            # only -1 on the diagonal: nothing downstream saw the change, as
                            # at a saturation's knee; the other side may see it
                            if np.count_nonzero(rp - r + (xp - x)):
                                break
                try:
                    dx = np.linalg.solve(jac, -r)
                except np.linalg.LinAlgError:
                    dx = np.linalg.lstsq(jac, -r, rcond=None)[0]
                if not np.all(np.isfinite(dx)):
                    break
                # backtracking: halve the step until the scaled residual decreases (a kink
                # such as a limiter's knee makes the full step overshoot onto another piece)
                lam = 1.0
                for _halving in range(_MAX_HALVINGS):
                    x_new = x + lam * dx
                    r_new, err_new = residual(x_new)
                    if err_new < err or err_new <= tol:
                        break
                    lam *= 0.5
                iterations += 1
                if lam < 1.0 or not err_new <= 0.1 * err:
                    jac = None  # the step did not contract enough: a fresh Jacobian
                x, r, err = x_new, r_new, err_new
                if err < best[0]:
                    best = (err, x.copy())
        else:
            omega = settings.relaxation
            r_prev: np.ndarray | None = None
            while err > tol and iterations < max_it:
                if settings.aitken and r_prev is not None:
                    dr = r - r_prev
                    denominator = float(dr @ dr)
                    if denominator > 0.0:
                        omega = -omega * float(r_prev @ dr) / denominator
                r_prev = r
                x = x + omega * r
                if not np.all(np.isfinite(x)):
                    break
                r, err = residual(x)
                iterations += 1
                if err < best[0]:
                    best = (err, x.copy())
        converged = err <= tol
        if not converged:
            if logged:
                self._log.append((t, run.loop.index, iterations, evaluations, err, 0))
            self._fail(run, t, err, iterations, r, x)
            # on_failure = "warn": go on from the best iterate (evaluated again, so that the
            # values the instances hold are its own, not those of a Jacobian column)
            r, err = residual(best[1])
            if logged:
                self._log[-1] = (t, run.loop.index, iterations, evaluations, err, 0)
        elif logged:
            self._log.append((t, run.loop.index, iterations, evaluations, err, 1))

    def _fail(
        self, run: _LoopRun, t: float, err: float, iterations: int, r: np.ndarray, x: np.ndarray
    ) -> None:
        loop = run.loop
        worst = ""
        if len(r):
            with np.errstate(invalid="ignore", over="ignore"):
                scaled = np.abs(r) / np.maximum(run.nominal, np.abs(x))
            k = int(np.argmax(np.where(np.isfinite(scaled), scaled, np.inf)))
            worst = f" (largest on {loop.variables[k]})"
        message = (
            f"{loop.label}: the {self.settings.solver} solver did not converge at "
            f"t={format_time(t)}: scaled residual {err:.3g} above the tolerance "
            f"{self.settings.tolerance:g} after {iterations} iterations{worst}"
        )
        if self.settings.on_failure == "warn":
            self.failures += 1
            if self.failures == 1:
                log.warning("%s; going on with the best iterate (later ones are counted)", message)
            return
        hint = (
            "; try solver 'newton', a relaxation below 1 or aitken = true"
            if self.settings.solver == "fixed-point"
            else "; the loop may have no solution there (or raise max_iterations)"
        )
        raise LoopConvergenceError(
            message + hint,
            loop=loop.label,
            time=t,
            residual=err,
            iterations=iterations,
        )

    # -- the loop ------------------------------------------------------------------------------

    def _prepare(self, ctx: RunContext) -> _Prepared:
        """What the solves of this run need: each loop's calls, slots, scales, work arrays."""
        plan = ctx.plan
        ordered = ctx.instances
        hot_of = {s.name: s.hot for s in ordered}
        slot_of: dict[str, int] = {}
        var_of: dict[str, Any] = {}
        for ip in plan.instances:
            slot = ip.first_slot
            for kind in ("Real", "Integer", "Boolean"):
                for v in ip.reads[kind]:
                    slot_of[f"{ip.name}.{v.name}"] = slot
                    var_of[f"{ip.name}.{v.name}"] = v
                    slot += 1
        settle = _settle_instances(plan, self.loops)
        prep = _Prepared(ctx, hot_of)
        for loop in self.loops:
            hots = [
                hot_of[n]._replace(conn_vr=hot_of[n].out_vr, n_conn=hot_of[n].n_out)
                for n in loop.instances
            ]
            nominal = np.array(
                [self.settings.nominal.get(v, nominal_of(var_of[v])) for v in loop.variables],
                dtype=float,
            )
            slots = np.array([slot_of[v] for v in loop.variables], dtype=np.intp)
            run = _LoopRun(loop, hots, slots, nominal)
            prep.runs.append(run)
            for n in loop.instances:
                prep.member_of[n] = run
        # the instances outside loops that read a point loop's outputs through feedthrough
        # and have stepped when it is solved: evaluated again after the solve
        jacobi = self.name == "jacobi"
        position = {name: i for i, name in enumerate(plan.order)}
        for run in prep.runs:
            if run.loop.mode == "point":
                end = position[run.loop.instances[-1]]
                run.settle_all = [hot_of[n] for n in settle.get(run.loop.index, [])]
                run.settle = [
                    hot_of[n] for n in settle.get(run.loop.index, []) if jacobi or position[n] < end
                ]
        return prep

    def _point_solve(
        self,
        prep: _Prepared,
        run: _LoopRun,
        t: float,
        initial: bool = False,
        logged: bool = True,
    ) -> None:
        """Solve an algebraic loop at ``t``: set inputs and read outputs, no step."""
        state, work, work_c = prep.ctx.state, prep.work, prep.work_c
        work[:] = state

        def evaluate(x: np.ndarray) -> np.ndarray:
            work[run.slots] = x
            # one group: every member's inputs from x, then every member's outputs
            step_groups((run.hots,), t, work_c, True, step=False)
            return state[run.slots]

        # the solution of the previous point is the better first guess: the values the
        # members hold now were read after the step, each from inputs of the other time
        guess = state[run.slots].copy() if run.last is None else run.last
        self._solve(run, t, evaluate, guess, logged)
        run.last = state[run.slots].copy()
        for hot in run.settle_all if initial else run.settle:
            exchange(hot, t, prep.ctx.state_c)

    def initialize(self, ctx: RunContext) -> None:
        """Solve the algebraic loops at t0 while the instances are in initialization mode.

        The inputs set and outputs read take part in each FMU's initialization; the loops are
        solved again once the instances have left it (:meth:`run`), since leaving
        initialization mode may change the values.

        Args:
            ctx: the instances and the value array.
        """
        self._prep = self._prepare(ctx)
        # the values the FMUs computed so far, read in the plan's order, as the first guess
        for slave in ctx.instances:
            exchange(slave.hot, ctx.start_time, ctx.state_c, inputs=False)
        for run in self._prep.runs:
            if run.loop.algebraic:
                self._point_solve(self._prep, run, float(ctx.start_time), True, logged=False)
                # the solve after initialization starts from the values the instances then
                # hold (what leaving initialization mode changed), not from this solution
                run.last = None

    def run(self, ctx: RunContext) -> None:
        """Every macro step, with the loops solved (module docstring)."""
        plan = ctx.plan
        ordered = ctx.instances
        state, state_c = ctx.state, ctx.state_c
        prep = self._prep if self._prep is not None and self._prep.ctx is ctx else None
        prep = prep or self._prepare(ctx)
        self._prep = None
        runs, member_of = prep.runs, prep.member_of
        work, work_c = prep.work, prep.work_c
        start = np.zeros_like(state)  # Jacobi: the values of t_n

        def point_solve(run: _LoopRun, t: float, initial: bool = False) -> None:
            self._point_solve(prep, run, t, initial)

        def step_solve(run: _LoopRun, t: float, h: float, source: np.ndarray) -> None:
            saved = save(run, t)
            work[:] = source
            stepped = False

            def evaluate(x: np.ndarray) -> np.ndarray:
                nonlocal stepped
                if stepped:
                    restore(run, saved, t)
                stepped = True
                work[run.slots] = x
                # one group: inputs from x, step (fmi2False: it may be rolled back), outputs
                bad = step_groups((run.hots,), t, work_c, True, 0.0, 0)
                if bad is not None:
                    bad.instance.check(DISCARD, "fmi2DoStep", t)
                return state[run.slots]

            try:
                self._solve(run, t, evaluate, state[run.slots].copy())
            finally:
                release(run, saved, t)

        def save(run: _LoopRun, t: float) -> list[Any]:
            saved: list[Any] = []
            run.held = saved
            for slave, c, get, _set, _free in run.state_fns:
                fmu_state = fmi2FMUstate()
                status = get(c, ctypes.byref(fmu_state))
                if status:
                    slave.check(status, "fmi2GetFMUstate", t)
                saved.append(fmu_state)
            return saved

        def restore(run: _LoopRun, saved: list[Any], t: float) -> None:
            for (slave, c, _get, set_state, _free), fmu_state in zip(
                run.state_fns, saved, strict=True
            ):
                status = set_state(c, fmu_state)
                if status:
                    slave.check(status, "fmi2SetFMUstate", t)

        def release(run: _LoopRun, saved: list[Any], t: float) -> None:
            run.held = None
            for (slave, c, _get, _set, free), fmu_state in zip(
                run.state_fns, saved[: len(run.state_fns)], strict=False
            ):
                if slave.failed:  # never call an instance again after error/fatal
                    continue
                status = free(c, ctypes.byref(fmu_state))
                if status:
                    slave.check(status, "fmi2FreeFMUstate", t)

        # What a macro step does, per phase of the common period of the step multiples:
        # ("group", [hot, ...]) stepped by step_groups, ("loop", run) a loop iterated over the
        # step, ("solve", run) a loop solved at the end of the step. A loop runs when the last
        # of its members is due in the execution order (so every instance that feeds it
        # through direct feedthrough has stepped, under Gauss-Seidel); under Jacobi after the
        # group of all other instances.
        jacobi = self.name == "jacobi"
        plain_hots = [
            s.hot
            if s.step_multiple == 1
            else s.hot._replace(conn_vr=s.hot.out_vr, n_conn=s.hot.n_out)
            for s in ordered
        ]
        multiples = [s.step_multiple for s in ordered]

        def units(k: int) -> list[tuple[str, Any]]:
            out: list[tuple[str, Any]] = []
            singles: list[HotCalls] = []
            loops_last: list[tuple[str, Any]] = []
            for s, hot, m in zip(ordered, plain_hots, multiples, strict=True):
                if k % m:
                    continue
                run = member_of.get(s.name)
                if run is None:
                    (singles if jacobi else out).append(hot if jacobi else ("group", [hot]))
                    continue
                last = s.name == run.loop.instances[-1]
                if run.loop.mode == "point":  # members step as usual, reading everything
                    member = run.hots[run.loop.instances.index(s.name)]
                    (singles if jacobi else out).append(member if jacobi else ("group", [member]))
                    if last:
                        (loops_last if jacobi else out).append(("solve", run))
                elif last:
                    (loops_last if jacobi else out).append(("loop", run))
            if jacobi:
                out = ([("group", singles)] if singles else []) + loops_last
            return out

        period = math.lcm(*multiples)
        schedule = [units(k) for k in range(period)] if period <= _MAX_SCHEDULE else None

        t0, h = float(ctx.start_time), float(ctx.base_step)
        n_steps, every = plan.n_steps, plan.record_every
        # t0: the loops' values as the master's initialization left them are solved now
        for run in runs:
            if run.loop.algebraic:
                point_solve(run, t0, initial=True)
        ctx.recorder.count = 0
        ctx.record(t0)

        next_record = min(every, n_steps)
        chores = Housekeeping(ctx, n_steps, "step", "co-simulation (loops)")
        n1 = 0
        try:
            for n in range(n_steps):
                t = t0 + n * h
                recording = n + 1 == next_record
                steps = schedule[n % period] if schedule is not None else units(n)
                if jacobi and any(kind == "loop" for kind, _ in steps):
                    start[:] = state
                t1 = t0 + (n + 1) * h
                for kind, item in steps:
                    if kind == "group":
                        bad = step_groups([item], t, state_c, recording, 0.0, fmi2True)
                        if bad is not None:
                            bad.instance.check(DISCARD, "fmi2DoStep", t)
                    elif kind == "solve":
                        point_solve(item, t1)
                    else:
                        step_solve(item, t, h, start if jacobi else state)
                n1 = n + 1
                if recording:
                    ctx.record(t1)
                    next_record = n1 + every if n1 + every <= n_steps else n_steps
                if chores.active:
                    chores.tick(n1)
        finally:
            for run in runs:
                if run.held is not None:
                    try:
                        release(run, run.held, t0 + n1 * h)
                    except Exception as exc:  # the first failure is the one reported
                        log.warning("while freeing saved FMU states: %s", exc)
            chores.close(n1)
        if self.failures:
            log.warning(
                "%d loop solve(s) did not converge and went on (on_failure = 'warn'); see the "
                "'converged' column of loops.csv",
                self.failures,
            )


def _check_settings(settings: LoopSettings) -> None:
    """Refuse impossible loop settings, naming the field (``loops.<field>``)."""
    if settings.solver not in LOOP_SOLVERS or not settings.active:
        raise SetupError(
            f"expected one of {', '.join(s for s in LOOP_SOLVERS if s != 'refuse')}, got "
            f"{settings.solver!r}",
            field="loops.solver",
        )
    if not (isinstance(settings.tolerance, float | int) and settings.tolerance > 0):
        raise SetupError(f"must be > 0, got {settings.tolerance!r}", field="loops.tolerance")
    if isinstance(settings.max_iterations, bool) or not (
        isinstance(settings.max_iterations, int) and settings.max_iterations >= 1
    ):
        raise SetupError(
            f"must be an integer >= 1, got {settings.max_iterations!r}",
            field="loops.max_iterations",
        )
    if not (isinstance(settings.relaxation, float | int) and settings.relaxation > 0):
        raise SetupError(f"must be > 0, got {settings.relaxation!r}", field="loops.relaxation")
    if settings.on_failure not in LOOP_FAILURE:
        raise SetupError(
            f"expected one of {', '.join(LOOP_FAILURE)}, got {settings.on_failure!r}",
            field="loops.on_failure",
        )


class LoopCoSimulation(CoSimulation):
    """A co-simulation whose loops are solved (module docstring).

    Takes the arguments of :class:`~wmr_cosim.engine.master.CoSimulation` (``algorithm``:
    ``"gauss-seidel"`` or ``"jacobi"``, how everything outside the loops steps) plus
    ``loops``. After :meth:`run` (also a failed one) ``loop_log`` holds every solve.

    Args:
        instances: the FMU instances.
        connections: output -> input couplings.
        loops: the loop settings (a solver other than ``"refuse"``).
        loops_csv: where to write the loop log (None: ``loops.csv`` next to ``output_csv``,
            or nowhere without one).
        **kwargs: the other keyword arguments of ``CoSimulation``.
    """

    def __init__(
        self,
        instances: Sequence[InstanceSpec],
        connections: Sequence[Connection],
        *,
        loops: LoopSettings,
        loops_csv: str | Path | None = None,
        **kwargs: Any,
    ):
        super().__init__(instances, connections, **kwargs)
        self.loops = loops
        self.loops_csv = None if loops_csv is None else Path(loops_csv)
        self.loop_log: Result | None = None
        self._solver: LoopSolving | None = None

    def _algorithm(self) -> Algorithm:
        if self._solver is not None:
            return self._solver
        if isinstance(self.algorithm, Algorithm):
            raise SetupError(
                "a loop solver runs within 'gauss-seidel' or 'jacobi', not a given Algorithm",
                field="algorithm",
            )
        return LoopSolving(self.algorithm, self.loops)

    def found_loops(self) -> list[Loop]:
        """The loops the solver iterates (checked; nothing is loaded)."""
        _plan, algorithm = self._plan()
        assert isinstance(algorithm, LoopSolving)
        return list(algorithm.loops)

    def run(self) -> Result:
        """As :meth:`CoSimulation.run`; also sets ``loop_log`` and writes ``loops.csv``."""
        self.loop_log = None
        self._solver = LoopSolving(self.algorithm, self.loops)  # type: ignore[arg-type]
        try:
            return super().run()
        finally:
            solver, self._solver = self._solver, None
            self.loop_log = solver.loop_log()
            target = self.loops_csv
            if target is None and self.output_csv is not None:
                target = self.output_csv.with_name("loops.csv")
            if target is not None and len(self.loop_log):
                try:
                    target.parent.mkdir(parents=True, exist_ok=True)
                    self.loop_log.to_csv(target)
                except OSError as exc:  # the results matter more than the loop log
                    log.error("could not write the loop log %s: %s", target, exc)
