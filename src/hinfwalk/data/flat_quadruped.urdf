<?xml version="1.0"?>
<!-- The flat quadruped of Table 1 (Aldaher & Savin), written by hinfwalk. -->
<robot name="flat-quadruped">
  <link name="world"/>
  <link name="base_x_link"/>
  <link name="base_z_link"/>
  <link name="body">
    <inertial><origin xyz="0 0 0.0" rpy="0 0 0"/><mass value="10.0"/><inertia ixx="1e-09" ixy="0" ixz="0" iyy="0.075" iyz="0" izz="0.075"/></inertial>
  </link>
  <joint name="base_x" type="prismatic">
    <parent link="world"/><child link="base_x_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-10" upper="10" effort="0" velocity="100"/>
  </joint>
  <joint name="base_z" type="prismatic">
    <parent link="base_x_link"/><child link="base_z_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-10" upper="10" effort="0" velocity="100"/>
  </joint>
  <joint name="base_pitch" type="revolute">
    <parent link="base_z_link"/><child link="body"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="0" velocity="100"/>
  </joint>
  <link name="front_thigh">
    <inertial><origin xyz="0 0 -0.15" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.022500000000000003" ixy="0" ixz="0" iyy="0.022500000000000003" iyz="0" izz="1e-09"/></inertial>
  </link>
  <link name="front_shank">
    <inertial><origin xyz="0 0 -0.15" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.022500000000000003" ixy="0" ixz="0" iyy="0.022500000000000003" iyz="0" izz="1e-09"/></inertial>
  </link>
  <link name="front_foot"/>
  <joint name="front_hip" type="revolute">
    <parent link="body"/><child link="front_thigh"/>
    <origin xyz="0.15 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="100" velocity="100"/>
  </joint>
  <joint name="front_knee" type="revolute">
    <parent link="front_thigh"/><child link="front_shank"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="100" velocity="100"/>
  </joint>
  <joint name="front_foot_joint" type="fixed">
    <parent link="front_shank"/><child link="front_foot"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/>
  </joint>
  <link name="rear_thigh">
    <inertial><origin xyz="0 0 -0.15" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.022500000000000003" ixy="0" ixz="0" iyy="0.022500000000000003" iyz="0" izz="1e-09"/></inertial>
  </link>
  <link name="rear_shank">
    <inertial><origin xyz="0 0 -0.15" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.022500000000000003" ixy="0" ixz="0" iyy="0.022500000000000003" iyz="0" izz="1e-09"/></inertial>
  </link>
  <link name="rear_foot"/>
  <joint name="rear_hip" type="revolute">
    <parent link="body"/><child link="rear_thigh"/>
    <origin xyz="-0.15 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="100" velocity="100"/>
  </joint>
  <joint name="rear_knee" type="revolute">
    <parent link="rear_thigh"/><child link="rear_shank"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="100" velocity="100"/>
  </joint>
  <joint name="rear_foot_joint" type="fixed">
    <parent link="rear_shank"/><child link="rear_foot"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/>
  </joint>
</robot>
