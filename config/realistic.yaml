# Realistic as-fabricated disk under whole-angle control (issue 9 item 8; docs/model.md 17):
# the paper's Table 1 disk with density, stiffness and gap 2n-harmonics of 1e-5..8e-5 at
# arbitrary angles and a damping mismatch of 1e-5, with
#   * the isotropic pump (each group's meander amplitude equalises its pump, 17.4),
#   * the group trims of `mrig-sim balance --config config/realistic.yaml` (Newton on the
#     Adler amplitude F of the pumped cycle: 717.5 -> 1e-10 rad/s; small-amplitude split
#     134.7 -> 20.1 Hz),
#   * control.mode whole_angle: amplitude loop at the balance's cycle amplitude (0.44465; the
#     trims' force depends on the amplitude, so balance and loop share it) and quadrature loop
#     at k_Q = 1000 1/s (limit |lambda_q| + omega_f = 1674 1/s).
# Measured drift figures: README, "Whole-angle control".
#   mrig-sim simulate --config config/realistic.yaml --rate-profile constant:1 --duration 14 --json
mrig_gyro:
  ros__parameters:
    excitation:
      isotropic_pump: true
      trim_voltages: [-1.0595120044004196, 2.0390638916452826, 1.0595120044004196, -2.0390638916452826]
    defects:
      density_amplitude: 8.0e-05
      density_angle: 1.1
      stiffness_amplitude: 3.0e-05
      stiffness_angle: -2.3
      gap_amplitude: 1.0e-05
      gap_angle: 0.4
      damping_mismatch: 1.0e-05
      damping_angle: 0.9
    control:
      mode: whole_angle
      amplitude_setpoint: 0.4446484596771405
      quadrature_gain: 1000.0
    initial:
      amplitude: 0.44
