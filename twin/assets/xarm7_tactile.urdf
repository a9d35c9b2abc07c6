<?xml version="1.0"?>
<!-- UFACTORY xArm7 + 3-D-printed DIN ISO 9409-1-A50 adapter + G1-WS-like tactile sensor, for PyBullet.
     Joint origins, axes, limits and efforts: xarm_ros2 xarm7_default_kinematics.yaml / the official
     modified DH table (twin/kinematics.py checks them). Link masses are approximate (vendor URDF
     magnitudes), inertias those of solid cylinders; geometry is simple cylinders. Sensor frame S
     = link "sensor_tcp": the centre of the undeformed gel surface, 34 mm beyond the flange,
     x along the 700-px image width, y along its height, z from the gel towards the plate. -->
<robot name="xarm7_tactile">
  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="black"><color rgba="0.08 0.08 0.08 1"/></material>
  <material name="gel"><color rgba="0.75 0.8 0.9 0.9"/></material>
  <link name="link_base">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="2.7"/><inertia ixx="0.00361688" ixy="0" ixz="0" iyy="0.00361688" iyz="0" izz="0.00273375"/></inertial>
    <visual><origin xyz="0 0 0.0635" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.127"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.0635" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.127"/></geometry></collision>
    <visual><origin xyz="0 0 0.1335" rpy="0 -0 0"/><geometry><cylinder radius="0.035" length="0.267"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.1335" rpy="0 -0 0"/><geometry><cylinder radius="0.035" length="0.267"/></geometry></collision>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="2.38"/><inertia ixx="0.00318821" ixy="0" ixz="0" iyy="0.00318821" iyz="0" izz="0.00240975"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.26"/><inertia ixx="0.00168788" ixy="0" ixz="0" iyy="0.00168788" iyz="0" izz="0.00127575"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
    <visual><origin xyz="0 -0.1465 0" rpy="1.570796327 -0 0"/><geometry><cylinder radius="0.035" length="0.293"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 -0.1465 0" rpy="1.570796327 -0 0"/><geometry><cylinder radius="0.035" length="0.293"/></geometry></collision>
  </link>
  <link name="link3">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.87"/><inertia ixx="0.00250502" ixy="0" ixz="0" iyy="0.00250502" iyz="0" izz="0.00189338"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <link name="link4">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.32"/><inertia ixx="0.00176825" ixy="0" ixz="0" iyy="0.00176825" iyz="0" izz="0.0013365"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
    <visual><origin xyz="0.03875 -0.17125 0" rpy="1.570796327 0.2225299305 0.2225299305"/><geometry><cylinder radius="0.035" length="0.351159"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0.03875 -0.17125 0" rpy="1.570796327 0.2225299305 0.2225299305"/><geometry><cylinder radius="0.035" length="0.351159"/></geometry></collision>
  </link>
  <link name="link5">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.33"/><inertia ixx="0.00178165" ixy="0" ixz="0" iyy="0.00178165" iyz="0" izz="0.00134662"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <link name="link6">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1.17"/><inertia ixx="0.00156731" ixy="0" ixz="0" iyy="0.00156731" iyz="0" izz="0.00118462"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
    <visual><origin xyz="0.038 0.0485 0" rpy="-1.570796327 0.6646018727 -0.6646018727"/><geometry><cylinder radius="0.035" length="0.123227"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0.038 0.0485 0" rpy="-1.570796327 0.6646018727 -0.6646018727"/><geometry><cylinder radius="0.035" length="0.123227"/></geometry></collision>
  </link>
  <link name="link7">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.42"/><inertia ixx="0.000562625" ixy="0" ixz="0" iyy="0.000562625" iyz="0" izz="0.00042525"/></inertial>
    <visual><origin xyz="0 0 -0.03" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.06"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 -0.03" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.06"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute"><parent link="link_base"/><child link="link1"/><origin xyz="0 0 0.267" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-6.283185307" upper="6.283185307" effort="50" velocity="3.14"/><dynamics damping="0.1" friction="0.0"/></joint>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0 0 0" rpy="-1.570796327 0 0"/><axis xyz="0 0 1"/><limit lower="-2.059" upper="2.0944" effort="50" velocity="3.14"/><dynamics damping="0.1" friction="0.0"/></joint>
  <joint name="joint3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0 -0.293 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/><limit lower="-6.283185307" upper="6.283185307" effort="30" velocity="3.14"/><dynamics damping="0.1" friction="0.0"/></joint>
  <joint name="joint4" type="revolute"><parent link="link3"/><child link="link4"/><origin xyz="0.0525 0 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/><limit lower="-0.19198" upper="3.927" effort="30" velocity="3.14"/><dynamics damping="0.1" friction="0.0"/></joint>
  <joint name="joint5" type="revolute"><parent link="link4"/><child link="link5"/><origin xyz="0.0775 -0.3425 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/><limit lower="-6.283185307" upper="6.283185307" effort="30" velocity="3.14"/><dynamics damping="0.1" friction="0.0"/></joint>
  <joint name="joint6" type="revolute"><parent link="link5"/><child link="link6"/><origin xyz="0 0 0" rpy="1.570796327 0 0"/><axis xyz="0 0 1"/><limit lower="-1.69297" upper="3.141592654" effort="20" velocity="3.14"/><dynamics damping="0.1" friction="0.0"/></joint>
  <joint name="joint7" type="revolute"><parent link="link6"/><child link="link7"/><origin xyz="0.076 0.097 0" rpy="-1.570796327 0 0"/><axis xyz="0 0 1"/><limit lower="-6.283185307" upper="6.283185307" effort="20" velocity="3.14"/><dynamics damping="0.1" friction="0.0"/></joint>
  <link name="adapter">
    <inertial><origin xyz="0 0 0.006" rpy="0 0 0"/><mass value="0.03"/><inertia ixx="7.80188e-06" ixy="0" ixz="0" iyy="7.80188e-06" iyz="0" izz="1.48837e-05"/></inertial>
    <visual><origin xyz="0 0 0.006" rpy="0 0 0"/><geometry><cylinder radius="0.0315" length="0.012"/></geometry><material name="black"/></visual>
    <collision><origin xyz="0 0 0.006" rpy="0 0 0"/><geometry><cylinder radius="0.0315" length="0.012"/></geometry></collision>
  </link>
  <joint name="flange_adapter" type="fixed"><parent link="link7"/><child link="adapter"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>
  <link name="sensor_body">
    <inertial><origin xyz="0 0 0.011" rpy="0 0 0"/><mass value="0.09"/><inertia ixx="1.0e-5" ixy="0" ixz="0" iyy="2.5e-5" iyz="0" izz="2.6e-5"/></inertial>
    <visual><origin xyz="0 0 0.01025" rpy="0 0 0"/><geometry><box size="0.0528 0.027 0.0205"/></geometry><material name="grey"/></visual>
    <visual><origin xyz="0 0 0.02125" rpy="0 0 0"/><geometry><box size="0.0245 0.015 0.0015"/></geometry><material name="gel"/></visual>
    <!-- rigid housing only: it stops 1.5 mm short of the gel surface; the soft gel is the sensor model's -->
    <collision><origin xyz="0 0 0.01025" rpy="0 0 0"/><geometry><box size="0.0528 0.027 0.0205"/></geometry></collision>
  </link>
  <joint name="adapter_sensor" type="fixed"><parent link="adapter"/><child link="sensor_body"/><origin xyz="0 0 0.012" rpy="0 0 0"/></joint>
  <link name="sensor_tcp">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.001"/><inertia ixx="1e-9" ixy="0" ixz="0" iyy="1e-9" iyz="0" izz="1e-9"/></inertial>
  </link>
  <joint name="sensor_gel" type="fixed"><parent link="sensor_body"/><child link="sensor_tcp"/><origin xyz="0 0 0.022" rpy="0 0 0"/></joint>
</robot>
