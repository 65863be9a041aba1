# The paper's device (Indeitsev et al. 2023, Table 1): the annular disk a = 420 um,
# b = 210 um, d = 270 nm, h = 40 um, E0 = 170 GPa, nu = 0.266, rho0 = 2329 kg/m^3, Q = 68230,
# mode n = 3, all four electrode groups at W = 10 V with the dW = 4 V meander, no defects, no
# trims, open loop.  These are the schema defaults (config/default.yaml lists every parameter);
# test/test_balance.py checks that this file loads to them.
mrig_gyro:
  ros__parameters:
    geometry:
      outer_radius: 4.2e-04
      inner_radius: 2.1e-04
      gap: 2.7e-07
      height: 4.0e-05
    material:
      youngs_modulus: 1.7e+11
      poisson_ratio: 0.266
      density: 2329.0
    resonator:
      quality_factor: 68230.0
      mode_number: 3
    electrodes:
      coverage: 1.0
    excitation:
      dc_voltage: 10.0
      ac_voltage: 4.0
      trim_voltages: [0.0, 0.0, 0.0, 0.0]
      detuning_mode: 'tongue_center'
      isotropic_pump: false
    control:
      mode: 'open_loop'
