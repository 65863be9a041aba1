"""Benchmark: cost of the whole-angle loops per slow-flow step (issue 9: < 30 % added).

The same disk (the default, and the default with unequal trims) stepped in 1 ms steps at
Omega = 1 rad/s from its steady state, open loop and under ``control.mode: whole_angle``;
alternating repetitions (40 x 200 steps), the minimum wall time of each (the shared
machine's noise is one-sided); the third case has a damping mismatch 1e-2 and
``control.damping_compensation`` under whole_angle (docs/model.md 17.8).  Prints us per 1 ms
step, sub-steps per step and the ratio.
"""

from __future__ import annotations

import time

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet

#: short alternating slices, many of them: the minimum of each catches an unpreempted slice
#: on the shared machine (load 7-10 on 2 cores when measured)
STEPS, REPEATS = 200, 40


def stepper(mode: str, extra: dict) -> SlowFlowStepper:
    if mode == "open_loop":             # control.* extras (damping compensation) need the loops
        extra = {k: v for k, v in extra.items() if not k.startswith("control.")}
    model = GyroModel.from_parameters(ParameterSet({"control.mode": mode,
                                                    "initial.amplitude": 0.4, **extra}))
    st = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    st.set_control(model.control)
    for _ in range(300):                 # onto the steady state
        st.step(1e-3, 1.0)
    return st


def timed(st: SlowFlowStepper) -> tuple[float, float]:
    n0, t0 = st.substeps, time.perf_counter()
    for _ in range(STEPS):
        st.step(1e-3, 1.0)
    return (time.perf_counter() - t0) / STEPS, (st.substeps - n0) / STEPS


def main() -> None:
    cases = {"default disk": {},
             "trimmed disk": {"excitation.trim_voltages": (-0.7, 1.3, 0.7, -1.3)},
             "damping-compensated disk": {"defects.damping_mismatch": 1e-2,
                                          "control.damping_compensation": True}}
    for name, extra in cases.items():
        steppers = {mode: stepper(mode, extra) for mode in ("open_loop", "whole_angle")}
        best = {mode: (1e9, 0.0) for mode in steppers}
        for _ in range(REPEATS):
            for mode, st in steppers.items():
                wall, subs = timed(st)
                if wall < best[mode][0]:
                    best[mode] = (wall, subs)
        (w0, s0), (w1, s1) = best["open_loop"], best["whole_angle"]
        print(f"{name}: open_loop {w0 * 1e6:.1f} us per 1 ms step ({s0:.0f} sub-steps, "
              f"{w0 / s0 * 1e6:.2f} us each), "
              f"whole_angle {w1 * 1e6:.1f} us ({s1:.0f} sub-steps, {w1 / s1 * 1e6:.2f} us each): "
              f"ratio per step {w1 / w0:.3f}, per sub-step {(w1 / s1) / (w0 / s0):.3f}")


if __name__ == "__main__":
    main()
