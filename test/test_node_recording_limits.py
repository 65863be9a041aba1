"""The node's output path at its limits: resonator topics at their own rate, a full disk while
recording (private tmpfs in a private mount namespace), a bad recording.path at start-up."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from mrig_sim.node.harness import NodeProcess, Probe, RunningNode, write_params_file  # noqa: E402


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_resonator_topics_follow_their_own_rate(tmp_path):
    """publish_rate 200 Hz, resonator_topics_rate 50 Hz: the resonator/* topics come at 50 Hz
    with stamps that are Imu stamps, in the bag as on the wire; a change applies live."""
    values = {"publish_rate": 200.0, "resonator_topics_rate": 50.0,
              "rate_input.source": "profile", "recording.enabled": True,
              "recording.path": "bag"}
    with RunningNode(tmp_path, values, topics=("imu", "orbit", "amplitudes")) as run:
        probe = run.probe
        time.sleep(2.0)
        imu = [_stamp_ns(m) for _, m in probe.messages["imu"]]
        orbit = [_stamp_ns(m) for _, m in probe.messages["orbit"]]
        assert set(orbit) <= set(imu)
        # 4 Imu per resonator message; a timer tick can slip (load), hence the band
        assert 3.2 <= len(imu) / len(orbit) <= 4.8, (len(imu), len(orbit))
        # the rule, independent of timer jitter: at most one per 1/50 s interval of the clock
        slots = [t * 50 // 1_000_000_000 for t in orbit]
        assert all(b > a for a, b in zip(slots, slots[1:]))
        assert probe.set({"resonator_topics_rate": 200.0})[0].successful
        n_imu, n_orbit = len(probe.messages["imu"]), len(probe.messages["orbit"])
        time.sleep(1.0)
        d_imu = len(probe.messages["imu"]) - n_imu
        d_orbit = len(probe.messages["orbit"]) - n_orbit
        assert d_orbit >= 0.9 * d_imu - 5, (d_imu, d_orbit)   # every step now
        rc = run.proc.stop(signal.SIGINT)
    assert rc == 0
    with AnyReader([tmp_path / "bag"]) as reader:
        stamps: dict[str, list[int]] = {}
        for conn, ts, _ in reader.messages():
            stamps.setdefault(conn.topic, []).append(ts)
    assert set(stamps["/resonator/pattern"]) <= set(stamps["/imu"])
    assert len(stamps["/resonator/pattern"]) < 0.8 * len(stamps["/imu"])


def test_bad_recording_path_at_start_names_the_parameter(tmp_path):
    """An existing non-directory path (/dev/null) is refused at start-up, exit 2, one line
    naming recording.path; nothing is created next to it."""
    for path, text in (("/dev/null", "not a directory"),
                       (str(tmp_path / "f" / "bag"), "cannot create the bag")):
        if path.startswith(str(tmp_path)):
            (tmp_path / "f").write_text("a file where a directory is needed")
        params = write_params_file(tmp_path / "p.yaml", {"recording.enabled": True,
                                                          "recording.path": path})
        with NodeProcess(params, cwd=tmp_path) as proc:
            rc = proc.proc.wait(timeout=30)
            out = proc.output()
        assert rc == 2, out
        line = [ln for ln in out.splitlines() if ln.startswith("mrig_gyro_node: error:")]
        assert len(line) == 1 and "recording.path" in line[0] and text in line[0], out
    assert not Path("/dev/null_1").exists()


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


def test_full_disk_while_recording(tmp_path):
    """The node records at 1 kHz onto a 2 MiB tmpfs (private mount namespace) that is nearly
    full. It keeps publishing, /diagnostics says ERROR (disk full), memory stays flat, SIGINT
    exits 0 and the bag holds every chunk that fitted (complete, read by rosbags and mcap)."""
    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.skip("needs root and unshare (util-linux) for a private tmpfs")
    disk, out = tmp_path / "disk", tmp_path / "out"
    disk.mkdir()
    out.mkdir()
    params = write_params_file(tmp_path / "p.yaml", {
        "publish_rate": 1000.0, "rate_input.source": "profile",
        "rate_input.profile": "sine:0.5,0.3", "noise.angle_random_walk": 1e-4,
        "recording.enabled": True, "recording.path": str(disk / "bag")})
    # 1 MiB of the 2 MiB taken: the bag fills the rest within seconds
    shell = ('mount -t tmpfs -o size=2m tmpfs "$1" || exit 97; '
             'head -c 1048576 /dev/zero > "$1/filler"; '
             '"$3" -m mrig_sim.node --ros-args --params-file "$4" & pid=$!; '
             'echo $pid > "$2/pid"; wait $pid; rc=$?; cp -a "$1/bag" "$2/bag"; exit $rc')
    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    with Probe(topics=("imu", "diagnostics")) as probe:
        log = (tmp_path / "node.log").open("w+")
        proc = subprocess.Popen(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                                 shell, "sh", str(disk), str(out), sys.executable, str(params)],
                                stdout=log, stderr=subprocess.STDOUT, env=env)
        try:
            assert probe.wait_until(lambda: (out / "pid").is_file()
                                    and (out / "pid").read_text().strip(), 20.0)
            pid = int((out / "pid").read_text())
            assert probe.wait_for("imu", 1, 30.0), log.read()
            level, message, values = probe.wait_diagnostics(
                lambda lv, msg, kv: lv == "ERROR" and "disk full" in msg, 40.0)
            assert level == "ERROR" and "recording stopped: disk full" in message, message
            rss0, n0, t0 = _rss_kib(pid), len(probe.messages["imu"]), time.monotonic()
            dropped0 = int(probe.diagnostics()[2]["recording dropped"])
            time.sleep(6.0)
            rss1, n1, t1 = _rss_kib(pid), len(probe.messages["imu"]), time.monotonic()
            dropped1 = int(probe.wait_diagnostics(
                lambda lv, msg, kv: int(kv["recording dropped"]) > dropped0, 5.0)[2][
                "recording dropped"])
            os.kill(pid, signal.SIGINT)
            rc = proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        log.seek(0)
        output = log.read()
    assert rc == 0, output
    assert "Traceback" not in output, output
    # still publishing at (about) 1 kHz after the disk filled up
    assert (n1 - n0) / (t1 - t0) > 500, (n1 - n0, t1 - t0)
    # the messages that no longer fit are counted, not kept: flat memory. The old writer grew
    # ~6 MiB/min here (0.6 MiB in 6 s); 1 MiB leaves room for allocator noise only.
    assert dropped1 > dropped0
    assert rss1 - rss0 < 1024, (rss0, rss1)
    bag = out / "bag"
    assert sorted(p.name for p in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    with AnyReader([bag]) as reader:
        n_imu = reader.topics["/imu"].msgcount
        stamps = [ts for conn, ts, _ in reader.messages() if conn.topic == "/imu"]
    assert n_imu == len(stamps) > 500
    assert stamps == sorted(stamps)
    # the bag is a prefix of the published stream (no chunk lost inside): from the first Imu
    # the probe received on, bag and probe agree stamp for stamp
    seen = [_stamp_ns(m) for _, m in probe.messages["imu"]]
    overlap = [t for t in stamps if t >= seen[0]]
    assert len(overlap) > 100 and overlap == seen[:len(overlap)]
    with (bag / "bag.mcap").open("rb") as stream:
        assert make_reader(stream).get_summary() is not None
