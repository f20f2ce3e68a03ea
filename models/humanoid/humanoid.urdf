<?xml version="1.0"?>
<!-- Free-floating humanoid: 93 kg torso and two 7-DOF arms (paper Table 3).
     Layout and sources: README.md in this folder. This file is the source of truth. -->
<robot name="humanoid">
  <link name="torso">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="93"/>
      <inertia ixx="18.6" ixy="-0.008" ixz="-0.027" iyy="15.4" iyz="0.058" izz="4.1"/>
    </inertial>
    <visual><origin xyz="0 0 0"/><geometry><box size="0.25 0.36 0.843"/></geometry><material name="white"><color rgba="0.92 0.92 0.92 1"/></material></visual>
    <visual><origin xyz="0 0 0.5215"/><geometry><sphere radius="0.1"/></geometry><material name="white"><color rgba="0.92 0.92 0.92 1"/></material></visual>
    <visual><origin xyz="0.095 0 0.5215" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.025" length="0.03"/></geometry><material name="dark"><color rgba="0.25 0.25 0.28 1"/></material></visual>
  </link>
  <link name="left_arm_link1">
    <inertial>
      <origin xyz="0 0 -0.14" rpy="0 0 0"/>
      <mass value="2.741"/>
      <inertia ixx="0.0124" ixy="3.6e-05" ixz="7.1e-05" iyy="0.0042" iyz="-0.0002" izz="0.0136"/>
    </inertial>
    <visual><origin xyz="0 0 -0.14" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.045" length="0.28"/></geometry><material name="arm"><color rgba="0.95 0.5 0.1 1"/></material></visual>
  </link>
  <joint name="left_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="left_arm_link1"/>
    <origin xyz="0 0.2 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="left_arm_link2">
    <inertial>
      <origin xyz="0 0 -0.072" rpy="0 0 0"/>
      <mass value="2.425"/>
      <inertia ixx="0.013" ixy="1.2e-05" ixz="-0.0032" iyy="0.0138" iyz="-0.0001" izz="0.0049"/>
    </inertial>
    <visual><origin xyz="0 0 -0.072" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.045" length="0.144"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="left_shoulder_roll" type="revolute">
    <parent link="left_arm_link1"/>
    <child link="left_arm_link2"/>
    <origin xyz="0 0 -0.28" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="left_arm_link3">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.209"/>
      <inertia ixx="0.007" ixy="-0.0001" ixz="0.0007" iyy="0.0069" iyz="0.0004" izz="0.0039"/>
    </inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.054"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="left_shoulder_yaw" type="revolute">
    <parent link="left_arm_link2"/>
    <child link="left_arm_link3"/>
    <origin xyz="0 0 -0.144" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="left_arm_link4">
    <inertial>
      <origin xyz="0 0 -0.137" rpy="0 0 0"/>
      <mass value="0.877"/>
      <inertia ixx="0.0025" ixy="0.0001" ixz="-0.0003" iyy="0.0027" iyz="0.0004" izz="0.0012"/>
    </inertial>
    <visual><origin xyz="0 0 -0.137" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.04" length="0.274"/></geometry><material name="arm"><color rgba="0.95 0.5 0.1 1"/></material></visual>
  </link>
  <joint name="left_elbow" type="revolute">
    <parent link="left_arm_link3"/>
    <child link="left_arm_link4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="left_arm_link5">
    <inertial>
      <origin xyz="0 0 -0.1325" rpy="0 0 0"/>
      <mass value="1.878"/>
      <inertia ixx="0.0035" ixy="1.3e-05" ixz="1.03e-05" iyy="0.0044" iyz="-9.7e-05" izz="0.0023"/>
    </inertial>
    <visual><origin xyz="0 0 -0.1325" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.04" length="0.265"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="left_wrist_yaw" type="revolute">
    <parent link="left_arm_link4"/>
    <child link="left_arm_link5"/>
    <origin xyz="0 0 -0.274" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="left_arm_link6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.409"/>
      <inertia ixx="0.0001" ixy="-8.9e-08" ixz="-4.4e-08" iyy="0.00014" iyz="4.2e-07" izz="0.00015"/>
    </inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.048"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="left_wrist_pitch" type="revolute">
    <parent link="left_arm_link5"/>
    <child link="left_arm_link6"/>
    <origin xyz="0 0 -0.265" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="left_arm_link7">
    <inertial>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <mass value="0.308"/>
      <inertia ixx="0.0003" ixy="-1.6e-06" ixz="1.7e-06" iyy="0.0002" iyz="-1.2e-05" izz="0.00017"/>
    </inertial>
    <visual><origin xyz="0 0 -0.05"/><geometry><box size="0.03 0.08 0.1"/></geometry><material name="dark"><color rgba="0.25 0.25 0.28 1"/></material></visual>
  </link>
  <joint name="left_wrist_roll" type="revolute">
    <parent link="left_arm_link6"/>
    <child link="left_arm_link7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="left_grasp"/>
  <joint name="left_grasp_fixed" type="fixed">
    <parent link="left_arm_link7"/>
    <child link="left_grasp"/>
    <origin xyz="0 0 -0.08" rpy="3.14159265358979 0 0"/>
  </joint>
  <link name="right_arm_link1">
    <inertial>
      <origin xyz="0 0 -0.14" rpy="0 0 0"/>
      <mass value="2.741"/>
      <inertia ixx="0.0124" ixy="-3.6e-05" ixz="7.1e-05" iyy="0.0042" iyz="0.0002" izz="0.0136"/>
    </inertial>
    <visual><origin xyz="0 0 -0.14" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.045" length="0.28"/></geometry><material name="arm"><color rgba="0.95 0.5 0.1 1"/></material></visual>
  </link>
  <joint name="right_shoulder_pitch" type="revolute">
    <parent link="torso"/>
    <child link="right_arm_link1"/>
    <origin xyz="0 -0.2 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="right_arm_link2">
    <inertial>
      <origin xyz="0 0 -0.072" rpy="0 0 0"/>
      <mass value="2.425"/>
      <inertia ixx="0.013" ixy="-1.2e-05" ixz="-0.0032" iyy="0.0138" iyz="0.0001" izz="0.0049"/>
    </inertial>
    <visual><origin xyz="0 0 -0.072" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.045" length="0.144"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="right_shoulder_roll" type="revolute">
    <parent link="right_arm_link1"/>
    <child link="right_arm_link2"/>
    <origin xyz="0 0 -0.28" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="right_arm_link3">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.209"/>
      <inertia ixx="0.007" ixy="0.0001" ixz="0.0007" iyy="0.0069" iyz="-0.0004" izz="0.0039"/>
    </inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.054"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="right_shoulder_yaw" type="revolute">
    <parent link="right_arm_link2"/>
    <child link="right_arm_link3"/>
    <origin xyz="0 0 -0.144" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="right_arm_link4">
    <inertial>
      <origin xyz="0 0 -0.137" rpy="0 0 0"/>
      <mass value="0.877"/>
      <inertia ixx="0.0025" ixy="-0.0001" ixz="-0.0003" iyy="0.0027" iyz="-0.0004" izz="0.0012"/>
    </inertial>
    <visual><origin xyz="0 0 -0.137" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.04" length="0.274"/></geometry><material name="arm"><color rgba="0.95 0.5 0.1 1"/></material></visual>
  </link>
  <joint name="right_elbow" type="revolute">
    <parent link="right_arm_link3"/>
    <child link="right_arm_link4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="right_arm_link5">
    <inertial>
      <origin xyz="0 0 -0.1325" rpy="0 0 0"/>
      <mass value="1.878"/>
      <inertia ixx="0.0035" ixy="-1.3e-05" ixz="1.03e-05" iyy="0.0044" iyz="9.7e-05" izz="0.0023"/>
    </inertial>
    <visual><origin xyz="0 0 -0.1325" rpy="3.14159265358979 0 0"/><geometry><cylinder radius="0.04" length="0.265"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="right_wrist_yaw" type="revolute">
    <parent link="right_arm_link4"/>
    <child link="right_arm_link5"/>
    <origin xyz="0 0 -0.274" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="right_arm_link6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.409"/>
      <inertia ixx="0.0001" ixy="8.9e-08" ixz="-4.4e-08" iyy="0.00014" iyz="-4.2e-07" izz="0.00015"/>
    </inertial>
    <visual><origin xyz="0 0 0"/><geometry><sphere radius="0.048"/></geometry><material name="arm"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="right_wrist_pitch" type="revolute">
    <parent link="right_arm_link5"/>
    <child link="right_arm_link6"/>
    <origin xyz="0 0 -0.265" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="right_arm_link7">
    <inertial>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <mass value="0.308"/>
      <inertia ixx="0.0003" ixy="1.6e-06" ixz="1.7e-06" iyy="0.0002" iyz="1.2e-05" izz="0.00017"/>
    </inertial>
    <visual><origin xyz="0 0 -0.05"/><geometry><box size="0.03 0.08 0.1"/></geometry><material name="dark"><color rgba="0.25 0.25 0.28 1"/></material></visual>
  </link>
  <joint name="right_wrist_roll" type="revolute">
    <parent link="right_arm_link6"/>
    <child link="right_arm_link7"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="100" velocity="1"/>
  </joint>
  <link name="right_grasp"/>
  <joint name="right_grasp_fixed" type="fixed">
    <parent link="right_arm_link7"/>
    <child link="right_grasp"/>
    <origin xyz="0 0 -0.08" rpy="3.14159265358979 0 0"/>
  </joint>
  <link name="head_camera"/>
  <joint name="head_camera_fixed" type="fixed">
    <parent link="torso"/>
    <child link="head_camera"/>
    <origin xyz="0.11 0 0.5215" rpy="-2.09439510239319 0 -1.5707963267949"/>
  </joint>
</robot>
