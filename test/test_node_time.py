"""use_sim_time: the model advances with /clock, not at all while it is paused, and a jump is
clamped to time.max_jump (with a warning). The rate comes from a built-in profile."""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from rosgraph_msgs.msg import Clock  # noqa: E402

from mrig_sim.node.harness import RunningNode, stamp_seconds  # noqa: E402
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF  # noqa: E402

RATE = 0.5   # rad/s, profile constant:0.5


def yaw_of(imu) -> float:
    return 2.0 * math.atan2(imu.orientation.z, imu.orientation.w)


def test_sim_time_follows_clock_pauses_and_clamps(tmp_path):
    values = {**PHYSICS_NOISE_OFF, "use_sim_time": True, "publish_rate": 100.0, "rate_input.source": "profile",
              "rate_input.profile": f"constant:{RATE}", "time.max_jump": 0.1}
    with RunningNode(tmp_path, values, wait_key=None,
                     topics=("imu", "rate", "diagnostics")) as run:
        probe = run.probe
        clock_pub = probe.publisher(Clock, "/clock")
        sim_ns = 100_000_000_000          # sim time starts at 100 s

        def tick(seconds: float, step_ns: int = 10_000_000) -> None:
            nonlocal sim_ns
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                sim_ns += step_ns
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(sim_ns, 1_000_000_000)
                clock_pub.publish(msg)
                time.sleep(step_ns / 1e9)

        # before /clock runs the node does not step or publish Imu
        assert probe.wait_until(lambda: clock_pub.get_subscription_count() > 0, 20.0)
        time.sleep(0.3)
        assert probe.messages["imu"] == [], "published without /clock"
        assert probe.wait_until(lambda: clock_pub.get_subscription_count() > 0, 10.0)
        tick(1.0)
        assert probe.wait_until(lambda: len(probe.messages["imu"]) > 0, 10.0)
        tick(1.0)
        time.sleep(0.1)
        running = [m for _, m in probe.messages["imu"]]
        n_before_pause = len(running)
        # --- pause: no /clock for 1.2 s -> no steps, no Imu, diagnostics still arrive -------
        diag_before = len(probe.messages["diagnostics"])
        time.sleep(1.2)
        assert len(probe.messages["imu"]) == n_before_pause
        assert len(probe.messages["diagnostics"]) > diag_before
        tick(1.0)                                     # resume
        time.sleep(0.1)
        resumed = [m for _, m in probe.messages["imu"]][n_before_pause:]
        # --- jump of 5 s in one /clock message -> clamped to time.max_jump --------------------
        last_before_jump = probe.last("imu")
        tick(0.02, step_ns=5_000_000_000)
        assert probe.wait_until(lambda: stamp_seconds(probe.last("imu"))
                                > stamp_seconds(last_before_jump) + 4.0, 5.0)
        after_jump = probe.last("imu")
        _, _, kv = probe.wait_diagnostics(lambda lv, m, kv: kv.get("clamped time jumps") == "1")
        log = run.output()

    stamps = np.array([stamp_seconds(m) for m in running + resumed])
    yaws = np.unwrap([yaw_of(m) for m in running + resumed])
    assert 100.0 < stamps[0] < 101.5 and stamps[-1] < 104.0     # sim time, not wall time
    # yaw follows sim time: 0.5 rad/s x (sim time since the first step), pause not counted
    assert np.allclose(yaws - yaws[0], RATE * (stamps - stamps[0]), atol=1e-6)
    assert yaws[-1] - yaws[0] > 0.9 * RATE * 2.5
    # paused: the wall-clock pause of 1.2 s added nothing
    assert stamps[n_before_pause] - stamps[n_before_pause - 1] < 0.05
    # jump: 5 s of sim time, but only max_jump = 0.1 s integrated
    d_yaw = yaw_of(after_jump) - yaw_of(last_before_jump)
    d_t = stamp_seconds(after_jump) - stamp_seconds(last_before_jump)
    assert d_t > 4.9
    assert d_yaw == pytest.approx(RATE * 0.1, abs=1e-6)
    assert kv["clamped time jumps"] == "1" and float(kv["clamped time [s]"]) > 4.8
    assert "clock jumped" in log
