"""Benchmark: cost of the analytic precession prediction for one parameter set (issue 8).

`mrig-sim analyze` builds one prediction per parameter epoch (GyroModel.precession_prediction:
ideal slow flow, pumped standing wave, phase reduction).  Prints the median wall time per
prediction over fresh models (the GyroModel itself is built outside the timed part) for the
ideal disk and each defect kind; the target is < 50 ms.  Uncached: the limit-cycle cache
(shared with the model build's second-order scale factor) is cleared before each call, so the
time is that of a new parameter set; cached: the prediction after the model build.
"""

from __future__ import annotations

import statistics
import time

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.precession import clear_limit_cycle_cache, predict_precession
from mrig_sim.params import ParameterSet

CASES = {
    "ideal": {},
    "density 3e-7": {"defects.density_amplitude": 3e-7, "defects.density_angle": 0.3},
    "stiffness 3e-6": {"defects.stiffness_amplitude": 3e-6},
    "gap 4e-4": {"defects.gap_amplitude": 4e-4, "defects.gap_angle": 1.0},
    "damping 1e-2": {"defects.damping_mismatch": 1e-2, "defects.damping_angle": 0.2},
}


def main() -> None:
    for name, over in CASES.items():
        model = GyroModel.from_parameters(ParameterSet(over))
        walls, cached = [], []
        for _ in range(20):
            clear_limit_cycle_cache()
            t0 = time.perf_counter()
            pred = predict_precession(model.basis, model.coefficients, model.flow)
            walls.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            predict_precession(model.basis, model.coefficients, model.flow)
            cached.append(time.perf_counter() - t0)
        print(f"{name:<16} F = {pred.drift_amplitude:.6g} rad/s, lock-in "
              f"{pred.lock_in_rate:.6g} rad/s: {statistics.median(walls) * 1e3:.2f} ms per "
              f"prediction uncached, {statistics.median(cached) * 1e3:.2f} ms cached "
              f"(median of 20; target < 50 ms)")


if __name__ == "__main__":
    main()
