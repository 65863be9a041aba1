"""Recording from the running node: a rosbag2 (MCAP) bag that rosbags and mcap read, with every
published message, the input, the parameter changes and custom_data; complete after SIGINT /
SIGTERM; recoverable up to the last chunk after SIGKILL."""

from __future__ import annotations

import json
import os
import re
import signal
import time

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

import mrig_sim  # noqa: E402
from mrig_sim.node.harness import RunningNode, stamp_seconds  # noqa: E402
from mrig_sim.params import ALL_SPECS  # noqa: E402
from mrig_sim.recording import recover_bag  # noqa: E402

RATE = 100.0
STATE_TOPICS = ("/resonator/orbit", "/resonator/pattern", "/resonator/rate",
                "/resonator/amplitudes", "/resonator/control")


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _drive(run, seconds: float, z: float = 0.2) -> int:
    """Publish a rate for ``seconds`` and change one parameter half way; returns sent count."""
    pub = run.probe.publisher(Vector3Stamped, "angular_rate")
    assert run.probe.wait_until(lambda: pub.get_subscription_count() > 0, 10.0)
    msg = Vector3Stamped()
    msg.vector.z = z
    sent, changed = 0, False
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(msg)
        sent += 1
        if not changed and time.monotonic() > end - seconds / 2:
            res = run.probe.set({"excitation.dc_voltage": 11.0})
            assert res[0].successful
            changed = True
        time.sleep(0.02)
    return sent


def _read_bag(path):
    """{topic: [(log_time_ns, msg)]} and custom_data, via rosbags AnyReader."""
    with AnyReader([path]) as reader:
        custom = dict(reader.readers[0].storage.metadata.custom or {})
        out = {t: [] for t in reader.topics}
        for conn, ts, raw in reader.messages():
            out[conn.topic].append((ts, reader.deserialize(raw, conn.msgtype)))
        types = {t: info.msgtype for t, info in reader.topics.items()}
    return out, custom, types


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_bag_is_complete_after_signal(tmp_path, sig):
    values = {"publish_rate": RATE, "recording.enabled": True, "recording.path": "bags/run",
              "seed": 7}
    name = "run"
    if sig == signal.SIGTERM:                # an existing path is never overwritten
        (tmp_path / "bags" / "run").mkdir(parents=True)
        name = "run_1"
    with RunningNode(tmp_path, values, topics=("imu",)) as run:
        _drive(run, 2.0)
        time.sleep(0.1)
        rc = run.proc.stop(sig)
        received = [m for _, m in run.probe.messages["imu"]]
        out = run.output()
    assert rc == 0, out
    m = re.search(r"published (\d+) imu messages; bag (\S+) holds (\d+)", out)
    assert m, out
    published, bag_count = int(m.group(1)), int(m.group(3))
    bag_dir = tmp_path / "bags" / name
    assert (bag_dir / "metadata.yaml").is_file() and m.group(2) == f"bags/{name}"
    msgs, custom, types = _read_bag(bag_dir)

    # every published Imu is in the bag, log time = header stamp
    imu = msgs["/imu"]
    assert len(imu) == published == bag_count
    assert all(ts == _stamp_ns(msg) for ts, msg in imu)
    # what the reliable subscriber saw is exactly the tail of the bag (nothing lost, same data)
    stamps = [_stamp_ns(msg) for _, msg in imu]
    first = stamps.index(_stamp_ns(received[0]))
    assert stamps[first:] == [_stamp_ns(msg) for msg in received]
    assert [msg.angular_velocity.z for _, msg in imu[first:]] == \
        [msg.angular_velocity.z for msg in received]
    assert types["/imu"] == "sensor_msgs/msg/Imu"
    for topic in STATE_TOPICS:
        assert [ts for ts, _ in msgs[topic]] == [ts for ts, _ in imu], topic
    assert len(msgs["/diagnostics"]) >= 1
    assert types["/resonator/amplitudes"] == "geometry_msgs/msg/QuaternionStamped"
    assert types["/resonator/control"] == "std_msgs/msg/Float64MultiArray"
    # the input as received
    inputs = msgs["/angular_rate"]
    assert types["/angular_rate"] == "geometry_msgs/msg/Vector3Stamped"
    assert len(inputs) > 10 and all(msg.vector.z == 0.2 for _, msg in inputs)
    # parameter events: the full set at the start, then the accepted change
    events = [msg for _, msg in msgs["/parameter_events"]]
    assert {p.name for p in events[0].new_parameters} == {s.name for s in ALL_SPECS}
    assert events[0].node == "/mrig_gyro"
    change = [p for ev in events[1:] for p in ev.changed_parameters]
    assert [(p.name, p.value.double_value) for p in change] == [("excitation.dc_voltage", 11.0)]
    # custom_data
    params = json.loads(custom["parameters"])
    assert params["excitation.dc_voltage"] == 10.0 and params["recording.enabled"] is True
    assert custom["seed"] == "7"
    assert custom["package_version"] == mrig_sim.__version__
    assert custom["mrig_sim_source"] == "node"

    # the mcap library reads the same messages (summary present: a complete file)
    mcap_file = bag_dir / f"{name}.mcap"
    with mcap_file.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == sum(
            len(v) for v in msgs.values())
        counts: dict[str, int] = {}
        for _, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert channel.message_encoding == "cdr"
    assert counts == {t: len(v) for t, v in msgs.items()}


