"""The node's wall-clock tick (the deadline thread, mrig_sim/node/ticker.py) as seen from another
process: stamps on the publish-rate grid, a live publish_rate change, loss accounting.

(use_sim_time still uses /clock and the rclpy timer: test_node_time.py. A clean SIGINT/SIGTERM
with the thread running and the bag finalised: test_node_recording.py.)
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from mrig_sim.node.harness import RunningNode  # noqa: E402


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _window(probe, seconds: float):
    start = len(probe.messages["imu"])
    time.sleep(seconds)
    items = probe.messages["imu"][start:]
    return (np.array([_stamp_ns(m) for _, m in items]),
            np.array([t for t, _ in items]))


def test_thread_tick_stamps_on_the_publish_grid(tmp_path, monkeypatch):
    monkeypatch.setenv("MRIG_GYRO_TICK", "thread")     # the node process inherits it
    rate = 500.0
    period = 2_000_000                                   # ns
    values = {"publish_rate": rate, "rate_input.source": "profile",
              "rate_input.profile": "sine:0.5,0.2"}
    with RunningNode(tmp_path, values, topics=("imu", "diagnostics")) as run:
        probe = run.probe
        _, _, kv = probe.wait_diagnostics(lambda lv, m, kv: "tick driver" in kv)
        assert kv["tick driver"] == "thread, wall-clock deadlines"
        stamps, _ = _window(probe, 2.0)
        recv_wall = time.time()
        _, _, kv = probe.wait_diagnostics(
            lambda lv, m, kv, n=int(kv["imu published"]): int(kv["imu published"]) > n + 500)
        skipped = int(kv["ticks skipped (late > catch-up limit)"])
        # --- publish_rate changed live: the grid goes on at the new period ----------------
        assert probe.set({"publish_rate": 200.0})[0].successful
        assert probe.wait_until(
            lambda: np.diff([_stamp_ns(m) for _, m in probe.messages["imu"][-3:]]).tolist()
            == [5_000_000, 5_000_000], 5.0)
        slow, _ = _window(probe, 1.0)

    steps = np.diff(stamps)
    # every stamp is on the grid: exactly one period after the last one, or (after a stall
    # beyond the catch-up limit, max(0.5 s, 3 periods)) a whole number of periods, the
    # deadlines in between skipped and counted by the node
    assert np.all(steps > 0) and np.all(steps % period == 0), np.unique(steps)
    missing = int(np.sum(steps // period - 1))
    assert missing <= skipped, (missing, skipped)
    # the stamps are a grid on the node clock (mean period = 1/rate, zero jitter by
    # construction; what a subscriber sees of the scheduler is in its receive times only)
    mean = (stamps[-1] - stamps[0]) / len(steps)
    print(f"{len(stamps)} stamps in {(stamps[-1] - stamps[0]) * 1e-9:.3f} s: mean period "
          f"{mean * 1e-6:.4f} ms, {missing} deadlines skipped in the window "
          f"({skipped} since the start)")
    assert mean == pytest.approx(period * (1 + missing / len(steps)), rel=1e-12)
    # no drift from the wall clock: a grid stamp never lies ahead of the time it is received
    # (1 ms: the clock readings of two processes), and it is not left behind either
    assert stamps[-1] <= recv_wall * 1e9 + 1e6
    assert recv_wall * 1e9 - stamps[-1] < 2.0e9
    # 200 Hz after the change, on its own grid
    assert np.all(np.diff(slow) % 5_000_000 == 0) and np.median(np.diff(slow)) == 5_000_000
