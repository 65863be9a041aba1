"""Benchmark: cost of the ``resonator/control`` row (issue 9 item 7) against the node's step.

For the default disk, open loop and under ``control.mode: whole_angle``: the wall time of one
:func:`~mrig_sim.sensor.control_row.control_row` call and of one node step at the default
``publish_rate`` (``GyroCore.advance`` over 1/publish_rate + ``sample``), minimum over
alternating repeats (the shared machine's noise is one-sided). The row is built only on the
steps that publish the resonator topics, so its share of the step budget is
(row cost x ``resonator_topics_rate``) / (step cost x ``publish_rate``). Also prints the CDR
size of one message (the bag stores it as is, before the chunk compression).
"""

from __future__ import annotations

import time

import numpy as np

from mrig_sim.params import ParameterSet
from mrig_sim.recording import StampedLayout
from mrig_sim.sensor.control_row import control_row
from mrig_sim.sensor.core import GyroCore

CALLS, REPEATS = 400, 7


def main() -> None:
    for mode in ("open_loop", "whole_angle"):
        core = GyroCore(ParameterSet({"control.mode": mode}))
        rate = float(core.params["publish_rate"])
        topics = float(core.params["resonator_topics_rate"])
        for _ in range(200):
            core.advance(1.0 / rate, 1.0)
        row_t, step_t = [], []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            for _ in range(CALLS):
                control_row(core)
            row_t.append((time.perf_counter() - t0) / CALLS)
            t0 = time.perf_counter()
            for _ in range(CALLS):
                core.advance(1.0 / rate, 1.0)
                core.sample()
            step_t.append((time.perf_counter() - t0) / CALLS)
        row, step = min(row_t), min(step_t)
        share = row * topics / (step * rate)
        size = StampedLayout.of("std_msgs/msg/Float64MultiArray", "").size
        print(f"{mode:>11}: control_row {row * 1e6:7.1f} us, node step "
              f"{step * 1e6:7.1f} us at {rate:g} Hz; at resonator_topics_rate {topics:g} Hz "
              f"the row adds {share:.2%} to the step time; one message {size} bytes CDR "
              f"(row {np.size(control_row(core))} float64)")


if __name__ == "__main__":
    main()
