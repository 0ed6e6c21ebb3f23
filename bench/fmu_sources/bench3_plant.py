"""Bench FMU (FMI 3.0, pythonfmu3): the same model as bench2_plant.py."""

from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability

N = 6


class Bench3Plant(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.u = 0.0
        self.s = [0.0] * N
        self.register_variable(
            Float64("time", causality=Fmi3Causality.independent,
                    variability=Fmi3Variability.continuous)
        )  # fmt: skip
        self.register_variable(Float64("u", causality=Fmi3Causality.input, start=0.0))
        for i in range(N):
            self.register_variable(
                Float64(f"x{i}", causality=Fmi3Causality.output, initial=Fmi3Initial.exact,
                        start=0.0, getter=lambda i=i: self.s[i])
            )  # fmt: skip

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for output in root.iter("Output"):
            output.set("dependencies", "")  # computed in do_step: no direct feedthrough
        return root

    def do_step(self, current_time, step_size):
        for i in range(N):
            self.s[i] += step_size * (self.u - 0.1 * i * self.s[i])
        return True
