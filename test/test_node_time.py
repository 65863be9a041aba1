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
MAX_JUMP = 2.0   # s
JUMP_NS = 8_000_000_000


def yaw_of(imu) -> float:
    return 2.0 * math.atan2(imu.orientation.z, imu.orientation.w)


def test_sim_time_follows_clock_pauses_and_clamps(tmp_path):
    # time.max_jump 2 s: /clock messages queued behind a node that a loaded machine stalled
    # (stalls up to ~1.4 s were seen) reach it as one step; the deliberate jump is 8 s
    values = {**PHYSICS_NOISE_OFF, "use_sim_time": True, "publish_rate": 100.0,
              "rate_input.source": "profile", "rate_input.profile": f"constant:{RATE}",
              "time.max_jump": MAX_JUMP}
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

        def caught_up() -> bool:
            """Wait until the node has stepped to the last /clock time (it lags on a loaded
            machine); after that, with /clock still, it has nothing more to publish."""
            def done():
                last = probe.last("imu")
                return last is not None and round(stamp_seconds(last) * 1e9) >= sim_ns
            return probe.wait_until(done, 10.0)

        # before /clock runs the node does not step or publish Imu
        assert probe.wait_until(lambda: clock_pub.get_subscription_count() > 0, 20.0)
        time.sleep(0.3)
        assert probe.messages["imu"] == [], "published without /clock"
        assert probe.wait_until(lambda: clock_pub.get_subscription_count() > 0, 10.0)
        tick(1.0)
        assert probe.wait_until(lambda: len(probe.messages["imu"]) > 0, 10.0)
        sim_running = sim_ns                          # the first Imu is stamped <= this
        tick(1.0)
        assert caught_up()
        running = [m for _, m in probe.messages["imu"]]
        n_before_pause = len(running)
        # --- pause: no /clock for 1.2 s -> no steps, no Imu, diagnostics still arrive -------
        diag_before = len(probe.messages["diagnostics"])
        time.sleep(1.2)
        assert len(probe.messages["imu"]) == n_before_pause
        assert len(probe.messages["diagnostics"]) > diag_before
        tick(1.0)                                     # resume
        assert caught_up()
        sim_resumed = sim_ns                          # ... and the last one this
        resumed = [m for _, m in probe.messages["imu"]][n_before_pause:]
        # --- jump of 8 s in one /clock message -> clamped to time.max_jump --------------------
        last_before_jump = probe.last("imu")
        sim_ns += JUMP_NS - 10_000_000
        tick(0.005)                                   # one /clock message: + 8 s
        assert probe.wait_until(lambda: stamp_seconds(probe.last("imu"))
                                > stamp_seconds(last_before_jump) + 7.0, 10.0)
        after_jump = probe.last("imu")
        _, _, kv = probe.wait_diagnostics(lambda lv, m, kv: kv.get("clamped time jumps") == "1")
        log = run.output()

    stamps = np.array([stamp_seconds(m) for m in running + resumed])
    yaws = np.unwrap([yaw_of(m) for m in running + resumed])
    assert 100.0 < stamps[0] < 101.5 and stamps[-1] < 104.0     # sim time, not wall time
    # yaw follows sim time: 0.5 rad/s x (sim time since the first step), pause not counted
    assert np.allclose(yaws - yaws[0], RATE * (stamps - stamps[0]), atol=1e-6)
    # ... over all the sim time published (the probe's 10 ms sleeps stretch on a loaded
    # machine: how much sim time that is, is counted, not assumed from the wall clock)
    assert stamps[0] <= sim_running * 1e-9 and stamps[-1] >= sim_resumed * 1e-9 - 1e-9
    assert yaws[-1] - yaws[0] >= RATE * (sim_resumed - sim_running) * 1e-9 - 1e-6
    assert sim_resumed - sim_running >= 500_000_000       # at least 50 /clock steps
    # paused: the first step after the pause is one /clock step (10 ms) after the last one
    # before it (a few more if the node is behind at the resume); sim time did not move
    assert stamps[n_before_pause] - stamps[n_before_pause - 1] < 0.5
    # jump: 8 s of sim time, but only max_jump = 2 s integrated
    d_yaw = yaw_of(after_jump) - yaw_of(last_before_jump)
    d_t = stamp_seconds(after_jump) - stamp_seconds(last_before_jump)
    assert d_t > 7.9
    assert d_yaw == pytest.approx(RATE * MAX_JUMP, abs=1e-6)
    assert kv["clamped time jumps"] == "1"
    assert float(kv["clamped time [s]"]) == pytest.approx(JUMP_NS * 1e-9 - MAX_JUMP, abs=0.05)
    assert "clock jumped" in log
