# Worked yield study of the README ("Monte Carlo tolerance and yield studies"):
#   tools/netns_run.sh .venv/bin/mrig-sim sweep docs/sweep/yield_study.yaml --out /tmp/yield
# As-fabricated disks, no balancing (the electronics issue #9 adds it): 2n-th density and
# Young's-modulus harmonics with log-normal amplitudes (median 3e-10, a factor e = 2.7 per
# sigma) at uniform angles, and Q spread by +-3000 (1 sigma). Paper's voltages (10 V + 4 V).
runs: 500
seed: 2026
parameters: {excitation.dc_voltage: 10.0, excitation.ac_voltage: 4.0,
             noise.angle_random_walk: 2.9e-6}
vary:
  defects.density_amplitude: {dist: lognormal, mean: -21.93, sigma: 1.0}
  defects.density_angle: {dist: uniform, low: 0.0, high: 6.283185307}
  defects.stiffness_amplitude: {dist: lognormal, mean: -21.93, sigma: 1.0}
  defects.stiffness_angle: {dist: uniform, low: 0.0, high: 6.283185307}
  resonator.quality_factor: {dist: normal, mean: 68230, std: 3000}
protocol: {rate_profile: "constant:1", duration: 2.0, static_duration: 2.0, output_rate: 200,
           balance: false, control_mode: open_loop}
metrics: [split_hz, lock_in_rate_rad_s, drift_deg_h, scale_factor_error_ppm, arw_deg_rt_h,
          status]
limits: {lock_in_rate_rad_s: [0.0, 0.01]}
