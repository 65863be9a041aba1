rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data:
    duration: '1.6'
    mrig_sim_source: simulate
    node_name: /mrig_gyro
    output_rate: '25.0'
    package_version: 0.1.0
    parameters: '{"control.amplitude_gain": 100.0, "control.amplitude_setpoint": 0.4,
      "control.damping_compensation": false, "control.filter_bandwidth": 200.0, "control.identification_rate":
      1.0, "control.mode": "open_loop", "control.quadrature_gain": 800.0, "defects.damping_angle":
      0.0, "defects.damping_mismatch": 0.0, "defects.density_amplitude": 0.0, "defects.density_angle":
      0.0, "defects.gap_amplitude": 0.0, "defects.gap_angle": 0.0, "defects.stiffness_amplitude":
      0.0, "defects.stiffness_angle": 0.0, "electrodes.coverage": 1.0, "electrostatics.model":
      "exact", "environment.reference_temperature": 300.0, "environment.temperature":
      300.0, "excitation.ac_voltage": 4.0, "excitation.dc_voltage": 10.0, "excitation.detuning":
      -0.00065, "excitation.detuning_mode": "tongue_center", "excitation.isotropic_pump":
      false, "excitation.trim_voltages": [0.0, 0.0, 0.0, 0.0], "excitation.voltage_noise_density":
      0.0, "frame_id": "imu_link", "geometry.gap": 2.7e-07, "geometry.height": 4e-05,
      "geometry.inner_radius": 0.00021, "geometry.outer_radius": 0.00042, "imu.angular_velocity_variance":
      0.0, "imu.unmeasured_axis_variance": 1000000.0, "initial.amplitude": 0.05, "initial.pattern_angle":
      0.0, "integration.max_step": 0.00025, "material.density": 2329.0, "material.poisson_ratio":
      0.266, "material.youngs_modulus": 170000000000.0, "material.youngs_modulus_tc":
      -6e-05, "noise.angle_random_walk": 0.0001, "noise.bias_instability": 0.0, "noise.rate_random_walk":
      0.0, "noise.readout": false, "noise.thermomechanical": false, "publish_rate":
      25.0, "rate_input.max_rate": 100.0, "rate_input.profile": "steps:0@0,2@0.4,-3@0.8,0@1.2",
      "rate_input.source": "profile", "rate_input.timeout": 0.5, "rate_input.type":
      "vector3_stamped", "readout.adc_bits": 16, "readout.adc_full_scale": 5e-05,
      "readout.adc_sample_rate": 20000000.0, "readout.bandwidth": 100.0, "readout.bias_voltage":
      10.0, "readout.current_noise_density": 2e-12, "readout.output_range": 100.0,
      "recording.enabled": false, "recording.path": "", "resonator.mode_number": 3,
      "resonator.quality_factor": 68230.0, "resonator.quality_factor_tc": -0.0033333333333333335,
      "resonator_topics_rate": 100.0, "seed": 7, "time.max_jump": 0.1}'
    rate_profile: steps:0@0,2@0.4,-3@0.8,0@1.2
    seed: '7'
  duration:
    nanoseconds: 1600000000
  files:
  - duration:
      nanoseconds: 1600000000
    message_count: 289
    path: steps.mcap
    starting_time:
      nanoseconds_since_epoch: 0
  message_count: 289
  relative_file_paths:
  - steps.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 41
    topic_metadata:
      name: /imu
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: sensor_msgs/msg/Imu
      type_description_hash: 
        RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b
  - message_count: 41
    topic_metadata:
      name: /resonator/orbit
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 41
    topic_metadata:
      name: /resonator/pattern
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 41
    topic_metadata:
      name: /resonator/rate
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  - message_count: 41
    topic_metadata:
      name: /resonator/amplitudes
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: geometry_msgs/msg/QuaternionStamped
      type_description_hash: 
        RIHS01_381add86c6c3160644d228ca342182c7fd6c7fab11c7a85ad817a9cc22dbac6e
  - message_count: 41
    topic_metadata:
      name: /resonator/control
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: std_msgs/msg/Float64MultiArray
      type_description_hash: 
        RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f
  - message_count: 1
    topic_metadata:
      name: /diagnostics
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 10
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: diagnostic_msgs/msg/DiagnosticArray
      type_description_hash: 
        RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
  - message_count: 1
    topic_metadata:
      name: /parameter_events
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 1000
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: rcl_interfaces/msg/ParameterEvent
      type_description_hash: 
        RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204
  - message_count: 41
    topic_metadata:
      name: /angular_rate
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 5
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: best_effort
      serialization_format: cdr
      type: geometry_msgs/msg/Vector3Stamped
      type_description_hash: 
        RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a
  version: 9
