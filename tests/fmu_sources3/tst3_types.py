"""Test FMU (FMI 3.0 co-simulation): the types and arrays the master exchanges.

x' = k * u integrated exactly for a held input (x <- x + h * k * u); y = gain * x; the
Float64 array input w[3] feeds the array output a[3] = (w1 + w2, w1 - w2, n x + w3); Int32 n,
Boolean flip and String label are parameters; count (Int32) counts the steps, positive
(Boolean) is x > 0.
"""

import numpy as np
from pythonfmu3 import (
    Boolean,
    Dimension,
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3Slave,
    Fmi3Variability,
    Int32,
    String,
)


class Tst3Types(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "types and arrays (test FMU)"
        self.time = 0.0
        self.k = 1.0
        self.gain = 2.0
        self.n = 3
        self.flip = False
        self.label = "none"
        self.u = 0.0
        self.w = np.zeros(3)
        self.x = 0.0
        self.y = 0.0
        self.a = np.zeros(3)
        self.count = 0
        self.positive = False
        self.register_variable(
            Float64(
                "time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous
            )
        )
        for name in ("k", "gain"):
            self.register_variable(
                Float64(
                    name,
                    causality=Fmi3Causality.parameter,
                    variability=Fmi3Variability.fixed,
                    start=getattr(self, name),
                )
            )
        self.register_variable(
            Int32(
                "n", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed, start=3
            )
        )
        self.register_variable(
            Boolean(
                "flip",
                causality=Fmi3Causality.parameter,
                variability=Fmi3Variability.fixed,
                start=False,
            )
        )
        self.register_variable(
            String(
                "label",
                causality=Fmi3Causality.parameter,
                variability=Fmi3Variability.fixed,
                start="none",
            )
        )
        self.register_variable(Float64("u", causality=Fmi3Causality.input, start=0.0))
        self.register_variable(
            Float64(
                "w",
                causality=Fmi3Causality.input,
                start=np.zeros(3),
                dimensions=[Dimension(start="3")],
            )
        )
        for name in ("x", "y"):
            self.register_variable(
                Float64(name, causality=Fmi3Causality.output, initial=Fmi3Initial.exact, start=0.0)
            )
        self.register_variable(
            Float64(
                "a",
                causality=Fmi3Causality.output,
                initial=Fmi3Initial.exact,
                start=np.zeros(3),
                dimensions=[Dimension(start="3")],
            )
        )
        self.register_variable(
            Int32(
                "count",
                causality=Fmi3Causality.output,
                variability=Fmi3Variability.discrete,
                initial=Fmi3Initial.exact,
                start=0,
            )
        )
        self.register_variable(
            Boolean(
                "positive",
                causality=Fmi3Causality.output,
                variability=Fmi3Variability.discrete,
                initial=Fmi3Initial.exact,
                start=False,
            )
        )

    def register_variable(self, var, **kwargs):
        super().register_variable(var, **kwargs)
        if getattr(var, "dimensions", None):
            # pythonfmu3 0.3.4 sets arrays with np.reshape(v, newshape=...), a keyword that
            # NumPy 2.4 removed (fmi3Set and state restore fail); set them without it
            name = var.local_name
            var.setter = lambda values: setattr(
                self, name, np.reshape(np.asarray(values), getattr(self, name).shape)
            )

    def _outputs(self):
        sign = -1.0 if self.flip else 1.0
        self.y = sign * self.gain * self.x
        self.a = np.array(
            [self.w[0] + self.w[1], self.w[0] - self.w[1], self.n * self.x + self.w[2]]
        )
        self.positive = bool(self.x > 0.0)

    def exit_initialization_mode(self):
        self._outputs()

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.k * self.u
        self.count += 1
        self._outputs()
        return True
