<?xml version="1.0"?>
<!--
  keygrasp's Franka Emika Panda (arm + Franka Hand), written for this project.

  Kinematics: Franka's published modified Denavit-Hartenberg parameters (Craig's
  convention, T(i-1 -> i) = RotX(alpha) TransX(a) TransZ(d) RotZ(theta)):
      joint   a (m)     d (m)   alpha (rad)
        1     0         0.333    0
        2     0         0        -pi/2
        3     0         0.316    pi/2
        4     0.0825    0        pi/2
        5    -0.0825    0.384    -pi/2
        6     0         0        pi/2
        7     0.088     0        pi/2
    flange    0         0.107    0
  Each joint origin below is that transform rewritten as URDF xyz-then-rpy:
  xyz = (a, -d sin(alpha), d cos(alpha)), rpy = (alpha, 0, 0).
  Joint limits, velocities and torques: Franka's datasheet for the Panda arm.
  Hand: mounted at -45 deg about the flange z; TCP 0.1034 m along the hand z;
  fingers prismatic 0-0.04 m each along the closing axis (hand y).

  Collision geometry: simple primitives (cylinders, spheres, boxes), one or two per link:
  a cylinder around the link's own joint axis and one around the next joint's housing.
  Their sizes were measured against the bounds of Franka's collision hulls, and
  tests/robot_model.rs checks that they enclose those hulls to within 1 mm; the meshes
  themselves are not used. They are envelopes for cheap checks (arm against the table
  plane), not faithful shapes.
-->
<robot name="panda">
  <link name="panda_link0">
    <collision>
      <origin xyz="-0.041 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.23 0.194 0.142"/></geometry>
    </collision>
  </link>
  <link name="panda_link1">
    <collision>
      <origin xyz="0 0 -0.096" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.192"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.037 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.184"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link2">
    <collision>
      <origin xyz="0 0 0.037" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.184"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.097 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.194"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint2" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link3">
    <collision>
      <origin xyz="0 0 -0.033" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.176"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0825 0.028 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.166"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint3" type="revolute">
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link4">
    <collision>
      <origin xyz="0 0 0.028" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.166"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0825 0.0345 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.179"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint4" type="revolute">
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
  </joint>
  <link name="panda_link5">
    <collision>
      <origin xyz="0 0 -0.105" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.32"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.075 -0.0725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.255"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint5" type="revolute">
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <link name="panda_link6">
    <collision>
      <origin xyz="0 0 0.006" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.088 0.0155 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.047" length="0.133"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint6" type="revolute">
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
  </joint>
  <link name="panda_link7">
    <collision>
      <origin xyz="0 0 0.0785" rpy="0 0 0"/>
      <geometry><cylinder radius="0.059" length="0.057"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.055 0.055 0.086" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>
  <joint name="panda_joint7" type="revolute">
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <!-- The flange: the tool mounting face. -->
  <link name="panda_link8"/>
  <joint name="panda_joint8" type="fixed">
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
  </joint>
  <!-- Franka Hand: one box around the housing, -0.027 to 0.067 m along the hand z. -->
  <link name="panda_hand">
    <collision>
      <origin xyz="0 -0.002 0.02" rpy="0 0 0"/>
      <geometry><box size="0.066 0.206 0.094"/></geometry>
    </collision>
  </link>
  <joint name="panda_hand_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
    <parent link="panda_link8"/>
    <child link="panda_hand"/>
  </joint>
  <!-- Tool centre point: between the fingertip pads, z = approach, y = closing axis. -->
  <link name="panda_hand_tcp"/>
  <joint name="panda_hand_tcp_joint" type="fixed">
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
    <parent link="panda_hand"/>
    <child link="panda_hand_tcp"/>
  </joint>
  <!-- Fingers: inner pad faces lie on the hand's y = 0 plane when the joint is 0 (closed).
       Each has a carriage block and a pad block reaching 0.0105 m below the TCP. -->
  <link name="panda_leftfinger">
    <collision>
      <origin xyz="0 0.016 0.0175" rpy="0 0 0"/>
      <geometry><box size="0.021 0.02 0.035"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.0076 0.045" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.021"/></geometry>
    </collision>
  </link>
  <link name="panda_rightfinger">
    <collision>
      <origin xyz="0 -0.016 0.0175" rpy="0 0 0"/>
      <geometry><box size="0.021 0.02 0.035"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 -0.0076 0.045" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.021"/></geometry>
    </collision>
  </link>
  <joint name="panda_finger_joint1" type="prismatic">
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <parent link="panda_hand"/>
    <child link="panda_leftfinger"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="100"/>
  </joint>
  <joint name="panda_finger_joint2" type="prismatic">
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <parent link="panda_hand"/>
    <child link="panda_rightfinger"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" velocity="0.2" effort="100"/>
    <mimic joint="panda_finger_joint1"/>
  </joint>
</robot>
