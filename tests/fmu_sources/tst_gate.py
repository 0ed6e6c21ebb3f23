"""Test FMU that lets a test decide when a run goes on (issue 18, item 8: no sleeps as sync).

At the communication point gate_time, if ``gate`` names a FIFO, do_step writes its process id
to the FIFO ``gate + ".ready"`` (opening it blocks until the test reads: the run is under way
and mid-run), then reads ``gate`` (blocks until the test opens it for writing and closes it).
Output y = end time of the last step.
"""

import os

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String


class TstGate(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gate = ""
        self.gate_time = 0.5
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(String("gate", **par))
        self.register_variable(Real("gate_time", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        if self.gate and abs(current_time - self.gate_time) < 1e-9:
            with open(self.gate + ".ready", "w") as fh:
                fh.write(str(os.getpid()))
            with open(self.gate) as fh:
                fh.read()
        self.y = current_time + step_size
        return True
