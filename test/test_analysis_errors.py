"""Bad input to ``mrig-sim analyze`` / ``compare``: a missing bag, a truncated .mcap, a bag
without metadata.yaml, a bag without the gyro's topics, a bag from another tool -- one clear
line, exit status 2, no traceback."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mrig_sim.cli.main import main
from mrig_sim.params import ParameterSet
from mrig_sim.recording import recover_bag
from mrig_sim.recording.batch import write_batch_bag
from mrig_sim.sensor.profiles import parse_profile


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("good") / "bag"
    write_batch_bag(path, ParameterSet(), parse_profile("steps:0@0,1@0.5"), 2.0, 50.0,
                    compression="none")          # one chunk per simulated second
    return path


def run_cli(capsys, *argv) -> tuple[int, str]:
    rc = main(list(argv))
    err = capsys.readouterr().err
    return rc, err


def assert_one_line(err: str, *fragments: str) -> None:
    assert err.startswith("mrig-sim: error: "), err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for f in fragments:
        assert f in err, (f, err)


def test_missing_bag(tmp_path, capsys, good):
    rc, err = run_cli(capsys, "analyze", str(tmp_path / "nope"))
    assert rc == 2
    assert_one_line(err, "no such file or directory", "nope")
    rc, err = run_cli(capsys, "compare", str(good), str(tmp_path / "nope"))
    assert rc == 2
    assert_one_line(err, "no such file")
    (tmp_path / "empty").mkdir()
    rc, err = run_cli(capsys, "analyze", str(tmp_path / "empty"))
    assert rc == 2
    assert_one_line(err, "not a rosbag2 bag directory")


def test_truncated_mcap_names_the_recovery(tmp_path, capsys, good):
    bag = tmp_path / "bag"
    shutil.copytree(good, bag)
    mcap = bag / "bag.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])             # metadata.yaml still there
    rc, err = run_cli(capsys, "analyze", str(bag))
    assert rc == 2
    assert_one_line(err, "truncated", f"python -m mrig_sim.recording {bag}")
    # a writer killed before close: no metadata.yaml either
    (bag / "metadata.yaml").unlink()
    rc, err = run_cli(capsys, "analyze", str(bag))
    assert rc == 2
    assert_one_line(err, "no metadata.yaml", f"python -m mrig_sim.recording {bag}")
    rc, err = run_cli(capsys, "analyze", str(mcap))          # the .mcap itself
    assert rc == 2
    assert_one_line(err, "without metadata.yaml", "python -m mrig_sim.recording")
    # the suggested recovery makes it analysable again (the complete chunks)
    assert recover_bag(bag) > 0
    assert main(["analyze", str(bag), "--json"]) == 0


def test_bag_without_the_gyro_topics(tmp_path, capsys):
    """An mcap bag (written with rosbags) that has only some of the gyro's topics."""
    store = get_typestore(Stores.ROS2_JAZZY)
    Vec = store.types["geometry_msgs/msg/Vector3Stamped"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    path = tmp_path / "partial"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/resonator/orbit", Vec.__msgtype__, typestore=store)
        writer.set_custom_data("mrig_sim_source", "simulate")
        for k in range(5):
            msg = Vec(header=Header(stamp=Time(sec=0, nanosec=k * 1000), frame_id="imu_link"),
                      vector=Vector3(x=0.5, y=0.0, z=0.125))
            writer.write(conn, k * 1000, store.serialize_cdr(msg, Vec.__msgtype__))
    rc, err = run_cli(capsys, "analyze", str(path))
    assert rc == 2
    assert_one_line(err, "lacks the gyro topics", "imu (sensor_msgs/msg/Imu)",
                    "resonator/pattern", "/resonator/orbit (geometry_msgs/msg/Vector3Stamped)")
    assert "not recorded by mrig_sim" not in err


def test_bag_from_another_tool(tmp_path, capsys):
    """A ros2-bag-style sqlite3 bag with an Imu and odometry, no mrig_sim custom_data."""
    store = get_typestore(Stores.ROS2_JAZZY)
    Imu = store.types["sensor_msgs/msg/Imu"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Quat = store.types["geometry_msgs/msg/Quaternion"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    path = tmp_path / "other_tool"
    with Writer(path, version=9) as writer:              # sqlite3 storage, as ros2 bag's
        conn = writer.add_connection("/imu/data", Imu.__msgtype__, typestore=store)
        writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=store)
        for k in range(5):
            msg = Imu(header=Header(stamp=Time(sec=k, nanosec=0), frame_id="base_link"),
                      orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0),
                      orientation_covariance=np.zeros(9),
                      angular_velocity=Vector3(x=0.0, y=0.0, z=0.1),
                      angular_velocity_covariance=np.zeros(9),
                      linear_acceleration=Vector3(x=0.0, y=0.0, z=9.81),
                      linear_acceleration_covariance=np.zeros(9))
            writer.write(conn, k * 10**9, store.serialize_cdr(msg, Imu.__msgtype__))
    rc, err = run_cli(capsys, "analyze", str(path))
    assert rc == 2
    assert_one_line(err, "not recorded by mrig_sim", "/imu/data (sensor_msgs/msg/Imu)",
                    "/odom (nav_msgs/msg/Odometry)", "mrig-sim simulate --out")
    rc, err = run_cli(capsys, "compare", str(path), str(path))
    assert rc == 2
    assert_one_line(err, "not recorded by mrig_sim")


def test_no_traceback_from_a_real_process(tmp_path):
    """The installed entry point: one line on stderr, status 2, for a missing bag."""
    proc = subprocess.run([sys.executable, "-m", "mrig_sim.cli", "analyze",
                           str(tmp_path / "missing")], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert_one_line(proc.stderr, "no such file or directory")


def test_bag_recorded_by_another_recorder_needs_the_parameters(tmp_path, capsys, good):
    """The gyro's topics re-recorded without mrig_sim's custom_data and parameter events (as
    ``ros2 bag record /imu /resonator/...`` would): analyze asks for --config/--set, and
    works with them."""
    from rosbags.highlevel import AnyReader  # noqa: PLC0415

    store = get_typestore(Stores.ROS2_JAZZY)
    path = tmp_path / "rerecorded"
    with AnyReader([good]) as reader, Writer(path, version=9,
                                             storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for conn in reader.connections:
            if conn.topic.startswith(("/imu", "/resonator/")):
                conns[conn.topic] = writer.add_connection(conn.topic, conn.msgtype,
                                                          typestore=store)
        for conn, ts, raw in reader.messages():
            if conn.topic in conns:
                writer.write(conns[conn.topic], ts, raw)
    rc, err = run_cli(capsys, "analyze", str(path))
    assert rc == 2
    assert_one_line(err, "no mrig_sim parameters", "--config/--set")
    assert main(["analyze", str(path), "--set", "excitation.dc_voltage=10", "--json"]) == 0
    assert main(["analyze", str(path), "--set", "excitation.dc_voltage=-1"]) == 2
    assert "excitation.dc_voltage" in capsys.readouterr().err
