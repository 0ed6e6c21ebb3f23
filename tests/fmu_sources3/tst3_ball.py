"""Test FMU (FMI 3.0, Model Exchange and co-simulation): a bouncing ball with state events.

h' = v, v' = -g; when h crosses 0 from above (event indicator h), v <- -e * v. With e = 0.7
the bounces accumulate (Zeno) at t = 2.56 s; the tests stop before. The
co-simulation interface integrates with explicit Euler (what pythonfmu3 offers); the tests
use the model-exchange one, integrated by the master's solver and by fmpy's simulate_fmu.
"""

from pythonfmu3 import (
    CoSimulation,
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3SlaveBase,
    Fmi3Variability,
    Int32,
    ModelExchange,
)
from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult


class Tst3Ball(Fmi3SlaveBase, ModelExchange, CoSimulation):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "bouncing ball (test FMU)"
        self.time = 0.0
        self.h = 1.0
        self.v = 0.0
        self.der_h = 0.0
        self.der_v = -9.81
        self.g = 9.81
        self.e = 0.7
        self.bounces = 0
        self.stop_after = 0  # bounces after which the ball asks to end the run (0: never)
        self.register_variable(
            Float64(
                "time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous
            )
        )
        self.register_variable(
            Float64(
                "h",
                causality=Fmi3Causality.output,
                start=1.0,
                variability=Fmi3Variability.continuous,
                initial=Fmi3Initial.exact,
            ),
            has_event_indicator=True,
        )
        self.register_variable(
            Float64(
                "der_h",
                causality=Fmi3Causality.local,
                variability=Fmi3Variability.continuous,
                derivative=1,
            )
        )
        self.register_variable(
            Float64(
                "v",
                causality=Fmi3Causality.output,
                start=0.0,
                variability=Fmi3Variability.continuous,
                initial=Fmi3Initial.exact,
            )
        )
        self.register_variable(
            Float64(
                "der_v",
                causality=Fmi3Causality.local,
                variability=Fmi3Variability.continuous,
                derivative=3,
            )
        )
        for name in ("g", "e"):
            self.register_variable(
                Float64(
                    name,
                    causality=Fmi3Causality.parameter,
                    variability=Fmi3Variability.fixed,
                    start=getattr(self, name),
                )
            )

        self.register_variable(
            Int32("stop_after", causality=Fmi3Causality.parameter,
                  variability=Fmi3Variability.fixed, start=0)
        )  # fmt: skip

    def get_continuous_state_derivatives(self):
        self.der_h = self.v
        self.der_v = -self.g
        return [self.der_h, self.der_v]

    def get_event_indicators(self):
        return [self.h]

    def update_discrete_states(self):
        # the solver stops at (or just past) the root of h: bounce when falling at the floor
        if self.h <= 1e-6 and self.v < 0.0:
            self.h = max(self.h, 2.2250738585072014e-308)  # just above the floor, as in the
            self.v = -self.e * self.v  # FMI Reference FMUs' BouncingBall
            self.bounces += 1
        return Fmi3UpdateDiscreteStatesResult(
            valuesOfContinuousStatesChanged=True,
            terminateSimulation=0 < self.stop_after <= self.bounces,
        )

    def do_step(self, current_time, step_size):
        self.v -= self.g * step_size
        self.h += self.v * step_size
        if self.h < 0.0:
            self.h, self.v = 0.0, -self.e * self.v
        return True
