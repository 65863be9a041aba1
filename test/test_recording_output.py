"""The output path (issue 11 items 2-3, issue 14 items 4, 8, 11b): batch bags written by rosbags'
Writer from numpy payloads, byte-identical across processes, read back by two independent
readers; resonator topics at their own rate; a full disk; recovery on a complete bag; an
existing non-directory recording path. No ROS graph (nothing calls rclpy.init)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from mrig_sim.node.messages import TOPICS
from mrig_sim.node.recorder import NodeRecorder
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.recording import RecordingError, recover_bag
from mrig_sim.recording.batch import qualified, write_batch_bag
from mrig_sim.recording.recover import main as recover_main
from mrig_sim.sensor.profiles import parse_profile

REPO = Path(__file__).resolve().parents[1]
PROFILE = "steps:0@0,1@0.3,-2@0.6"
STATE = [qualified(TOPICS[k].name) for k in ("orbit", "pattern", "rate", "amplitudes")]


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _simulate(out: Path, *extra: str) -> None:
    cmd = [sys.executable, "-m", "mrig_sim.cli", "simulate", "--rate-profile", PROFILE,
           "--duration", "1.0", "--output-rate", "500", "--seed", "4", "--set",
           "noise.angle_random_walk=1e-4", "--quiet", "--out", str(out), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr


def _mcap_topics(mcap_path: Path) -> dict[str, list]:
    """{topic: [(log_time, decoded message)]} with the mcap library's ROS 2 decoder."""
    out: dict[str, list] = {}
    with mcap_path.open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def test_batch_bags_from_two_processes_are_byte_identical_and_read_by_two_readers(tmp_path):
    """Two processes (different heap histories) write the same run: identical files. The bag
    reads back the same through rosbags' AnyReader and through the mcap library's decoder."""
    _simulate(tmp_path / "a" / "run")
    _simulate(tmp_path / "b" / "run")
    a, b = tmp_path / "a" / "run", tmp_path / "b" / "run"
    assert sorted(p.name for p in a.iterdir()) == ["metadata.yaml", "run.mcap"]
    assert (a / "run.mcap").read_bytes() == (b / "run.mcap").read_bytes()
    assert (a / "metadata.yaml").read_bytes() == (b / "metadata.yaml").read_bytes()

    by_mcap = _mcap_topics(a / "run.mcap")
    with AnyReader([a]) as reader:
        by_rosbags: dict[str, list] = {}
        for conn, ts, raw in reader.messages():
            by_rosbags.setdefault(conn.topic, []).append((ts, reader.deserialize(raw,
                                                                                 conn.msgtype)))
    assert {t: len(v) for t, v in by_mcap.items()} == {t: len(v) for t, v in by_rosbags.items()}
    imu_m, imu_r = by_mcap["/imu"], by_rosbags["/imu"]
    assert len(imu_m) == 501
    for (t1, m1), (t2, m2) in zip(imu_m, imu_r, strict=True):
        assert t1 == t2 == m1.header.stamp.sec * 10**9 + m1.header.stamp.nanosec
        assert m1.angular_velocity.z == m2.angular_velocity.z
        assert list(m1.angular_velocity_covariance) == list(m2.angular_velocity_covariance)
        assert m1.orientation.w == m2.orientation.w and m1.header.frame_id == "imu_link"
    for (_, m1), (_, m2) in zip(by_mcap["/resonator/pattern"], by_rosbags["/resonator/pattern"],
                                strict=True):
        assert (m1.vector.x, m1.vector.y, m1.vector.z) == (m2.vector.x, m2.vector.y, m2.vector.z)


