# Two-gyro example, robot 2 (launch/mrig_two_gyros.launch.xml / .py): the gyro of /robot2,
# another seed and another defect than robot 1.
#   mrig_gyro_node --ros-args -r __ns:=/robot2 --params-file config/robot2.yaml
/robot2/mrig_gyro:
  ros__parameters:
    seed: 2
    frame_id: 'robot2/imu_link'
    noise:
      angle_random_walk: 2.9e-06
    defects:
      stiffness_amplitude: 2.0e-09    # a stiffness harmonic instead of a density one
      stiffness_angle: -0.4
