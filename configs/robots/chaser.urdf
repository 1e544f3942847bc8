<?xml version="1.0"?>
<!-- smsnav chaser: a 1500 kg servicing spacecraft base with a 7-DOF arm (≈3.25 m reach from the
     shoulder). Arm links are uniform cylinders along their local z; inertias are the closed-form
     cylinder values (Izz = m r²/2, Ixx = Iyy = m (3r² + L²)/12) about each link CoM; the tool
     (4 kg) and the EE camera (0.5 kg) hang on the flange through fixed joints.
     Base frame: x towards the target-facing side (arm shoulder and base camera), z "up".
     Camera links follow the optical convention: z along the boresight, x right, y down. -->
<robot name="smsnav_chaser">
  <link name="base">
    <!-- 2.0 x 1.8 x 1.8 m box, 1500 kg -->
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1500.0"/>
      <inertia ixx="810.0000" ixy="0" ixz="0" iyy="905.0000" iyz="0" izz="905.0000"/>
    </inertial>
    <visual><geometry><box size="2.0 1.8 1.8"/></geometry></visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="1.05 0 0" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="800" velocity="0.5"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="40"/>
      <inertia ixx="0.444000" ixy="0" ixz="0" iyy="0.444000" iyz="0" izz="0.288000"/>
    </inertial>
    <visual><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><cylinder radius="0.12" length="0.3"/></geometry></visual>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="800" velocity="0.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.325" rpy="0 0 0"/>
      <mass value="25"/>
      <inertia ixx="0.942708" ixy="0" ixz="0" iyy="0.942708" iyz="0" izz="0.125000"/>
    </inertial>
    <visual><origin xyz="0 0 0.325" rpy="0 0 0"/><geometry><cylinder radius="0.1" length="0.65"/></geometry></visual>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.65" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="500" velocity="0.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.325" rpy="0 0 0"/>
      <mass value="25"/>
      <inertia ixx="0.942708" ixy="0" ixz="0" iyy="0.942708" iyz="0" izz="0.125000"/>
    </inertial>
    <visual><origin xyz="0 0 0.325" rpy="0 0 0"/><geometry><cylinder radius="0.1" length="0.65"/></geometry></visual>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.65" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="500" velocity="0.5"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.325" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.744667" ixy="0" ixz="0" iyy="0.744667" iyz="0" izz="0.081000"/>
    </inertial>
    <visual><origin xyz="0 0 0.325" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.65"/></geometry></visual>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.65" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="300" velocity="0.5"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.325" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.744667" ixy="0" ixz="0" iyy="0.744667" iyz="0" izz="0.081000"/>
    </inertial>
    <visual><origin xyz="0 0 0.325" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.65"/></geometry></visual>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.65" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="300" velocity="0.5"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.049333" ixy="0" ixz="0" iyy="0.049333" iyz="0" izz="0.032000"/>
    </inertial>
    <visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.08" length="0.2"/></geometry></visual>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" effort="150" velocity="0.5"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.010292" ixy="0" ixz="0" iyy="0.010292" iyz="0" izz="0.012250"/>
    </inertial>
    <visual><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.1"/></geometry></visual>
  </link>
  <!-- tool frame: 0.15 m beyond the flange -->
  <joint name="tool_joint" type="fixed">
    <parent link="link7"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
  </joint>
  <link name="tool0">
    <!-- tool / gripper: 4 kg, CoM 8 cm beyond the tool frame origin along the tool axis -->
    <inertial>
      <origin xyz="0 0 -0.07" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.008"/>
    </inertial>
  </link>
  <!-- EE camera: on the flange, offset 8 cm, looking along the tool z axis -->
  <joint name="ee_camera_joint" type="fixed">
    <parent link="link7"/>
    <child link="ee_camera_optical"/>
    <origin xyz="0.08 0 0.12" rpy="0 0 0"/>
  </joint>
  <link name="ee_camera_optical">
    <!-- EE camera body: 0.5 kg -->
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0003"/>
    </inertial>
  </link>
  <!-- base camera: on the target-facing face, boresight along base +x -->
  <joint name="base_camera_joint" type="fixed">
    <parent link="base"/>
    <child link="base_camera_optical"/>
    <origin xyz="1.0 0.6 0.7" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="base_camera_optical"/>
</robot>