def test_resonator_topics_at_their_own_rate_in_the_batch_bag(tmp_path):
    """Imu at the output rate (500 Hz), resonator/* at resonator_topics_rate (default 100 Hz:
    every 5th sample, on the 10 ms grid); at or above the output rate: every sample."""
    run = write_batch_bag(tmp_path / "r", ParameterSet({}), parse_profile(PROFILE), 1.0, 500.0)
    with AnyReader([run.path]) as reader:
        stamps: dict[str, list[int]] = {}
        for conn, ts, _ in reader.messages():
            stamps.setdefault(conn.topic, []).append(ts)
    assert stamps["/imu"] == [k * 2_000_000 for k in range(501)]
    for topic in STATE:
        assert stamps[topic] == [k * 10_000_000 for k in range(101)], topic
    fast = write_batch_bag(tmp_path / "f", ParameterSet({"resonator_topics_rate": 500.0}),
                           parse_profile(PROFILE), 0.2, 500.0)
    odd = write_batch_bag(tmp_path / "o", ParameterSet({"resonator_topics_rate": 30.0}),
                          parse_profile(PROFILE), 0.2, 500.0)
    with AnyReader([fast.path]) as reader:
        counts = {t: i.msgcount for t, i in reader.topics.items()}
    assert all(counts[t] == counts["/imu"] == 101 for t in STATE)
    with AnyReader([odd.path]) as reader:
        got = [ts for conn, ts, _ in reader.messages() if conn.topic == "/resonator/orbit"]
    # the first sample at or after each multiple of 1/30 s on the 2 ms sample grid
    want = sorted({int(np.ceil(k / 30.0 / 0.002 - 1e-9)) * 2_000_000 for k in range(7)})
    assert got == want
    with pytest.raises(ParameterError, match="resonator_topics_rate"):
        ParameterSet({"resonator_topics_rate": 0.0})


def test_recovery_of_a_complete_bag_says_nothing_to_do_and_exits_0(tmp_path, capsys):
    run = write_batch_bag(tmp_path / "bag", ParameterSet({}), parse_profile("constant:0"), 0.1,
                          50.0)
    before = {p.name: p.read_bytes() for p in run.path.iterdir()}
    assert recover_main([str(run.path)]) == 0
    out = capsys.readouterr().out
    assert "complete, nothing to do" in out
    assert {p.name: p.read_bytes() for p in run.path.iterdir()} == before
    assert recover_main([str(tmp_path / "missing")]) == 1      # a real failure still fails


def test_existing_non_directory_recording_path_is_refused(tmp_path):
    """/dev/null (or any file) is refused with a reason naming recording.path, never turned
    into /dev/null_1; an existing directory still gets the _1 suffix."""
    params = ParameterSet({})
    names = {key: qualified(spec.name) for key, spec in TOPICS.items()}
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for path in ("/dev/null", str(a_file)):
        with pytest.raises(RecordingError, match="recording.path") as info:
            NodeRecorder.open(path, params, names, "/mrig_gyro", 0)
        assert "not a directory" in str(info.value)
    assert not Path("/dev/null_1").exists() and not (tmp_path / "file_1").exists()
    with pytest.raises(RecordingError, match="recording.path: cannot create the bag"):
        NodeRecorder.open(str(a_file / "sub" / "bag"), params, names, "/mrig_gyro", 0)
    (tmp_path / "dir").mkdir()
    rec = NodeRecorder.open(str(tmp_path / "dir"), params, names, "/mrig_gyro", 0)
    rec.close()
    assert rec.path == tmp_path / "dir_1" and (rec.path / "metadata.yaml").is_file()


FULL_DISK_WRITER = textwrap.dedent(
    """
    import json, sys
    from pathlib import Path
    import numpy as np
    from mrig_sim.recording import BagWriter, DiskFullError, StampedLayout

    disk, out = Path(sys.argv[1]), Path(sys.argv[2])
    bag = BagWriter(disk / "bag", custom_data={"seed": "1"}, chunk_size=64 * 1024)
    bag.add_topic("/imu", "sensor_msgs/msg/Imu")
    layout = StampedLayout.of("sensor_msgs/msg/Imu", "imu_link")
    rng = np.random.default_rng(0)         # random floats: zstd cannot shrink them much
    written, error = 0, ""
    for block in range(100000):
        t = np.arange(block * 1000, (block + 1) * 1000, dtype=np.int64) * 1_000_000
        try:
            bag.write_many("/imu", layout.build(t, rng.normal(size=(1000, 37))), t)
            bag.flush()
        except DiskFullError as exc:
            error = str(exc)
            break
        written += 1000
    bag.close()                                      # no-op: the full disk closed it
    json.dump({"written": written, "count": bag.message_count, "dropped": bag.dropped,
               "error": error, "closed": bag.closed, "full": bag.disk_full,
               "files": sorted(p.name for p in (disk / "bag").iterdir())},
              open(out / "result.json", "w"))
    """
)


