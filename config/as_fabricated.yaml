# As-fabricated disk (issue 9 preset): the paper's Table 1 disk with realistic fabrication
# defects -- density, stiffness and gap 2n-harmonics of 3e-5..8e-5 at arbitrary angles and a
# damping mismatch of 1e-5 -- balanced by the four electrode-group trims that
# `mrig-sim balance --config config/as_fabricated.yaml` computes (Adler drift amplitude F on
# the pumped cycle 495.5 -> 1e-11 rad/s; small-amplitude split 93.03 -> 2.77 Hz).
# Open loop (whole_angle with an isotropic pump: config/realistic.yaml).  Measured drift
# figures: README, "Electronic balancing".
#   mrig-sim simulate --config config/as_fabricated.yaml --rate-profile constant:20 ...
mrig_gyro:
  ros__parameters:
    excitation:
      trim_voltages: [-0.7275398170756507, 1.3214865107417322, 0.7275398170756507, -1.3214865107417322]
    defects:
      density_amplitude: 5.0e-05
      density_angle: 1.1
      stiffness_amplitude: 8.0e-05
      stiffness_angle: -2.3
      gap_amplitude: 3.0e-05
      gap_angle: 0.4
      damping_mismatch: 1.0e-05
      damping_angle: 0.9
    initial:
      amplitude: 0.45
