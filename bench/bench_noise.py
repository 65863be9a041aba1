"""Benchmark: cost of the noise sources per node step (GyroCore advance + sample at 1 kHz).

Prints, measured in one run (interleaved rounds, best of each, so that machine load affects
every variant alike): microseconds per 1 ms step with every noise source off, with the
thermomechanical SDE only, with the readout chain only, with both (the default) and with the
DC-bias voltage noise on top (off by default), and the ratio to the noise-off cost.  Issue 10 asks for < 30 % added.
"""

from __future__ import annotations

import time

from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore

VARIANTS = {
    "noise off": {"noise.thermomechanical": False, "noise.readout": False},
    "thermomechanical only": {"noise.readout": False},
    "readout chain only": {"noise.thermomechanical": False},
    "both (default)": {},
    "default + voltage noise": {"excitation.voltage_noise_density": 1e-7},
}
STEPS = 3000
ROUNDS = 5


def per_step(core: GyroCore) -> float:
    t0 = time.perf_counter()
    for _ in range(STEPS):
        core.advance(1e-3, 1.0)
        core.sample()
    return (time.perf_counter() - t0) / STEPS * 1e6


def main() -> None:
    cores = {}
    for name, extra in VARIANTS.items():
        core = GyroCore(ParameterSet({"publish_rate": 1000.0, **extra}))
        for _ in range(500):                    # onto the limit cycle
            core.advance(1e-3, 1.0)
            core.sample()
        cores[name] = core
    best = {name: float("inf") for name in VARIANTS}
    for _ in range(ROUNDS):
        for name, core in cores.items():
            best[name] = min(best[name], per_step(core))
    base = best["noise off"]
    for name, us in best.items():
        print(f"{name:24s} {us:7.1f} us per 1 ms step   x{us / base:.3f}")


if __name__ == "__main__":
    main()
