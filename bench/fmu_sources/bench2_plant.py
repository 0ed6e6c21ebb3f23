"""Bench FMU (FMI 2.0, pythonfmu): x' = u integrated per step, outputs x and 5 more states."""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real

N = 6


class Bench2Plant(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.s = [0.0] * N
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        for i in range(N):
            self.register_variable(
                Real(f"x{i}", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                     getter=lambda i=i: self.s[i])
            )  # fmt: skip

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")  # the states do not depend on u at a point
        return root

    def do_step(self, current_time, step_size):
        for i in range(N):
            self.s[i] += step_size * (self.u - 0.1 * i * self.s[i])
        return True
