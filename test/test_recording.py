"""Tests of mrig_sim.recording: real bag files (rosbags' Writer) read back by rosbags, mcap and
rclpy.

No ROS graph: nothing here calls rclpy.init (serialisation only).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Empty

from mrig_sim.recording import (
    TYPESTORE,
    BagClosedError,
    BagCompleteError,
    BagExistsError,
    BagWriter,
    InvalidArgumentError,
    MessageTypeMismatchError,
    QosProfile,
    RecordingError,
    RecoveryError,
    StampedLayout,
    TopicConflictError,
    UnknownMessageTypeError,
    UnknownTopicError,
    canonical_cdr,
    message_definition,
    recover_bag,
    unique_bag_path,
)
from mrig_sim.recording.payloads import FLOAT_FIELDS, UNSTAMPED
from mrig_sim.sensor.control_row import CONTROL_LABEL
from mrig_sim.recording.writer import CUSTOM_DATA_FILE

REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000  # ns
TYPES = {
    "/imu": (Imu, "sensor_msgs/msg/Imu"),
    "/gyro/rate": (Vector3Stamped, "geometry_msgs/msg/Vector3Stamped"),
    "/diagnostics": (DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray"),
    "/parameter_events": (ParameterEvent, "rcl_interfaces/msg/ParameterEvent"),
}


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def make_imu(i: int, ns: int) -> Imu:
    msg = Imu()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = "gyro_link"
    msg.orientation.z = 0.001 * i
    msg.orientation.w = 1.0
    msg.orientation_covariance[8] = 1e-6
    msg.angular_velocity.z = 0.5 + 1e-3 * i
    msg.angular_velocity_covariance[8] = 2.5e-7
    msg.linear_acceleration_covariance[0] = -1.0
    return msg


def make_vec(i: int, ns: int) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = "resonator"
    msg.vector.x = float(i)
    msg.vector.y = -0.25 * i
    msg.vector.z = 1e-9 * i
    return msg


def make_diag(i: int, ns: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp(ns)
    status = DiagnosticStatus(
        level=bytes([i % 3]),
        name="mrig_gyro: resonator",
        message=f"amplitude ok #{i}",
        hardware_id="disk-k3",
        values=[KeyValue(key="amplitude", value=f"{0.1 + i * 1e-3:.6f}")],
    )
    msg.status = [status, DiagnosticStatus(level=b"\x00", name="pump", message="ok")]
    return msg


def make_param_event(i: int, ns: int) -> ParameterEvent:
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=10.0 + i)
    return ParameterEvent(
        stamp=stamp(ns),
        node="/mrig_gyro",
        changed_parameters=[Parameter(name="excitation.W", value=value)],
    )


def message_plan(n_imu: int = 300) -> list[tuple[str, object, int]]:
    """Interleaved (topic, message, t_ns): 1 kHz Imu, 500 Hz rate, 50 Hz diag, a few params."""
    plan = []
    for i in range(n_imu):
        ns = T0 + i * 1_000_000
        plan.append(("/imu", make_imu(i, ns), ns))
        if i % 2 == 0:
            plan.append(("/gyro/rate", make_vec(i // 2, ns), ns))
        if i % 20 == 0:
            plan.append(("/diagnostics", make_diag(i // 20, ns), ns))
        if i % 60 == 30:
            plan.append(("/parameter_events", make_param_event(i // 60, ns), ns))
    return plan


def write_bag(path: Path, plan, **kwargs) -> BagWriter:
    with BagWriter(path, **kwargs) as bag:
        for topic, (_, msg_type) in TYPES.items():
            qos = QosProfile(depth=1000) if topic == "/parameter_events" else "reliable"
            bag.add_topic(topic, msg_type, qos=qos)
        bag.add_topic("/gyro/config", "geometry_msgs/msg/Vector3Stamped", qos="transient_local")
        bag.set_custom_data("seed", "1234")
        bag.write("/gyro/config", make_vec(-1, T0), T0)
        for topic, msg, ns in plan:
            bag.write(topic, msg, ns)
        bag.set_custom_data("note", 'W=10 V, dW=4 V: "paper" Fig. 20\nsecond line, ü')
    return bag


def expected_counts(plan) -> dict[str, int]:
    counts: dict[str, int] = {"/gyro/config": 1}
    for topic, _, _ in plan:
        counts[topic] = counts.get(topic, 0) + 1
    return counts


@pytest.fixture(scope="module")
def written_bag(tmp_path_factory):
    plan = message_plan()
    path = tmp_path_factory.mktemp("bags") / "run"
    bag = write_bag(path, plan, custom_data={"package_version": "0.1.0"})
    return bag, plan


# -- reading back -----------------------------------------------------------------------------


def test_layout_and_metadata(written_bag):
    bag, plan = written_bag
    # rosbags' names: <bag>.mcap (rosbag2 writes <bag>_0.mcap), ros_distro "rosbags"; the
    # custom_data file kept for recovery is gone once the bag is complete
    assert sorted(p.name for p in bag.path.iterdir()) == ["metadata.yaml", "run.mcap"]
    info = yaml.safe_load((bag.path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "rosbags"
    assert info["relative_file_paths"] == ["run.mcap"]
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in info["topics_with_message_count"]}
    assert hashes["/imu"] == installed_type_hash("sensor_msgs/msg/Imu")
    assert bag.message_count == len(plan) + 1


def test_anyreader_roundtrip(written_bag):
    bag, plan = written_bag
    with AnyReader([bag.path]) as reader:
        assert reader.message_count == len(plan) + 1
        counts = {t: info.msgcount for t, info in reader.topics.items()}
        assert counts == expected_counts(plan)
        custom = reader.readers[0].storage.metadata.custom
        assert custom == {
            "package_version": "0.1.0",
            "seed": "1234",
            "note": 'W=10 V, dW=4 V: "paper" Fig. 20\nsecond line, ü',
        }
        assert reader.start_time == T0
        got = {t: [] for t in counts}
        for conn, ts, raw in reader.messages():
            got[conn.topic].append((ts, reader.deserialize(raw, conn.msgtype)))
    want = {t: [] for t in counts}
    for topic, msg, ns in plan:
        want[topic].append((ns, msg))
    for (ts, imu), (ns, ref) in zip(got["/imu"], want["/imu"], strict=True):
        assert ts == ns
        assert imu.header.frame_id == "gyro_link"
        assert (imu.header.stamp.sec, imu.header.stamp.nanosec) == (
            ref.header.stamp.sec,
            ref.header.stamp.nanosec,
        )
        assert imu.angular_velocity.z == ref.angular_velocity.z
        assert list(imu.linear_acceleration_covariance) == list(ref.linear_acceleration_covariance)
    for (_, vec), (_, ref) in zip(got["/gyro/rate"], want["/gyro/rate"], strict=True):
        assert (vec.vector.x, vec.vector.y, vec.vector.z) == (
            ref.vector.x,
            ref.vector.y,
            ref.vector.z,
        )
    for (_, diag), (_, ref) in zip(got["/diagnostics"], want["/diagnostics"], strict=True):
        assert len(diag.status) == 2
        assert diag.status[0].level == ref.status[0].level[0]
        assert diag.status[0].message == ref.status[0].message
        assert diag.status[0].values[0].value == ref.status[0].values[0].value
    for (_, ev), (_, ref) in zip(got["/parameter_events"], want["/parameter_events"], strict=True):
        assert ev.node == "/mrig_gyro"
        assert ev.changed_parameters[0].name == "excitation.W"
        assert ev.changed_parameters[0].value.double_value == (
            ref.changed_parameters[0].value.double_value
        )


def test_qos_profiles_survive(written_bag):
    bag, _ = written_bag
    with Rosbag2Reader(bag.path) as reader:
        by_topic = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert by_topic["/imu"][0].depth == 10
    assert by_topic["/imu"][0].reliability.name == "RELIABLE"
    assert by_topic["/imu"][0].durability.name == "VOLATILE"
    assert by_topic["/gyro/config"][0].durability.name == "TRANSIENT_LOCAL"
    assert by_topic["/parameter_events"][0].depth == 1000


def test_mcap_reader_roundtrip(written_bag):
    bag, plan = written_bag
    with bag.mcap_path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics.message_count == len(plan) + 1
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata   # rosbags writes no type hash here
        metadata_names = [m.name for m in reader.iter_metadata()]
        assert "rosbag2" in metadata_names
        decoded = list(reader.iter_decoded_messages(topics=["/imu", "/parameter_events"]))
    imus = [d for d in decoded if d.channel.topic == "/imu"]
    refs = [(msg, ns) for topic, msg, ns in plan if topic == "/imu"]
    assert len(imus) == len(refs)
    for item, (ref, ns) in zip(imus, refs, strict=True):
        assert item.schema.name == "sensor_msgs/msg/Imu"
        assert item.message.log_time == item.message.publish_time == ns
        assert item.decoded_message.angular_velocity.z == ref.angular_velocity.z
    events = [d.decoded_message for d in decoded if d.channel.topic == "/parameter_events"]
    assert [e.changed_parameters[0].value.double_value for e in events] == [
        msg.changed_parameters[0].value.double_value
        for topic, msg, _ in plan
        if topic == "/parameter_events"
    ]


def test_rclpy_deserialize_roundtrip(written_bag):
    bag, plan = written_bag
    by_topic: dict[str, list[bytes]] = {}
    with bag.mcap_path.open("rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            by_topic.setdefault(channel.topic, []).append(message.data)
    for topic, (cls, _) in TYPES.items():
        refs = [msg for t, msg, _ in plan if t == topic]
        assert [deserialize_message(data, cls) for data in by_topic[topic]] == refs


def installed_type_hash(msg_type: str) -> str:
    """RIHS01 hash from the installed ROS package's ``.json`` (independent of rosbags)."""
    package, _, name = msg_type.split("/")
    path = Path(sys.prefix) / "share" / package / "msg" / f"{name}.json"
    data = json.loads(path.read_text())
    return next(h["hash_string"] for h in data["type_hashes"] if h["type_name"] == msg_type)


