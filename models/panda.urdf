<?xml version="1.0"?>
<!--
  Franka Emika Panda (7 revolute joints, without the hand) for hfvc: the "bring your own robot"
  example (experiments/panda_link6_line.yaml, docs/model.md#panda).

  Kinematics: the published Panda geometry (Franka's documented kinematics, as in
  franka_description): joint origins d1 = 0.333, d3 = 0.316, a4 = 0.0825, a5 = -0.0825,
  d5 = 0.384, a7 = 0.088 m, twists -90, +90, +90, -90, +90, +90 deg, all joint axes along
  their local z; the flange is 0.107 m beyond joint 7 (not a joint here). Limits: Franka's
  datasheet (position, 87/12 N m torque, 2.175/2.61 rad/s speed).

  Inertial parameters: a DOCUMENTED APPROXIMATION. Link masses and centres of mass are those
  of the published identification (Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, RA-L 2019)
  as carried in common Panda descriptions; they were not re-checked against the paper here.
  Each link's rotational inertia about its centre of mass is that of a uniform solid cylinder
  (its collision cylinder below), not the identified one. Collision geometry: one cylinder
  per link, a coarse envelope used for contact localization. No friction: the plant adds it.
-->
<robot name="franka_panda">
  <link name="panda_link0">
    <inertial>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <mass value="2.9"/>
      <inertia ixx="0.0093" ixy="0" ixz="0" iyy="0.0093" iyz="0" izz="0.0093"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.14"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link1">
    <inertial>
      <origin xyz="0.003875 0.002081 -0.04762" rpy="0 0 0"/>
      <mass value="4.970684"/>
      <inertia ixx="0.019903" ixy="0" ixz="0" iyy="0.019903" iyz="0" izz="0.00894723"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0965" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.193"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0965" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.193"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link2">
    <inertial>
      <origin xyz="-0.003141 -0.02872 0.003495" rpy="1.5708 0 0"/>
      <mass value="0.646926"/>
      <inertia ixx="0.00596552" ixy="0" ixz="0" iyy="0.00596552" iyz="0" izz="0.00116447"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.158 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.06" length="0.316"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 -0.158 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.06" length="0.316"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link3">
    <inertial>
      <origin xyz="0.027518 0.039252 -0.066502" rpy="0 0 0"/>
      <mass value="3.228604"/>
      <inertia ixx="0.00895938" ixy="0" ixz="0" iyy="0.00895938" iyz="0" izz="0.00581149"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.04 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <link name="panda_link4">
    <inertial>
      <origin xyz="-0.05317 0.104419 0.027454" rpy="1.5708 0 0"/>
      <mass value="3.587895"/>
      <inertia ixx="0.0296226" ixy="0" ixz="0" iyy="0.0296226" iyz="0" izz="0.00542669"/>
    </inertial>
    <visual>
      <origin xyz="-0.0825 0.2 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.055" length="0.3"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0825 0.2 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.055" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link5">
    <inertial>
      <origin xyz="-0.011953 0.041065 -0.038437" rpy="0 0 0"/>
      <mass value="1.225946"/>
      <inertia ixx="0.00501361" ixy="0" ixz="0" iyy="0.00501361" iyz="0" izz="0.00185424"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.2"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link6">
    <inertial>
      <origin xyz="0.060149 -0.014117 -0.010517" rpy="0 1.5708 0"/>
      <mass value="1.666555"/>
      <inertia ixx="0.00338866" ixy="0" ixz="0" iyy="0.00338866" iyz="0" izz="0.00208319"/>
    </inertial>
    <visual>
      <origin xyz="0.044 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.05" length="0.13"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.044 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.05" length="0.13"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <link name="panda_link7">
    <inertial>
      <origin xyz="0.010517 -0.004252 0.061597" rpy="0 0 0"/>
      <mass value="0.735522"/>
      <inertia ixx="0.000985293" ixy="0" ixz="0" iyy="0.000985293" iyz="0" izz="0.000744716"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
  </link>
</robot>
