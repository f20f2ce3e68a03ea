<?xml version="1.0"?>
<!-- small free-floating two-link arm for integrator tests (numbers are arbitrary test values) -->
<robot name="two_link_arm">
  <link name="base"><inertial><origin xyz="0.01 -0.02 0.03"/><mass value="10"/><inertia ixx="0.8" ixy="0.01" ixz="-0.02" iyy="0.6" iyz="0.03" izz="0.5"/></inertial></link>
  <link name="upper"><inertial><origin xyz="0.25 0 0"/><mass value="2"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial></link>
  <link name="lower"><inertial><origin xyz="0.2 0.01 0"/><mass value="1.5"/><inertia ixx="0.008" ixy="0.001" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0.3 0 0.2" rpy="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="3"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/><origin xyz="0.5 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="3"/></joint>
  <joint name="tip_fixed" type="fixed"><parent link="lower"/><child link="tip"/><origin xyz="0.4 0 0"/></joint>
</robot>
