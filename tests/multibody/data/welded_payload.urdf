<?xml version="1.0"?>
<!-- free base, one revolute joint, a massive payload welded to the arm by a fixed joint, a
     prismatic joint after it (test values, arbitrary) -->
<robot name="welded_payload">
  <link name="base"><inertial><mass value="20"/><inertia ixx="2" ixy="0.1" ixz="0" iyy="3" iyz="0" izz="4"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.2 0 0"/><mass value="3"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="payload"><inertial><origin xyz="0 0.05 0" rpy="0.2 0.1 0"/><mass value="5"/><inertia ixx="0.3" ixy="0" ixz="0.01" iyy="0.2" iyz="0" izz="0.25"/></inertial></link>
  <link name="slider"><inertial><origin xyz="0.05 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0.5 0 0.3" rpy="0 0.4 0"/><axis xyz="0 0.6 0.8"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="weld" type="fixed"><parent link="arm"/><child link="payload"/><origin xyz="0.4 0 0" rpy="0.3 0 0.2"/></joint>
  <joint name="slide" type="prismatic"><parent link="payload"/><child link="slider"/><origin xyz="0.1 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>
