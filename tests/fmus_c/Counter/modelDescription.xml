<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Counter" guid="{0c7e5b2d-2a41-4f0e-8d3b-3c1f00000002}"
    description="Counts its steps, terminates itself at end_time, takes only equal steps (forklift-cosim tests)"
    generationTool="forklift-cosim tests/fmus_c" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Counter" canHandleVariableCommunicationStepSize="false"
      canGetAndSetFMUstate="false" canSerializeFMUstate="false" needsExecutionTool="false"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Time"><Real quantity="Time" unit="s"/></SimpleType>
  </TypeDefinitions>
  <DefaultExperiment startTime="0" stopTime="20" stepSize="0.1"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="end_time" valueReference="0" causality="parameter" variability="fixed" description="the time at which the counter ends the simulation">
      <Real declaredType="Time" start="9" min="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="time" valueReference="1" causality="output" variability="continuous" initial="calculated" description="the end of the last step">
      <Real declaredType="Time"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="step_size" valueReference="2" causality="output" variability="continuous" initial="calculated" description="the last step's size">
      <Real declaredType="Time"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="step_tolerance" valueReference="3" causality="parameter" variability="fixed" description="relative tolerance on equal step sizes (0: to the last bit)">
      <Real start="0" min="0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="count" valueReference="0" causality="output" variability="discrete" initial="calculated" description="steps taken">
      <Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="5"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="3"/>
      <Unknown index="5"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
