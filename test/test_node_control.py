"""control.mode on the node (issue 9 item 4): live-settable, loop states in /diagnostics, a
set-point no pump holds rejected (successful=false naming the parameter, nothing changes)."""

from __future__ import annotations

import os

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from mrig_sim.node.harness import RunningNode  # noqa: E402


def test_control_mode_live_and_in_diagnostics(tmp_path):
    with RunningNode(tmp_path, {"publish_rate": 50.0, "initial.amplitude": 0.4}) as run:
        probe = run.probe
        assert probe.get(["control.mode"])[0] == "open_loop"
        res = probe.set({"control.mode": "whole_angle"})
        assert res[0].successful, res[0].reason
        diag = probe.wait_diagnostics(lambda level, msg, kv: kv.get("control mode") ==
                                      "whole_angle" and "pump command u_A" in kv, timeout=20.0)
        assert diag is not None and diag[2].get("control mode") == "whole_angle"
        assert len(diag[2]["group DC voltages [V]"].split()) == 4
        res = probe.set({"control.amplitude_setpoint": 0.89, "excitation.ac_voltage": 2.0},
                        atomically=True)
        assert not res.successful and "control.amplitude_setpoint" in res.reason
        assert probe.get(["control.amplitude_setpoint"])[0] == pytest.approx(0.4)
        res = probe.set({"control.mode": "closed"})
        assert not res[0].successful and "control.mode" in res[0].reason
