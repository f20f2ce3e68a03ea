<?xml version="1.0"?>
<!-- ISS (mass properties of the original framework) with a handrail, its grasp frame and an
     ArUco marker. Sources and conventions: README.md in this folder. -->
<robot name="iss_handrail">
  <link name="iss">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="193234"/>
      <inertia ixx="10426428" ixy="-1070491" ixz="881715" iyy="34578885" iyz="881715" izz="42551654"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="2.1" length="8.0"/></geometry><material name="white"><color rgba="0.92 0.92 0.92 1"/></material></visual>
    <visual><origin xyz="0 0 0"/><geometry><box size="1.0 30.0 1.0"/></geometry><material name="truss"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0 14.0 0"/><geometry><box size="12.0 1.0 0.05"/></geometry><material name="panel"><color rgba="0.15 0.3 0.7 1"/></material></visual>
    <visual><origin xyz="0 -14.0 0"/><geometry><box size="12.0 1.0 0.05"/></geometry><material name="panel"><color rgba="0.15 0.3 0.7 1"/></material></visual>
    <visual><origin xyz="-0.161 -0.5 2.405" rpy="1.6207963267949 0 0.0707963267948969"/><geometry><cylinder radius="0.0165" length="0.5"/></geometry><material name="rail"><color rgba="0.95 0.85 0.1 1"/></material></visual>
    <visual><origin xyz="-0.178662199646307 -0.250937905596632 2.25874739615883" rpy="0 0 0"/><geometry><cylinder radius="0.012" length="0.317494792317669"/></geometry><material name="rail"><color rgba="0.95 0.85 0.1 1"/></material></visual>
    <visual><origin xyz="-0.143337800353693 -0.749062094403368 2.24625260384117" rpy="0 0 0"/><geometry><cylinder radius="0.012" length="0.29250520768233"/></geometry><material name="rail"><color rgba="0.95 0.85 0.1 1"/></material></visual>
    <visual><origin xyz="0 0 2.1025"/><geometry><box size="0.15 0.15 0.005"/></geometry><material name="marker_white"><color rgba="1 1 1 1"/></material></visual>
    <visual><origin xyz="0 0 2.104"/><geometry><box size="0.10 0.10 0.002"/></geometry><material name="marker_black"><color rgba="0.05 0.05 0.05 1"/></material></visual>
  </link>
  <link name="marker"/>
  <joint name="marker_fixed" type="fixed">
    <parent link="iss"/>
    <child link="marker"/>
    <origin xyz="0 0 2.105" rpy="0 0 0"/>
  </joint>
  <link name="grasp"/>
  <joint name="grasp_fixed" type="fixed">
    <parent link="marker"/>
    <child link="grasp"/>
    <origin xyz="-0.161 -0.5 0.3" rpy="0 0.05 -1.5"/>
  </joint>
</robot>
