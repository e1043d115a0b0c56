<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Numbers" guid="{8a2f4c1e-5b3d-4e6f-9a17-3c1f00000003}"
    description="Real, Integer, Enumeration and Boolean inputs and outputs, no String, and faults on demand (forklift-cosim tests)"
    generationTool="forklift-cosim tests/fmus_c" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Numbers" canHandleVariableCommunicationStepSize="true"
      canGetAndSetFMUstate="false" canSerializeFMUstate="false" needsExecutionTool="false"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Color">
      <Enumeration>
        <Item name="red" value="1"/>
        <Item name="green" value="2"/>
        <Item name="blue" value="3"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="Fault">
      <Enumeration>
        <Item name="none" value="1"/>
        <Item name="error" value="2" description="fmi2DoStep returns fmi2Error"/>
        <Item name="fatal" value="3" description="fmi2DoStep returns fmi2Fatal"/>
        <Item name="discard" value="4" description="fmi2DoStep returns fmi2Discard, not terminated"/>
        <Item name="nan" value="5" description="r_out is NaN"/>
        <Item name="terminate" value="6" description="fmi2DoStep ends the simulation (fmi2Discard, fmi2Terminated)"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.01"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="r_in" valueReference="0" causality="input" variability="continuous" description="Real input">
      <Real unit="m/s" start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="gain" valueReference="1" causality="parameter" variability="tunable" description="Real parameter">
      <Real start="2" min="-10" max="10"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="r_out" valueReference="2" causality="output" variability="continuous" initial="calculated" description="gain * r_in">
      <Real unit="m/s"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="x" valueReference="3" causality="output" variability="continuous" initial="calculated" description="integral of r_in">
      <Real unit="m"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="i_in" valueReference="0" causality="input" variability="discrete" description="Integer input">
      <Integer start="0" min="-1000" max="1000"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="i_out" valueReference="1" causality="output" variability="discrete" initial="calculated" description="2 * i_in">
      <Integer/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="e_in" valueReference="2" causality="input" variability="discrete" description="Enumeration input">
      <Enumeration declaredType="Color" start="1"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="e_out" valueReference="3" causality="output" variability="discrete" initial="calculated" description="the Color after e_in">
      <Enumeration declaredType="Color"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="fault" valueReference="4" causality="input" variability="discrete" description="what fmi2DoStep does">
      <Enumeration declaredType="Fault" start="1"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="integer_sets" valueReference="5" causality="output" variability="discrete" initial="calculated" description="fmi2SetInteger calls in step mode">
      <Integer/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="boolean_sets" valueReference="6" causality="output" variability="discrete" initial="calculated" description="fmi2SetBoolean calls in step mode">
      <Integer/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="b_in" valueReference="0" causality="input" variability="discrete" description="Boolean input">
      <Boolean start="false"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="b_out" valueReference="1" causality="output" variability="discrete" initial="calculated" description="not b_in">
      <Boolean/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="6"/>
      <Unknown index="8"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="13"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="3"/>
      <Unknown index="4"/>
      <Unknown index="6"/>
      <Unknown index="8"/>
      <Unknown index="10"/>
      <Unknown index="11"/>
      <Unknown index="13"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
