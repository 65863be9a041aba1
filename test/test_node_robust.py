"""Issue 14: the node under abuse -- input type switches, parameter sets that would freeze it,
models that cannot be built, unknown names, lost input, SIGKILL, a seeded parameter fuzz.

Every test runs the real node as its own process (``RunningNode``) and talks to it over DDS on
loopback, as ``ros2 param`` / ``ros2 topic`` would.
"""

from __future__ import annotations

import math
import os
import random
import signal
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

import rclpy  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from mrig_sim.sensor.core import PHYSICS_NOISE_OFF  # noqa: E402
from mrig_sim.node.harness import NodeProcess, RunningNode, stamp_seconds, \
    write_params_file  # noqa: E402

#: the four in-range values of issue 14 item 2 that froze the node for seconds
FREEZING = {
    "detuning 0.1": {"excitation.detuning_mode": "fixed", "excitation.detuning": 0.1},
    "detuning 0.01": {"excitation.detuning_mode": "fixed", "excitation.detuning": 0.01},
    "max_step 1e-6": {"integration.max_step": 1e-6},
    "max_step 1e-7": {"integration.max_step": 1e-7},
    "Q 1e-300": {"resonator.quality_factor": 1e-300},
}


class _Publishers:
    """Rate publishers in a second DDS participant (own context): DDS refuses two types on one
    topic within a participant, so the Vector3Stamped one lives in the probe and the
    TwistStamped one here."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("rate_source_2", context=self.context)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.twist = self.node.create_publisher(TwistStamped, "/angular_rate", qos)

    def close(self):
        self.node.destroy_node()
        self.context.try_shutdown()


def test_rate_input_type_switches_with_two_publishers(tmp_path):
    """Item 1: 40 run-time switches of rate_input.type while a Vector3Stamped (+0.5 rad/s) and a
    TwistStamped (-0.3 rad/s) publisher both send at 100 Hz: the node stays up and its true
    rate follows the selected type (before the fix a message still queued on the old
    subscription ended the node with AttributeError, 7 times in 60 switches)."""
    values = {"publish_rate": 100.0, "rate_input.type": "vector3_stamped"}
    with RunningNode(tmp_path, values, topics=("rate", "diagnostics"), wait_key="rate") as run:
        probe = run.probe
        vec_pub = probe.publisher(Vector3Stamped, "angular_rate")
        other = _Publishers()
        stop = [False]
        import threading

        def pump():
            vec, tw = Vector3Stamped(), TwistStamped()
            vec.vector.z, tw.twist.angular.z = 0.5, -0.3
            while not stop[0]:
                now = probe.node.get_clock().now().to_msg()
                vec.header.stamp = tw.header.stamp = now
                vec_pub.publish(vec)
                other.twist.publish(tw)
                time.sleep(0.01)

        thread = threading.Thread(target=pump, daemon=True)
        thread.start()
        followed, slowest = 0, 0.0
        try:
            for i in range(40):
                kind, want = (("twist_stamped", -0.3) if i % 2 == 0
                              else ("vector3_stamped", 0.5))
                res = probe.set({"rate_input.type": kind})
                assert res[0].successful, res[0].reason
                # follow: the published true rate becomes the selected publisher's value; the
                # switch makes a new subscription, which the publisher must discover first
                # (asynchronous; one of 40 took > 3 s in a CI run), hence 10 s
                t0 = time.monotonic()
                ok = probe.wait_until(
                    lambda want=want: (m := probe.last("rate")) is not None
                    and abs(m.vector.x - want) < 1e-12, 10.0)
                slowest = max(slowest, time.monotonic() - t0)
                followed += ok
                assert run.proc.alive(), run.output()
                time.sleep(0.02 * (i % 5))      # switch at different phases of the stream
        finally:
            stop[0] = True
            thread.join(timeout=2.0)
            other.close()
        assert run.proc.alive(), run.output()
        assert followed == 40
        _, _, kv = probe.wait_diagnostics(lambda lv, m, kv: "input ignored after a type change"
                                          in kv, 5.0)
        print(f"40 switches followed (slowest {slowest:.2f} s); "
              f"{kv['input ignored after a type change']} queued "
              f"messages of the old type ignored")
        assert "Traceback" not in run.output()
        assert run.proc.stop() == 0


def _imu_gap_max(probe, since: float) -> float:
    recv = [t for t, _ in probe.messages["imu"] if t >= since]
    return float(np.max(np.diff(recv))) if len(recv) > 1 else math.inf


@pytest.mark.parametrize("label", list(FREEZING))
def test_freezing_values_are_rejected_and_node_stays_responsive(tmp_path, label):
    """Item 2: each value that froze the node is rejected with a reason naming it; the
    parameter service answers within 1 s, Imu keeps flowing (gaps < 1 s) and SIGINT ends the
    node within 5 s. Also at start-up: exit 2 with the same one-line reason."""
    values = FREEZING[label]
    with RunningNode(tmp_path, {"publish_rate": 100.0}, topics=("imu", "diagnostics")) as run:
        probe = run.probe
        probe.set({"publish_rate": 100.0})          # services discovered before timing
        t0 = time.monotonic()
        res = probe.set(values, atomically=True)
        answer_s = time.monotonic() - t0
        assert not res.successful
        for name in values:
            if name != "excitation.detuning_mode":
                assert name in res.reason, res.reason
        assert "compute budget" in res.reason
        assert answer_s < 1.0
        time.sleep(1.0)
        gap = _imu_gap_max(probe, t0)
        assert gap < 1.0, gap
        t1 = time.monotonic()
        probe.get(["integration.max_step"])
        get_s = time.monotonic() - t1
        assert get_s < 1.0
        assert probe.get(list(values)) == [
            {"excitation.detuning_mode": "tongue_center", "excitation.detuning": -6.5e-4,
             "integration.max_step": 2.5e-4, "resonator.quality_factor": 68230.0}[n]
            for n in values]
        t2 = time.monotonic()
        assert run.proc.stop(signal.SIGINT, timeout=5.0) == 0
        stop_s = time.monotonic() - t2
        assert stop_s < 5.0
    print(f"{label}: answer {answer_s * 1e3:.0f} ms, get {get_s * 1e3:.0f} ms, imu gap max "
          f"{gap * 1e3:.0f} ms, SIGINT -> exit in {stop_s:.2f} s; reason: {res.reason}")
    # the same values at start-up: exit 2 with one line naming them
    path = write_params_file(tmp_path / "bad.yaml", values)
    proc = NodeProcess(path)
    try:
        code = proc.proc.wait(timeout=30.0)
    finally:
        proc.stop()
    out = proc.output()
    assert code == 2, out
    assert "compute budget" in out and any(n in out for n in values)


def test_model_that_cannot_be_built_is_rejected_or_reported(tmp_path):
    """Item 5: youngs_modulus / gap / density at 1e-300 are rejected before the answer (scaled
    prediction: pull-in or compute budget); inner_radius 1e-300 (a new shape: only the worker
    can tell) is answered 'pending', then reported failed: ERROR naming it in /diagnostics, the
    value reverted; the ERROR clears with the next good model."""
    with RunningNode(tmp_path, {"publish_rate": 50.0}, topics=("imu", "diagnostics")) as run:
        probe = run.probe
        for name in ("material.youngs_modulus", "geometry.gap", "material.density"):
            res = probe.set({name: 1e-300})
            assert not res[0].successful, name
            assert name in res[0].reason, res[0].reason
            print(f"{name}=1e-300 -> {res[0].reason}")
        assert probe.get(["material.youngs_modulus"]) == [170e9]
        # (rclpy 7.1.6 replaces the reason of a successful result by '': the answer cannot
        # say 'pending'; the pending change shows in /diagnostics and the failure follows)
        res = probe.set({"geometry.inner_radius": 1e-300})[0]
        assert res.successful
        level, message, _ = probe.wait_diagnostics(
            lambda lv, m, kv: lv == "ERROR" and "geometry.inner_radius" in m, 10.0)
        assert level == "ERROR" and "reverted" in message, message
        assert probe.get(["geometry.inner_radius"]) == [210e-6]
        print(f"inner_radius=1e-300 -> successful, then: {message}")
        # the ERROR stays until the next good model (here: a good structure change) or reset
        res = probe.set({"geometry.inner_radius": 200e-6})[0]
        assert res.successful
        level, message, kv = probe.wait_diagnostics(
            lambda lv, m, kv: lv != "ERROR" and kv.get("model rebuilds") == "1", 10.0)
        assert level != "ERROR", message
        # failure again, then ~/reset clears it
        probe.set({"geometry.inner_radius": 1e-300})
        probe.wait_diagnostics(lambda lv, m, kv: lv == "ERROR", 10.0)
        assert probe.reset().success
        level, message, _ = probe.wait_diagnostics(lambda lv, m, kv: lv != "ERROR", 5.0)
        assert level != "ERROR", message
        assert run.proc.alive()


def test_structure_change_to_an_invalid_model_is_reverted_without_tick_errors(tmp_path):
    """The seeded fuzz's outer radius 0.0866 m at W = 61 V with voltage noise: the tongue
    centre resolves to sigma1 = -0.55, outside the excitation.detuning range.  The structure
    change is answered 'pending', the rebuild refuses the model (ERROR naming
    excitation.dc_voltage and the range), the value is reverted and the node keeps
    publishing with no exception in a tick.  Before the fix the model was built, and its
    voltage-noise field (an Excitation holding the resolved detuning, validated against the
    user range) raised 'excitation.detuning out of range' in every tick: the change was never
    applied nor reverted, the rebuild was re-submitted each tick."""
    values = {"publish_rate": 50.0, "excitation.dc_voltage": 61.18,
              "excitation.voltage_noise_density": 1e-4}
    with RunningNode(tmp_path, values, topics=("imu", "diagnostics")) as run:
        probe = run.probe
        assert probe.wait_for("imu", 5, 10.0)
        assert probe.set({"geometry.outer_radius": 0.0866})[0].successful     # pending
        level, message, _ = probe.wait_diagnostics(
            lambda lv, m, kv: lv == "ERROR" and "geometry.outer_radius" in m, 30.0)
        assert "reverted" in message and "excitation.dc_voltage" in message, message
        assert "[-0.1, 0.1]" in message, message
        assert probe.get(["geometry.outer_radius"]) == [420e-6]
        assert probe.wait_for("imu", 25, 10.0)
        kv = probe.wait_diagnostics(lambda lv, m, kv: kv.get("pending parameter change")
                                    == "none" and kv.get("rebuild in progress") == "false",
                                    10.0)[2]
        assert kv["status"] == "ok" and kv["model rebuilds"] == "0", kv
        assert run.proc.alive()
    out = run.output()
    assert "_on_step failed" not in out and "Traceback" not in out, out[-3000:]


def _children(pid: int) -> list[int]:
    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [int(c) for c in f.read().split()]
        except OSError:
            pass
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_worker_exits_with_a_sigkilled_node(tmp_path):
    """Item 9: SIGKILL of the node right after start (worker still warming up) and during a
    rebuild: the rebuild worker is gone within 0.2 s (it had outlived the node by 0.5-2 s)."""
    for during_rebuild in (False, True):
        run = RunningNode(tmp_path / str(during_rebuild), {"publish_rate": 50.0},
                          topics=("imu",))
        try:
            workers = _children(run.proc.pid)
            assert len(workers) == 1, workers
            if during_rebuild:
                time.sleep(2.0)
                run.probe.set({"geometry.outer_radius": 430e-6})
            run.proc.proc.send_signal(signal.SIGKILL)
            run.proc.proc.wait(timeout=5.0)
            t0 = time.monotonic()
            gone = run.probe.wait_until(lambda: not _alive(workers[0]), 5.0, 0.005)
            after = time.monotonic() - t0
        finally:
            run.close()
        print(f"SIGKILL {'during a rebuild' if during_rebuild else 'at start'}: worker gone "
              f"after {after * 1e3:.0f} ms")
        assert gone and after < 0.2, after


def test_lost_input_is_counted_from_stamp_gaps(tmp_path):
    """Item 10: a 200 Hz rate stream with every 10th message withheld (stamps regular): the
    diagnostics count the missing messages from the stamp gaps; reordered stamps are counted."""
    with RunningNode(tmp_path, {"publish_rate": 50.0}, topics=("diagnostics",),
                     wait_key="diagnostics") as run:
        probe = run.probe
        pub = probe.publisher(Vector3Stamped, "angular_rate")
        assert probe.wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
        msg = Vector3Stamped()
        msg.vector.z = 0.1
        base = time.time_ns()
        withheld = sent = 0
        for i in range(400):
            if i % 10 == 9 and i > 20:
                # the last one (i = 399) has no successor: a loss after the last message
                # cannot be known (README), so it is not expected in the count
                withheld += i < 399
                continue
            t = base + i * 5_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            pub.publish(msg)
            sent += 1
            time.sleep(0.005)
        for back in (1, 2):         # two stamps that go back
            t = base + (400 - 10 * back) * 5_000_000
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            pub.publish(msg)
        _, _, kv = probe.wait_diagnostics(
            lambda lv, m, kv: int(kv.get("input stamps out of order", 0)) >= 2, 5.0)
        received = int(kv["input messages received"])
        lost = int(kv["input lost (stamp gaps)"])
        print(f"withheld {withheld}, received {received}, counted lost {lost}, DDS "
              f"message_lost {kv['input lost (DDS message_lost)']}")
        # best effort on loopback can lose a few of its own: each is counted as well, except
        # one lost before the first or after the last received message (not knowable)
        dds_lost = sent - (received - 2)
        assert withheld + dds_lost - 2 <= lost <= withheld + dds_lost
        if dds_lost == 0:
            assert lost == withheld
        assert int(kv["input stamps out of order"]) == 2


def test_seeded_parameter_fuzz(tmp_path):
    """~200 random set_parameters calls (seeded): in-range, out-of-range, wrong-typed, NaN,
    extreme and unknown values, single and atomic. No crash, no NaN published, a rejected
    atomic request changes nothing, and the node answers and publishes afterwards."""
    from mrig_sim.params import ALL_SPECS

    rng = random.Random(1414)
    specs = [s for s in ALL_SPECS if not s.name.startswith("recording.")]
    extremes = [0.0, -0.0, 1e-300, -1e-300, 1e300, math.nan, math.inf, -math.inf, 1e-7, 0.1,
                -1.0, 5e3]

    def value_for(spec):
        roll = rng.random()
        if roll < 0.1:
            return rng.choice(["x", True, 3, 2.5, ""])
        if spec.kind == "float":
            if roll < 0.5 and spec.minimum is not None and spec.maximum is not None:
                lo, hi = spec.minimum, spec.maximum
                return lo + (hi - lo) * rng.random()
            return rng.choice(extremes)
        if spec.kind == "int":
            return rng.choice([spec.default, 0, 1, 2, 5, 25, -3, 2**31 - 1])
        if spec.kind == "bool":
            return rng.choice([True, False])
        if spec.choices:
            return rng.choice(list(spec.choices) + ["nope"])
        if spec.name == "rate_input.profile":
            return rng.choice(["constant:0.5", "sine:1,2", "wobble", "steps:0,1@1", ""])
        return rng.choice(["imu_link", "", "a b"])

    values = {"publish_rate": 100.0}
    with RunningNode(tmp_path, values, topics=("imu", "rate", "diagnostics")) as run:
        probe = run.probe
        names = [s.name for s in ALL_SPECS]
        structure = {s.name for s in ALL_SPECS if s.group == "structure"}
        counts = {"accepted": 0, "rejected": 0}

        def settle():
            for _ in range(30):     # ~1 s per diagnostics message; a mode_number re-solve takes seconds under load
                probe.wait_for("diagnostics", 1, 3.0)
                kv = probe.diagnostics()[2]
                if kv.get("rebuild in progress") == "false" and \
                        kv.get("pending parameter change") == "none":
                    return
            raise AssertionError(f"rebuild did not settle: {kv}\n{run.output()[-4000:]}")
        for i in range(200):
            k = rng.choice([1, 1, 2, 3])
            chosen = {s.name: value_for(s) for s in rng.sample(specs, k)}
            if rng.random() < 0.05:
                chosen["no.such_name" if rng.random() < 0.5 else ""] = 1.0
            atomic = rng.random() < 0.5
            before = probe.get(names) if atomic else None
            if atomic:
                res = probe.set(chosen, atomically=True, timeout=5.0)
                counts["accepted" if res.successful else "rejected"] += 1
                if not res.successful:
                    assert res.reason, chosen
                    assert probe.get(names) == before, (chosen, res.reason)
                accepted = res.successful
            else:
                results = probe.set(chosen, timeout=5.0)
                for r in results:
                    counts["accepted" if r.successful else "rejected"] += 1
                accepted = any(r.successful for r in results)
            if accepted and any(n in structure for n in chosen):
                settle()       # a rebuild may still fail and revert: not part of the next check
            assert run.proc.alive(), (i, chosen, run.output()[-3000:])
            if i % 20 == 19:                 # back to a sane set now and then
                probe.set({"excitation.detuning_mode": "tongue_center",
                           "integration.max_step": 2.5e-4, "publish_rate": 100.0,
                           "rate_input.source": "topic"}, atomically=True)
        res = probe.set({"publish_rate": 100.0, "integration.max_step": 2.5e-4},
                        atomically=True)
        assert res.successful, res.reason
        assert probe.wait_for("imu", 20, 10.0)
        t0 = time.monotonic()
        assert probe.get(["publish_rate"]) == [100.0], run.output()[-6000:]
        assert time.monotonic() - t0 < 1.0
        assert run.proc.alive()
        imus = [m for _, m in probe.messages["imu"]]
        for m in imus:
            assert all(math.isfinite(v) for v in (
                m.angular_velocity.z, m.orientation.z, m.orientation.w,
                m.angular_velocity_covariance[8], m.orientation_covariance[8])), m
        for _, m in probe.messages["rate"]:
            assert all(math.isfinite(v) for v in (m.vector.x, m.vector.y, m.vector.z))
        stamps = [stamp_seconds(m) for m in imus]
        recv = np.array([t for t, _ in probe.messages["imu"]])
        print(f"fuzz: {counts}, {len(imus)} imu, all finite; stamp span "
              f"{stamps[-1] - stamps[0]:.1f} s, receive span {recv[-1] - recv[0]:.1f} s, "
              f"max receive gap {np.diff(recv).max():.2f} s")
        assert counts["accepted"] > 20 and counts["rejected"] > 20
    assert "Traceback" not in run.output(), run.output()[-3000:]


def test_analyze_angle_error_of_an_ideal_node_bag_with_topic_input(tmp_path):
    """Item 6: a node bag of the ideal disk driven through the angular_rate topic (rate changes
    at arbitrary times between ticks): analyze reports an angle error below 1e-6 rad. The old
    rule (recorded rate held over each sample interval) reported -6.6e-4 rad on such bags; the
    replay of the recorded input integrates what the node integrated (the model's own angle
    error on the ideal disk is ~1e-12 rad)."""
    from mrig_sim.analysis.analyze import analyze
    from mrig_sim.analysis.bagdata import read_bag

    bag = tmp_path / "topic_bag"
    values = {**PHYSICS_NOISE_OFF, "publish_rate": 100.0, "recording.enabled": True,
              "recording.path": str(bag), "time.max_jump": 1.0}
    rates = [0.0, 0.8, 0.8, -0.5, 1.3, 1.3, 0.2, -1.1, -1.1, 0.0]
    with RunningNode(tmp_path, values, topics=("imu",)) as run:
        pub = run.probe.publisher(Vector3Stamped, "angular_rate")
        assert run.probe.wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
        msg = Vector3Stamped()
        for i in range(90):                       # ~37 Hz, never in phase with the 100 Hz ticks
            msg.vector.z = rates[(i // 9) % len(rates)]
            msg.header.stamp = run.probe.node.get_clock().now().to_msg()
            pub.publish(msg)
            time.sleep(0.027)
        assert run.proc.stop(signal.SIGINT, timeout=15.0) == 0, run.output()
    data = read_bag(bag)
    rep = analyze(data).report
    s = rep["summary"]
    print(f"rule: {s['true_angle_rule']}; final true angle {s['final_true_angle_rad']:+.6f} "
          f"rad, max |angle error| {s['max_abs_angle_error_rad']:.2e} rad")
    assert s["true_angle_rule"].startswith("recorded angular_rate input replayed")
    assert abs(s["final_true_angle_rad"]) > 0.2     # the body really turned
    assert s["max_abs_angle_error_rad"] < 1e-6
    for seg in rep["segments"]:
        assert abs(seg["angle_error_rad"]) < 1e-6, seg


def test_flood_loss_is_accounted_for(tmp_path):
    """Item 10 under real loss: a 5 kHz-stamped flood (published as fast as this process can,
    regular synthetic stamps) into the best-effort depth-5 subscription. Whatever DDS or the
    queue loses shows in the counters: received + counted lost = index of the last received
    message + 1 (the node reports its stamp; a loss after it is not knowable); beyond ~90 %
    loss the count is a lower bound."""
    with RunningNode(tmp_path, {"publish_rate": 200.0}, topics=("diagnostics",),
                     wait_key="diagnostics") as run:
        probe = run.probe
        pub = probe.publisher(Vector3Stamped, "angular_rate", depth=1000)
        assert probe.wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
        time.sleep(0.5)
        msg = Vector3Stamped()
        msg.vector.z = 0.2
        base = time.time_ns()
        sent = 10000
        for i in range(sent):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(base + i * 200_000,
                                                                     1_000_000_000)
            pub.publish(msg)
            if i < 50:                  # a paced lead-in: the first message surely arrives
                time.sleep(0.003)       # (a loss before the first one cannot be known)
        time.sleep(1.5)
        _, _, kv = probe.wait_diagnostics(lambda lv, m, kv: True, 3.0)
        probe.wait_for("diagnostics", 1, 3.0)
        kv = probe.diagnostics()[2]
        received = int(kv["input messages received"])
        lost = int(kv["input lost (stamp gaps)"])
        print(f"flood: sent {sent}, received {received} ({100 * (1 - received / sent):.1f} % "
              f"lost), counted from stamps {lost}, DDS message_lost "
              f"{kv['input lost (DDS message_lost)']}, stamp gaps {kv['input stamp gaps']}")
        # every message up to the last one received is either received or counted lost: the
        # stamps are synthetic and regular, so the count is exact there (below ~90 % loss);
        # what is lost after it (UDP drops of the flood's tail on a loaded machine) is not
        # knowable from stamps and is not asserted on
        last_index = (int(kv["last input stamp [ns]"]) - base) // 200_000
        assert 0 <= last_index < sent
        actual = last_index + 1 - received
        print(f"last received index {last_index}, tail not knowable {sent - 1 - last_index}")
        if actual < 0.9 * sent:                        # up to ~90 % loss: counted exactly
            assert actual == lost, (sent, received, last_index, lost)
        else:                                          # beyond: a lower bound (README)
            assert 0.4 * actual <= lost <= actual, (sent, received, last_index, lost)
        assert int(kv["input stamps out of order"]) == 0
