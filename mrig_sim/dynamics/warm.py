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
    _warm_batch(profile)
    return time.perf_counter() - start


def _warm_batch(profile) -> None:
    """The compiled whole-run paths of ``simulate`` and the batch bag (sensor/batch_readout.py,
    sensor/readout_kernel.py)."""
    import tempfile  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from mrig_sim.params import ParameterSet  # noqa: PLC0415
    from mrig_sim.recording.batch import write_batch_bag  # noqa: PLC0415
    from mrig_sim.sensor.run import simulate  # noqa: PLC0415

    params = ParameterSet({"noise.angle_random_walk": 1e-6})
    for extra in ({}, {"excitation.voltage_noise_density": 1e-6}):
        simulate(params.updated(extra), parse_profile_steps(), 0.01, 1000.0)
    simulate(params, profile, 0.01, 1000.0)
    with tempfile.TemporaryDirectory(prefix="mrig_warm_") as tmp:
        write_batch_bag(Path(tmp) / "bag", params, profile, 0.01, 1000.0)


def parse_profile_steps():
    """A steps profile with a knot between two samples (the split-interval path)."""
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415

    return parse_profile("steps:0@0,0.1@0.0045")


def main() -> int:
    print(f"numba kernels ready ({warm():.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
