<?xml version="1.0" encoding="utf-8"?>
<!-- The Northern Clipper with thruster dynamics: the same system as SystemStructure.ssd, in the Open Simulation
     Platform's format (libcosim). -->
<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">
  <StartTime>0.0</StartTime>
  <BaseStepSize>0.1</BaseStepSize>
  <Algorithm>fixedStep</Algorithm>
  <Simulators>
    <Simulator name="thrusters" source="resources/NorthernClipperThrusters.fmu">
      <InitialValues>
        <InitialValue variable="T_thrust"><Real value="2.0"/></InitialValue>
        <InitialValue variable="f_rate_max"><Real value="50000.0"/></InitialValue>
      </InitialValues>
    </Simulator>
    <Simulator name="hull" source="resources/NorthernClipper.fmu"/>
  </Simulators>
  <Connections>
    <VariableConnection><Variable simulator="thrusters" name="f1"/><Variable simulator="hull" name="f1"/></VariableConnection>
    <VariableConnection><Variable simulator="thrusters" name="f2"/><Variable simulator="hull" name="f2"/></VariableConnection>
    <VariableConnection><Variable simulator="thrusters" name="f3"/><Variable simulator="hull" name="f3"/></VariableConnection>
    <VariableConnection><Variable simulator="thrusters" name="alpha1"/><Variable simulator="hull" name="alpha1"/></VariableConnection>
    <VariableConnection><Variable simulator="thrusters" name="alpha2"/><Variable simulator="hull" name="alpha2"/></VariableConnection>
  </Connections>
</OspSystemStructure>
