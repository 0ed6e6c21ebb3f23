"""Model Exchange instances (FMI 2.0 and 3.0): the master integrates them between its points.

To the algorithms a model-exchange instance looks like a co-simulation one: the same
:class:`~wmr_cosim.engine.instance.HotCalls`, whose ``do_step(component, t, h, no_set_prior)``
integrates the FMU from ``t`` to ``t + h`` with fmpy's bundled CVode
(``fmpy.sundials.CVodeSolver``: BDF, dense linear solver, absolute tolerance ``rtol *
nominal`` per state), driven the way fmpy's own ``simulate_fmu`` drives it:

* the solver is advanced to the next communication point, or to the FMU's next time event if
  that comes first;
* a state event (a sign change of an event indicator) makes CVode stop at the root, which its
  root finder locates to about ``100 * machine epsilon * max(|t|, |h|)`` in time (SUNDIALS
  CVODE documentation, "Rootfinding");
* after each solver step ``completedIntegratorStep`` is called where the FMU asks for it
  (step events);
* on a time, state or step event the FMU goes through event mode (``enterEventMode``, the
  discrete-state iteration until it converges, ``enterContinuousTimeMode``) and the solver is
  restarted from the new states.

Inputs are set at the communication point ``t`` and held over the step, like any instance's.
A held input that changed at ``t`` is a discontinuity of the right-hand side, so the solver is
restarted there too (its history would be wrong across it); Integer and Boolean inputs are set
in event mode, as FMI requires for discrete inputs. After a rollback (adaptive stepping: the
FMU state is restored at an earlier time) the solver restarts at that time. An FMU that asks to
terminate the simulation (in its event iteration or ``completedIntegratorStep``) ends the run
there, as a co-simulation FMU's request does (:mod:`wmr_cosim.engine.algorithms`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model, fmi3Boolean, fmi3InstanceEnvironment

from wmr_cosim.engine.fmi3 import FMI3_LOGGER, FMI3Calls
from wmr_cosim.engine.instance import DISCARD, ERROR, Instance
from wmr_cosim.engine.solver_options import SolverSettings
from wmr_cosim.errors import FMUError

MAX_EVENT_ITERATIONS = 1000  # discrete-state iterations at one event before giving up


class _HeldInputs:
    """fmpy's solver re-applies an ``Input`` in its root function; held inputs need nothing."""

    def apply(self, time: float, **_: Any) -> None:
        pass


class _TerminationRequestError(Exception):
    """The FMU asked to terminate in its event iteration (caught by ``integrate``)."""


