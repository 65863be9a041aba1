"""ROS 2 integration on real DDS (loopback-only namespace): QoS overrides, the generated params
file through the node, and two namespaced gyros side by side, started with the arguments that
mrig_two_gyros.launch.xml makes launch_ros pass (ros2 launch itself is not available here)."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from rclpy.event_handler import SubscriptionEventCallbacks  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.highlevel import AnyReader  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from mrig_sim.sensor.core import PHYSICS_NOISE_OFF  # noqa: E402
from mrig_sim.node.harness import NodeProcess, Probe, RunningNode  # noqa: E402
from mrig_sim.params import ALL_SPECS, defaults  # noqa: E402
from mrig_sim.params.params_file import params_yaml  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0


class _Listener:
    """Two Imu subscriptions on one topic, best effort and reliable, in the probe's node."""

    def __init__(self, probe: Probe, topic: str) -> None:
        self.best_effort: list = []
        self.reliable: list = []
        self.incompatible: list = []
        node = probe.node
        node.create_subscription(Imu, topic, self.best_effort.append,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        node.create_subscription(
            Imu, topic, self.reliable.append,
            QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=self.incompatible.append))


def _publisher_qos(probe: Probe, topic: str):
    assert probe.wait_until(lambda: len(probe.node.get_publishers_info_by_topic(topic)) == 1,
                            10.0), topic
    return probe.node.get_publishers_info_by_topic(topic)[0].qos_profile


def test_imu_uses_the_rep2003_profile_and_declares_read_only_overrides(tmp_path):
    with RunningNode(tmp_path, {"publish_rate": RATE}) as run:
        probe = run.probe
        qos = _publisher_qos(probe, "/imu")
        assert qos.reliability == ReliabilityPolicy.RELIABLE
        assert qos.durability == DurabilityPolicy.VOLATILE
        names = [f"qos_overrides./imu.publisher.{p}" for p in ("history", "depth", "reliability")]
        names += [f"qos_overrides./angular_rate.subscription.{p}"
                  for p in ("history", "depth", "reliability")]
        assert probe.get(names) == ["system_default", 0, "reliable", "keep_last", 5, "best_effort"]
        assert all(d.read_only for d in probe.describe(names))
        # a reliable subscriber (the probe) receives; QoS overrides cannot change at run time
        assert probe.wait_for("imu", 20, 10.0)
        res = probe.set({"qos_overrides./imu.publisher.reliability": "best_effort"})
        assert not res[0].successful and "read-only" in res[0].reason
        # the node's own parameters still set fine next to the read-only ones
        assert probe.set({"excitation.dc_voltage": 11.0})[0].successful


def test_best_effort_override_from_a_params_file(tmp_path):
    """Reaches a best-effort subscriber, not a reliable one (which gets an incompatible-QoS
    event); the depth/history and the input subscription's override take effect too."""
    values = {"publish_rate": RATE,
              "qos_overrides./imu.publisher.reliability": "best_effort",
              "qos_overrides./imu.publisher.history": "keep_last",
              "qos_overrides./imu.publisher.depth": 3,
              "qos_overrides./angular_rate.subscription.reliability": "reliable"}
    with RunningNode(tmp_path, values, wait_key="orbit") as run:
        probe = run.probe
        listener = _Listener(probe, "/imu")
        assert _publisher_qos(probe, "/imu").reliability == ReliabilityPolicy.BEST_EFFORT
        assert probe.wait_until(lambda: len(listener.best_effort) >= 50, 15.0)
        time.sleep(0.3)
        assert listener.reliable == [] and probe.messages["imu"] == []
        assert listener.incompatible and listener.incompatible[0].total_count >= 1
        assert probe.get(["qos_overrides./imu.publisher.depth",
                          "qos_overrides./imu.publisher.history"]) == [3, "keep_last"]
        subs = probe.node.get_subscriptions_info_by_topic("/angular_rate")
        assert [s.qos_profile.reliability for s in subs] == [ReliabilityPolicy.RELIABLE]
        assert "ignoring" not in run.output()


def test_override_with_p_uses_the_resolved_topic_name(tmp_path):
    """Namespaced node: the override key is /robot1/imu; the root-namespace key /imu is
    ignored with a warning that lists the node's real names."""
    ros_args = ["-r", "__ns:=/robot1",
                "-p", "qos_overrides./robot1/imu.publisher.reliability:=best_effort",
                "-p", "qos_overrides./imu.publisher.depth:=7"]
    with RunningNode(tmp_path, {}, ros_args=ros_args, target="/robot1/mrig_gyro",
                     wait_key="orbit") as run:
        probe = run.probe
        listener = _Listener(probe, "/robot1/imu")
        assert _publisher_qos(probe, "/robot1/imu").reliability == ReliabilityPolicy.BEST_EFFORT
        assert probe.wait_until(lambda: len(listener.best_effort) >= 20, 15.0)
        assert listener.reliable == []
        assert probe.get(["qos_overrides./robot1/imu.publisher.depth"]) == [0]
        out = run.output()
        assert "ignoring 'qos_overrides./imu.publisher.depth'" in out
        assert "qos_overrides./robot1/imu.publisher.reliability" in out


