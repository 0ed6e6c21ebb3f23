"""Test FMU for the loop solvers: y = a * f(u) + b + w, direct feedthrough from u and w to y.

``kind`` picks f: 0 -> u (affine), 1 -> cos(u), 2 -> u**2. ``w`` is a second input, so a
source can move the fixed point in time. The output is computed by its getter, so it reflects
the inputs set at the same communication point; ModelStructure declares y depends on u and w.
Built by tests/test_loops.py (with and without canGetAndSetFMUstate), not by helper_fmus.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class LoopFn(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.kind = 0
        self.a = 1.0
        self.b = 0.0
        self.u = 0.0
        self.w = 0.0
        self.register_variable(
            Integer("kind", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        for name in ("a", "b"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        for name in ("u", "w"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        self.register_variable(
            Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact, getter=self._y)
        )

    def _y(self):
        f = (lambda u: u, math.cos, lambda u: u * u)[self.kind]
        return self.a * f(self.u) + self.b + self.w

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        index = {sv.get("name"): str(i + 1) for i, sv in enumerate(root.iter("ScalarVariable"))}
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", f"{index['u']} {index['w']}")
        return root

    def do_step(self, current_time, step_size):
        return True
