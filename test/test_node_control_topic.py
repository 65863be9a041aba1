"""``resonator/control`` on the running node (issue 9 item 7): under whole_angle its loop
states agree with /diagnostics and the set-point; a live trim change shows on it."""

from __future__ import annotations

import os

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from mrig_sim.node.harness import RunningNode  # noqa: E402
from mrig_sim.sensor.control_row import CONTROL_INDEX, CONTROL_LABEL  # noqa: E402

SETPOINT = 0.42


def _value(msg, name: str) -> float:
    return float(msg.data[CONTROL_INDEX[name]])


def test_control_topic_under_whole_angle(tmp_path):
    values = {"publish_rate": 100.0, "resonator_topics_rate": 20.0,
              "control.mode": "whole_angle", "control.amplitude_setpoint": SETPOINT,
              "noise.thermomechanical": False, "noise.readout": False}
    with RunningNode(tmp_path, values, topics=("imu", "control", "diagnostics")) as run:
        probe = run.probe
        # settled loops in /diagnostics (the amplitude loop's time constant is ~10 ms)
        diag = probe.wait_diagnostics(
            lambda level, msg, kv: "amplitude error (filtered)" in kv
            and abs(float(kv["amplitude error (filtered)"])) < 1e-3 * SETPOINT, timeout=30.0)
        assert diag is not None and diag[2].get("control mode") == "whole_angle", diag
        assert probe.wait_for("control", 3)
        msg = probe.last("control")
        kv = diag[2]
        assert msg.layout.dim[0].label == CONTROL_LABEL
        assert len(msg.data) == msg.layout.dim[0].size == len(CONTROL_INDEX)
        assert _value(msg, "mode") == 1.0
        assert _value(msg, "amplitude_setpoint") == SETPOINT == float(kv["amplitude setpoint"])
        # the amplitude loop holds the set-point (the 1 %)
        assert abs(_value(msg, "amplitude_filtered") - SETPOINT) < 0.01 * SETPOINT
        assert abs(_value(msg, "amplitude_error")) < 0.01 * SETPOINT
        # settled loop states are constant: the topic (20 Hz) and /diagnostics (1 Hz, 9
        # significant digits) sampled at different steps agree to the loops' residual ripple
        # (zero rate and no noise: the loops sit at their fixed point)
        assert _value(msg, "pump_command_u_a") == pytest.approx(
            float(kv["pump command u_A"]), rel=1e-6)
        dc = [float(v) for v in kv["group DC voltages [V]"].split()]
        assert [_value(msg, f"dc_voltage_g{g}") for g in range(4)] == pytest.approx(dc,
                                                                                   rel=1e-5)
        assert _value(msg, "saturated_amplitude") == _value(msg, "saturated_quadrature") == 0.0
        assert kv["control saturated"] == "none"
        assert _value(msg, "split_hz") == pytest.approx(float(kv["residual split [Hz]"]),
                                                        rel=1e-8, abs=1e-12)

        # a live trim change: trims and the residual split follow on the topic
        res = probe.set({"excitation.trim_voltages": [0.0, 0.05, 0.0, 0.0]})
        assert res[0].successful, res[0].reason
        assert probe.wait_until(lambda: probe.last("control") is not None
                                and _value(probe.last("control"), "trim_voltage_g1") == 0.05,
                                timeout=20.0)
        msg = probe.last("control")
        assert _value(msg, "split_hz") != 0.0
        diag = probe.wait_diagnostics(
            lambda level, m, kv: kv.get("trim voltages [V]") == "0 0.05 0 0", timeout=20.0)
        assert diag[2]["trim voltages [V]"] == "0 0.05 0 0"
        assert _value(msg, "split_hz") == pytest.approx(float(diag[2]["residual split [Hz]"]),
                                                        rel=1e-8)
