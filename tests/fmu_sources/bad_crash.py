"""Faulty test FMU: takes the whole process down at communication point crash_time.

mode 0: ``os._exit(3)`` (no cleanup, no exception: the process just ends with status 3);
mode 1: a segmentation fault (reads address 0 with ctypes.string_at);
mode 2: ``os.abort()`` (SIGABRT).
Output y = end time of the last step. Each step first sleeps step_sleep seconds of wall time,
so that a test can see rows flushed before the crash. Only ever run through
wmr_cosim.engine.isolate (a child process).
"""

import ctypes
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class BadCrash(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.crash_time = 0.5
        self.step_sleep = 0.0
        self.mode = 0
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("crash_time", **par))
        self.register_variable(Real("step_sleep", **par))
        self.register_variable(Integer("mode", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        if self.step_sleep > 0.0:
            time.sleep(self.step_sleep)
        if current_time >= self.crash_time - 1e-9:
            if self.mode == 0:
                os._exit(3)
            elif self.mode == 1:
                ctypes.string_at(0)
            else:
                os.abort()
        self.y = current_time + step_size
        return True
