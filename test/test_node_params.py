"""Live parameters through the standard parameter services (what ``ros2 param`` uses).

The node runs as its own process; this process is the client (AsyncParameterClient).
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

from rcl_interfaces.msg import ParameterType  # noqa: E402

from mrig_sim.node.harness import RunningNode, stamp_seconds  # noqa: E402


def _diag_float(kv, key):
    return float(kv[key])


def test_set_reject_describe_atomic(tmp_path):
    with RunningNode(tmp_path, {"publish_rate": 50.0}) as run:
        probe = run.probe
        # --- accepted: visible through get and in diagnostics -----------------------------
        _, _, before = probe.wait_diagnostics(lambda lv, m, kv: "dc voltage W [V]" in kv)
        res = probe.set({"excitation.dc_voltage": 12.0})
        assert res[0].successful, res[0].reason
        assert probe.get(["excitation.dc_voltage"]) == [12.0]
        _, _, kv = probe.wait_diagnostics(
            lambda lv, m, kv: kv.get("dc voltage W [V]") == "12", 5.0)
        assert _diag_float(kv, "dc voltage W [V]") == 12.0
        # the mean voltage softens the mode: the pump (tongue centre) follows
        assert _diag_float(kv, "detuning sigma1") != _diag_float(before, "detuning sigma1")
        # an integer for a float parameter is accepted as a double (ros2 param set ... 11)
        res = probe.set({"excitation.dc_voltage": 11})
        assert res[0].successful, res[0].reason
        assert probe.get(["excitation.dc_voltage"]) == [11.0]

        def unchanged():
            return probe.get(["excitation.dc_voltage", "geometry.inner_radius",
                              "excitation.ac_voltage"]) == [11.0, 210e-6, 4.0]

        # --- rejected, each with a reason naming the parameter and the allowed range ---------
        cases = {
            "inner above outer": ({"geometry.inner_radius": 5e-4},
                                  ["geometry.inner_radius", "outer_radius"]),
            "NaN": ({"excitation.dc_voltage": math.nan},
                    ["excitation.dc_voltage", "not finite", "[0, 200] V"]),
            "out of range": ({"excitation.ac_voltage": 500.0},
                             ["excitation.ac_voltage", "out of range", "[0, 200] V"]),
            "wrong type": ({"excitation.dc_voltage": "high"},
                           ["excitation.dc_voltage", "expected a float", "[0, 200] V"]),
            "bool for a float": ({"excitation.ac_voltage": True},
                                 ["excitation.ac_voltage", "[0, 200] V"]),
            "exclusive bound": ({"geometry.inner_radius": 0.0},
                                ["geometry.inner_radius", "(0, 0.1] m"]),
            "bad choice": ({"rate_input.type": "pose"}, ["rate_input.type", "'odometry'"]),
            "bad profile": ({"rate_input.source": "profile", "rate_input.profile": "wobble:1"},
                            ["rate_input.profile", "unknown kind"]),
        }
        reasons = {}
        for label, (values, words) in cases.items():
            res = probe.set(values, atomically=True)
            assert not res.successful, label
            for word in words:
                assert word in res.reason, (label, res.reason)
            reasons[label] = res.reason
            assert unchanged(), label
        # unknown and empty names: refused with a reason that names them (issue 14 item 7;
        # rclpy alone says "undeclared parameter(s): []" and accepts '')
        res = probe.set({"excitation.dc_voltge": 12.0})
        assert not res[0].successful
        assert "'excitation.dc_voltge'" in res[0].reason and "unknown" in res[0].reason
        reasons["unknown name"] = res[0].reason
        res = probe.set({"": 1.0})
        assert not res[0].successful and "empty name" in res[0].reason, res[0].reason
        res = probe.set({"excitation.dc_voltage": 13.0, "bogus.name": 1, "": "x"},
                        atomically=True)
        assert not res.successful
        assert "'bogus.name'" in res.reason and "empty name" in res.reason, res.reason
        assert unchanged()
        names = probe.result(probe.params.list_parameters()).result.names
        assert "" not in names and "bogus.name" not in names
        # atomic request with one bad value changes nothing
        res = probe.set({"excitation.dc_voltage": 13.0, "excitation.ac_voltage": -1.0},
                        atomically=True)
        assert not res.successful and "excitation.ac_voltage" in res.reason
        assert unchanged()
        # ... and with good values applies all of them at once
        res = probe.set({"excitation.dc_voltage": 10.0, "excitation.ac_voltage": 3.5},
                        atomically=True)
        assert res.successful, res.reason
        _, _, kv = probe.wait_diagnostics(lambda lv, m, kv: kv.get("ac voltage dW [V]") == "3.5")
        assert kv["dc voltage W [V]"] == "10"
        for label, reason in reasons.items():
            print(f"{label:18s} -> {reason}")

        # --- describe: units, ranges, types ------------------------------------------------
        d_dc, d_b, d_n, d_src = probe.describe(["excitation.dc_voltage", "geometry.inner_radius",
                                                "resonator.mode_number", "rate_input.source"])
        assert d_dc.type == ParameterType.PARAMETER_DOUBLE and not d_dc.read_only
        assert "unit V" in d_dc.description and "[0, 200] V" in d_dc.description
        assert (d_dc.floating_point_range[0].from_value,
                d_dc.floating_point_range[0].to_value) == (0.0, 200.0)
        assert "unit m" in d_b.description and "outer_radius" in d_b.additional_constraints
        assert d_n.type == ParameterType.PARAMETER_INTEGER
        assert (d_n.integer_range[0].from_value, d_n.integer_range[0].to_value) == (2, 20)
        assert d_src.type == ParameterType.PARAMETER_STRING
        assert "'profile'" in d_src.additional_constraints
        # every schema parameter is declared
        from mrig_sim.params import ALL_SPECS

        listed = probe.result(probe.params.list_parameters()).result.names
        assert {s.name for s in ALL_SPECS} <= set(listed)

        # --- publish_rate and frame_id are live -------------------------------------------
        res = probe.set({"publish_rate": 100.0, "frame_id": "other_frame"})
        assert all(r.successful for r in res)
        assert probe.wait_until(lambda: probe.last("imu").header.frame_id == "other_frame", 5.0)
        time.sleep(1.0)
        recent = [stamp_seconds(m) for t, m in probe.messages["imu"]
                  if m.header.frame_id == "other_frame"][-60:]
        assert np.median(np.diff(recent)) == pytest.approx(0.01, rel=0.1)
        assert run.proc.alive()


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_geometry_change_does_not_stall_publication(tmp_path):
    """A structure change re-solves the eigenproblem (40-170 ms of CPU here) in the nice-19
    worker process; the publishing thread must keep ticking meanwhile.

    What is measured, per rebuild, from the published stream itself: the node names (in
    /diagnostics) the header stamps of the tick that submitted the rebuild and of the tick that
    applied it; both are messages in the stream. Had the re-solve run on the publishing thread
    (the regression this guards), the submitting tick would block for the whole re-solve and
    the next tick would apply it: NO message stamped between the two, on any machine and at any
    load. Off the thread, the ticks go on: every rebuild window longer than 2 periods holds at
    least one message strictly inside it. This does not compare gap lengths with absolute
    bounds: on the shared, loaded 2-core machine scheduler gaps of 90-600 ms were seen with or
    without rebuilds (CI: an 89 ms gap at the first rebuild, the probe's receive gaps regular),
    while the nice-19 worker's own time grows with the load too (60 ms to > 1 s).
    """
    rate = 100.0       # 10 ms: a re-solve (>= 40 ms) spans >= 4 periods
    period = 1.0 / rate
    with RunningNode(tmp_path, {"publish_rate": rate}, topics=("imu", "diagnostics")) as run:
        probe = run.probe
        _, _, kv0 = probe.wait_diagnostics(lambda lv, m, kv: "natural frequency [Hz]" in kv)
        f0 = _diag_float(kv0, "natural frequency [Hz]")
        start = len(probe.messages["imu"])
        t0 = time.monotonic()
        windows = []       # (submit stamp, apply stamp, rebuild time [s]) per rebuild
        changes = [{"geometry.outer_radius": r} for r in (430e-6, 440e-6, 420e-6, 425e-6)]
        changes.append({"material.youngs_modulus": 160e9})   # a material change re-solves too
        for i, change in enumerate(changes, start=1):
            res = probe.set(change)
            assert res[0].successful, res[0].reason
            # the worker runs at nice 19: on a loaded machine a rebuild can take seconds, and
            # with two extra busy loops on the 2 cores the first one (behind the start-up
            # warm-up) did not finish within 30 s
            _, _, kv = probe.wait_diagnostics(
                lambda lv, m, kv, i=i: kv.get("model rebuilds") == str(i), 90.0)
            assert kv["model rebuilds"] == str(i)
            windows.append((int(kv["last rebuild submitted at [ns]"]),
                            int(kv["last rebuild applied at [ns]"]),
                            _diag_float(kv, "last rebuild time [s]")))
        elapsed = time.monotonic() - t0
        assert _diag_float(kv, "natural frequency [Hz]") < f0     # softer disk, lower f
        assert float(kv["outer radius [m]"]) == pytest.approx(425e-6)
        time.sleep(0.1)
        imus = [m for _, m in probe.messages["imu"][start:]]
    stamps = np.array([_stamp_ns(m) for m in imus])
    assert np.all(np.diff(stamps) > 0)
    longest = 0
    for k, (submit, applied, rebuild_s) in enumerate(windows):
        # both ticks published (reliable subscription, deep queue: nothing is lost)
        assert submit in stamps and applied in stamps, (k, submit, applied)
        window = (applied - submit) * 1e-9
        inside = int(np.sum((stamps > submit) & (stamps < applied)))
        print(f"rebuild {k + 1}: {rebuild_s * 1e3:6.1f} ms in the worker, window "
              f"{window * 1e3:6.1f} ms, {inside} ticks published inside "
              f"(~{window / period - 1:.0f} due)")
        if window > 2 * period:
            longest = max(longest, applied - submit)
            assert inside >= 1, (f"rebuild {k + 1}: no message in its {window * 1e3:.0f} ms "
                                 f"window: the publishing thread waited for the re-solve")
    # not vacuous: the re-solve (>= 40 ms of CPU) outlasts 2 periods
    assert longest > 0
    gaps = np.diff(stamps) * 1e-9
    print(f"{len(imus)} imu in {elapsed:.2f} s during {len(windows)} rebuilds; stamp gap max "
          f"{gaps.max() * 1e3:.1f} ms")
    assert all(math.isfinite(m.angular_velocity.z) for m in imus)


def test_namespace_and_remapping(tmp_path):
    """Namespaced and remapped like any ROS node. With a namespace the params file needs a key
    that matches the namespaced name (here ``/**``): rcl ignores a plain ``mrig_gyro:`` then."""
    from sensor_msgs.msg import Imu

    from mrig_sim.node.harness import NodeProcess, Probe, write_params_file

    params = write_params_file(tmp_path / "ns.yaml", {"publish_rate": 50.0,
                                                      "frame_id": "ns_frame"}, node_name="/**")
    with Probe(target="/robot1/mrig_gyro", topics=("diagnostics",)) as probe:
        got = []
        probe.node.create_subscription(Imu, "/robot1/imu/data_raw", got.append, 10)
        proc = NodeProcess(params, ["-r", "__ns:=/robot1", "-r", "imu:=imu/data_raw"])
        try:
            assert probe.wait_until(lambda: len(got) > 0, 20.0), proc.output()
            assert got[-1].header.frame_id == "ns_frame"
            assert probe.get(["publish_rate"]) == [50.0]
            assert probe.reset().success                       # /robot1/mrig_gyro/reset
            names = dict(probe.node.get_topic_names_and_types())
            assert "/robot1/resonator/orbit" in names and "/diagnostics" in names
            assert "/robot1/angular_rate" in names
        finally:
            assert proc.stop() == 0


@pytest.mark.parametrize("args, words", [
    (["-p", "excitation.dc_voltage:=500.0"], ["excitation.dc_voltage", "[0, 200] V"]),
    (["-p", "geometry.inner_radius:=0.0005"], ["geometry.inner_radius", "outer_radius"]),
    (["-p", "rate_input.source:=profile", "-p", "rate_input.profile:=wobble"],
     ["rate profile", "wobble"]),
], ids=["range", "inner_above_outer", "profile"])
def test_invalid_start_parameters_exit_2_with_one_line(tmp_path, args, words):
    from mrig_sim.node.harness import NodeProcess

    proc = NodeProcess(None, args)
    rc = proc.proc.wait(timeout=30)
    out = proc.output()
    assert rc == 2, out
    line = [ln for ln in out.splitlines() if ln.startswith("mrig_gyro_node: error: ")]
    assert len(line) == 1 and "Traceback" not in out, out
    for word in words:
        assert word in line[0]
