# Two-gyro example, robot 1 (launch/mrig_two_gyros.launch.xml / .py): the gyro of /robot1.
# Keyed with the node's fully qualified name, so it applies to the namespaced node only:
#   mrig_gyro_node --ros-args -r __ns:=/robot1 --params-file config/robot1.yaml
# Everything not set here keeps its default (mrig-sim params --yaml lists them all).
/robot1/mrig_gyro:
  ros__parameters:
    seed: 1
    frame_id: 'robot1/imu_link'
    noise:
      angle_random_walk: 2.9e-06      # 0.01 deg/h^0.5
    defects:
      density_amplitude: 1.0e-09      # a slightly imperfect disk: density harmonic ...
      density_angle: 0.3              # ... at 0.3 rad
