# README "Worked yield study II: as-fabricated disks, balancing and whole-angle control" (balanced, whole_angle):
#   tools/netns_run.sh .venv/bin/mrig-sim sweep docs/sweep/fab_whole_angle.yaml --out /tmp/fab_whole_angle
# As-fabricated tolerances: 2n-th density, Young's-modulus and gap harmonics, log-normal
# amplitudes with median 3.2e-5 and sigma 0.59 in ln (1e-5 .. 1e-4 is +-2 sigma), uniform
# angles; Q = 68230 +- 3000; the paper's voltages (10 V + 4 V).  The four SPECs of the study
# (fab_open, fab_balanced, fab_trim10mv, fab_whole_angle) share the seed, so run i is the same disk in each.
runs: 500
seed: 2027
parameters: {excitation.dc_voltage: 10.0, excitation.ac_voltage: 4.0, excitation.isotropic_pump: true,
             noise.angle_random_walk: 2.9e-6}
vary:
  defects.density_amplitude: {dist: lognormal, mean: -10.36, sigma: 0.59}
  defects.density_angle: {dist: uniform, low: 0.0, high: 6.283185307}
  defects.stiffness_amplitude: {dist: lognormal, mean: -10.36, sigma: 0.59}
  defects.stiffness_angle: {dist: uniform, low: 0.0, high: 6.283185307}
  defects.gap_amplitude: {dist: lognormal, mean: -10.36, sigma: 0.59}
  defects.gap_angle: {dist: uniform, low: 0.0, high: 6.283185307}
  resonator.quality_factor: {dist: normal, mean: 68230, std: 3000}
  # appended (the draws above stay those of study II): 1/Q mismatch, median 1e-3
  defects.damping_mismatch: {dist: lognormal, mean: -6.908, sigma: 1.0}
  defects.damping_angle: {dist: uniform, low: 0.0, high: 6.283185307}
protocol: {rate_profile: "constant:1", duration: 2.0, output_rate: 200, balance: true,
           control_mode: whole_angle}
metrics: [split_hz, lock_in_rate_rad_s, drift_deg_h, scale_factor_error_ppm, status]
limits: {lock_in_rate_rad_s: [0.0, 0.01], drift_deg_h: [-10.0, 10.0]}
