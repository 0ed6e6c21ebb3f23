"""Slave class of TstReexport; lives apart from the FMU script on purpose (see tst_reexport)."""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real


class TstReexport(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 1.0
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        self.y = current_time + step_size
        return True
