<?xml version="1.0" encoding="UTF-8"?>
<!-- Controller contract v2 (docs/interfaces.md). The guid must equal CTRL_GUID in controller.c;
     the value references must equal the enums there. -->
<fmiModelDescription fmiVersion="2.0" modelName="ControllerCTemplate"
    guid="{6d0b7e52-1c4f-4e0a-9f51-3a2c8e7d9b10}"
    description="Proportional powered-extension controller in C (imhydraulics controller template)"
    generationTool="imhydraulics fmu_src/templates/controller_c" version="1.0"
    variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="ControllerCTemplate" canHandleVariableCommunicationStepSize="true"
      canNotUseMemoryManagementFunctions="true"/>
  <UnitDefinitions>
    <Unit name="A"><BaseUnit A="1"/></Unit>
    <Unit name="Pa"><BaseUnit kg="1" m="-1" s="-2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning" description="bad measurement: safe output"/>
    <Category name="logStatusError" description="errors"/>
    <Category name="logParameterError" description="a parameter value refused at fmi2ExitInitializationMode (the imhydraulics master: bad input, exit 2)"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.001"/>
  <!-- ModelStructure refers to the variables by their position (1-based) in this list -->
  <ModelVariables>
    <ScalarVariable name="v_cmd" valueReference="0" causality="input" variability="continuous"
        description="commanded piston velocity (operator joystick), + = extension"><Real unit="m/s" start="0.0"/></ScalarVariable>
    <ScalarVariable name="p_a" valueReference="1" causality="input" variability="continuous"
        description="head chamber pressure (gauge)"><Real unit="Pa" start="0.0"/></ScalarVariable>
    <ScalarVariable name="p_b" valueReference="2" causality="input" variability="continuous"
        description="rod chamber pressure (gauge)"><Real unit="Pa" start="0.0"/></ScalarVariable>
    <ScalarVariable name="p_s" valueReference="3" causality="input" variability="continuous"
        description="supply pressure at the valve block (gauge)"><Real unit="Pa" start="0.0"/></ScalarVariable>
    <ScalarVariable name="p_r" valueReference="4" causality="input" variability="continuous"
        description="return line pressure (gauge)"><Real unit="Pa" start="0.0"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="5" causality="input" variability="continuous"
        description="piston position (0 = retracted)"><Real unit="m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="6" causality="input" variability="continuous"
        description="piston velocity, + = extension"><Real unit="m/s" start="0.0"/></ScalarVariable>
    <ScalarVariable name="i_sa" valueReference="7" causality="output" variability="discrete"
        description="solenoid current of K_sa"><Real unit="A"/></ScalarVariable>
    <ScalarVariable name="i_sb" valueReference="8" causality="output" variability="discrete"
        description="solenoid current of K_sb"><Real unit="A"/></ScalarVariable>
    <ScalarVariable name="i_at" valueReference="9" causality="output" variability="discrete"
        description="solenoid current of K_at"><Real unit="A"/></ScalarVariable>
    <ScalarVariable name="i_bt" valueReference="10" causality="output" variability="discrete"
        description="solenoid current of K_bt"><Real unit="A"/></ScalarVariable>
    <ScalarVariable name="p_s_cmd" valueReference="11" causality="output" variability="discrete"
        description="pump pressure request"><Real unit="Pa"/></ScalarVariable>
    <ScalarVariable name="p_r_cmd" valueReference="12" causality="output" variability="discrete"
        description="return-line pressure request"><Real unit="Pa"/></ScalarVariable>
    <ScalarVariable name="mode" valueReference="0" causality="output" variability="discrete"
        description="0 off, 1 PE, 2 PR"><Integer/></ScalarVariable>
    <ScalarVariable name="fault" valueReference="1" causality="output" variability="discrete"
        description="0 normal, 1 bad measurement: safe output"><Integer/></ScalarVariable>
    <ScalarVariable name="sample_time" valueReference="13" causality="parameter" variability="fixed"
        description="controller sample period"><Real unit="s" start="0.01"/></ScalarVariable>
    <ScalarVariable name="v_full" valueReference="14" causality="parameter" variability="fixed"
        description="commanded velocity at full valve current"><Real unit="m/s" start="0.5"/></ScalarVariable>
    <ScalarVariable name="p_supply" valueReference="15" causality="parameter" variability="fixed"
        description="pump pressure request while moving"><Real unit="Pa" start="10000000.0"/></ScalarVariable>
    <ScalarVariable name="p_return" valueReference="16" causality="parameter" variability="fixed"
        description="return-line pressure request (the return check's cracking pressure)"><Real unit="Pa" start="700000.0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="8"/><Unknown index="9"/><Unknown index="10"/><Unknown index="11"/>
      <Unknown index="12"/><Unknown index="13"/><Unknown index="14"/><Unknown index="15"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="8"/><Unknown index="9"/><Unknown index="10"/><Unknown index="11"/>
      <Unknown index="12"/><Unknown index="13"/><Unknown index="14"/><Unknown index="15"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
