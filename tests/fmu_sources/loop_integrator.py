"""Test FMU for the loop solvers: integrator x' = k * u, exact for an input held over a step.

No direct feedthrough (x has an empty dependency list). Registered variables only, so
pythonfmu's get/set FMU state covers everything. Built by tests/test_loops.py.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class LoopIntegrator(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.x0 = 0.0
        self.u = 0.0
        self.x = 0.0
        for name in ("k", "x0"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * (self.k * self.u)
        return True
