<?xml version="1.0"?>
<!--
  One virtual rate-integrating gyro: node mrig_gyro (executable mrig_gyro_node of mrig_sim).

    ros2 launch mrig_sim mrig_gyro.launch.xml
    ros2 launch mrig_sim mrig_gyro.launch.xml namespace:=robot1 params_file:=/path/robot1.yaml \
        publish_rate:=500.0 recording:=true recording_path:=runs/robot1

  Arguments (README, section "Launch files"): params_file, namespace, use_sim_time,
  publish_rate, recording, recording_path. The parameters given by the arguments come after
  the params file, so they win over the file's values. A params file for a namespaced node must
  be keyed '/**' or '/<namespace>/mrig_gyro' (the node-key option of mrig-sim params writes one).
  Not run here (no `launch` package on this machine): test/test_launch_files.py checks the file.
-->
<launch>
  <arg name="params_file" default="$(find-pkg-share mrig_sim)/config/default.yaml"
       description="ROS 2 params file of the gyro (default: every parameter at its default)"/>
  <arg name="namespace" default=""
       description="namespace of the node and its topics ('' = root: /imu, /resonator/...)"/>
  <arg name="use_sim_time" default="false"
       description="follow /clock instead of the wall clock"/>
  <arg name="publish_rate" default="200.0"
       description="Imu output and integration rate [Hz], 1 to 5000"/>
  <arg name="recording" default="false"
       description="record a rosbag2 (MCAP) bag of everything the node publishes"/>
  <arg name="recording_path" default=""
       description="bag directory ('' = mrig_gyro_TIME in the working directory)"/>

  <node pkg="mrig_sim" exec="mrig_gyro_node" name="mrig_gyro" namespace="$(var namespace)"
        output="screen">
    <param from="$(var params_file)"/>
    <param name="use_sim_time" value="$(var use_sim_time)" type="bool"/>
    <param name="publish_rate" value="$(var publish_rate)" type="float"/>
    <param name="recording.enabled" value="$(var recording)" type="bool"/>
    <param name="recording.path" value="$(var recording_path)" type="str"/>
  </node>
</launch>
