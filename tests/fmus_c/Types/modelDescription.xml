<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Types" guid="{6d1c3e0a-6f2b-4c55-9a57-3c1f00000001}"
    description="One input, parameter and output of every FMI 2.0 type, and faults on demand (forklift-cosim tests)"
    generationTool="forklift-cosim tests/fmus_c" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Types" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUstate="false" canSerializeFMUstate="false" needsExecutionTool="false"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Position"><Real quantity="Length" unit="m"/></SimpleType>
    <SimpleType name="Velocity"><Real quantity="Velocity" unit="m/s"/></SimpleType>
    <SimpleType name="Color">
      <Enumeration>
        <Item name="red" value="1"/>
        <Item name="green" value="2"/>
        <Item name="blue" value="3"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Mode">
      <Enumeration>
        <Item name="pass" value="1" description="e_out = e_in"/>
        <Item name="rotate" value="2" description="e_out = the Color after e_in"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Fault">
      <Enumeration>
        <Item name="none" value="1"/>
        <Item name="error" value="2" description="fmi2DoStep returns fmi2Error"/>
        <Item name="fatal" value="3" description="fmi2DoStep returns fmi2Fatal"/>
        <Item name="discard" value="4" description="fmi2DoStep returns fmi2Discard, not terminated"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="r_in" valueReference="0" causality="input" variability="continuous" description="Real input">
      <Real declaredType="Velocity" start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="gain" valueReference="1" causality="parameter" variability="tunable" description="Real parameter">
      <Real start="2" min="-10" max="10"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="x" valueReference="2" causality="output" variability="continuous" initial="calculated" description="integral of gain * r_in">
      <Real declaredType="Position"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="r_out" valueReference="3" causality="output" variability="continuous" initial="calculated" description="gain * r_in">
      <Real declaredType="Velocity"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="i_in" valueReference="0" causality="input" variability="discrete" description="Integer input">
      <Integer start="0" min="-1000" max="1000"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="offset" valueReference="1" causality="parameter" variability="fixed" description="Integer parameter">
      <Integer start="1"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="i_out" valueReference="2" causality="output" variability="discrete" initial="calculated" description="i_in + offset">
      <Integer/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="steps" valueReference="3" causality="output" variability="discrete" initial="calculated" description="steps taken">
      <Integer/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="e_in" valueReference="4" causality="input" variability="discrete" description="Enumeration input">
      <Enumeration declaredType="Color" start="1"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="mode" valueReference="5" causality="parameter" variability="fixed" description="Enumeration parameter">
      <Enumeration declaredType="Mode" start="1"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="e_out" valueReference="6" causality="output" variability="discrete" initial="calculated" description="e_in, or the Color after it">
      <Enumeration declaredType="Color"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="fault" valueReference="7" causality="input" variability="discrete" description="the status fmi2DoStep returns">
      <Enumeration declaredType="Fault" start="1"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="b_in" valueReference="0" causality="input" variability="discrete" description="Boolean input">
      <Boolean start="false"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="invert" valueReference="1" causality="parameter" variability="fixed" description="Boolean parameter">
      <Boolean start="false"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="b_out" valueReference="2" causality="output" variability="discrete" initial="calculated" description="b_in XOR invert">
      <Boolean/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="s_in" valueReference="0" causality="input" variability="discrete" description="String input">
      <String start=""/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="prefix" valueReference="1" causality="parameter" variability="fixed" description="String parameter">
      <String start="id:"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="s_out" valueReference="2" causality="output" variability="discrete" initial="calculated" description="prefix + s_in">
      <String/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="11"/>
      <Unknown index="15"/>
      <Unknown index="18"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="11"/>
      <Unknown index="15"/>
      <Unknown index="18"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