def test_message_definitions_and_hashes_match_the_installed_packages():
    for msg_type in ("sensor_msgs/msg/Imu", "rcl_interfaces/msg/ParameterEvent",
                     "diagnostic_msgs/msg/DiagnosticArray", "geometry_msgs/msg/QuaternionStamped"):
        text, rihs01 = message_definition(msg_type)
        assert rihs01 == installed_type_hash(msg_type), msg_type
        assert "MSG: std_msgs/Header" in text or msg_type.startswith("rcl_")
    assert message_definition("sensor_msgs/Imu") == message_definition("sensor_msgs/msg/Imu")


def test_canonical_cdr_matches_rclpy():
    """rclpy leaves garbage in CDR padding (and extra bytes for some types): the canonical form
    is the typestore's serialisation, and rclpy deserialises it to the same message."""
    samples = [
        make_imu(3, T0),
        make_vec(5, T0),
        make_diag(7, T0),
        make_param_event(1, T0),
        JointState(name=["a", "bb"], position=[1.0, 2.0], velocity=[], effort=[0.5]),
        Empty(),
    ]
    for msg in samples:
        cls = type(msg)
        msg_type = f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"
        canonical = canonical_cdr(serialize_message(msg), msg_type)
        assert deserialize_message(canonical, cls) == msg
        assert canonical_cdr(canonical, msg_type) == canonical
        assert bytes(TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(canonical, msg_type),
                                             msg_type)) == canonical
    with pytest.raises(InvalidArgumentError):
        canonical_cdr(serialize_message(make_imu(0, T0))[:100], "sensor_msgs/msg/Imu")
    with pytest.raises(InvalidArgumentError):
        canonical_cdr(b"\x00\x00\x00\x00", "sensor_msgs/msg/Imu")     # big endian


