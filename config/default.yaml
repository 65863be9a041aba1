# mrig_gyro parameters: every parameter of the schema (mrig_sim/params/schema.py) with its
# default, i.e. the resonator of Table 1 of the paper (a = 420 um, b = 210 um, d = 270 nm,
# h = 40 um, E0 = 170 GPa, nu = 0.266, rho0 = 2329 kg/m^3, Q = 68230, mode n = 3) driven at
# W = 10 V, dW = 4 V.   mrig_gyro_node --ros-args --params-file config/default.yaml
# The CLI reads the same file: mrig-sim simulate --config config/default.yaml
# Floats are written with a decimal point (ROS would reject an integer for a double
# parameter; the node converts, other tools may not). Units and ranges: mrig-sim params.
mrig_gyro:
  ros__parameters:
    geometry:
      # outer radius a of the annular disk
      outer_radius: 4.2e-04  # (0, 0.1] m
      # inner radius b of the annular disk (b < a)
      inner_radius: 2.1e-04  # (0, 0.1] m
      # capacitive gap d between the rim and the electrodes
      gap: 2.7e-07  # (0, 0.001] m
      # disk height (thickness along z) h
      height: 4.0e-05  # (0, 0.01] m
    material:
      # mean Young's modulus E0
      youngs_modulus: 1.7e+11  # (0, 2e+12] Pa
      # Poisson's ratio nu (plane stress)
      poisson_ratio: 0.266  # (-1, 0.5)
      # mean density rho0
      density: 2329.0  # (0, 100000] kg/m^3
    resonator:
      # quality factor Q of the working modes
      quality_factor: 68230.0  # (0, 1e+12]
      # circumferential wave number n of the working mode pair (cos n phi, sin n phi)
      mode_number: 3  # [2, 20]
    electrodes:
      # fraction of the rim circumference covered by electrodes (scales the electrostatic terms; 1 = full rim, as in the paper)
      coverage: 1.0  # (0, 1]
    electrostatics:
      # 'exact': the co-energy integrated exactly over the rim and the exact 0/1 meander harmonics; 'quartic': the paper's 4th-order co-energy and first-harmonic meander (for comparing with the paper's figures)
      model: 'exact'  # one of 'exact', 'quartic'
    excitation:
      # DC voltage W on every electrode group
      dc_voltage: 10.0  # [0, 200] V
      # amplitude dW of the 0/1 meander added to W (V = W + dW M(t))
      ac_voltage: 4.0  # [0, 200] V
      # pump detuning sigma1: pump frequency Lambda = (2 + sigma1) omega; used when excitation.detuning_mode is 'fixed'
      detuning: -6.5e-04  # [-0.1, 0.1]
      # 'tongue_center': the pump tracks twice the electrostatically softened natural frequency (drive PLL); 'fixed': use excitation.detuning
      detuning_mode: 'tongue_center'  # one of 'tongue_center', 'fixed'
    defects:
      # relative amplitude d_rho of the 2n-th density harmonic
      density_amplitude: 0.0  # [0, 0.5]
      # phase phi_rho of the density harmonic cos(2 n phi + phi_rho)
      density_angle: 0.0  # [-6.28319, 6.28319] rad
      # relative amplitude d_E of the 2n-th Young's modulus harmonic
      stiffness_amplitude: 0.0  # [0, 0.5]
      # phase phi_E of the stiffness harmonic cos(2 n phi + phi_E)
      stiffness_angle: 0.0  # [-6.28319, 6.28319] rad
      # damping mismatch delta: the two principal damping axes have 1/Q (1 +- delta/2)
      damping_mismatch: 0.0  # [0, 1]
      # physical angle on the disk of the more strongly damped axis (1/Q (1 + delta/2))
      damping_angle: 0.0  # [-6.28319, 6.28319] rad
      # relative amplitude g of the 2n-th gap harmonic d(phi) = d (1 + g cos(2 n phi + phi_g))
      gap_amplitude: 0.0  # [0, 0.5]
      # phase phi_g of the gap harmonic cos(2 n phi + phi_g)
      gap_angle: 0.0  # [-6.28319, 6.28319] rad
    initial:
      # initial standing-wave amplitude (rim displacement / gap) at start and on reset
      amplitude: 0.05  # (0, 0.95]
      # initial physical standing-wave (antinode) angle on the disk, case frame
      pattern_angle: 0.0  # [-6.28319, 6.28319] rad
    noise:
      # white rate noise added to the readout, as angle random walk (0: the deterministic physics only; 2.9e-6 rad/s^0.5 = 0.01 deg/h^0.5)
      angle_random_walk: 0.0  # [0, 1] rad/s^0.5
    # seed of every random source (noise)
    seed: 0  # [0, 2147483647]
    # rate of the imu output and of the integration steps
    publish_rate: 200.0  # [1, 5000] Hz
    # frame_id of the published Imu (REP 145)
    frame_id: 'imu_link'  # any string
    integration:
      # largest internal RK4 step of the slow flow (a smaller one is used automatically when the linearised dynamics needs it)
      max_step: 2.5e-04  # [1e-07, 0.01] s
    rate_input:
      # 'topic': true rate from the angular_rate topic; 'profile': from rate_input.profile
      source: 'topic'  # one of 'topic', 'profile'
      # message type of the angular_rate topic (z component used)
      type: 'vector3_stamped'  # one of 'vector3_stamped', 'twist_stamped', 'imu', 'odometry'
      # built-in rate profile SPEC (same syntax as mrig-sim simulate --rate-profile), time from node start
      profile: 'constant:0.0'  # any string
      # without a rate message for this long the node holds zero rate and warns
      timeout: 0.5  # [0.001, 3600] s
      # rate commands with a larger |z| are dropped
      max_rate: 100.0  # (0, 1000] rad/s
    imu:
      # override of the z angular-velocity variance (0: computed from the model)
      angular_velocity_variance: 0.0  # [0, 1e+06] (rad/s)^2
      # variance reported for the unmeasured x/y angular velocity and roll/pitch
      unmeasured_axis_variance: 1.0e+06  # (0, 1e+12] (rad/s)^2
    time:
      # largest sim-time (/clock) step integrated at once; a larger jump is clamped with a warning (never below 3 publish periods; on the wall clock only stalls > 10 s are clamped)
      max_jump: 0.1  # [0.0001, 10] s
    recording:
      # record a rosbag2 (MCAP) bag of everything the node publishes
      enabled: false  # true or false
      # bag directory ('' = mrig_gyro_<time> in the working directory); an existing path gets a _1, _2, ... suffix, never overwritten
      path: ''  # any string
