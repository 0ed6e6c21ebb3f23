"""Faulty test FMU: tries to run code in the process that isolates it (issue 18, item 7).

An isolated run's child writes its outcome to the file named by its second argument. This FMU,
running in that child, writes there instead a pickle that creates the file ``marker`` when it
is unpickled, then ends the child with ``os._exit(0)``. A parent that unpickled the outcome
would run that code. Only ever run through wmr_cosim.engine.isolate.
"""

import os
import pickle
import sys

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String


class _CreatesTheMarker:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (open, (self.path, "w"))  # what unpickling calls


class BadOutcome(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.marker = ""
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(String("marker", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        with open(sys.argv[2], "wb") as fh:
            fh.write(pickle.dumps(_CreatesTheMarker(self.marker)))
        os._exit(0)
