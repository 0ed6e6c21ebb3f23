"""Test FMU: static gain y = k * u with direct feedthrough from u to y (and local two_k = 2 k).

The output is computed by its getter, so it reflects the input set in the same
communication point (direct feedthrough), and ModelStructure declares y depends on u.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class TstGain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.answer = 42
        self.register_variable(
            Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable)
        )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(
            Real(
                "y",
                causality=Fmi2Causality.output,
                initial=Fmi2Initial.exact,
                getter=lambda: self.k * self.u,
            )
        )
        self.register_variable(
            Integer("answer", causality=Fmi2Causality.local, variability=Fmi2Variability.constant)
        )
        # A calculated local (no start value): the master must refuse to set it.
        self.register_variable(
            Real("two_k", causality=Fmi2Causality.local, getter=lambda: 2.0 * self.k)
        )

    def to_xml(self, model_options=None):
        # pythonfmu writes no dependencies (meaning "y depends on everything"); say it exactly.
        root = super().to_xml(model_options or {})
        index = {sv.get("name"): str(i + 1) for i, sv in enumerate(root.iter("ScalarVariable"))}
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", index["u"])
        return root

    def do_step(self, current_time, step_size):
        return True