def test_bad_override_value_is_one_line_exit_2(tmp_path):
    proc = NodeProcess(None, ["-p", "qos_overrides./imu.publisher.reliability:=sometimes"],
                       cwd=tmp_path)
    try:
        rc = proc.proc.wait(timeout=30)
    finally:
        proc.stop()
    out = proc.output()
    assert rc == 2, out
    errors = [ln for ln in out.splitlines() if "error" in ln.lower()]
    assert errors == ["mrig_gyro_node: error: qos_overrides./imu.publisher.reliability: "
                      "'sometimes' is not allowed; expected one of reliable, best_effort, "
                      "system_default, best_available"], out
    assert "Traceback" not in out


@pytest.mark.parametrize("key", ["mrig_gyro", "/robot1/mrig_gyro"])
def test_generated_params_file_is_accepted_unchanged(tmp_path, key):
    """`mrig-sim params --yaml` output as the node's --params-file: every parameter is
    declared with exactly the file's (= the schema's) value, nothing is warned about."""
    path = tmp_path / "params.yaml"
    path.write_text(params_yaml(node_key=key))
    ns = key.rsplit("/", 1)[0] if "/" in key else ""
    ros_args = ["-r", f"__ns:={ns}"] if ns else []
    target = "/" + key.lstrip("/")
    with Probe(target, topics=("imu",)) as probe:
        with NodeProcess(path, ros_args, cwd=tmp_path) as proc:
            assert probe.wait_for("imu", 1, 30.0), proc.output()
            names = [s.name for s in ALL_SPECS]
            expected = defaults()
            got = {n: tuple(v) if isinstance(v, (list, tuple)) or hasattr(v, "typecode") else v
                   for n, v in zip(names, probe.get(names), strict=True)}   # arrays: tuples
            assert got == expected
            assert all(type(got[n]) is type(expected[n]) for n in names)
            assert "ignoring" not in proc.output() and "error" not in proc.output().lower()


def test_single_gyro_launch_arguments_reach_the_node(tmp_path):
    """mrig_gyro.launch.xml with namespace:=robot9 publish_rate:=50 (an integer, as a user may
    type it): the node runs as /robot9/mrig_gyro with publish_rate 50.0, recording off and an
    empty recording.path (a string, not YAML null)."""
    from independent.launch_refs import node_invocation

    fqn, args = node_invocation(ROOT / "launch" / "mrig_gyro.launch.xml",
                                {"namespace": "robot9", "publish_rate": "50"}, ROOT, tmp_path)
    assert fqn == "/robot9/mrig_gyro"
    assert args[5] == str(ROOT / "config" / "default.yaml")
    with Probe(fqn, topics=("imu",)) as probe:
        with NodeProcess(None, args, cwd=tmp_path) as proc:
            assert probe.wait_for("imu", 3, 30.0), proc.output()
            assert probe.get(["publish_rate", "recording.enabled", "recording.path",
                              "use_sim_time"]) == [50.0, False, "", False]
    assert not list(tmp_path.glob("mrig_gyro_*"))      # no bag


# ------------------------------------------------------------------------- two namespaced nodes

def _two_gyro_launch(tmp_path) -> dict[str, list[str]]:
    """The node arguments mrig_two_gyros.launch.xml (including mrig_gyro.launch.xml) makes
    launch_ros start for `ros2 launch mrig_sim mrig_two_gyros.launch.xml recording:=true
    publish_rate:=100.0` (independent/launch_refs.py; the source tree stands for share/)."""
    from independent.launch_refs import include_invocations

    calls = include_invocations(ROOT / "launch" / "mrig_two_gyros.launch.xml",
                                {"recording": "true", "publish_rate": repr(RATE)}, ROOT,
                                tmp_path)
    return {fqn.split("/")[1]: args for fqn, args in calls}