class ModelExchangeCalls:
    """The integration of a model-exchange instance (a mixin of Instance subclasses).

    Subclasses set ``_event_update`` (one discrete-state update: returns (needs another,
    terminate, next event time defined, next event time)), ``_derivatives`` and the
    FMI-version names.
    """

    solver: Any = None
    time = 0.0
    next_event_defined = False
    next_event_time = math.inf
    _held: list[float] | None = None
    _restart = False

    @property
    def settings(self: Any) -> SolverSettings:
        return self.plan.spec.solver or SolverSettings()

    # -- events -----------------------------------------------------------------------------

    def _fmu_call(self: Any, what: str, t: float, fn: Any, *args: Any) -> Any:
        """Call one of fmpy's high-level methods, turning its exception into an FMUError."""
        try:
            return fn(*args)
        except FMUError:
            raise
        except Exception as exc:
            status = getattr(exc, "status", ERROR)
            if status >= ERROR:
                self.failed = True
            raise self.error(f"{what} failed ({exc})", what, t) from exc

    def _event_iteration(self: Any, t: float) -> None:
        """Iterate the discrete states to a fixed point (the FMU is in event mode)."""
        for _ in range(MAX_EVENT_ITERATIONS):
            again, terminate, defined, when = self._event_update(t)
            if terminate:
                raise _TerminationRequestError(t)
            if not again:
                self.next_event_defined = bool(defined)
                self.next_event_time = when if defined else math.inf
                return
        raise self.error(
            f"the discrete states did not converge in {MAX_EVENT_ITERATIONS} event iterations",
            self.EVENT_UPDATE,
            t,
        )

    def _handle_event(self: Any, t: float, before_iteration: Any = None) -> None:
        """Event mode at ``t``: enter it, (set discrete inputs), iterate, back to continuous."""
        self._fmu_call("enterEventMode", t, self.fmu.enterEventMode)
        if before_iteration is not None:
            before_iteration()
        self._event_iteration(t)
        self._fmu_call("enterContinuousTimeMode", t, self.fmu.enterContinuousTimeMode)
        self._restart = True

    def _terminate_refused(self: Any, t: float, where: str) -> FMUError:
        return self.error(
            f"the FMU asked to terminate the simulation {where}; the master ends a run at an "
            "FMU's request only within a step",
            self.EVENT_UPDATE,
            t,
            status="terminate",
        )

    def exit_initialization(self: Any, t0: float) -> None:
        super().exit_initialization(t0)  # -> event mode (FMI 2.0 and 3.0 alike)
        try:
            self._event_iteration(t0)
        except _TerminationRequestError:
            raise self._terminate_refused(t0, "at its initial event") from None
        self._fmu_call("enterContinuousTimeMode", t0, self.fmu.enterContinuousTimeMode)
        self.time = t0

    def set_generic_inputs(self: Any, t: float) -> None:
        # Integer and Boolean inputs are discrete: FMI lets them change in event mode only.
        if self.lifecycle == "initialized":
            try:
                self._handle_event(t, lambda: super(ModelExchangeCalls, self).set_generic_inputs(t))
            except _TerminationRequestError:
                raise self._terminate_refused(t, "when its discrete inputs changed") from None
        else:
            super().set_generic_inputs(t)

    # -- the solver -------------------------------------------------------------------------

    def _make_solver(self: Any, t: float) -> Any:
        from fmpy.sundials import CVodeSolver

        md = self.plan.md
        settings = self.settings
        fmu = self.fmu
        return CVodeSolver(
            nx=md.numberOfContinuousStates,
            nz=md.numberOfEventIndicators,
            get_x=fmu.getContinuousStates,
            set_x=fmu.setContinuousStates,
            get_dx=self._derivatives,
            get_z=fmu.getEventIndicators,
            get_nominals=fmu.getNominalsOfContinuousStates,
            set_time=fmu.setTime,
            input=_HeldInputs(),
            startTime=t,
            maxStep=settings.max_step or self.duration / 50.0,
            relativeTolerance=settings.rtol,
            maxNumSteps=settings.max_num_steps,
        )

    def _step_function(self: Any, do_step: Any) -> Any:
        return self.integrate

    def integrate(self: Any, component: Any, t: float, h: float, no_set_prior: int) -> int:
        """Integrate from ``t`` to ``t + h`` (the HotCalls' do_step; see the module docstring).

        Returns the FMI status: OK, or DISCARD if the solver failed (an adaptive master
        retries with a smaller step; a fixed-step one stops with an FMUError).
        """
        fmu = self.fmu
        if self.solver is None:
            self.solver = self._make_solver(t)
            self.time = t
            self._held = list(self.in_real_buf) if self.in_real_n else None
        held = list(self.in_real_buf) if self.in_real_n else None
        # (t + h of the last step and the algorithm's t0 + n * h may differ in the last bit)
        if not math.isclose(t, self.time, rel_tol=1e-12, abs_tol=1e-15):
            # a rollback restored the FMU's state at t
            self._fmu_call("setTime", t, fmu.setTime, t)
            self._restart = True
        elif held != self._held:
            self._restart = True  # a held input jumped at t
        self._held = held
        if self._restart:
            self.solver.reset(t)
            self._restart = False
        t_end = t + h
        time = t
        needs_completed = self.plan.md.modelExchange.needsCompletedIntegratorStep
        while not (time > t_end or math.isclose(time, t_end)):
            # as fmpy's simulate_fmu: stop at a time event that comes before the point
            target, event_at = t_end, self.next_event_time
            if self.next_event_defined and target > event_at and not math.isclose(target, event_at):
                target = event_at
            time_event = self.next_event_defined and math.isclose(target, event_at)
            try:
                state_event, _roots, time = self.solver.step(time, target)
            except RuntimeError as exc:  # CVode gave up (too many steps, convergence, ...)
                self.messages.append(
                    f"[solver] CVode failed between t={time!r} and t={target!r}: {exc}"
                )
                self.time = math.nan
                return DISCARD
            self._fmu_call("setTime", time, fmu.setTime, time)
            step_event = False
            if needs_completed:
                step_event, terminate = self._fmu_call(
                    "completedIntegratorStep", time, fmu.completedIntegratorStep
                )
                if terminate:
                    return self._request_termination(t, time)
            time_event = time_event and not state_event  # a root before the time event
            if time_event or state_event or step_event:
                try:
                    self._handle_event(time)
                except _TerminationRequestError:
                    return self._request_termination(t, time)
                self.solver.reset(time)
                self._restart = False
        self.time = t_end
        return 0

    termination_request: tuple[float, float] | None = None  # (t of the step, t_s)

    def _request_termination(self: Any, t: float, t_s: float) -> int:
        """Report the FMU's request to end the run at ``t_s`` as a discard of the step."""
        self.termination_request = (t, t_s)
        self.time = math.nan
        return DISCARD

    def accept_termination(self: Any, t: float) -> bool:
        """After a discard from the step at ``t``: did the FMU ask to end the run?

        :attr:`terminated_at` is then the time the integration had reached.
        """
        request, self.termination_request = self.termination_request, None
        if self.terminated_at is not None or request is None or request[0] != t:
            return False
        self.terminated_at = request[1]
        return True

    def state_functions(self: Any) -> tuple[Any, Any, Any]:
        """Get, set and free the FMU state; setting one restarts the solver at its time."""
        get, set_state, free = super().state_functions()

        def restore(component: Any, state: Any) -> int:
            status = set_state(component, state)
            self._restart = True
            self.time = math.nan  # the next integrate() starts from the restored time
            return status

        return get, restore, free