def _in_tmpfs(tmp_path: Path, script: str, size: str = "2m") -> subprocess.CompletedProcess:
    """Run ``python script DISK OUT`` in a private mount namespace with a ``size`` tmpfs at
    DISK (never the real disk); DISK/bag is copied to OUT/bag before the namespace ends."""
    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.skip("needs root and unshare (util-linux) for a private tmpfs")
    disk, out = tmp_path / "disk", tmp_path / "out"
    disk.mkdir()
    out.mkdir()
    (tmp_path / "script.py").write_text(script)
    shell = ('mount -t tmpfs -o size="$1" tmpfs "$2" || exit 97; "$4" "$5" "$2" "$3"; rc=$?; '
             'cp -a "$2/bag" "$3/bag"; exit $rc')
    return subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", shell,
                           "sh", size, str(disk), str(out), sys.executable,
                           str(tmp_path / "script.py")],
                          capture_output=True, text=True, env=_env(), timeout=120)


def test_full_disk_closes_the_bag_with_what_fits(tmp_path):
    """On a 2 MiB tmpfs: the writer refuses the chunk that does not fit, closes a complete bag
    with everything before it (the node test checks memory and diagnostics)."""
    proc = _in_tmpfs(tmp_path, FULL_DISK_WRITER)
    assert proc.returncode == 0, proc.stderr
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    assert res["full"] and res["closed"] and "disk full" in res["error"]
    assert res["files"] == ["bag.mcap", "metadata.yaml"]
    # ~340 B per Imu: 2 MiB holds ~6000; the last 1000-message chunk did not fit
    assert 3000 <= res["written"] <= 6000 and res["dropped"] == 1000
    assert res["count"] == res["written"]
    bag = tmp_path / "out" / "bag"
    with AnyReader([bag]) as reader:
        assert reader.message_count == res["written"]
        assert sum(1 for _ in reader.messages()) == res["written"]
        assert reader.readers[0].storage.metadata.custom == {"seed": "1"}
    with (bag / "bag.mcap").open("rb") as stream:
        assert make_reader(stream).get_summary().statistics.message_count == res["written"]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == res["written"]
    with pytest.raises(RecordingError, match="complete"):
        recover_bag(bag)


def test_recorder_never_waits_for_a_stalled_writer(tmp_path):
    """While the bag writer is stalled (its lock held, as a hung disk would), record_step and
    flush return at once; the bounded queue drops whole blocks and counts them; afterwards
    the bag holds exactly the steps that were not dropped."""
    import threading  # noqa: PLC0415

    from mrig_sim.node import recorder as recorder_mod  # noqa: PLC0415

    names = {key: qualified(spec.name) for key, spec in TOPICS.items()}
    rec = NodeRecorder.open(str(tmp_path / "bag"), ParameterSet({}), names, "/mrig_gyro", 0)
    imu = tuple(float(i) for i in range(37))
    state = {"orbit": (1.0, 2.0, 3.0), "pattern": (4.0, 5.0, 6.0), "rate": (7.0, 8.0, 9.0),
             "amplitudes": (0.1, 0.2, 0.3, 0.4)}
    steps = recorder_mod.BLOCK_STEPS * (recorder_mod.QUEUE_ITEMS + 50)
    done = threading.Event()

    def produce():
        for k in range(steps):
            rec.record_step(1_000_000 * (k + 1), "imu_link", imu, state if k % 10 == 0 else None)
        rec.flush()
        done.set()

    with rec.writer._lock:                         # the writer thread blocks on its next write
        producer = threading.Thread(target=produce)
        producer.start()
        assert done.wait(60.0), "record_step waited for the stalled writer"
        assert rec.dropped > 0
    rec.close()
    with AnyReader([rec.path]) as reader:
        n_imu = reader.topics["/imu"].msgcount
        n_orbit = reader.topics["/resonator/orbit"].msgcount
    per_block = recorder_mod.BLOCK_STEPS * (1 + 4 / 10)      # Imu + 4 topics every 10th step
    assert rec.dropped % per_block == 0                      # whole blocks only
    assert n_imu + rec.dropped / per_block * recorder_mod.BLOCK_STEPS == steps
    assert n_orbit == n_imu // 10


