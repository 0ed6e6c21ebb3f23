<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Tst2Oscillator" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f008}"
  description="damped oscillator with an input and a time event (test FMU)" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="tst2_oscillator" canGetAndSetFMUstate="true"/>
  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit><Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit><Unit name="s"><BaseUnit s="1"/></Unit></UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="1" causality="output" variability="continuous" initial="calculated"><Real unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="2" causality="local" variability="continuous" initial="calculated"><Real derivative="1" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="der(v)" valueReference="3" causality="local" variability="continuous" initial="calculated"><Real derivative="2" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="4" causality="input" variability="continuous"><Real start="0" unit="m/s2"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="4"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="6" causality="parameter" variability="fixed" initial="exact"><Real start="0.5"/></ScalarVariable>
    <ScalarVariable name="t_switch" valueReference="7" causality="parameter" variability="fixed" initial="exact"><Real start="0.5" unit="s"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="8" causality="parameter" variability="fixed" initial="exact"><Real start="1" unit="m"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/><Unknown index="2" dependencies=""/></Outputs>
    <Derivatives><Unknown index="3"/><Unknown index="4"/></Derivatives>
    <InitialUnknowns><Unknown index="1"/><Unknown index="2"/><Unknown index="3"/><Unknown index="4"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
