# robot_localization ekf_node configuration equivalent to examples/planar_ekf.py (documentation:
# robot_localization is not installed or run here). Same measurements: wheel odometry speed and
# yaw rate, and ONLY the gyro's yaw rate (angular_velocity.z) from the mrig_gyro Imu.
#   ros2 run robot_localization ekf_node --ros-args --params-file robot_localization_ekf.yaml
# Differences to planar_ekf.py: robot_localization predicts, then updates each measurement as
# it arrives (one output interval of lag at each rate change; planar_ekf.py updates the
# interval's velocities first, then moves the pose), and its state is 15-dimensional
# (two_d_mode pins z, roll, pitch and their rates).
ekf_filter_node:
  ros__parameters:
    frequency: 50.0                 # Hz; the gyro's publish_rate (200 Hz default) or lower
    sensor_timeout: 0.1
    two_d_mode: true
    publish_tf: true
    map_frame: map
    odom_frame: odom
    base_link_frame: base_link
    world_frame: odom
    # wheel odometry: forward speed vx and yaw rate vyaw (planar_ekf.py: ODOM_V_SIGMA,
    # ODOM_W_SIGMA; put them in the Odometry message's twist covariance)
    odom0: /wheel/odometry
    odom0_config: [false, false, false,    # x y z
                   false, false, false,    # roll pitch yaw
                   true,  false, false,    # vx vy vz
                   false, false, true,     # vroll vpitch vyaw
                   false, false, false]    # ax ay az
    odom0_differential: false
    # the virtual gyro: yaw rate only. Its angular_velocity_covariance[8] is the model's rate
    # variance (or imu.angular_velocity_variance when set); the topic is /<namespace>/imu.
    imu0: /imu
    imu0_config: [false, false, false,
                  false, false, false,
                  false, false, false,
                  false, false, true,      # vyaw <- mrig_gyro angular_velocity.z
                  false, false, false]
    imu0_differential: false
    imu0_remove_gravitational_acceleration: false
    # REP 2003: the gyro publishes reliable; robot_localization subscribes with its own QoS.
    # To make the gyro best effort: qos_overrides./imu.publisher.reliability: best_effort on
    # the mrig_gyro node (README, "QoS").
    # process noise of the velocities (planar_ekf.py Q_V, Q_W, per second), diagonal order
    # x y z roll pitch yaw vx vy vz vroll vpitch vyaw ax ay az; only vx and vyaw set here
    process_noise_covariance: [0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  1.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 1.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0,
                               0.0,  0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  0.0, 0.0, 0.0]
