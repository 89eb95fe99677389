<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="CosimStop" guid="{6d1c8b1e-0c1f-4c47-9a57-1f2b3c4d5e60}"
                     description="Counts steps; asks to end the simulation after t_end" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="CosimStop" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="discrete" initial="exact"
                    description="number of completed steps"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="t" valueReference="1" causality="output" variability="continuous" initial="exact"
                    description="time of the FMU"><Real unit="s" start="0"/></ScalarVariable>
    <ScalarVariable name="t_end" valueReference="2" causality="parameter" variability="fixed" initial="exact"
                    description="the simulation ends at this time"><Real unit="s" start="0.005"/></ScalarVariable>
    <ScalarVariable name="request_end" valueReference="3" causality="parameter" variability="fixed" initial="exact"
                    description="ask to end the simulation (true) or only refuse the step (false)"><Boolean start="true"/></ScalarVariable>
    <ScalarVariable name="warn_until" valueReference="4" causality="parameter" variability="fixed" initial="exact"
                    description="fmi2GetReal and fmi2DoStep return fmi2Warning while the time is before this"><Real unit="s" start="-1"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="5" causality="input" variability="continuous"
                    description="not used; setting it after a discarded step returns fmi2Error"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="reach_end" valueReference="6" causality="parameter" variability="fixed" initial="exact"
                    description="compute up to t_end and end there (true) or refuse the step that passes it (false)"><Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="fail_reset" valueReference="7" causality="parameter" variability="fixed" initial="exact"
                    description="fmi2Reset returns fmi2Error (true)"><Boolean start="false"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
