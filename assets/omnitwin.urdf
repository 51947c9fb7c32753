<?xml version="1.0"?>
<robot name="omnitwin">
  <link name="base_link">
    <inertial>
      <origin xyz="0.0 0.0 0.335" rpy="0 0 0" />
      <mass value="22.0" />
      <inertia ixx="0.8719333333333333" ixy="0" ixz="0" iyy="2.430266666666667" iyz="0" izz="3.65" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <geometry>
        <mesh filename="platform.glb" />
      </geometry>
    </visual>
  </link>
  <link name="caster1_link">
    <inertial>
      <origin xyz="-0.0155 0.0 0.05" rpy="0 0 0" />
      <mass value="6.51" />
      <inertia ixx="0.0515" ixy="0" ixz="0" iyy="0.0515" iyz="0" izz="0.103" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <geometry>
        <mesh filename="caster1.glb" />
      </geometry>
    </visual>
  </link>
  <joint name="caster1_steering" type="continuous">
    <parent link="base_link" />
    <child link="caster1_link" />
    <origin xyz="0.39 0.0 0.0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
  </joint>
  <link name="caster1_wheel_right_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.0" />
      <inertia ixx="0.002035" ixy="0" ixz="0" iyy="0.00407" iyz="0" izz="0.002035" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <geometry>
        <mesh filename="wheel1.glb" />
      </geometry>
    </visual>
  </link>
  <joint name="caster1_wheel_right" type="continuous">
    <parent link="caster1_link" />
    <child link="caster1_wheel_right_link" />
    <origin xyz="-0.075 -0.13 0.05" rpy="0 0 0" />
    <axis xyz="0 1 0" />
  </joint>
  <link name="caster1_wheel_left_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.0" />
      <inertia ixx="0.002035" ixy="0" ixz="0" iyy="0.00407" iyz="0" izz="0.002035" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <geometry>
        <mesh filename="wheel1.glb" />
      </geometry>
    </visual>
  </link>
  <joint name="caster1_wheel_left" type="continuous">
    <parent link="caster1_link" />
    <child link="caster1_wheel_left_link" />
    <origin xyz="-0.075 0.13 0.05" rpy="0 0 0" />
    <axis xyz="0 1 0" />
  </joint>
  <link name="caster2_link">
    <inertial>
      <origin xyz="-0.0155 0.0 0.05" rpy="0 0 0" />
      <mass value="6.51" />
      <inertia ixx="0.0505" ixy="0" ixz="0" iyy="0.0505" iyz="0" izz="0.101" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <geometry>
        <mesh filename="caster2.glb" />
      </geometry>
    </visual>
  </link>
  <joint name="caster2_steering" type="continuous">
    <parent link="base_link" />
    <child link="caster2_link" />
    <origin xyz="-0.41 0.0 0.0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
  </joint>
  <link name="caster2_wheel_right_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.0" />
      <inertia ixx="0.002035" ixy="0" ixz="0" iyy="0.00407" iyz="0" izz="0.002035" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <geometry>
        <mesh filename="wheel2.glb" />
      </geometry>
    </visual>
  </link>
  <joint name="caster2_wheel_right" type="continuous">
    <parent link="caster2_link" />
    <child link="caster2_wheel_right_link" />
    <origin xyz="-0.075 -0.13 0.05" rpy="0 0 0" />
    <axis xyz="0 1 0" />
  </joint>
  <link name="caster2_wheel_left_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <mass value="0.0" />
      <inertia ixx="0.002035" ixy="0" ixz="0" iyy="0.00407" iyz="0" izz="0.002035" />
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0" />
      <geometry>
        <mesh filename="wheel2.glb" />
      </geometry>
    </visual>
  </link>
  <joint name="caster2_wheel_left" type="continuous">
    <parent link="caster2_link" />
    <child link="caster2_wheel_left_link" />
    <origin xyz="-0.075 0.13 0.05" rpy="0 0 0" />
    <axis xyz="0 1 0" />
  </joint>
</robot>
