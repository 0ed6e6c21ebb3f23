"""A trivial pass-through FMU for benchmarking the master: y = u, no state."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial


class BenchPassthrough(Fmi2Slave):
    """y = u (direct feedthrough), nothing else."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(
            Real(
                "u",
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous,
                start=0.0,
                description="input [1]",
            )
        )
        self.register_variable(
            Real(
                "y",
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact,
                start=0.0,
                description="output = input [1]",
            )
        )

    def do_step(self, current_time, step_size):
        self.y = self.u
        return True
