"""Batch bags (``mrig-sim simulate --out``, :mod:`mrig_sim.recording.batch`): the node's layout,
timing, determinism, agreement with the array batch run, CLI."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from mrig_sim.cli.main import main
from mrig_sim.node.messages import PARAMETER_EVENTS, TOPICS
from mrig_sim.node.recorder import NodeRecorder
from mrig_sim.params import ALL_SPECS, ParameterSet
from mrig_sim.recording.batch import qualified, write_batch_bag
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.run import simulate
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF

PROFILE = "steps:0@0,1.5@0.4,-2@0.8"


def metadata_topics(bag_dir) -> dict[str, dict]:
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    return {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}, info


def read_all(bag_dir):
    out = {}
    with AnyReader([bag_dir]) as reader:
        custom = dict(reader.readers[0].storage.metadata.custom)
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    return custom, out


def payloads(mcap_path):
    with mcap_path.open("rb") as f:
        return [(ch.topic, m.log_time, m.data) for _, ch, m in make_reader(f).iter_messages()]


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    path = tmp_path_factory.mktemp("batch") / "run"
    run = write_batch_bag(path, ParameterSet({**PHYSICS_NOISE_OFF, "seed": 3}), parse_profile(PROFILE, 1.2), 1.2,
                          50.0)
    return run


def test_layout_matches_the_node_recorder(batch, tmp_path):
    """Same topics, types and offered QoS as a bag the node's recorder writes, plus the input
    rate; custom_data has the node's keys, with mrig_sim_source = simulate."""
    params = ParameterSet({**PHYSICS_NOISE_OFF, "seed": 3, "publish_rate": 50.0})
    names = {key: qualified(spec.name) for key, spec in TOPICS.items()}
    rec = NodeRecorder.open(str(tmp_path / "node"), params, names, "/mrig_gyro", 0)
    rec.close()
    node_topics, node_info = metadata_topics(rec.path)
    batch_topics, batch_info = metadata_topics(batch.path)
    assert set(batch_topics) == set(node_topics) | {"/angular_rate"}
    for name, entry in node_topics.items():
        a, b = entry["topic_metadata"], batch_topics[name]["topic_metadata"]
        assert (a["type"], a["serialization_format"], a["offered_qos_profiles"]) == (
            b["type"], b["serialization_format"], b["offered_qos_profiles"]), name
    assert batch_topics["/angular_rate"]["topic_metadata"]["type"] == \
        "geometry_msgs/msg/Vector3Stamped"
    node_custom, batch_custom = node_info["custom_data"], batch_info["custom_data"]
    assert set(node_custom) - {"use_sim_time"} <= set(batch_custom)
    assert batch_custom["mrig_sim_source"] == "simulate"
    assert batch_custom["rate_profile"] == PROFILE
    assert float(batch_custom["duration"]) == 1.2
    assert batch_custom["seed"] == "3"
    assert '"publish_rate": 50.0' in batch_custom["parameters"]


def test_stamps_counts_and_content(batch):
    custom, msgs = read_all(batch.path)
    n = 61                                          # 1.2 s at 50 Hz, sample 0 included
    for key in ("imu", "orbit", "pattern", "rate", "amplitudes"):
        got = msgs[qualified(TOPICS[key].name)]
        assert [ts for ts, _ in got] == [k * 20_000_000 for k in range(n)]
        assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in got] == \
            [k * 20_000_000 for k in range(n)]
    assert [ts for ts, _ in msgs["/diagnostics"]] == [10**9]
    (ts0, event), = msgs[PARAMETER_EVENTS.name]
    assert ts0 == 0 and event.node == "/mrig_gyro"
    assert {p.name for p in event.new_parameters} == {s.name for s in ALL_SPECS}
    # true input rate on angular_rate and resonator/rate x (rate of the interval ending there)
    t = np.arange(n) / 50.0
    z = [m.vector.z for _, m in msgs["/angular_rate"]]
    profile = parse_profile(PROFILE)
    assert z == [profile.rate(float(x)) for x in t]
    x = np.array([m.vector.x for _, m in msgs["/resonator/rate"]])
    assert x[0] == 0.0 and x[20] == 0.0 and x[21] == 1.5 and x[40] == 1.5 and x[41] == -2.0
    imu = [m for _, m in msgs["/imu"]]
    assert all(m.header.frame_id == "imu_link" for m in imu)
    assert all(m.linear_acceleration_covariance[0] == -1.0 for m in imu)
    yaw = np.unwrap([2 * math.atan2(m.orientation.z, m.orientation.w) for m in imu])
    # ideal disk: the estimate follows the true angle up to the transients of the orbit after
    # the two rate steps and RK4 error (2.6e-9 rad with exact electrostatics)
    assert yaw[-1] == pytest.approx(1.5 * 0.4 - 2.0 * 0.4, abs=1e-8)
    assert batch.final_true_angle == pytest.approx(-0.2, abs=1e-12)
    assert batch.messages == sum(len(v) for v in msgs.values())


