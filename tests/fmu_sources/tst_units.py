"""Test FMU with units: pos [m] and len_typed (declaredType Length, m) out; vel [m/s] and
pos_in (declaredType Length) in. pythonfmu cannot declare units, so to_xml adds them."""

from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real


class TstUnits(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.pos = 0.0
        self.len_typed = 0.0
        self.vel = 0.0
        self.pos_in = 0.0
        for name in ("pos", "len_typed"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact)
            )
        for name in ("vel", "pos_in"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        units = Element("UnitDefinitions")
        SubElement(SubElement(units, "Unit", name="m"), "BaseUnit", m="1")
        SubElement(SubElement(units, "Unit", name="m/s"), "BaseUnit", m="1", s="-1")
        types = Element("TypeDefinitions")
        SubElement(SubElement(types, "SimpleType", name="Length"), "Real", unit="m")
        # The schema wants UnitDefinitions and TypeDefinitions right after CoSimulation.
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, types)
        root.insert(position, units)
        for sv in root.iter("ScalarVariable"):
            real = sv.find("Real")
            name = sv.get("name")
            if name == "pos":
                real.set("unit", "m")
            elif name == "vel":
                real.set("unit", "m/s")
            else:
                real.set("declaredType", "Length")
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        return True
