<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="tst_stair"
  guid="{5f0c9a52-2b1e-4d0e-9a57-5ea1d1e5a1a9}"
  description="Test FMU in C: asks to terminate at stop_at; Integer, Boolean, Enumeration, String variables"
  generationTool="hand-written (tests/fmu_sources/c_stair)" variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="tst_stair" canHandleVariableCommunicationStepSize="true"
    canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Phase">
      <Enumeration>
        <Item name="running" value="1" description="stepping"/>
        <Item name="finished" value="2" description="asked to terminate"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Mode">
      <Enumeration>
        <Item name="up" value="1"/>
        <Item name="down" value="2"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="stop_at" valueReference="0" causality="parameter" variability="fixed"
      description="time at which the FMU asks to terminate">
      <Real unit="s" start="0.9"/>
    </ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous"
      initial="exact" description="the FMU's time">
      <Real unit="s" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="counter" valueReference="2" causality="output" variability="discrete"
      initial="exact" description="offset + steps taken (minus them when mode = down)">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="odd" valueReference="3" causality="output" variability="discrete"
      initial="exact" description="counter is odd">
      <Boolean start="false"/>
    </ScalarVariable>
    <ScalarVariable name="phase" valueReference="4" causality="output" variability="discrete"
      initial="exact">
      <Enumeration declaredType="Phase" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="label" valueReference="5" causality="output" variability="discrete"
      initial="exact">
      <String start="stair"/>
    </ScalarVariable>
    <ScalarVariable name="offset" valueReference="6" causality="parameter" variability="fixed">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="mode" valueReference="7" causality="parameter" variability="fixed">
      <Enumeration declaredType="Mode" start="1"/>
    </ScalarVariable>
    <ScalarVariable name="may_terminate" valueReference="8" causality="parameter"
      variability="fixed" description="false: never ask to terminate">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="report_terminated" valueReference="9" causality="parameter"
      variability="fixed" description="false: the step is discarded without fmi2Terminated">
      <Boolean start="true"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
