<?xml version="1.0"?>
<!--
  Two gyros side by side: /robot1/mrig_gyro and /robot2/mrig_gyro, each with its own params
  file (config/robot1.yaml, config/robot2.yaml: other seeds and defects) and its own bag.

    ros2 launch mrig_sim mrig_two_gyros.launch.xml recording:=true

  Each include is in its own scoped group, so the arguments of one gyro do not leak into the
  other. test/test_node_ros_integration.py runs the same two nodes (same files, namespaces and
  recording parameters) in one test. Not run with ros2 launch here.
-->
<launch>
  <arg name="publish_rate" default="200.0" description="Imu output rate of both gyros [Hz]"/>
  <arg name="recording" default="false" description="record one bag per gyro"/>
  <arg name="use_sim_time" default="false" description="both gyros follow /clock"/>

  <group>
    <include file="$(find-pkg-share mrig_sim)/launch/mrig_gyro.launch.xml">
      <arg name="namespace" value="robot1"/>
      <arg name="params_file" value="$(find-pkg-share mrig_sim)/config/robot1.yaml"/>
      <arg name="publish_rate" value="$(var publish_rate)"/>
      <arg name="use_sim_time" value="$(var use_sim_time)"/>
      <arg name="recording" value="$(var recording)"/>
      <arg name="recording_path" value="robot1_bag"/>
    </include>
  </group>
  <group>
    <include file="$(find-pkg-share mrig_sim)/launch/mrig_gyro.launch.xml">
      <arg name="namespace" value="robot2"/>
      <arg name="params_file" value="$(find-pkg-share mrig_sim)/config/robot2.yaml"/>
      <arg name="publish_rate" value="$(var publish_rate)"/>
      <arg name="use_sim_time" value="$(var use_sim_time)"/>
      <arg name="recording" value="$(var recording)"/>
      <arg name="recording_path" value="robot2_bag"/>
    </include>
  </group>
</launch>
