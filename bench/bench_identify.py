"""Benchmark: device-style balancing (`mrig-sim balance --identify`, issue 9 item 3).

For each defect case: the model's trims (``dynamics/balance.py``, Newton on the phase
reduction) and the trims identified from the replica's readout
(``sensor/calibration.py``), their relative difference |t_id - t_model| / |t_model|, the
residual first harmonic of the measured drift, the number of probe sweeps, the simulated time
and the wall time of the identification (one run each, on whatever else the machine runs).
"""

from __future__ import annotations

import numpy as np

from mrig_sim.dynamics.balance import balance
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.calibration import IdentifySettings, identify_trims

CASES = {
    "density 1e-4 @ 0.7": {"defects.density_amplitude": 1e-4, "defects.density_angle": 0.7},
    "density 3e-5 @ -2.4": {"defects.density_amplitude": 3e-5, "defects.density_angle": -2.4},
    "stiffness 1e-4 @ -1.3": {"defects.stiffness_amplitude": 1e-4,
                              "defects.stiffness_angle": -1.3},
    "stiffness 5e-5 @ 0.9": {"defects.stiffness_amplitude": 5e-5, "defects.stiffness_angle": 0.9},
    "gap 1e-4 @ 2.2": {"defects.gap_amplitude": 1e-4, "defects.gap_angle": 2.2},
    "gap 3e-4 @ -1.1": {"defects.gap_amplitude": 3e-4, "defects.gap_angle": -1.1},
    "combined (+ damping 1e-5)": {
        "defects.density_amplitude": 3e-5, "defects.density_angle": 0.7,
        "defects.stiffness_amplitude": 8e-5, "defects.stiffness_angle": 2.0,
        "defects.gap_amplitude": 5e-5, "defects.gap_angle": -0.4,
        "defects.damping_mismatch": 1e-5, "defects.damping_angle": 0.3},
}


def main() -> None:
    print(f"bound on the simulated time: {IdentifySettings().max_simulated_time():.1f} s")
    print(f"{'case':<28} {'F before':>9} {'|t_model|':>9} {'rel diff':>9} {'residual':>9} "
          f"{'sweeps':>6} {'sim [s]':>7} {'wall [s]':>8}")
    for name, values in CASES.items():
        params = ParameterSet(values)
        model = GyroModel.from_parameters(params)
        expected = balance(model.basis, model.config)
        res = identify_trims(params)
        t_model = np.array(expected.trim_voltages)
        rel = np.linalg.norm(np.array(res.trim_voltages) - t_model) / np.linalg.norm(t_model)
        print(f"{name:<28} {expected.drift_amplitude_before_rad_s:>9.4g} "
              f"{np.linalg.norm(t_model):>9.4g} {rel:>9.2e} "
              f"{res.residual_drift_amplitude_rad_s:>9.2e} {res.measurements:>6d} "
              f"{res.simulated_time_s:>7.2f} {res.wall_time_s:>8.2f}"
              + ("" if res.converged else "  NOT converged"))


if __name__ == "__main__":
    main()
