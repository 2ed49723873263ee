<?xml version="1.0"?>
<!--
  omx: ROBOTIS OpenMANIPULATOR-X, joints 1-4 (four XM430-W350-T), for tbg-hil (issue 27). The gripper is
  absent: its two 1 g finger links are dropped, its servo is part of link5's published mass.

  Numbers (masses, centres of mass, inertia tensors, joint origins and axes, position and velocity limits)
  carry over from ROBOTIS-GIT/open_manipulator, file
  open_manipulator_description/urdf/open_manipulator_x/open_manipulator_x_arm.urdf.xacro at commit
  3fd6fa94727f863deec52d4f461f39a5fe4d2b10 (2025-12-12); link1 is the base, fixed to the world at its
  origin (open_manipulator_x.urdf.xacro, joint world_fixed). Home pose [0, -1, 1, 0] rad
  (open_manipulator_bringup/config/open_manipulator_x/initial_positions.yaml); servo IDs 11-14 at 1 Mbps
  in the ROBOTIS ros2_control description.

  Ours, not ROBOTIS': the effort limits, 4.1 N m = the XM430-W350's stall torque at 12 V (e-manual
  xm430-w350 Specifications; the source file's 1000 is a placeholder), and the visuals (plain cylinders
  and boxes instead of the STL meshes, so the file stands alone). The source's joint damping of 0.1 N m s/rad
  is a Gazebo tuning, not a measurement: omitted (the emulator's friction is [emulator.plant.friction]).
  Axes: joint1 about z (yaw), joints 2-4 about y (pitch); q = 0 is the arm straight up with link5 forward.
  The motors' rotors are not in the URDF: the reflected rotor inertia is the controller's [arm] armature.
-->
<robot name="omx">
  <link name="link1">
    <inertial>
      <origin xyz="3.0876154e-04 0.0 -1.2176461e-04"/>
      <mass value="7.9119962e-02"/>
      <inertia ixx="1.2505234e-05" ixy="0.0" ixz="-1.7855208e-07" iyy="2.1898364e-05" iyz="0.0" izz="1.9267361e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.012 0 0.009"/>
      <geometry><cylinder radius="0.025" length="0.018"/></geometry>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.012 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="4.1" velocity="4.8"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="-3.0184870e-04 5.4043684e-04 0.047433464"/>
      <mass value="9.8406837e-02"/>
      <inertia ixx="3.4543422e-05" ixy="-1.6031095e-08" ixz="-3.8375155e-07" iyy="3.2689329e-05" iyz="2.8511935e-08" izz="1.8850320e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.036"/>
      <geometry><box size="0.034 0.028 0.046"/></geometry>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.0 0.0 0.0595" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="4.1" velocity="4.8"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="1.0308393e-02 3.7743363e-04 1.0170197e-01"/>
      <mass value="1.3850917e-01"/>
      <inertia ixx="3.3055381e-04" ixy="-9.7940978e-08" ixz="-3.8505711e-05" iyy="3.4290447e-04" iyz="-1.5717516e-06" izz="6.0346498e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.012 0 0.064" rpy="0 -0.185 0"/>
      <geometry><box size="0.028 0.034 0.130"/></geometry>
    </visual>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.024 0 0.128" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.4" effort="4.1" velocity="4.8"/>
  </joint>

  <link name="link4">
    <inertial>
      <origin xyz="9.0909590e-02 3.8929816e-04 2.2413279e-04"/>
      <mass value="1.3274562e-01"/>
      <inertia ixx="3.0654178e-05" ixy="-1.2764155e-06" ixz="-2.6874417e-07" iyy="2.4230292e-04" iyz="1.1559550e-08" izz="2.5155057e-04"/>
    </inertial>
    <visual>
      <origin xyz="0.062 0 0"/>
      <geometry><box size="0.124 0.034 0.028"/></geometry>
    </visual>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.124 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7" upper="1.97" effort="4.1" velocity="4.8"/>
  </joint>

  <link name="link5">
    <inertial>
      <origin xyz="4.4206755e-02 3.6839985e-07 8.9142216e-03"/>
      <mass value="1.4327573e-01"/>
      <inertia ixx="8.0870749e-05" ixy="0.0" ixz="-1.0157896e-06" iyy="7.5980465e-05" iyz="0.0" izz="9.3127351e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.063 0 0"/>
      <geometry><box size="0.126 0.050 0.030"/></geometry>
    </visual>
  </link>

  <joint name="end_effector_joint" type="fixed">
    <parent link="link5"/>
    <child link="end_effector_link"/>
    <origin xyz="0.126 0.0 0.0" rpy="0 0 0"/>
  </joint>
  <link name="end_effector_link"/>
</robot>
