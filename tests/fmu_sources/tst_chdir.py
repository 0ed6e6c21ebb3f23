"""Test FMU that changes the process's working directory in do_step (issue 18, item 6).

It goes to the folder named by its parameter ``elsewhere`` at its first step. Output y = end
time of the last step.
"""

import os

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String


class TstChdir(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.elsewhere = ""
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(String("elsewhere", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        if self.elsewhere:
            os.chdir(self.elsewhere)
        self.y = current_time + step_size
        return True
