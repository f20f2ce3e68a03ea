<?xml version="1.0"?>
<!-- ETS-VII chaser: base + 6-DOF arm. Numbers and sources: README.md in this folder.
     Generated once from the tables of README.md; this file is the source of truth. -->
<robot name="ets7">
  <link name="base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2552"/>
      <inertia ixx="6206" ixy="48.16" ixz="78.52" iyy="3541" iyz="-29.22" izz="7087"/>
    </inertial>
    <visual><origin xyz="0 0 -0.35"/><geometry><box size="2.5 2.5 1.7"/></geometry><material name="gold"><color rgba="0.85 0.65 0.13 1"/></material></visual>
    <visual><origin xyz="-0.785 -0.295 0.75"/><geometry><cylinder radius="0.12" length="0.5"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0 3.0 -0.35"/><geometry><box size="1.6 3.5 0.05"/></geometry><material name="panel"><color rgba="0.15 0.3 0.7 1"/></material></visual>
    <visual><origin xyz="0 -3.0 -0.35"/><geometry><box size="1.6 3.5 0.05"/></geometry><material name="panel"><color rgba="0.15 0.3 0.7 1"/></material></visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <mass value="35.01"/>
      <inertia ixx="1.218" ixy="-0.07309" ixz="0.00071" iyy="0.5132" iyz="0.1132" izz="1.692"/>
    </inertial>
    <visual><origin xyz="0 0 0.0875" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.175"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0 0.1375 0.2625" rpy="1.00406710927139 0 3.14159265358979"/><geometry><cylinder radius="0.05" length="0.325960120260132"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="-0.785 -0.295 1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.435 0 0" rpy="0 0 0"/>
      <mass value="22.45"/>
      <inertia ixx="0.102" ixy="0" ixz="-0.00214" iyy="3.651" iyz="0" izz="3.752"/>
    </inertial>
    <visual><origin xyz="0.2175 0 0" rpy="1.5707963267949 0 1.5707963267949"/><geometry><cylinder radius="0.06" length="0.435"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0.6525 0 0" rpy="1.5707963267949 0 1.5707963267949"/><geometry><cylinder radius="0.05" length="0.435"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0.275 0.35" rpy="-1.5707963267949 0 -1.5707963267949"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.315 0 0.275" rpy="0 0 0"/>
      <mass value="21.89"/>
      <inertia ixx="0.4327" ixy="0" ixz="-0.6328" iyy="2.448" iyz="0" izz="2.528"/>
    </inertial>
    <visual><origin xyz="0.1575 0 0.1375" rpy="0.853091186091417 0 1.5707963267949"/><geometry><cylinder radius="0.06" length="0.418150690541101"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0.4725 0 0.275" rpy="1.5707963267949 0 1.5707963267949"/><geometry><cylinder radius="0.05" length="0.315"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.87 0 0" rpy="0 0 1.5707963267949"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 -0.1335" rpy="0 0 0"/>
      <mass value="16.54"/>
      <inertia ixx="0.3878" ixy="0" ixz="0.01675" iyy="0.3963" iyz="0" izz="0.072"/>
    </inertial>
    <visual><origin xyz="0 0 -0.06675" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.06" length="0.1335"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0 0 -0.20025" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.05" length="0.1335"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.63 0 0.275" rpy="0 0 -1.5707963267949"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.1385" rpy="0 0 0"/>
      <mass value="26"/>
      <inertia ixx="0.5727" ixy="0" ixz="-0.2313" iyy="0.641" iyz="0" izz="0.129"/>
    </inertial>
    <visual><origin xyz="0 0 0.06925" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.1385"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0 0 0.20775" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.1385"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 -0.267" rpy="1.5707963267949 1.5707963267949 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.266" rpy="0 0 0"/>
      <mass value="18.49"/>
      <inertia ixx="0.165" ixy="0.000781" ixz="-0.0145" iyy="0.241" iyz="-0.000137" izz="0.259"/>
    </inertial>
    <visual><origin xyz="0 0 0.133" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.266"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0 0 0.399" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.266"/></geometry><material name="grey"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.277" rpy="3.14159265358979 1.5707963267949 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="end_effector"/>
  <joint name="end_effector_fixed" type="fixed">
    <parent link="link6"/>
    <child link="end_effector"/>
    <origin xyz="0 0 0.532" rpy="0 0 0"/>
  </joint>
</robot>