@pytest.mark.parametrize("msg_type", sorted(FLOAT_FIELDS))
def test_block_payloads_equal_the_typestore_serialisation(msg_type):
    """Payloads built from numpy arrays are byte for byte the typestore's CDR of the message
    with those stamps and values, each value in the field FLOAT_FIELDS names."""
    rng = np.random.default_rng(5)
    for frame_id in ("", "imu_link", "abc"):          # 0..3 bytes of padding before the floats
        layout = StampedLayout.of(msg_type, frame_id)
        stamps = np.array([0, 1, 999_999_999, 1_700_000_000_123_456_789, 2**31 * 10**9 - 1])
        values = rng.normal(size=(len(stamps), layout.floats))
        for data, t, row in zip(layout.build(stamps, values), stamps, values, strict=True):
            msg = TYPESTORE.deserialize_cdr(data, msg_type)
            assert bytes(TYPESTORE.serialize_cdr(msg, msg_type)) == data
            if msg_type in UNSTAMPED:          # resonator/control: no header, fixed label
                assert msg.layout.dim[0].label == CONTROL_LABEL
            else:
                assert msg.header.frame_id == frame_id
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
            for name, value in zip(FLOAT_FIELDS[msg_type], row, strict=True):
                obj = msg
                base, _, index = name.partition("[")
                for part in base.split("."):
                    obj = getattr(obj, part)
                got = obj[int(index[:-1])] if index else obj
                assert got == value, name


