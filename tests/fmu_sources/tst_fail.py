"""Test FMU that misbehaves on purpose at communication point fail_time.

mode 0: do_step raises (pythonfmu returns fmi2Fatal); 1: do_step returns False (fmi2Discard);
2: exit_initialization_mode raises; 3: do_step logs a warning and goes on;
4: output y becomes NaN. Output y = end time of the last step (or NaN in mode 4).
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status


class TstFail(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_time = 0.5
        self.mode = 0
        self.label = "fail"
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("fail_time", **par))
        self.register_variable(Integer("mode", **par))
        self.register_variable(String("label", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def exit_initialization_mode(self):
        if self.mode == 2:
            raise RuntimeError(f"{self.label}: refusing to initialize")

    def do_step(self, current_time, step_size):
        # Compare with a tolerance: the master's grid times are t0 + n*h, not exact decimals.
        due = current_time >= self.fail_time - 1e-9
        if due and self.mode == 0:
            raise RuntimeError(f"{self.label}: boom at t={current_time}")
        if due and self.mode == 1:
            return False
        if due and self.mode == 3:
            self.log(f"{self.label}: careful at t={current_time}", status=Fmi2Status.warning)
        self.y = math.nan if due and self.mode == 4 else current_time + step_size
        return True