def test_same_inputs_give_byte_identical_bags(tmp_path):
    params = ParameterSet({**PHYSICS_NOISE_OFF, "noise.angle_random_walk": 1e-4, "seed": 11})
    profile = parse_profile(PROFILE, 1.0)
    a = write_batch_bag(tmp_path / "a" / "run", params, profile, 1.0, 40.0)
    b = write_batch_bag(tmp_path / "b" / "run", params, profile, 1.0, 40.0)
    mcap_a = (a.path / "run.mcap").read_bytes()
    assert mcap_a == (b.path / "run.mcap").read_bytes()
    assert (a.path / "metadata.yaml").read_text() == (b.path / "metadata.yaml").read_text()
    # another directory name: same payloads (the name is only in the MCAP metadata)
    c = write_batch_bag(tmp_path / "c" / "other", params, profile, 1.0, 40.0)
    assert payloads(c.path / "other.mcap") == payloads(a.path / "run.mcap")
    # another seed: different noise in the Imu, same physics
    d = write_batch_bag(tmp_path / "d" / "run", params.updated({"seed": 12}), profile, 1.0,
                        40.0)
    pa, pd = payloads(a.path / "run.mcap"), payloads(d.path / "run.mcap")
    imu_a = [m for topic, _, m in pa if topic == "/imu"]
    imu_d = [m for topic, _, m in pd if topic == "/imu"]
    orbit_a = [m for topic, _, m in pa if topic == "/resonator/orbit"]
    orbit_d = [m for topic, _, m in pd if topic == "/resonator/orbit"]
    assert imu_a[1:] != imu_d[1:] and orbit_a == orbit_d


def test_agrees_with_the_array_batch_run(tmp_path):
    """The bag writer and sensor.run.simulate are two consumers of the same model."""
    params = ParameterSet({**PHYSICS_NOISE_OFF, "defects.density_amplitude": 1e-7})
    profile = parse_profile(PROFILE, 1.2)
    run = write_batch_bag(tmp_path / "run", params, profile, 1.2, 100.0)
    res = simulate(params, profile, 1.2, 100.0)
    _, msgs = read_all(run.path)
    theta = np.array([m.vector.x for _, m in msgs["/resonator/pattern"]])
    r = np.array([m.vector.x for _, m in msgs["/resonator/orbit"]])
    assert np.max(np.abs(theta - res.modal_angle)) < 1e-9
    assert np.max(np.abs(r - res.major)) < 1e-9
    assert run.final_estimated_angle == pytest.approx(float(res.estimated_angle[-1]), abs=1e-9)


def test_parameter_changes_and_namespace(tmp_path):
    run = write_batch_bag(tmp_path / "run", ParameterSet(PHYSICS_NOISE_OFF), parse_profile("constant:1"), 1.0,
                          50.0, changes=[(0.5, {"excitation.dc_voltage": 12})],
                          namespace="/robot/gyro")
    custom, msgs = read_all(run.path)
    assert custom["node_name"] == "/robot/gyro/mrig_gyro"
    assert "/robot/gyro/imu" in msgs and "/robot/gyro/resonator/pattern" in msgs
    assert "/diagnostics" in msgs and "/parameter_events" in msgs
    events = msgs["/parameter_events"]
    assert [ts for ts, _ in events] == [0, 500_000_000]
    (change,) = events[1][1].changed_parameters
    assert change.name == "excitation.dc_voltage" and change.value.double_value == 12.0
    assert change.value.type == 3                                   # double, not integer
    diag = msgs["/diagnostics"][0][1].status[0]
    assert {kv.key: kv.value for kv in diag.values}["dc voltage W [V]"] == "12"


def test_bad_arguments(tmp_path):
    profile = parse_profile("constant:1")
    with pytest.raises(ValueError, match="duration"):
        write_batch_bag(tmp_path / "a", ParameterSet(PHYSICS_NOISE_OFF), profile, -1.0)
    with pytest.raises(ValueError, match="outside the run"):
        write_batch_bag(tmp_path / "b", ParameterSet(PHYSICS_NOISE_OFF), profile, 1.0, changes=[(2.0, {})])
    with pytest.raises(ValueError, match="rate input"):
        write_batch_bag(tmp_path / "c", ParameterSet(PHYSICS_NOISE_OFF), profile, 1.0,
                        changes=[(0.5, {"rate_input.profile": "constant:2"})])
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_cli_simulate_out(tmp_path, capsys):
    bag = tmp_path / "bag"
    assert main(["simulate", "--rate-profile", "constant:0.5", "--duration", "0.5", "--out",
                 str(bag), "--output-rate", "40", "--seed", "5", "--quiet", "--json",
                 "--set", "noise.thermomechanical=false", "--set", "noise.readout=false"]) == 0
    import json  # noqa: PLC0415

    s = json.loads(capsys.readouterr().out)
    assert s["samples"] == 21 and s["bag"] == str(bag) and s["bag_bytes"] > 0
    assert s["estimated_angle_rad"] == pytest.approx(0.25, rel=1e-6)   # start-up: RK4 3e-7
    custom, _ = read_all(bag)
    assert custom["seed"] == "5"
    # an existing bag is never overwritten; --change without --out; --model full
    for argv, text in (
            (["--out", str(bag)], "exists already"),
            (["--change", "0.1:excitation.dc_voltage=11"], "--change needs --out"),
            (["--out", str(tmp_path / "x"), "--model", "full"], "--model full"),
            (["--out", str(tmp_path / "y"), "--change", "oops"], "T:NAME=VALUE"),
            (["--out", str(tmp_path / "z"), "--change", "0.1:excitation.dc_voltage=-3"],
             "excitation.dc_voltage")):
        rc = main(["simulate", "--rate-profile", "constant:0.5", "--duration", "0.5",
                   "--quiet", *argv])
        err = capsys.readouterr().err
        assert rc == 2, argv
        assert err.startswith("mrig-sim: error: ") and text in err and err.count("\n") == 1
    assert not (tmp_path / "x").exists() and not (tmp_path / "z").exists()
