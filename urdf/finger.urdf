<?xml version="1.0"?>
<!-- finger_tap's finger: a fixed metacarpal (the hand) and the index finger as one rigid segment about the MCP joint,
     as the model has it (docs/MODEL.md). x forward along the finger at theta = 0, z up (dorsal), y to the left; the
     joint turns about +y, so flexion (theta > 0) turns the tip down, as in joint_states. Mass, centre of mass and
     moment of inertia about the joint are the model's defaults (config/finger.yaml: 0.065 kg, 0.044 m, 5.9e-4 kg m^2);
     the shapes are simple and illustrative. Limits: the usual range of an MCP joint (30 deg extension, 90 deg
     flexion); the simulation itself has none. -->
<robot name="finger_tap_finger">
  <material name="bone"><color rgba="0.90 0.78 0.67 1.0"/></material>
  <material name="hand"><color rgba="0.55 0.55 0.60 1.0"/></material>
  <material name="joint"><color rgba="0.95 0.95 0.95 1.0"/></material>

  <link name="metacarpal">
    <visual>
      <origin xyz="-0.04 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.011" length="0.08"/></geometry>
      <material name="hand"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.012"/></geometry>
      <material name="joint"/>
    </visual>
  </link>

  <joint name="mcp" type="revolute">
    <parent link="metacarpal"/>
    <child link="proximal_phalanx"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.5708" effort="2.0" velocity="30.0"/>
  </joint>

  <link name="proximal_phalanx">
    <inertial>
      <origin xyz="0.044 0 0" rpy="0 0 0"/>
      <mass value="0.065"/>
      <inertia ixx="2.1e-6" ixy="0" ixz="0" iyy="4.642e-4" iyz="0" izz="4.642e-4"/>
    </inertial>
    <visual>
      <origin xyz="0.044 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.008" length="0.088"/></geometry>
      <material name="bone"/>
    </visual>
  </link>
</robot>
