"""The node as a process: a constant rate in, REP 145 Imu out; every rate_input.type; timeout.

Each test starts ``python -m mrig_sim.node --ros-args --params-file <tmp>`` and talks to it
from this process (rclpy, own context) inside the loopback-only namespace.
"""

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

from geometry_msgs.msg import TwistStamped, Vector3Stamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from mrig_sim.node.harness import RunningNode, stamp_seconds  # noqa: E402
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF  # noqa: E402

#: bound on the delivery latency (publish here -> applied by the node, on the node clock) of
#: the message that starts or ends a rate phase. The node applies a message at its arrival, so
#: the phase it integrates is the publisher's shifted by these latencies: typically < 1 ms on
#: loopback DDS, but the shared, loaded 2-core machine stalls a process for up to ~0.25 s (the
#: CI failures of the stiffness-defect case were latency spreads above the 20 ms this test
#: used to assume). The yaw is therefore compared with the phase the node applied, located in
#: resonator/rate (x = the true rate at every step) to within one step; this bound only checks
#: that each switch was applied after it was sent and within a second.
LATENCY_MAX = 1.0


def trapezoid(y, x) -> float:
    y, x = np.asarray(y, float), np.asarray(x, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def send(pub, z: float, duration: float, period: float = 0.01) -> float:
    """Publish Vector3Stamped(z) every ``period`` for ``duration``; returns the wall time
    (the node's clock) just before the first publish."""
    msg = Vector3Stamped()
    msg.vector.z = z
    t_first = time.time()
    end = time.monotonic() + duration
    while True:
        pub.publish(msg)
        if time.monotonic() >= end:
            return t_first
        time.sleep(period)


def yaw_of(imu) -> float:
    return 2.0 * math.atan2(imu.orientation.z, imu.orientation.w)


@pytest.mark.parametrize("defect", [0.0, 3e-8], ids=["ideal", "stiffness_defect"])
def test_constant_rate_gives_yaw_within_model_drift(tmp_path, defect):
    # resonator/rate at every step: its x is the per-step truth interpolated below
    values = {**PHYSICS_NOISE_OFF, "publish_rate": 200.0, "resonator_topics_rate": 200.0,
              "defects.stiffness_amplitude": defect,
              # timeout 5 s: a node process stalled for > 0.5 s on the loaded machine (seen)
              # applies the queued input late and would time it out in between (the timeout
              # itself: test_every_rate_input_type_drops_and_timeout)
              "noise.angle_random_walk": 1e-5, "rate_input.timeout": 5.0,
              "frame_id": "gyro_frame"}
    with RunningNode(tmp_path, values) as run:
        probe = run.probe
        pub = probe.publisher(Vector3Stamped, "angular_rate")
        assert probe.wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
        send(pub, 0.0, 0.3)
        t_on = send(pub, 0.5, 2.0)
        t_off = send(pub, 0.0, 0.3)
        t_neg = send(pub, -0.5, 0.4)
        t_neg_off = send(pub, 0.0, 0.3)

        def settled():    # the node applied the last 0 and ran 0.2 s more (it may lag here)
            got = [m for _, m in probe.messages["rate"] if stamp_seconds(m) > t_neg_off]
            return any(m.vector.x == 0.0 for m in got) and \
                stamp_seconds(got[-1]) > t_neg_off + 0.5
        assert probe.wait_until(settled, 10.0)
        imus = sorted((m for _, m in probe.messages["imu"]), key=stamp_seconds)
        rates = sorted((m for _, m in probe.messages["rate"]), key=stamp_seconds)

    t_imu = np.array([stamp_seconds(m) for m in imus])
    yaw = np.unwrap([yaw_of(m) for m in imus])
    avz = np.array([m.angular_velocity.z for m in imus])
    t_rate = np.array([stamp_seconds(m) for m in rates])
    true_rate = np.array([m.vector.x for m in rates])
    drift = np.array([m.vector.z for m in rates])

    def applied_phase(t_start, t_end, rate):
        """(start, end, uncertainty) [node clock] of the phase of ``rate`` as the node applied it: from the
        first step whose true rate is ``rate`` (sent at ``t_start``) to the first one after
        it that is not (sent at ``t_end``). A switch that arrived within step (t_k-1, t_k]
        shows at t_k, so the length is known to within the longer of the two steps."""
        k0 = int(np.searchsorted(t_rate, t_start))
        while true_rate[k0] != rate:
            k0 += 1
        k1 = k0 + int(np.argmax(true_rate[k0:] != rate))
        assert k1 > k0 and true_rate[k1] != rate
        # applied after it was sent, and within LATENCY_MAX (stamps: the node's clock, the
        # send times: this process's clock; the same host clock)
        for k, sent in ((k0, t_start), (k1, t_end)):
            assert sent <= t_rate[k] <= sent + LATENCY_MAX, (k, sent, t_rate[k])
        step = max(t_rate[k0] - t_rate[k0 - 1], t_rate[k1] - t_rate[k1 - 1])
        return t_rate[k0], t_rate[k1], step

    def yaw_change(t_start, t_end, rate, t_after):
        """Yaw change across a rate phase [t_start, t_end) vs. rate * (the phase as the node
        applied it) + drift."""
        i0 = np.searchsorted(t_imu, t_start) - 1            # last sample before the phase
        i1 = np.searchsorted(t_imu, t_end + t_after)        # a sample after it settled
        assert i0 >= 0 and i1 < len(t_imu)
        s0, s1 = t_imu[i0], t_imu[i1]
        sel = (t_rate >= s0) & (t_rate <= s1)
        d_int = trapezoid(drift[sel], t_rate[sel])
        # trapezoid error bound for an integrand monotone within each step: half its
        # variation times the step, summed
        quad = float(np.sum(0.5 * np.abs(np.diff(drift[sel])) * np.diff(t_rate[sel])))
        a0, a1, step = applied_phase(t_start, t_end, rate)
        tol = abs(rate) * step + quad + 4 * 1e-5 * math.sqrt(s1 - s0) + 1e-9
        expected = rate * (a1 - a0) + d_int
        return yaw[i1] - yaw[i0], expected, tol, d_int

    dyaw, expected, tol, d_int = yaw_change(t_on, t_off, 0.5, 0.15)
    print(f"yaw change {dyaw:.6f} rad, expected {expected:.6f} (drift {d_int:.6f}), "
          f"error {dyaw - expected:.2e}, tolerance {tol:.2e}")
    assert dyaw > 0.8                                         # +z rotation -> positive yaw
    assert abs(dyaw - expected) <= tol, (dyaw, expected, tol, d_int)
    if defect == 0.0:
        # the ideal disk turns by the true rotation: 0.5 rad/s over the publisher's window
        # [t_on, t_off) as it really was (2 s plus one 10 ms publish period, or more when this
        # test process was descheduled in its publish loop: a 2.16 s window was seen in CI),
        # shifted by the two delivery latencies (each in [0, LATENCY_MAX], checked above)
        assert abs(dyaw - 0.5 * (t_off - t_on)) <= 0.5 * (0.012 + LATENCY_MAX)
        assert abs(dyaw - expected) <= tol           # exactly the phase it applied
        assert t_off - t_on >= 2.0
    else:
        assert d_int < -4 * tol                               # the drift is real and counted
    dneg, expected_neg, tol_neg, _ = yaw_change(t_neg, t_neg_off, -0.5, 0.15)
    assert dneg < -0.15
    assert abs(dneg - expected_neg) <= tol_neg, (dneg, expected_neg, tol_neg)

    # rate output over steps entirely inside the +0.5 phase as the node applied it (20 ms
    # after its start: the readout low-pass settles in ~8 ms): 0.5 + the model's drift
    a_on, a_off, _ = applied_phase(t_on, t_off, 0.5)
    inside = (t_imu > a_on + 0.02) & (t_imu < a_off - 0.01)
    assert inside.sum() > 300
    d_inside = np.interp(t_imu[inside], t_rate, drift)
    assert np.all(avz[inside] > 0.0)
    assert abs(avz[inside].mean() - (0.5 + d_inside.mean())) < 2e-3
    assert np.allclose(np.interp(t_imu[inside], t_rate, true_rate), 0.5)

    # REP 145 fields and covariance rules on every message
    u = 1e6
    for m in imus:
        assert m.header.frame_id == "gyro_frame"
        assert m.orientation.x == 0.0 and m.orientation.y == 0.0
        assert m.angular_velocity.x == 0.0 and m.angular_velocity.y == 0.0
        assert m.linear_acceleration_covariance[0] == -1.0
        av = np.array(m.angular_velocity_covariance).reshape(3, 3)
        oc = np.array(m.orientation_covariance).reshape(3, 3)
        assert np.count_nonzero(av - np.diag(np.diag(av))) == 0
        assert np.count_nonzero(oc - np.diag(np.diag(oc))) == 0
        assert av[0, 0] == av[1, 1] == u and 0.0 < av[2, 2] < u
        assert oc[0, 0] == oc[1, 1] == u and 0.0 < oc[2, 2] < u
    # the first samples are flagged start-up (data not valid: output range^2 = 1e4 added, the
    # low-pass settles in 5 / (2 pi 100 Hz) = 8 ms); from then on the yaw variance grows with
    # time since reset
    yaw_var = np.array([m.orientation_covariance[8] for m in imus])
    yaw_var = yaw_var[np.argmax(yaw_var < 1e4):]
    assert yaw_var[-1] > yaw_var[0]
    if defect == 0.0:
        assert np.all(np.diff(yaw_var) >= 0.0)
    # timing of the stream: stamps are the node clock, about 1/publish_rate apart
    assert np.median(np.diff(t_imu)) == pytest.approx(0.005, rel=0.05)


def _rate_msg(kind: str, z: float):
    if kind == "vector3_stamped":
        msg = Vector3Stamped()
        msg.vector.z = z
    elif kind == "twist_stamped":
        msg = TwistStamped()
        msg.twist.angular.z = z
    elif kind == "imu":
        msg = Imu()
        msg.angular_velocity.z = z
    else:
        msg = Odometry()
        msg.twist.twist.angular.z = z
    return msg


_CLASSES = {"vector3_stamped": Vector3Stamped, "twist_stamped": TwistStamped, "imu": Imu,
            "odometry": Odometry}


def test_every_rate_input_type_drops_and_timeout(tmp_path):
    """All four rate_input.type values (switched live), dropped commands, timeout WARN."""
    values = {"publish_rate": 100.0, "rate_input.timeout": 0.3, "rate_input.max_rate": 10.0,
              "imu.angular_velocity_variance": 1e-4}
    with RunningNode(tmp_path, values) as run:
        probe = run.probe
        for i, kind in enumerate(_CLASSES):
            if i > 0:
                res = probe.set({"rate_input.type": kind})
                assert res[0].successful, res[0].reason
            pub = probe.publisher(_CLASSES[kind], "angular_rate")
            z = 0.1 * (i + 1)
            assert probe.wait_until(lambda pub=pub: pub.get_subscription_count() > 0, 10.0), kind

            def sees(z=z, pub=pub, kind=kind):
                pub.publish(_rate_msg(kind, z))
                m = probe.last("rate")
                return m is not None and m.vector.x == z

            assert probe.wait_until(sees, 10.0, 0.02), kind
        imu = probe.last("imu")
        assert imu.angular_velocity_covariance[8] == 1e-4       # override parameter
        # non-finite and out-of-range commands are dropped and counted; the rate is held
        for bad in (math.nan, 50.0, -math.inf):
            pub.publish(_rate_msg(kind, bad))
            pub.publish(_rate_msg(kind, 0.4))
            time.sleep(0.02)
        time.sleep(0.05)
        assert probe.last("rate").vector.x == 0.4
        level, message, kv = probe.wait_diagnostics(
            lambda lv, msg, kv: kv.get("dropped input count") == "3", 5.0)
        assert kv["dropped input count"] == "3" and kv["rate input type"] == "odometry"
        assert all(math.isfinite(m.vector.x) and abs(m.vector.x) <= 0.4
                   for _, m in probe.messages["rate"])
        # no input for > timeout: hold zero and WARN
        assert probe.wait_until(lambda: pub.publish(_rate_msg(kind, 0.45))
                                or probe.last("rate").vector.x == 0.45, 5.0, 0.02)
        pub.publish(_rate_msg(kind, 0.45))
        t_stop = time.monotonic()
        assert probe.wait_until(lambda: probe.last("rate").vector.x == 0.0, 5.0)
        assert time.monotonic() - t_stop >= 0.25
        level, message, kv = probe.wait_diagnostics(lambda lv, msg, kv: kv.get(
            "input timeout") == "true", 5.0)
        assert level == "WARN" and "input timeout" in message
        assert "dropped" in run.output()                      # throttled warning in the log
