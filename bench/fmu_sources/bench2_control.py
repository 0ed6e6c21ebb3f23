"""Bench FMU (FMI 2.0, pythonfmu): a controller u = k (1 - x0) stepped each step."""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real


class Bench2Control(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 0.0
        self.u = 0.0
        self.register_variable(Real("x0", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")  # u is computed in do_step: no feedthrough
        return root

    def do_step(self, current_time, step_size):
        self.u = 2.0 * (1.0 - self.x0)
        return True