def test_bag_after_sigkill_is_recoverable(tmp_path):
    values = {"publish_rate": RATE, "recording.enabled": True, "recording.path": "killed"}
    with RunningNode(tmp_path, values, topics=("imu", "diagnostics")) as run:
        _drive(run, 2.5)
        received = [m for _, m in run.probe.messages["imu"]]
        flushes = len(run.probe.messages["diagnostics"])      # the bag is flushed per status
        run.proc.stop(signal.SIGKILL)
    bag_dir = tmp_path / "killed"
    assert not (bag_dir / "metadata.yaml").exists()
    recovered = recover_bag(bag_dir)
    assert recovered > 0 and (bag_dir / "metadata.yaml").is_file()
    msgs, custom, _ = _read_bag(bag_dir)
    assert custom["mrig_sim_source"] == "node" and "parameters" in custom
    imu = [msg for _, msg in msgs["/imu"]]
    # a prefix of the stream: every message up to the last flush (once a second), in order
    got = [stamp_seconds(m) for m in imu]
    seen = [stamp_seconds(m) for m in received]
    assert got == sorted(got)
    overlap = [s for s in got if s >= seen[0]]          # the subscriber joined a bit later
    assert overlap == seen[:len(overlap)]
    lost = seen[-1] - got[-1]
    assert flushes >= 1 and 0.0 <= lost <= 1.5, (lost, flushes)
    with (bag_dir / "killed.mcap").open("rb") as stream:
        assert make_reader(stream).get_summary() is not None


def test_recording_toggled_at_run_time(tmp_path):
    with RunningNode(tmp_path, {"publish_rate": RATE}, topics=("imu",)) as run:
        probe = run.probe
        res = probe.set({"recording.path": "live"})
        assert res[0].successful
        res = probe.set({"recording.enabled": True})
        assert res[0].successful, res[0].reason
        # while recording, the path and the input type are fixed (reason given)
        res = probe.set({"recording.path": "other"})
        assert not res[0].successful and "recording.path" in res[0].reason
        res = probe.set({"rate_input.type": "imu"})
        assert not res[0].successful and "rate_input.type" in res[0].reason
        time.sleep(1.0)
        res = probe.set({"recording.enabled": False})
        assert res[0].successful
        assert (tmp_path / "live" / "metadata.yaml").is_file()     # closed at once
        n_after = len(probe.messages["imu"])
        time.sleep(0.3)
        assert len(probe.messages["imu"]) > n_after                # still publishing
    msgs, custom, _ = _read_bag(tmp_path / "live")
    assert 0.7 * RATE <= len(msgs["/imu"]) <= 1.6 * RATE
    events = [msg for _, msg in msgs["/parameter_events"]]
    assert [p.name for p in events[-1].changed_parameters] == ["recording.enabled"]
    assert json.loads(custom["parameters"])["recording.enabled"] is True
