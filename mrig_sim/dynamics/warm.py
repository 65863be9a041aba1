"""Compile (or load) every numba kernel once, so the node and ``simulate`` start warm.

``python -m mrig_sim.dynamics.warm`` (run by ``make setup``): each specialisation the package
uses -- quartic and exact fields, noise on and off, the per-step path, the whole-run call and
the ensemble -- is called once; numba writes it to its cache (:mod:`.numba_cache`).
"""

from __future__ import annotations

import sys
import time


def warm() -> float:
    """Call every kernel once; returns the wall time [s]."""
    start = time.perf_counter()
    from mrig_sim.params import ParameterSet  # noqa: PLC0415
    from mrig_sim.sensor.batch_kernel import integrate_run, run_ensemble  # noqa: PLC0415
    from mrig_sim.sensor.core import GyroCore  # noqa: PLC0415
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415

    profile = parse_profile("constant:0.1")
    for extra in ({}, {"electrostatics.model": "quartic"},
                  {"excitation.voltage_noise_density": 1e-6},
                  {"noise.thermomechanical": False}):
        params = ParameterSet(extra)
        core = GyroCore(params)
        core.advance(1e-3, 0.1, 0.2)
        core.advance(1e-3, 0.2, 0.2, max_substeps=2)
        core.sample()
        integrate_run(params, profile, 0.005, 1000.0, model=core.model)
    run_ensemble([{"seed": 1}], profile, 0.002, 1000.0)
    return time.perf_counter() - start


def main() -> int:
    print(f"numba kernels ready ({warm():.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
