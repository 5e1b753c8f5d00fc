<?xml version="1.0" encoding="utf-8"?>
<!-- The milliAmpere with thruster dynamics, a current step and wind: the same system as SystemStructure.ssd,
     in the Open Simulation Platform's format (libcosim). -->
<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">
  <StartTime>0.0</StartTime>
  <BaseStepSize>0.1</BaseStepSize>
  <Algorithm>fixedStep</Algorithm>
  <Simulators>
    <Simulator name="thrusters" source="resources/MilliAmpereThrusters.fmu">
      <InitialValues>
        <InitialValue variable="T_thrust"><Real value="0.5"/></InitialValue>
        <InitialValue variable="f_rate_max"><Real value="1000.0"/></InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="env" source="resources/Environment.fmu">
      <InitialValues>
        <InitialValue variable="current_step_time"><Real value="60.0"/></InitialValue>
        <InitialValue variable="current_step_speed"><Real value="0.15"/></InitialValue>
        <InitialValue variable="current_step_direction"><Real value="2.356194490192345"/></InitialValue>
        <InitialValue variable="wind_speed"><Real value="3.0"/></InitialValue>
        <InitialValue variable="wind_direction"><Real value="3.141592653589793"/></InitialValue>
        <InitialValue variable="A_Fw"><Real value="4.0"/></InitialValue>
        <InitialValue variable="A_Lw"><Real value="7.5"/></InitialValue>
        <InitialValue variable="L_oa"><Real value="5.0"/></InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="hull" source="resources/MilliAmpere.fmu"/>
  </Simulators>
  <Connections>
    <VariableConnection><Variable simulator="thrusters" name="fx1"/><Variable simulator="hull" name="fx1"/></VariableConnection>
    <VariableConnection><Variable simulator="thrusters" name="fy1"/><Variable simulator="hull" name="fy1"/></VariableConnection>
    <VariableConnection><Variable simulator="thrusters" name="fx2"/><Variable simulator="hull" name="fx2"/></VariableConnection>
    <VariableConnection><Variable simulator="thrusters" name="fy2"/><Variable simulator="hull" name="fy2"/></VariableConnection>
    <VariableConnection><Variable simulator="env" name="current_speed"/><Variable simulator="hull" name="current_speed"/></VariableConnection>
    <VariableConnection><Variable simulator="env" name="current_direction"/><Variable simulator="hull" name="current_direction"/></VariableConnection>
    <VariableConnection><Variable simulator="env" name="X_wind"/><Variable simulator="hull" name="X_ext"/></VariableConnection>
    <VariableConnection><Variable simulator="env" name="Y_wind"/><Variable simulator="hull" name="Y_ext"/></VariableConnection>
    <VariableConnection><Variable simulator="env" name="N_wind"/><Variable simulator="hull" name="N_ext"/></VariableConnection>
    <VariableConnection><Variable simulator="hull" name="psi"/><Variable simulator="env" name="psi"/></VariableConnection>
    <VariableConnection><Variable simulator="hull" name="u"/><Variable simulator="env" name="u"/></VariableConnection>
    <VariableConnection><Variable simulator="hull" name="v"/><Variable simulator="env" name="v"/></VariableConnection>
  </Connections>
</OspSystemStructure>
