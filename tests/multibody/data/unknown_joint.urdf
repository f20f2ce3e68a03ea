<?xml version="1.0"?>
<robot name="bad_joint">
  <link name="base"><inertial><mass value="10"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="wrist"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="j1" type="hinge"><parent link="base"/><child link="wrist"/><axis xyz="0 0 1"/></joint>
</robot>
