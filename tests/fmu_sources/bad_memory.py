"""Faulty test FMU: allocates ``alloc_mib`` MiB in each do_step (issue 18, item 7).

Run through wmr_cosim.engine.isolate with a memory limit, the allocation fails (MemoryError,
which pythonfmu reports as fmi2Fatal) instead of taking the machine's memory.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class BadMemory(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.alloc_mib = 0.0
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("alloc_mib", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        block = bytearray(int(self.alloc_mib * 2**20))
        self.y = float(len(block))
        return True
