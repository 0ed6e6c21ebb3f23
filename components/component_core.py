"""What the FMI 2.0 and FMI 3.0 bindings of the components share (written once).

A component declares its ports as a table of :class:`Port` and implements the hooks of
:class:`ComponentCore`: ``_setup`` (check parameters, build the internal state),
``_compute_outputs`` (outputs from state and current inputs), ``_step`` (advance the
internal state) and ``_internal_state`` / ``_restore_internal_state`` (everything that is
not a registered variable, as JSON-serialisable data). The core then

- sets every port's start value and asks the binding to register it (``_register``);
- computes outputs lazily, so an output with direct feedthrough reflects inputs set at the
  current communication point (FMI 2.0 and 3.0 both allow get-after-set before the next step);
- rejects NaN/infinite inputs and non-physical parameters with an exception whose message
  names the variable (pythonfmu/pythonfmu3 turn it into a fatal/error status plus a log
  message), and likewise an output that is not finite after a step;
- memoizes what each value-reference list of the hot get/set calls means;
- saves and restores the *whole* state (registered variables and internal state).

The bindings are thin: ``fmi_support.py`` (pythonfmu, FMI 2.0) and ``fmi3_support.py``
(pythonfmu3, FMI 3.0) only register variables with their library's types and route the FMI
callbacks here. This module imports neither library. It is bundled into each FMU inside a
package whose name is unique to that FMU and edition (see ``wmr_cosim.build``), so it only
uses relative imports.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar


@dataclass(frozen=True)
class Port:
    """One FMI variable of a component.

    ``depends_on`` (outputs only): the inputs with direct feedthrough to this output within a
    communication point; ``()`` means none. ``string``: a String variable (parameters only,
    e.g. a file name; ``start`` is then a str and the finiteness checks skip it).

    What importers show (written into the model description by the build): ``display_unit``
    (``""``: the unit's default, ``deg`` for ``rad`` and ``deg/s`` for ``rad/s``; ``rpm`` for
    shaft speeds), ``nominal`` (the magnitude of the variable, which error controls such as
    the adaptive step scale by; None: not stated), ``tunable`` (a parameter the slave reads
    at every step, so that it may change between steps; False: fixed after initialization).
    """

    name: str
    causality: str  # "input", "output", "parameter"; "local" for Model Exchange's extras
    unit: str  # SI unit ("1" for dimensionless, "" for none)
    description: str
    start: float | str = 0.0
    min: float | None = None
    max: float | None = None
    integer: bool = False
    depends_on: tuple[str, ...] = ()
    string: bool = False
    display_unit: str = ""
    nominal: float | None = None
    tunable: bool = False


# The nominal magnitude of each signal (input or output) of the components, by port name
# (a name means the same quantity in every component: plant.x feeds path.x). Magnitudes of the
# paper's scenarios (Petrov, IECON'91, Figs. 3-5: v = 0.167 m/s, e_y0 = 0.05 m), as measured in
# this project's runs of scenarios/paper_fig3.toml, paper_fig4.toml, paper_fig5.toml.
# Importers scale tolerances and plots by them; the adaptive step scales its error by them.
NOMINAL_SIGNALS: dict[str, float] = {
    # positions, m: the paths are metres long (Fig. 4 runs 3.3 m in 20 s; circle radius 1 m)
    "x": 1.0,
    "y": 1.0,
    "e_x": 1.0,
    "e_y": 0.05,  # the start offset e_y0 of Figs. 4 and 5
    "e_y_dot": 0.05,  # m/s, Fig. 4's e_y'0 = 0.043 m/s
    # angles, rad: headings turn by radians (circle: 2 pi), steering stays below alpha_max
    "theta": 1.0,
    "e_theta": 0.3,  # Fig. 4's start heading error 0.26 rad
    "alpha": 0.3,  # Fig. 4's steering peaks at 0.275 rad
    "alpha_ref": 0.3,
    "alpha_model": 0.3,
    "beta_1": 50.0,  # wheel rotation angles: 56 rad after Fig. 4's 20 s (3.3 m / 0.06 m)
    "beta_2": 50.0,
    "beta_3": 50.0,
    # speeds
    "v": 0.2,  # m/s, the paper's 0.167 m/s
    "v_ref": 0.2,
    "alpha_dot": 1.0,  # rad/s, Fig. 4 peak 0.89 rad/s
    "yaw_rate": 0.3,  # rad/s, Fig. 4 peak 0.29 rad/s
    "omega_drive": 3.0,  # rad/s, v n_d / r = 0.167 / 0.06 = 2.8 rad/s
    "omega_drive_model": 3.0,
    "omega_drive_target": 3.0,
    "omega_steer": 1.0,  # rad/s, Fig. 3's 0.5 rad/s step, Fig. 4's 0.89 rad/s peak
    "omega_steer_model": 1.0,
    "omega_steer_target": 1.0,
    "omega_steer_ref": 1.0,
    # motors
    "u_drive": 2.0,  # V, cruising at 0.167 m/s takes 2.1 V (Fig. 4)
    "u_steer": 10.0,  # V, Fig. 3's step peaks at 15 V, Fig. 4's start at the 24 V limit
    "u_drive_cmd": 2.0,  # V, the motor control's u_drive (CurrentLimiter's input)
    "u_steer_cmd": 10.0,  # V, the motor control's u_steer
    "i_drive": 2.0,  # A, 1.5 A cruising (Fig. 4)
    "i_steer": 2.0,  # A, Fig. 3's step peaks at 2.5 A
    "load_force": 10.0,  # N, scenarios/load_step.toml's 15 N step
}


def with_nominals(ports: tuple[Port, ...]) -> tuple[Port, ...]:
    """``ports`` with each input's and output's nominal from :data:`NOMINAL_SIGNALS` (a
    nominal given on the port itself wins). A signal missing from the table is an error, so
    that no component goes without."""
    out = []
    for port in ports:
        if port.causality in ("input", "output") and port.nominal is None and not port.string:
            if port.name not in NOMINAL_SIGNALS:
                raise KeyError(f"no nominal value for the signal {port.name!r}")
            port = dataclasses.replace(port, nominal=NOMINAL_SIGNALS[port.name])
        out.append(port)
    return tuple(out)


# value-reference lists memoized per instance by the fast get/set paths
_MAX_PLANS = 64


def _setter(names: tuple[str, ...]) -> Callable[[Any, list[float]], None]:
    """A function ``f(slave, values)`` that sets the attributes ``names`` from ``values``.

    Generated as one unpacking assignment (``self.a, self.b, = values``, as dataclasses
    generate their methods): 3 to 4 times cheaper than a loop of setattr calls, on the call
    every host makes every step. ``names`` are our own ports' names, checked to be plain
    identifiers.
    """
    if not all(name.isidentifier() and not name.startswith("__") for name in names):
        raise ValueError(f"not attribute names: {names!r}")
    targets = "".join(f"self.{name}, " for name in names)
    namespace: dict[str, Any] = {}
    exec(f"def set_values(self, values):\n    {targets}= values\n", namespace)
    return namespace["set_values"]


def _getter(names: tuple[str, ...]) -> Callable[[dict[str, float]], list[float]]:
    """A function from the output cache to the values of ``names``, as a list."""
    if len(names) == 1:
        name = names[0]
        return lambda cache: [cache[name]]
    pick = operator.itemgetter(*names)
    return lambda cache: list(pick(cache))


class ComponentCore:
    """FMI-version-neutral base of the component slaves (mixed into a binding's base).

    A binding calls :meth:`_init_component` at the end of its ``__init__`` and implements
    ``_register(port)`` plus ``_generic_get_floats`` / ``_generic_set_floats`` (its library's
    own type-checking versions, for lists the fast paths do not cover).
    """

    PORTS: ClassVar[tuple[Port, ...]] = ()
    # description and default experiment are applied per instance, since the pythonfmu(3)
    # base __init__ resets them
    MODEL_DESCRIPTION: ClassVar[str] = ""
    DEFAULT_STOP_TIME: ClassVar[float] = 1.0
    DEFAULT_STEP: ClassVar[float] = 1e-3
    # Model Exchange (a component with continuous states, FMI 3.0 edition): the output ports
    # that are its continuous states (in the order of _continuous_states), and local
    # variables whose zero crossings are its state events (values from _event_indicators)
    CONTINUOUS_STATES: ClassVar[tuple[str, ...]] = ()
    EVENT_INDICATORS: ClassVar[tuple[Port, ...]] = ()

    # provided by the library base classes (pythonfmu's Fmi2Slave, pythonfmu3's Fmi3Slave)
    vars: Any
    modelName: str | None  # noqa: N815 - pythonfmu's attribute name

    def _init_component(self, default_experiment: Callable[..., Any]) -> None:
        """Register the ports and build the state; ``default_experiment`` is the library's
        DefaultExperiment class."""
        self.author = "wmr-cosim"
        self.description = self.MODEL_DESCRIPTION
        self.license = "MIT"
        self.default_experiment = default_experiment(
            start_time=0.0, stop_time=self.DEFAULT_STOP_TIME, step_size=self.DEFAULT_STEP
        )
        self._inputs = tuple(p.name for p in self.PORTS if p.causality == "input")
        self._parameters = tuple(p.name for p in self.PORTS if p.causality == "parameter")
        self._tunable = frozenset(
            p.name for p in self.PORTS if p.causality == "parameter" and p.tunable
        )
        self._output_cache: dict[str, float] | None = None
        self._initialized = False
        for port in self.PORTS:
            if port.causality != "output":
                object.__setattr__(self, port.name, int(port.start) if port.integer else port.start)
            self._register(port)
        # value reference -> name of every floating-point port, and which of them are outputs:
        # the fast paths of the get/set calls below (the hot FMI calls) use these
        floats = {p.name: p for p in self.PORTS if not (p.integer or p.string)}
        self._real_names = {vr: v.name for vr, v in self.vars.items() if v.name in floats}
        self._real_outputs = frozenset(
            vr for vr, name in self._real_names.items() if floats[name].causality == "output"
        )
        self._real_settable = frozenset(self._real_names) - self._real_outputs
        self._get_plans: dict[tuple[int, ...], Any] = {}
        self._set_plans: dict[tuple[int, ...], Any] = {}
        self._last_get: tuple[list[int] | None, Any] = (None, False)
        self._last_set: tuple[list[int] | None, Any] = (None, False)
        # every component's state follows from its parameters' start values
        self._setup()

    # -- provided by the binding --------------------------------------------------------------
    def _register(self, port: Port) -> None:
        raise NotImplementedError

    def _generic_get_floats(self, vrs: list[int]) -> list[float]:
        raise NotImplementedError

    def _generic_set_floats(self, vrs: list[int], values: list[float]) -> None:
        raise NotImplementedError

    def _warn(self, message: str) -> None:
        """Write a warning to the FMU's log."""
        raise NotImplementedError

    def _set_port(self, name: str, value: Any) -> None:
        """The setter of a registered input or parameter."""
        if self._initialized and name in self._parameters:
            self._retune(name, value)
            return
        object.__setattr__(self, name, value)
        self._output_cache = None  # outputs may depend directly on this value

    def _retune(self, name: str, value: Any) -> None:
        """Set a parameter after initialization.

        A fixed parameter keeps its value and the set is ignored with a warning in the FMU's
        log: the slave read it when initialization ended, so a new value would not take
        effect (or only in part). It is not an exception, because pythonfmu turns every
        exception into fmi2Fatal, which ends the instance. A tunable parameter takes the
        value if it passes the component's checks; else the old value stays and the call
        fails, as for any non-physical value.
        """
        if name not in self._tunable:
            tunable = ", ".join(sorted(self._tunable)) or "none"
            self._warn(
                f"{self.modelName}: parameter {name} is fixed after initialization (the slave "
                f"read it when initialization ended); {value!r} ignored, it stays "
                f"{getattr(self, name)!r}. Tunable parameters: {tunable}"
            )
            return
        old = getattr(self, name)
        object.__setattr__(self, name, value)
        try:
            self._check_finite((name,))
            self._check_tunable()
        except ValueError:
            object.__setattr__(self, name, old)
            raise
        self._output_cache = None

    # Fast paths of the two calls a master makes every step (the libraries' generic versions
    # check each variable's type and call a getter/setter closure per value). Anything not a
    # plain floating-point port goes to the generic version, which raises the library's error.
    def _get_floats(self, vrs: list[int]) -> list[float]:
        # A host asks for the same few value-reference lists every step: each list is
        # classified once (a plan: an itemgetter over the output cache, or False for lists
        # that are not all float outputs). The list of the previous call is checked first;
        # comparing two short lists is cheaper than hashing one.
        if vrs == self._last_get[0]:
            getter = self._last_get[1]
        else:
            key = tuple(vrs)
            getter = self._get_plans.get(key)
            if getter is None:
                getter = self._plan(self._get_plans, key, self._real_outputs, _getter)
            self._last_get = (list(vrs), getter)
        if getter is False:  # inputs/parameters too, or unknown references
            return self._get_floats_mixed(vrs)
        cache = self._output_cache
        return getter(cache if cache is not None else self._outputs_now())

    def _set_floats(self, vrs: list[int], values: list[float]) -> None:
        if vrs == self._last_set[0]:
            setter = self._last_set[1]
        else:
            key = tuple(vrs)
            setter = self._set_plans.get(key)
            if setter is None:
                setter = self._plan(self._set_plans, key, self._real_settable, _setter)
            self._last_set = (list(vrs), setter)
        if setter is False or len(values) != len(vrs):
            self._generic_set_floats(vrs, values)  # the generic path rejects or routes them
            return
        setter(self, values)
        self._output_cache = None  # outputs may depend directly on these values

    def _plan(
        self,
        plans: dict[tuple[int, ...], Any],
        key: tuple[int, ...],
        allowed: frozenset[int],
        make: Callable[[tuple[str, ...]], Any],
    ) -> Any:
        """``make(names)`` for the list ``key`` if all its references are in ``allowed``,
        else False; memoized in ``plans``."""
        plan = (
            make(tuple(self._real_names[vr] for vr in key))
            if key and all(vr in allowed for vr in key)
            else False
        )
        if len(plans) < _MAX_PLANS:  # a host that varies its lists must not grow this forever
            plans[key] = plan
        return plan

    def _get_floats_mixed(self, vrs: list[int]) -> list[float]:
        names, outputs = self._real_names, self._real_outputs
        try:
            return [
                float(self._output(names[vr]) if vr in outputs else getattr(self, names[vr]))
                for vr in vrs
            ]
        except KeyError:
            # the library's error for an unknown reference; its own getters otherwise
            return self._generic_get_floats(vrs)

    def _outputs_now(self) -> dict[str, float]:
        """The output cache, computed from the current state and inputs if stale."""
        if self._output_cache is None:
            if not self._initialized:
                # initialization mode: outputs follow the start values and parameters set so
                # far (hosts such as libcosim propagate values in this mode)
                # a half-set parameter combination may not check yet; it is checked on exit
                with contextlib.suppress(ValueError):
                    self._setup()
            self._output_cache = self._compute_outputs()
        return self._output_cache

    def _output(self, name: str) -> float:
        cache = self._output_cache
        return (cache if cache is not None else self._outputs_now())[name]

    # -- parameter checks shared by the components -------------------------------------------
    def _require_positive(self, *names: str) -> None:
        """Raise ValueError naming the first of these parameters that is not > 0."""
        for name in names:
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f"{self.modelName}: parameter {name} = {value!r}: must be > 0")

    def _require_nonnegative(self, *names: str) -> None:
        """Raise ValueError naming the first of these parameters that is not >= 0."""
        for name in names:
            value = getattr(self, name)
            if not value >= 0.0:
                raise ValueError(f"{self.modelName}: parameter {name} = {value!r}: must be >= 0")

    def _require_choice(self, name: str, choices: tuple[int, ...] = (0, 1)) -> None:
        """Raise ValueError unless the (integer) parameter is one of ``choices``."""
        value = getattr(self, name)
        if value not in choices:
            allowed = " or ".join(str(c) for c in choices)
            raise ValueError(f"{self.modelName}: parameter {name} = {value!r}: must be {allowed}")

    # -- hooks for the components ---------------------------------------------------------
    def _setup(self) -> None:
        """Check parameters and (re)build the internal state from them."""
        raise NotImplementedError

    def _check_tunable(self) -> None:
        """Check the tunable parameters (raise ValueError naming one that is wrong); run when
        one is set after initialization. Components with tunable parameters override it."""

    def _compute_outputs(self) -> dict[str, float]:
        raise NotImplementedError

    def _step(self, current_time: float, step_size: float) -> None:
        raise NotImplementedError

    def _internal_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def _restore_internal_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    # Model Exchange hooks (only for components with CONTINUOUS_STATES)
    def _continuous_states(self) -> list[float]:
        raise NotImplementedError

    def _set_continuous_states(self, values: list[float]) -> None:
        raise NotImplementedError

    def _state_derivatives(self) -> list[float]:
        """Time derivatives of the continuous states at the current state, inputs and mode."""
        raise NotImplementedError

    def _event_indicators(self) -> list[float]:
        return []

    def _update_discrete_states(self) -> None:
        """At an event: update the modes the right-hand side holds between events."""

    # -- FMI callbacks (the same in both FMI versions) --------------------------------------
    def exit_initialization_mode(self) -> None:
        self._check_finite(self._parameters + self._inputs)
        self._setup()
        self._initialized = True
        self._output_cache = None
        self._inputs_only_fast_set()

    def _inputs_only_fast_set(self) -> None:
        """After initialization parameters go through _set_port (fixed ones are refused,
        tunable ones checked): the fast set path keeps the inputs only."""
        inputs = frozenset(self._inputs)
        self._real_settable = frozenset(
            vr for vr in self._real_settable if self._real_names[vr] in inputs
        )
        self._set_plans = {}
        self._last_set = (None, False)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if not self._initialized:  # a host that skipped initialization mode
            self.exit_initialization_mode()
        if not (step_size > 0.0 and math.isfinite(step_size)):
            raise ValueError(f"communication step size {step_size!r}: must be > 0 and finite")
        self._check_finite(self._inputs)
        self._step(current_time, step_size)
        # Outputs are computed here once (the getters then use the cache) and checked: a state
        # that overflowed is reported, naming the output, instead of handed on as NaN.
        self._output_cache = outputs = self._compute_outputs()
        self._check_outputs(
            outputs, f"after the step from t = {current_time!r} s (step size {step_size!r} s)"
        )
        return True

    def _check_outputs(self, outputs: dict[str, float], when: str) -> None:
        for name, value in outputs.items():
            if not math.isfinite(value):
                self._output_cache = None
                raise ValueError(
                    f"{self.modelName}: output {name} = {value!r} is not finite {when}"
                )

    def _check_finite(self, names: tuple[str, ...]) -> None:
        for name in names:
            value = getattr(self, name)
            if not isinstance(value, str) and not math.isfinite(value):
                raise ValueError(f"{self.modelName}: variable {name} = {value!r} is not finite")

    # Whole-state save/restore: registered inputs/parameters plus the internal state. The
    # copies keep a saved state independent of the running instance.
    def _get_fmu_state(self) -> dict[str, Any]:
        return copy.deepcopy(
            {
                "variables": {n: getattr(self, n) for n in self._inputs + self._parameters},
                "initialized": self._initialized,
                "internal": self._internal_state(),
            }
        )

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        state = copy.deepcopy(state)
        for name, value in state["variables"].items():
            object.__setattr__(self, name, value)
        self._initialized = state["initialized"]
        if self._initialized:
            self._inputs_only_fast_set()
        self._restore_internal_state(state["internal"])
        self._output_cache = None


def port_table_markdown(ports: tuple[Port, ...]) -> str:
    """The port table as Markdown (used to check the component readmes)."""
    rows = ["| name | causality | unit | start | description |", "|---|---|---|---|---|"]
    for p in ports:
        start = "" if p.causality == "output" else repr(p.start)
        rows.append(f"| `{p.name}` | {p.causality} | {p.unit} | {start} | {p.description} |")
    return "\n".join(rows)
