<?xml version="1.0"?>
<!--
  The two-link Cartesian robot of Section IV of Guarino Lo Bianco and Gerelli,
  "Nonlinear Variable Structure Filter for the Online Trajectory Scaling":
  two orthogonal prismatic joints in a horizontal plane (gravity along -z does
  no work on them). Joint 1 (x) carries link 1 and, through joint 2 (y),
  link 2, so the joint-space inertia is H = diag(m1 + m2, m2) with
  m1 = 23.90 kg and m2 = 3.88 kg. Viscous friction 1.5e-3 and 2.8e-3 N s/m,
  force limits 15 N, velocity limits 0.65 m/s. Position limits are not given
  in the paper; +-1 m contains its ellipse.
  Visual geometry is for replays only: a fixed rail along x, a carriage
  (link 1) with a beam along y, and a slider (link 2) with a tool ball.
-->
<robot name="prismatic_xy">
  <material name="rail"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="carriage"><color rgba="0.20 0.45 0.75 1"/></material>
  <material name="slider"><color rgba="0.90 0.55 0.15 1"/></material>

  <link name="base">
    <visual>
      <origin xyz="0.4 0 -0.05" rpy="0 0 0"/>
      <geometry><box size="2.4 0.12 0.04"/></geometry>
      <material name="rail"/>
    </visual>
  </link>

  <joint name="joint_x" type="prismatic">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="1.0" effort="15.0" velocity="0.65"/>
    <dynamics damping="1.5e-3" friction="0.0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="23.90"/>
      <inertia ixx="0.5" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.5"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.16 2.2 0.04"/></geometry>
      <material name="carriage"/>
    </visual>
  </link>

  <joint name="joint_y" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="1.0" effort="15.0" velocity="0.65"/>
    <dynamics damping="2.8e-3" friction="0.0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.88"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.14 0.14 0.06"/></geometry>
      <material name="slider"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="slider"/>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
