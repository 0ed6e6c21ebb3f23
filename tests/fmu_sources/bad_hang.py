"""Faulty test FMU: do_step never returns from communication point hang_time on.

An endless loop in Python code called from fmi2DoStep: the host cannot interrupt it (SIGINT
does not stop a pythonfmu FMU), only kill it. Output y = end time of the last step. Each step
first sleeps step_sleep seconds of wall time, so that a test can see rows flushed before the
hang. Only ever run through wmr_cosim.engine.isolate (a child process).
"""

import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class BadHang(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.hang_time = 0.5
        self.step_sleep = 0.0
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("hang_time", **par))
        self.register_variable(Real("step_sleep", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        if self.step_sleep > 0.0:
            time.sleep(self.step_sleep)
        if current_time >= self.hang_time - 1e-9:
            while True:
                pass
        self.y = current_time + step_size
        return True
