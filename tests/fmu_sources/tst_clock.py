"""Test FMU without inputs that reports how the master stepped it.

Outputs: t_start (communication point of the last doStep), h_last (its step size),
t_end (t_start + h_last), n_steps (Integer count of doStep calls), odd (Boolean: n_steps odd).
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class TstClock(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.t_start = 0.0
        self.h_last = 0.0
        self.t_end = 0.0
        self.n_steps = 0
        self.odd = False
        out = dict(causality=Fmi2Causality.output, initial=Fmi2Initial.exact)
        for name in ("t_start", "h_last", "t_end"):
            self.register_variable(Real(name, **out))
        self.register_variable(Integer("n_steps", variability=Fmi2Variability.discrete, **out))
        self.register_variable(Boolean("odd", variability=Fmi2Variability.discrete, **out))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        self.t_start = current_time
        self.h_last = step_size
        self.t_end = current_time + step_size
        self.n_steps += 1
        self.odd = self.n_steps % 2 == 1
        return True