# -- errors -----------------------------------------------------------------------------------


def test_existing_path_is_never_touched(tmp_path):
    existing = tmp_path / "bag"
    existing.mkdir()
    (existing / "keep.txt").write_text("precious")
    with pytest.raises(BagExistsError, match=str(existing)):
        BagWriter(existing)
    assert [p.name for p in existing.iterdir()] == ["keep.txt"]
    assert (existing / "keep.txt").read_text() == "precious"
    a_file = tmp_path / "file"
    a_file.write_bytes(b"x")
    with pytest.raises(BagExistsError):
        BagWriter(a_file)
    assert a_file.read_bytes() == b"x"
    assert issubclass(BagExistsError, RecordingError)


def test_unique_bag_path(tmp_path):
    base = tmp_path / "run"
    assert unique_bag_path(base) == base
    base.mkdir()
    assert unique_bag_path(base) == tmp_path / "run_1"
    (tmp_path / "run_1").mkdir()
    assert unique_bag_path(str(base)) == tmp_path / "run_2"
    bag = BagWriter.create_unique(base)
    bag.close()
    assert bag.path == tmp_path / "run_2"
    assert (tmp_path / "run_2" / "run_2.mcap").is_file()


def test_unknown_message_type(tmp_path):
    with BagWriter(tmp_path / "bag") as bag:
        with pytest.raises(UnknownMessageTypeError, match="nonexistent_msgs/msg/Gyro") as info:
            bag.add_topic("/x", "nonexistent_msgs/msg/Gyro")
        assert isinstance(info.value, RecordingError)
        assert "typestore" in str(info.value)
        with pytest.raises(UnknownMessageTypeError, match="NoSuchType"):
            bag.add_topic("/x", "sensor_msgs/msg/NoSuchType")
        with pytest.raises(InvalidArgumentError):
            bag.add_topic("/x", "Imu")
        with pytest.raises(InvalidArgumentError):
            bag.add_topic("relative", "sensor_msgs/msg/Imu")
        with pytest.raises(InvalidArgumentError):
            bag.add_topic("/x", "sensor_msgs/msg/Imu", qos="latched")
        bag.add_topic("/imu", "sensor_msgs/msg/Imu")
        bag.add_topic("/imu", "sensor_msgs/msg/Imu")  # same again: no-op
        with pytest.raises(TopicConflictError):
            bag.add_topic("/imu", "geometry_msgs/msg/Vector3Stamped")
        with pytest.raises(UnknownTopicError):
            bag.write("/nope", make_imu(0, T0), T0)
        with pytest.raises(MessageTypeMismatchError):
            bag.write("/imu", make_vec(0, T0), T0)
        with pytest.raises(InvalidArgumentError):
            bag.write("/imu", make_imu(0, T0), 1.5)
        with pytest.raises(InvalidArgumentError):
            bag.set_custom_data("seed", 42)
        with pytest.raises(InvalidArgumentError):
            bag.write_serialized("/imu", "not bytes", T0)
        bag.write("/imu", make_imu(0, T0), T0)
    bag.close()  # idempotent
    with pytest.raises(BagClosedError):
        bag.write("/imu", make_imu(1, T0), T0 + 1)
    with AnyReader([bag.path]) as reader:
        assert reader.message_count == 1
    with pytest.raises(BagCompleteError, match="complete, nothing to do"):
        recover_bag(bag.path)
    assert issubclass(BagCompleteError, RecoveryError)
    for size in (0, 600 * 1024):
        with pytest.raises(InvalidArgumentError, match="chunk_size"):
            BagWriter(tmp_path / f"c{size}", chunk_size=size)
    with pytest.raises(InvalidArgumentError, match="compression"):
        BagWriter(tmp_path / "lz4", compression="lz4")      # rosbags' MCAP storage: zstd only