# the step of a model-exchange instance is the master's integration, not an FMI call
_INTEGRATION = "integration (CVode)"


class ModelExchange2(ModelExchangeCalls, Instance):
    """A running FMI 2.0 model-exchange instance (see the module docstring)."""

    # (the co-simulation functions are not in a model-exchange library)
    FUNCTIONS = tuple(
        n
        for n in Instance.FUNCTIONS
        if n not in ("fmi2DoStep", "fmi2GetBooleanStatus", "fmi2GetRealStatus")
    )
    HOT_NAMES = ("fmi2SetReal", None, "fmi2GetReal")
    CALL_NAMES = {"fmi2DoStep": _INTEGRATION}
    EVENT_UPDATE = "fmi2NewDiscreteStates"

    def __init__(self, plan: Any, base_step: float, duration: float):
        super().__init__(plan, base_step)
        self.duration = duration

    def _library(self, unzipdir: Path) -> Any:
        md = self.plan.md
        return FMU2Model(
            guid=md.guid,
            unzipDirectory=str(unzipdir),
            modelIdentifier=md.modelExchange.modelIdentifier,
            instanceName=self.name,
        )

    def _event_update(self, t: float) -> tuple[bool, bool, bool, float]:
        again, terminate, _nominals, _values, defined, when = self._fmu_call(
            "fmi2NewDiscreteStates", t, self.fmu.newDiscreteStates
        )
        return again, terminate, defined, when

    def _derivatives(self, dx: Any, nx: int) -> Any:
        return self.fmu.getDerivatives(dx, nx)


class ModelExchange3(ModelExchangeCalls, FMI3Calls, Instance):
    """A running FMI 3.0 model-exchange instance (see the module docstring)."""

    FUNCTIONS = FMI3Calls.COMMON_FUNCTIONS
    HOT_NAMES = ("fmi3SetFloat64", None, "fmi3GetFloat64")
    CALL_NAMES = {**FMI3Calls.CALL_NAMES, "fmi2DoStep": _INTEGRATION}
    INSTANTIATE = "fmi3InstantiateModelExchange"
    EVENT_UPDATE = "fmi3UpdateDiscreteStates"

    def __init__(self, plan: Any, base_step: float, duration: float):
        super().__init__(plan, base_step)
        self.duration = duration

    def _library(self, unzipdir: Path) -> Any:
        md = self.plan.md
        return FMU3Model(
            guid=md.guid,
            unzipDirectory=str(unzipdir),
            modelIdentifier=md.modelExchange.modelIdentifier,
            instanceName=self.name,
        )

    def _instantiate(self, fmu_logging: str) -> Any:
        env = self.open_log_sink(fmu_logging)
        component = self.fmu.fmi3InstantiateModelExchange(
            self.name.encode("utf-8"),
            self.plan.md.guid.encode("utf-8"),
            self.resource_path(),
            fmi3Boolean(False),  # visible
            fmi3Boolean(self.logging_on),
            fmi3InstanceEnvironment(env),
            FMI3_LOGGER,
        )
        self.fmu.component = component
        return component

    def _event_update(self, t: float) -> tuple[bool, bool, bool, float]:
        again, terminate, _nominals, _values, defined, when = self._fmu_call(
            "fmi3UpdateDiscreteStates", t, self.fmu.updateDiscreteStates
        )
        return again, terminate, defined, when

    def _derivatives(self, dx: Any, nx: int) -> Any:
        return self.fmu.getContinuousStateDerivatives(dx, nx)
