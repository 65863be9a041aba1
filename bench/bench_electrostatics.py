"""Benchmark: cost of one slow-flow step with exact vs quartic electrostatics (issue 8).

The same limit cycle (defaults, Omega = 10 rad/s) is stepped in 1 ms node steps with
``electrostatics.model`` = quartic (straight-line compiled polynomial) and exact (numba kernel
with the 48-point fast-phase mean of the exact force).  Prints the wall time per RK4 sub-step
and per 1 ms step of each, the sub-steps per step, and the ratio exact / quartic measured in
this run (target: <= 1.5).  The numba kernel is compiled (or loaded from its cache) before
timing; the one-off load time of the first call is printed separately.
"""

from __future__ import annotations

import time

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet

STEPS = 3000


def per_step(model_name: str) -> tuple[float, float, float]:
    t0 = time.perf_counter()
    model = GyroModel.from_parameters(ParameterSet({"electrostatics.model": model_name}))
    st = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    st.step(1e-3, 10.0)
    first = time.perf_counter() - t0
    for _ in range(500):                     # settle onto the limit cycle
        st.step(1e-3, 10.0)
    best = float("inf")
    for _ in range(3):                       # best of 3 (the machine is shared)
        n0, t0 = st.substeps, time.perf_counter()
        for _ in range(STEPS):
            st.step(1e-3, 10.0)
        wall = time.perf_counter() - t0
        best = min(best, wall)
        subs = (st.substeps - n0) / STEPS
    return best / STEPS, subs, first


def main() -> None:
    results = {name: per_step(name) for name in ("quartic", "exact")}
    for name, (step, subs, first) in results.items():
        print(f"{name:<8} {step * 1e6:7.1f} us per 1 ms step, {subs:.1f} sub-steps per step, "
              f"{step / subs * 1e6:6.2f} us per sub-step (model build + first step "
              f"{first * 1e3:.0f} ms)")
    ratio = results["exact"][0] / results["quartic"][0]
    print(f"step cost exact / quartic = {ratio:.2f} (target <= 1.5)")


if __name__ == "__main__":
    main()
