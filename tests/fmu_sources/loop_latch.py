"""Test FMU: y = a * u + b with direct feedthrough, and u0 = the input u it had when it left
initialization mode (a state set from an input during initialization, as an FMU that computes
its initial state from its inputs does). Built by tests/test_loops.py.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class LoopLatch(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 1.0
        self.b = 0.0
        self.u = 0.0
        self.u0 = 0.0
        for name in ("a", "b"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(
            Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, getter=self._y)
        )
        self.register_variable(
            Real("u0", causality=Fmi2Causality.output, initial=Fmi2Initial.exact)
        )

    def _y(self):
        return self.a * self.u + self.b

    def exit_initialization_mode(self):
        self.u0 = self.u  # the initial state comes from the input seen in initialization mode

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        names = [sv.get("name") for sv in root.iter("ScalarVariable")]
        index = {name: str(i + 1) for i, name in enumerate(names)}
        for unknown in root.iter("Unknown"):
            owner = names[int(unknown.get("index")) - 1]
            unknown.set("dependencies", index["u"] if owner == "y" else "")
        return root

    def do_step(self, current_time, step_size):
        return True
