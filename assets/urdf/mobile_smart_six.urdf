<?xml version="1.0"?>
<!--
  Mobile Comau Smart SiX (6-1.4) on a holonomic x/y platform, for comanip.

  Kinematics: the catalogue figures of the Smart SiX 6-1.4 (a1 = 0.150, d1 = 0.450,
  a2 = 0.590, a3 = 0.130, d4 = 0.647, flange d6 = 0.095 m), mounted 0.30 m above the
  platform's floor frame. Zero configuration: upper arm vertical, J3 = 0 folds the forearm
  along the upper arm (the Comau convention: J3 = -90 deg puts the forearm horizontal).
  Joint ranges and speeds are the catalogue's; efforts are plausible motor/gear figures.
  The platform's speed limit (3 m/s) is chosen so that the paper's circle (r = 1.5 m,
  T = 3.8 s: 2.48 m/s) is feasible for the bases.

  Inertias are NOT manufacturer data: each link is a plausible solid (box or cylinder)
  with a mass chosen so the arm weighs about 157.5 kg (catalogue: about 160 kg);
  the platform (200 kg) and carriage (50 kg) likewise. Comments give the solid used.
  Frames: every link frame sits on its joint axis; the tool frame `grasp` is the grasp
  point, 0.10 m ahead of the flange, x pointing out of the flange, z up at the
  configuration used for grasping.
-->
<robot name="mobile_smart_six">
  <link name="world"/>

  <!-- carriage: the virtual link between the holonomic base's x and y joints (negligible
       mass, no visual); the base's mass and inertia sit on the platform, which moves in x
       and y, so the base has the same inertia along both -->
  <joint name="base_x" type="prismatic">
    <parent link="world"/><child link="carriage"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-10" upper="10" effort="3000" velocity="3.0"/>
  </joint>
  <link name="carriage">
    <inertial><origin xyz="0 0 0"/><mass value="0.001"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>

  <!-- platform: box 0.8 x 0.8 x 0.2 m, 250 kg (the whole base) -->
  <joint name="base_y" type="prismatic">
    <parent link="carriage"/><child link="platform"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-10" upper="10" effort="3000" velocity="3.0"/>
  </joint>
  <link name="platform">
    <inertial><origin xyz="0 0 0.2"/><mass value="250"/>
      <inertia ixx="14.167" ixy="0" ixz="0" iyy="14.167" iyz="0" izz="26.667"/></inertial>
    <visual><origin xyz="0 0 0.2"/><geometry><box size="0.8 0.8 0.2"/></geometry></visual>
  </link>

  <!-- arm base (fixed part of the Smart SiX): cylinder r 0.2 h 0.2 m, 40 kg -->
  <joint name="arm_mount" type="fixed">
    <parent link="platform"/><child link="arm_base"/>
    <origin xyz="0 0 0.30" rpy="0 0 0"/>
  </joint>
  <link name="arm_base">
    <inertial><origin xyz="0 0 0.1"/><mass value="40"/>
      <inertia ixx="0.533" ixy="0" ixz="0" iyy="0.533" iyz="0" izz="0.8"/></inertial>
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.2" length="0.2"/></geometry></visual>
  </link>

  <!-- J1, turret: box 0.4 x 0.35 x 0.4 m, 45 kg -->
  <joint name="j1" type="revolute">
    <parent link="arm_base"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="1500" velocity="2.443"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0.05 0 0.25"/><mass value="45"/>
      <inertia ixx="1.059" ixy="0" ixz="0" iyy="1.2" iyz="0" izz="1.059"/></inertial>
    <visual><origin xyz="0.05 0 0.25"/><geometry><box size="0.4 0.35 0.4"/></geometry></visual>
  </link>

  <!-- J2, upper arm (a1 = 0.15, d1 = 0.45; length a2 = 0.59): box 0.15 x 0.2 x 0.59 m, 32 kg -->
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.15 0 0.45" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.484" upper="2.705" effort="2000" velocity="2.793"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0 0 0.295"/><mass value="32"/>
      <inertia ixx="1.035" ixy="0" ixz="0" iyy="0.988" iyz="0" izz="0.167"/></inertial>
    <visual><origin xyz="0 0 0.295"/><geometry><box size="0.15 0.2 0.59"/></geometry></visual>
  </link>

  <!-- J3, elbow: the frame's x runs along the forearm (up at J3 = 0). 22 kg -->
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.59" rpy="0 -1.5707963267948966 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2.967" upper="0" effort="1000" velocity="2.967"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0.1 0 0.1"/><mass value="22"/>
      <inertia ixx="0.25" ixy="0" ixz="0" iyy="0.45" iyz="0" izz="0.45"/></inertial>
    <visual><origin xyz="0.1 0 0.09"/><geometry><box size="0.35 0.2 0.2"/></geometry></visual>
  </link>

  <!-- J4, forearm roll (a3 = 0.13 off the elbow, 0.30 along it): cylinder r 0.07 L 0.347 m, 12 kg -->
  <joint name="j4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.30 0 0.13" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.665" upper="3.665" effort="250" velocity="7.854"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="0.17 0 0"/><mass value="12"/>
      <inertia ixx="0.0294" ixy="0" ixz="0" iyy="0.135" iyz="0" izz="0.135"/></inertial>
    <visual><origin xyz="0.17 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.07" length="0.347"/></geometry></visual>
  </link>

  <!-- J5, wrist pitch at the wrist centre (d4 = 0.647 = 0.30 + 0.347): 5 kg -->
  <joint name="j5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0.347 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.269" upper="2.269" effort="250" velocity="6.545"/>
  </joint>
  <link name="link5">
    <inertial><origin xyz="0.04 0 0"/><mass value="5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.015"/></inertial>
    <visual><origin xyz="0.04 0 0"/><geometry><box size="0.1 0.1 0.1"/></geometry></visual>
  </link>

  <!-- J6, flange roll (d6 = 0.095): 1.5 kg -->
  <joint name="j6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0.095 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-47.12" upper="47.12" effort="150" velocity="9.599"/>
  </joint>
  <link name="link6">
    <inertial><origin xyz="0.01 0 0"/><mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.0015"/></inertial>
    <visual><origin xyz="0.01 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.05" length="0.02"/></geometry></visual>
  </link>

  <!-- gripper on the flange: box 0.1 x 0.12 x 0.12 m, 2 kg -->
  <joint name="gripper_mount" type="fixed">
    <parent link="link6"/><child link="gripper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper">
    <inertial><origin xyz="0.05 0 0"/><mass value="2"/>
      <inertia ixx="0.0048" ixy="0" ixz="0" iyy="0.0041" iyz="0" izz="0.0041"/></inertial>
    <visual><origin xyz="0.05 0 0"/><geometry><box size="0.1 0.12 0.12"/></geometry></visual>
  </link>

  <!-- the grasp point -->
  <joint name="grasp_mount" type="fixed">
    <parent link="gripper"/><child link="grasp"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/>
  </joint>
  <link name="grasp"/>
</robot>