def _read_bag(path: Path):
    with AnyReader([path]) as reader:
        custom = dict(reader.readers[0].storage.metadata.custom or {})
        out = {t: [] for t in reader.topics}
        for conn, _, raw in reader.messages():
            out[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    return out, custom


def test_two_namespaced_gyros_side_by_side(tmp_path):
    robots = ("robot1", "robot2")
    probes = {r: Probe(f"/{r}/mrig_gyro", name=f"probe_{r}") for r in robots}
    procs = {}
    launch = _two_gyro_launch(tmp_path)
    assert sorted(launch) == list(robots)
    assert launch["robot1"][:4] == ["-r", "__node:=mrig_gyro", "-r", "__ns:=/robot1"]
    assert str(ROOT / "config" / "robot1.yaml") in launch["robot1"]
    try:
        for r in robots:
            procs[r] = NodeProcess(None, launch[r], cwd=tmp_path)
        for r in robots:
            assert probes[r].wait_for("imu", 5, 30.0), procs[r].output()
        p1, p2 = probes["robot1"], probes["robot2"]
        # each with its own parameters (config/robot1.yaml, config/robot2.yaml)
        names = ["seed", "frame_id", "defects.density_amplitude", "defects.stiffness_amplitude",
                 "recording.path"]
        assert p1.get(names) == [1, "robot1/imu_link", 1e-9, 0.0, "robot1_bag"]
        assert p2.get(names) == [2, "robot2/imu_link", 0.0, 2e-9, "robot2_bag"]
        assert p1.last("imu").header.frame_id == "robot1/imu_link"
        assert p2.last("imu").header.frame_id == "robot2/imu_link"
        # the graph: each topic of a robot has exactly its node, nothing in the root namespace
        # (endpoint discovery is asynchronous and per endpoint: a loaded machine was seen to
        # show robot2's imu delivered while its resonator/orbit endpoint was not yet in the
        # probe's graph, so the graph is polled up to 10 s before it is asserted)
        graph = p1.node

        def endpoints(r: str) -> dict[str, list[tuple[str, str]]]:
            found = {topic: [(p.node_namespace, p.node_name)
                             for p in graph.get_publishers_info_by_topic(f"/{r}/{topic}")]
                     for topic in ("imu", "resonator/orbit", "resonator/rate")}
            found["angular_rate (sub)"] = [
                (s.node_namespace, s.node_name)
                for s in graph.get_subscriptions_info_by_topic(f"/{r}/angular_rate")]
            return found

        for r in robots:
            expected = dict.fromkeys(endpoints(r), [(f"/{r}", "mrig_gyro")])
            p1.wait_until(lambda r=r, expected=expected: endpoints(r) == expected, 10.0)
            assert endpoints(r) == expected
        assert graph.get_publishers_info_by_topic("/imu") == []
        # a rate sent to robot1 turns robot1 only
        pub = p1.publisher(Vector3Stamped, "angular_rate")
        assert p1.wait_until(lambda: pub.get_subscription_count() == 1, 10.0)
        msg = Vector3Stamped()
        msg.vector.z = 0.5
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            pub.publish(msg)
            time.sleep(0.02)
        assert p1.last("rate").vector.x == 0.5
        assert {m.vector.x for _, m in p2.messages["rate"]} == {0.0}
    finally:
        codes = {r: p.stop(signal.SIGINT) for r, p in procs.items()}
        for p in probes.values():
            p.close()
    assert codes == {"robot1": 0, "robot2": 0}, {r: p.output() for r, p in procs.items()}
    # each bag: its own namespace's topics, its own input, its own parameters
    for r, other in (("robot1", "robot2"), ("robot2", "robot1")):
        bag, custom = _read_bag(tmp_path / f"{r}_bag")
        assert custom["node_name"] == f"/{r}/mrig_gyro"
        assert json.loads(custom["parameters"])["seed"] == {"robot1": 1, "robot2": 2}[r]
        assert f"/{r}/imu" in bag and len(bag[f"/{r}/imu"]) > 50
        assert not any(t.startswith(f"/{other}/") for t in bag), sorted(bag)
        assert {t for t in bag if not t.startswith(f"/{r}/")} <= {"/diagnostics",
                                                                 "/parameter_events"}
        assert all(m.header.frame_id == f"{r}/imu_link" for m in bag[f"/{r}/imu"])
        for diag in bag["/diagnostics"]:
            values = {kv.key: kv.value for kv in diag.status[0].values}
            assert values["recording"].endswith(f"{r}_bag")
        received = bag.get(f"/{r}/angular_rate", [])
        if r == "robot1":
            assert len(received) > 20 and {m.vector.z for m in received} == {0.5}
        else:
            assert received == []


# ------------------------------------------------------------------- EKF example on a node bag

def test_ekf_example_on_a_bag_recorded_by_the_node(tmp_path):
    """examples/planar_ekf.py on a node bag (ideal noise-free disk, built-in steps profile): the heading
    error stays below the bound of test_nav_example.py (the same three terms; the node's
    jittered intervals are integrated exactly by both the node and the truth rule)."""
    import subprocess
    import sys

    values = {**PHYSICS_NOISE_OFF, "publish_rate": 50.0, "rate_input.source": "profile",
              "rate_input.profile": "steps:0@0,0.6@0.5,-0.3@1.5", "recording.enabled": True,
              "recording.path": "node_bag"}
    with RunningNode(tmp_path, values, topics=("imu",)) as run:
        time.sleep(2.5)
        assert run.proc.stop(signal.SIGINT) == 0, run.output()
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "planar_ekf.py"),
                           str(tmp_path / "node_bag"), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    (result,) = json.loads(proc.stdout)
    print("node bag:", json.dumps(result))
    assert result["samples"] > 80 and "exact" in result["truth"]
    assert result["ekf_heading_error_rad"]["max_abs"] < 1e-6, result
    assert result["odometry_only_heading_error_rad"]["max_abs"] > 1e-3