# -- determinism, compression, threads --------------------------------------------------------


def test_identical_writes_give_identical_bytes(tmp_path):
    plan = message_plan(120)
    first = write_bag(tmp_path / "a" / "run", plan, chunk_size=8 * 1024)
    second = write_bag(tmp_path / "b" / "run", plan, chunk_size=8 * 1024)
    assert first.mcap_path.read_bytes() == second.mcap_path.read_bytes()
    assert (first.path / "metadata.yaml").read_bytes() == (
        second.path / "metadata.yaml"
    ).read_bytes()


DETERMINISM_WRITER = textwrap.dedent(
    """
    import random, sys
    from pathlib import Path
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String
    sys.path.insert(0, sys.argv[2])
    from test_recording import message_plan, write_bag

    # Give each process a different heap history: rclpy's serialiser leaves whatever was in
    # reused memory in the CDR padding bytes.
    rng = random.Random(sys.argv[3])
    junk = [
        serialize_message(String(data="".join(rng.choices("abcdefgh", k=rng.randrange(1, 700)))))
        for _ in range(300)
    ]
    del junk
    write_bag(Path(sys.argv[1]), message_plan(200), chunk_size=8 * 1024)
    """
)


def test_identical_writes_in_two_processes(tmp_path):
    """Padding bytes from rclpy differ between processes; the files must not."""
    script = tmp_path / "det.py"
    script.write_text(DETERMINISM_WRITER)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), str(tmp_path / d / "run"), str(REPO / "test"), d],
            env=env,
            stderr=subprocess.PIPE,
            text=True,
        )
        for d in ("p1", "p2")
    ]
    for proc in procs:
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
    one, two = (tmp_path / d / "run" for d in ("p1", "p2"))
    assert (one / "run.mcap").read_bytes() == (two / "run.mcap").read_bytes()
    assert (one / "metadata.yaml").read_bytes() == (two / "metadata.yaml").read_bytes()


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_compressions_read_back(tmp_path, compression):
    plan = message_plan(100)
    bag = write_bag(tmp_path / "bag", plan, compression=compression, chunk_size=4096)
    with bag.mcap_path.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert len(summary.chunk_indexes) > 1
    want = "" if compression == "none" else compression
    assert {c.compression for c in summary.chunk_indexes} == {want}
    with AnyReader([bag.path]) as reader:
        n = 0
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
    assert n == len(plan) + 1


