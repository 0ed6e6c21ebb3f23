<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Tst3Typed" instantiationToken="{5b0d2c1e-7a44-4e0e-9d8e-3f1a8c2b6e01}"
  description="FMI 3.0 numeric types (test FMU)">
  <CoSimulation modelIdentifier="tst3_typed" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="1" causality="input" start="0"/>
    <Float32 name="f" valueReference="2" causality="input" start="0"/>
    <Int8 name="i8" valueReference="3" causality="input" variability="discrete" start="0"/>
    <UInt16 name="w" valueReference="4" causality="input" variability="discrete" start="0"/>
    <Boolean name="b" valueReference="5" causality="input" variability="discrete" start="false"/>
    <Float64 name="x" valueReference="6" causality="output" initial="exact" start="0"/>
    <Float32 name="f2" valueReference="7" causality="output"/>
    <Int8 name="i8p" valueReference="8" causality="output" variability="discrete"/>
    <UInt16 name="w2" valueReference="9" causality="output" variability="discrete"/>
    <Int64 name="steps" valueReference="10" causality="output" variability="discrete" initial="exact" start="0"/>
    <Boolean name="nb" valueReference="11" causality="output" variability="discrete"/>
    <Float64 name="k" valueReference="12" causality="parameter" variability="fixed" start="1"/>
    <Float64 name="t_end" valueReference="13" causality="parameter" variability="fixed" start="1e300"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="6" dependencies=""/>
    <Output valueReference="7" dependencies="2"/>
    <Output valueReference="8" dependencies="3"/>
    <Output valueReference="9" dependencies="4"/>
    <Output valueReference="10" dependencies=""/>
    <Output valueReference="11" dependencies="5"/>
    <InitialUnknown valueReference="7" dependencies="2"/>
    <InitialUnknown valueReference="8" dependencies="3"/>
    <InitialUnknown valueReference="9" dependencies="4"/>
    <InitialUnknown valueReference="11" dependencies="5"/>
  </ModelStructure>
</fmiModelDescription>