def test_recorder_blocks_follow_a_frame_id_change(tmp_path):
    """A frame_id change ends the block: every recorded message carries the frame_id (and
    the values) of its own step, as the published one does."""
    names = {key: qualified(spec.name) for key, spec in TOPICS.items()}
    rec = NodeRecorder.open(str(tmp_path / "bag"), ParameterSet({}), names, "/mrig_gyro", 0)
    for k in range(30):
        frame = "a" if k < 12 else "imu_link_2"
        imu = tuple(float(k + i) for i in range(37))
        rec.record_step(10_000_000 * (k + 1), frame, imu,
                        {"orbit": (float(k), 0.0, 0.0)} if k % 3 == 0 else None)
    rec.close()
    with AnyReader([rec.path]) as reader:
        got = [(conn.topic, reader.deserialize(raw, conn.msgtype))
               for conn, _, raw in reader.messages()]
    imu = [m for t, m in got if t == "/imu"]
    orbit = [m for t, m in got if t == "/resonator/orbit"]
    assert [m.header.frame_id for m in imu] == ["a"] * 12 + ["imu_link_2"] * 18
    assert [m.orientation.x for m in imu] == [float(k) for k in range(30)]
    assert [m.vector.x for m in orbit] == [float(k) for k in range(0, 30, 3)]
    assert [m.header.frame_id for m in orbit] == ["a"] * 4 + ["imu_link_2"] * 6


def test_recorded_bytes_equal_the_published_messages():
    """What the node publishes (rclpy messages filled by messages.fill_*) and what it records
    (float rows -> numpy CDR) are the same bytes once rclpy's padding is zeroed: for ordinary
    samples, a variance override and a sample with NaN/inf (replaced in both paths)."""
    import math  # noqa: PLC0415

    from rclpy.serialization import serialize_message  # noqa: PLC0415

    from mrig_sim.node.messages import imu_row, sample_messages, state_rows  # noqa: PLC0415
    from mrig_sim.recording import StampedLayout, canonical_cdr  # noqa: PLC0415
    from mrig_sim.sensor.control_row import control_row  # noqa: PLC0415
    from mrig_sim.sensor.core import GyroCore  # noqa: PLC0415

    core = GyroCore(ParameterSet({"noise.angle_random_walk": 1e-4, "seed": 2}))
    cases = []
    for k in range(5):
        core.advance(0.004, 0.7 * k - 1.0)
        cases.append((core.sample(), core.state.copy(), core.params))
    sample = cases[0][0]
    bad = type(sample)(**{**sample.__dict__, "ideal_rate": math.nan, "drift": math.inf,
                          "rate_variance": math.nan, "angle_variance": -1.0})
    cases.append((bad, np.array([math.nan, 0.0, 0.0, 0.0]), core.params))
    cases.append((sample, cases[0][1], core.params.updated(
        {"imu.angular_velocity_variance": 1e-4, "frame_id": "gyro"})))
    for i, (smp, state, params) in enumerate(cases):
        t_ns = 1_700_000_000_000_000_000 + 1_234_567 * i
        control = control_row(core)
        published = sample_messages(smp, state, params, t_ns, control=control)
        frame = str(params["frame_id"])
        rows = {"imu": imu_row(smp, float(params["imu.unmeasured_axis_variance"]),
                               float(params["imu.angular_velocity_variance"])),
                **state_rows(smp, state), "control": control}
        for key, row in rows.items():
            msg_type = TOPICS[key].type_name
            (recorded,) = StampedLayout.of(msg_type, frame).build(np.array([t_ns]),
                                                                  np.array([row]))
            assert recorded == canonical_cdr(serialize_message(published[key]), msg_type), \
                (i, key)


def test_batch_changes_of_frame_id_and_resonator_rate_apply_from_their_step(tmp_path):
    run = write_batch_bag(tmp_path / "c", ParameterSet({}), parse_profile("constant:0.2"), 0.2,
                          500.0, changes=[(0.1, {"frame_id": "b",
                                                 "resonator_topics_rate": 500.0})])
    with AnyReader([run.path]) as reader:
        got: dict[str, list] = {}
        for conn, ts, raw in reader.messages():
            got.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    # applied at the step boundary t = 0.1 s: sample 50 (t = 0.1) is the last one before
    frames = [m.header.frame_id for _, m in got["/imu"]]
    assert frames == ["imu_link"] * 51 + ["b"] * 50
    orbit = [ts for ts, _ in got["/resonator/orbit"]]
    assert orbit == [k * 10_000_000 for k in range(11)] + [k * 2_000_000 for k in range(51, 101)]
    assert {m.header.frame_id for ts, m in got["/angular_rate"] if ts > 100_000_000} == {"b"}
