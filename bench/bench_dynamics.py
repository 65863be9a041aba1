"""Benchmark: slow-flow stepping speed, real-time factor of `simulate`, averaged vs full ODE.

Prints (issue 3):
* RK4 sub-steps per second of one trajectory and the cost of one node step (1 ms);
* real-time factor of `mrig_sim.sensor.run.simulate` at 1 kHz output (simulated / wall time);
* averaged model vs the full fast modal ODE (`--model full`) for the same simulated time:
  wall-time ratio and the precession-rate error of each against eta * Omega.
"""

from __future__ import annotations

import time

import numpy as np

from mrig_sim.sensor.core import PHYSICS_NOISE_OFF
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.run import simulate
from mrig_sim.dynamics.stepper import SlowFlowStepper


def stepping() -> None:
    model = GyroModel.from_parameters(ParameterSet())
    st = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    for _ in range(300):               # settle onto the limit cycle
        st.step(1e-3, 10.0)
    n0, t0 = st.substeps, time.perf_counter()
    for _ in range(2000):
        st.step(1e-3, 10.0)
    wall = time.perf_counter() - t0
    subs = st.substeps - n0
    print(f"slow flow: {subs / wall:,.0f} RK4 sub-steps/s, {subs / 2.0:,.0f} sub-steps per "
          f"simulated s, one 1 ms node step {wall / 2000 * 1e6:.1f} us "
          f"(stepper alone: {wall / 2.0 * 1e3:.1f} ms wall per simulated s, "
          f"real-time factor {2.0 / wall:.0f}x)")
    core = GyroCore(ParameterSet())
    t0 = time.perf_counter()
    for _ in range(2000):
        core.advance(1e-3, 10.0)
        core.sample()
    wall = time.perf_counter() - t0
    print(f"GyroCore advance + sample at 1 kHz: {wall / 2000 * 1e6:.1f} us per step "
          f"({wall / 2.0 * 100:.1f} % of one core at 1 kHz)")


def realtime_factor() -> None:
    t0 = time.perf_counter()
    res = simulate(ParameterSet(), parse_profile("steps:0@0,10@1,-5@2"), 3.0, 1000.0)
    wall = time.perf_counter() - t0
    print(f"simulate, 3 s at 1 kHz output: wall {wall:.2f} s, real-time factor "
          f"{3.0 / wall:.1f}x (aim 1000x), status {res.status}")


def averaged_vs_full() -> None:
    rate, duration = 10.0, 2e-3
    # noise off: the comparison is of the deterministic precession; 5 kHz output (the averaged
    # model's output rate is the node's publish_rate, at most 5 kHz): 10 samples over 2 ms
    params = ParameterSet({**PHYSICS_NOISE_OFF, "initial.amplitude": 0.5})
    out = {}
    for model in ("averaged", "full"):
        t0 = time.perf_counter()
        res = simulate(params, parse_profile(f"constant:{rate}"), duration, 5000.0, model)
        wall = time.perf_counter() - t0
        slope = np.polyfit(res.time, res.modal_angle, 1)[0]
        err = abs(slope / (res.model.coefficients.eta * rate) - 1.0)
        out[model] = (wall, err)
        print(f"{model:>8}: {duration * 1e3:.0f} ms simulated in {wall:.3f} s; precession rate "
              f"rel. error vs eta*Omega {err:.1e}")
    print(f"speed-up averaged / full: {out['full'][0] / out['averaged'][0]:,.0f}x for the same "
          f"simulated time (the full run's error is the O(epsilon) ripple of the fast terms)")


if __name__ == "__main__":
    stepping()
    realtime_factor()
    averaged_vs_full()