def test_threads_share_one_writer(tmp_path):
    bag = BagWriter(tmp_path / "bag", chunk_size=2048)
    bag.add_topic("/imu", "sensor_msgs/msg/Imu")
    bag.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")

    def worker(k: int) -> None:
        for i in range(100):
            ns = T0 + (k * 100 + i) * 1000
            if k % 2:
                bag.write("/imu", make_imu(i, ns), ns)
            else:
                bag.write("/parameter_events", make_param_event(i, ns), ns)
            if i % 25 == 0:
                bag.flush()

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    bag.close()
    with AnyReader([bag.path]) as reader:
        assert {t: i.msgcount for t, i in reader.topics.items()} == {
            "/imu": 200,
            "/parameter_events": 200,
        }
        assert sum(1 for _ in reader.messages()) == 400


# -- crash safety and recovery ----------------------------------------------------------------


def chunk_table(mcap_path: Path) -> list[tuple[int, int, int]]:
    """(chunk start offset, chunk end offset, messages in chunk) from a complete MCAP."""
    with mcap_path.open("rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
        table = []
        for index in indexes:
            stream.seek(index.chunk_start_offset + 9)
            body = stream.read(index.chunk_length - 9)
            chunk = Chunk.read(ReadDataStream(BytesIO(body)))
            count = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
            table.append((index.chunk_start_offset, index.chunk_start_offset + index.chunk_length,
                          count))  # fmt: skip
    return table


def test_recover_any_truncation(tmp_path):
    """Cut a finished bag at many byte offsets: recovery keeps exactly the complete chunks."""
    plan = message_plan(150)
    bag = write_bag(tmp_path / "full" / "run", plan, compression="zstd", chunk_size=2048)
    data = bag.mcap_path.read_bytes()
    table = chunk_table(bag.mcap_path)
    assert len(table) > 6
    assert sum(n for _, _, n in table) == len(plan) + 1
    ends = [end for _, end, _ in table]
    cuts = [ends[0], ends[1], ends[3], ends[3] - 1, ends[3] + 3, table[6][0] + 40, len(data) - 5]
    for k, cut in enumerate(cuts):
        bag_dir = tmp_path / f"cut{k}" / "run"
        bag_dir.mkdir(parents=True)
        (bag_dir / "run.mcap").write_bytes(data[:cut])
        # what the killed writer leaves beside the MCAP (BagWriter keeps custom_data there)
        (bag_dir / CUSTOM_DATA_FILE).write_text(yaml.safe_dump({"seed": "1234"}))
        with pytest.raises(Exception):  # rosbags cannot read a file without footer
            Rosbag2Reader(bag_dir / "run.mcap").open()
        expected = sum(n for _, end, n in table if end <= cut)
        assert recover_bag(bag_dir) == expected, f"cut at {cut}"
        assert (bag_dir / "run.mcap.truncated").read_bytes() == data[:cut]
        with AnyReader([bag_dir]) as reader:
            assert reader.message_count == expected
            assert sum(1 for _ in reader.messages()) == expected
            custom = reader.readers[0].storage.metadata.custom
        assert custom["seed"] == "1234"
        assert custom["recovered_from"] == "run.mcap.truncated"
        assert not (bag_dir / CUSTOM_DATA_FILE).exists()


def test_recover_stops_at_corrupt_chunk(tmp_path):
    """A flipped byte inside a chunk ends the recovered part before it. rosbags writes no chunk
    CRC (the old writer's check), so the corruption is found by zstd and by reading every
    message as CDR of its type; a changed float inside a message would go unnoticed."""
    bag = write_bag(tmp_path / "full" / "run", message_plan(100), compression="zstd",
                    chunk_size=2048)  # fmt: skip
    table = chunk_table(bag.mcap_path)
    data = bytearray(bag.mcap_path.read_bytes())
    data[table[3][0] + 80] ^= 0xFF  # inside the compressed message bytes of chunk 3
    bag_dir = tmp_path / "corrupt" / "run"
    bag_dir.mkdir(parents=True)
    (bag_dir / "run.mcap").write_bytes(bytes(data[: table[5][0]]))
    assert recover_bag(bag_dir) == sum(n for _, _, n in table[:3])


def test_recover_needs_an_mcap(tmp_path):
    with pytest.raises(RecoveryError, match="no .mcap"):
        recover_bag(tmp_path)
    (tmp_path / "x.mcap").write_bytes(b"\x89MC")
    with pytest.raises(RecoveryError, match="not an MCAP"):
        recover_bag(tmp_path)


def test_recover_complete_mcap_without_metadata(written_bag, tmp_path):
    bag, plan = written_bag
    copy = tmp_path / "run"
    copy.mkdir()
    shutil.copy(bag.mcap_path, copy / "run.mcap")
    assert recover_bag(copy) == len(plan) + 1
    assert (copy / "run.mcap").read_bytes() == bag.mcap_path.read_bytes()  # untouched
    assert not (copy / "run.mcap.truncated").exists()
    # rebuilt from the bag info rosbags stores in the MCAP (pyyaml: same content, not the
    # same text as rosbags' ruamel output)
    assert yaml.safe_load((copy / "metadata.yaml").read_text()) == \
        yaml.safe_load((bag.path / "metadata.yaml").read_text())


SIGKILL_WRITER = textwrap.dedent(
    """
    import sys, time
    from sensor_msgs.msg import Imu
    from mrig_sim.recording import BagWriter

    bag = BagWriter(sys.argv[1], chunk_size=4096, custom_data={"seed": "7"})
    bag.add_topic("/imu", "sensor_msgs/msg/Imu")
    bag.set_custom_data("W", "10.0")
    msg = Imu()
    msg.header.frame_id = "gyro_link"
    deadline = time.monotonic() + 20.0
    i = 0
    while time.monotonic() < deadline:
        msg.angular_velocity.z = float(i)
        bag.write("/imu", msg, 1_000_000_000 + i * 1_000_000)
        i += 1
        if i % 50 == 0:
            bag.flush()
            print(f"flushed {i}", flush=True)
    print("deadline reached without SIGKILL", flush=True)
    """
)


def test_sigkill_then_recover(tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(SIGKILL_WRITER)
    bag_dir = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, str(script), str(bag_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    flushed = 0
    try:
        for line in proc.stdout:
            if line.startswith("flushed "):
                flushed = int(line.split()[1])
                if flushed >= 2000:
                    break
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read()
    assert flushed >= 2000
    assert not (bag_dir / "metadata.yaml").exists()
    start = time.perf_counter()
    recovered = recover_bag(bag_dir)
    assert time.perf_counter() - start < 5
    assert recovered >= flushed
    assert (bag_dir / "killed.mcap.truncated").is_file()
    with AnyReader([bag_dir]) as reader:
        assert reader.message_count == recovered
        values = [reader.deserialize(raw, c.msgtype).angular_velocity.z
                  for c, _, raw in reader.messages()]  # fmt: skip
        custom = reader.readers[0].storage.metadata.custom
    assert values == [float(i) for i in range(recovered)]
    assert custom["seed"] == "7" and custom["W"] == "10.0"
    assert custom["recovered_from"] == "killed.mcap.truncated"


def test_flush_makes_messages_durable(tmp_path):
    """After flush() a copy of the open file recovers every message written so far."""
    bag = BagWriter(tmp_path / "live", chunk_size=512 * 1024)
    bag.add_topic("/imu", "sensor_msgs/msg/Imu")
    for i in range(37):
        bag.write_serialized("/imu", serialize_message(make_imu(i, T0)), T0 + i)
    snapshot = tmp_path / "snap" / "live"
    snapshot.mkdir(parents=True)
    shutil.copy(bag.mcap_path, snapshot / "live.mcap")
    assert recover_bag(snapshot) == 0  # still in the unfinished chunk
    bag.flush()
    shutil.rmtree(snapshot)
    snapshot.mkdir()
    shutil.copy(bag.mcap_path, snapshot / "live.mcap")
    assert recover_bag(snapshot) == 37
    bag.close()
