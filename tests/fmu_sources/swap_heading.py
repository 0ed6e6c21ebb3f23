"""Substitute for PathController (tests/test_swap.py): a proportional heading controller.

Same port names and units as PathController (inputs x, y, theta, v; outputs alpha_ref, v_ref),
another law: steer towards the heading -k_y (y - line_y) that leads back to the line y = line_y,

    alpha_ref = clip(k_theta * (-k_y * (y - line_y) - theta), +-alpha_max),   v_ref = v_cruise.

With the defaults and v = 0.167 m/s, l = 0.16 m the small-angle loop is
y'' + (k_theta v / l) y' + (k_theta k_y v^2 / l) y = 0: damping ratio 0.88, settles in ~10 s.
alpha_ref has direct feedthrough from y and theta; ModelStructure says so, and the units are
declared (pythonfmu cannot, so to_xml adds them). The class is defined in this script (see
the pythonfmu refcount note in wmr_cosim.engine.master.guard_pythonfmu_module).
"""

from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real

UNITS = {
    "1": {},
    "m": {"m": "1"},
    "rad": {"rad": "1"},
    "m/s": {"m": "1", "s": "-1"},
    "rad/m": {"rad": "1", "m": "-1"},
}
INPUTS = (("x", "m"), ("y", "m"), ("theta", "rad"), ("v", "m/s"))
OUTPUTS = (("alpha_ref", "rad", ("y", "theta")), ("v_ref", "m/s", ()))
PARAMETERS = (
    ("k_y", "rad/m", 2.0),
    ("k_theta", "1", 1.0),
    ("v_cruise", "m/s", 0.167),
    ("alpha_max", "rad", 0.5),
    ("line_y", "m", 0.0),
)


class SwapHeading(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, _unit in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name, _unit, start in PARAMETERS:
            setattr(self, name, start)
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        for name, _unit, _deps in OUTPUTS:
            self.register_variable(
                Real(
                    name,
                    causality=Fmi2Causality.output,
                    initial=Fmi2Initial.exact,
                    getter=lambda name=name: self._output(name),
                )
            )

    def _output(self, name):
        if name == "v_ref":
            return self.v_cruise
        command = self.k_theta * (-self.k_y * (self.y - self.line_y) - self.theta)
        return max(-self.alpha_max, min(self.alpha_max, command))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        units = Element("UnitDefinitions")
        for unit, base in UNITS.items():
            SubElement(SubElement(units, "Unit", name=unit), "BaseUnit", **base)
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        declared = {n: u for n, u in INPUTS}
        declared.update({n: u for n, u, _ in OUTPUTS})
        declared.update({n: u for n, u, _ in PARAMETERS})
        index = {}
        for i, sv in enumerate(root.iter("ScalarVariable"), start=1):
            index[sv.get("name")] = i
            sv.find("Real").set("unit", declared[sv.get("name")])
            if sv.get("causality") == "input":
                sv.attrib.pop("initial", None)
        deps = {n: d for n, _, d in OUTPUTS}
        names = {i: n for n, i in index.items()}
        for unknown in root.find("ModelStructure/Outputs"):
            name = names[int(unknown.get("index"))]
            unknown.set("dependencies", " ".join(str(index[d]) for d in deps[name]))
        return root

    def do_step(self, current_time, step_size):
        return True  # a static law: nothing to integrate
