<?xml version="1.0"?>
<!-- Samsung FARA-AT2 with joints 4-6 locked: the 3-DOF arm of Le & Kang 2020, Table 1.
     Zero configuration: the arm stretched along world +x; gravity along -z.
     Frames and inertias as resolved in MODEL.md ("The robot"): every COM inside its link,
     principal inertias about the COM with axes parallel to the link frame.
     Effort limits are the DAC full scale (MODEL.md): 1500, 1500, 800 N·m. -->
<robot name="fara_at2_3dof">
  <link name="base">
    <!-- Visuals only (drawn by Foxglove's 3D panel; ftc's dynamics read the inertials alone):
         shapes sized from the link lengths of MODEL.md ("The robot"). -->
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.14" length="0.06"/></geometry>
      <material name="plinth"><color rgba="0.25 0.25 0.28 1"/></material>
    </visual>
  </link>

  <link name="link1">
    <visual>
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.15"/></geometry>
      <material name="column"><color rgba="0.85 0.85 0.88 1"/></material>
    </visual>
    <inertial>
      <origin xyz="-0.0983 -2.9e-8 0.0646" rpy="0 0 0"/>
      <mass value="56.5"/>
      <inertia ixx="0.39" ixy="0" ixz="0" iyy="0.59" iyz="0" izz="0.56"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" effort="1500" velocity="3.0"/>
  </joint>

  <link name="link2">
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.075" length="0.16"/></geometry>
      <material name="joint"><color rgba="0.15 0.35 0.7 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.1275 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.05" length="0.255"/></geometry>
      <material name="upper-arm"><color rgba="0.85 0.85 0.88 1"/></material>
    </visual>
    <inertial>
      <origin xyz="0.0981 -1.0e-6 0.0055" rpy="0 0 0"/>
      <mass value="35.6"/>
      <inertia ixx="0.39" ixy="0" ixz="0" iyy="0.44" iyz="0" izz="0.76"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" effort="1500" velocity="3.0"/>
  </joint>

  <link name="link3">
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
      <material name="joint"><color rgba="0.15 0.35 0.7 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.205 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.04" length="0.41"/></geometry>
      <material name="forearm"><color rgba="0.85 0.85 0.88 1"/></material>
    </visual>
    <inertial>
      <origin xyz="0.0546 -1.0e-5 0.0805" rpy="0 0 0"/>
      <mass value="58.9"/>
      <inertia ixx="0.22" ixy="0" ixz="0" iyy="1.2" iyz="0" izz="1.2"/>
    </inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.255 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6180" upper="2.6180" effort="800" velocity="3.0"/>
  </joint>

  <link name="tool">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
      <material name="tool"><color rgba="0.9 0.45 0.1 1"/></material>
    </visual>
  </link>
  <joint name="tool" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0.41 0 0" rpy="0 0 0"/>
  </joint>
</robot>
