"""``~/balance`` on the node (issue 9 items 3, 7): the identification from the readout runs
while the Imu keeps publishing, then the trims are applied (get_parameters shows them) and
the residual is reported in the response and in /diagnostics."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from std_srvs.srv import Trigger  # noqa: E402

from mrig_sim.dynamics.balance import balance  # noqa: E402
from mrig_sim.dynamics.model import GyroModel  # noqa: E402
from mrig_sim.node.harness import RunningNode  # noqa: E402
from mrig_sim.params import ParameterSet  # noqa: E402

DEFECT = {"defects.density_amplitude": 1e-5, "defects.density_angle": 2.0,
          "defects.stiffness_amplitude": 2e-5, "defects.stiffness_angle": -0.9}


def test_balance_service_identifies_and_applies_trims(tmp_path):
    model = GyroModel.from_parameters(ParameterSet(DEFECT))
    expected = np.array(balance(model.basis, model.config).trim_voltages)
    with RunningNode(tmp_path, dict(DEFECT, publish_rate=100.0)) as run:
        probe = run.probe
        client = probe.node.create_client(Trigger, "/mrig_gyro/balance")
        assert client.wait_for_service(timeout_sec=10.0)
        time.sleep(1.0)
        before = len(probe.messages["imu"])
        pre = [t for t, _ in probe.messages["imu"] if t >= time.monotonic() - 1.0]
        t0 = time.monotonic()
        reply = probe.result(client.call_async(Trigger.Request()), timeout=300.0)
        t1 = time.monotonic()
        assert reply.success, reply.message
        assert "residual drift" in reply.message
        trims = np.array(probe.get(["excitation.trim_voltages"])[0])
        # within 1 % of the model's answer (docs/model.md 7.4: measured 2e-5 .. 2e-3)
        assert np.linalg.norm(trims - expected) < 1e-2 * np.linalg.norm(expected), (
            trims, expected)
        # publication did not stop: the Imu kept coming over the whole call at no less than
        # half the rate of the second before it (on a loaded machine that is below 100 Hz),
        # and the largest receive gap is well below the call's duration (a blocked timer
        # would show as one gap of the whole call; measured 19-123 ms for a 2.5-3.7 s call)
        stamps = [t for t, _ in probe.messages["imu"][before:] if t0 <= t <= t1]
        assert t1 - t0 > 1.0
        assert len(stamps) > 0.5 * len(pre) * (t1 - t0), (len(stamps), len(pre), t1 - t0)
        gaps = np.diff([t0] + stamps + [t1])
        gap = float(np.max(gaps))
        where = ([t0] + stamps)[int(np.argmax(gaps))] - t0
        print(f"largest gap at {where:.2f} s after the call")
        print(f"~/balance: {t1 - t0:.2f} s, {len(stamps)} imu, largest gap {gap * 1e3:.0f} ms;"
              f" {reply.message}")
        assert gap < min(0.5, 0.25 * (t1 - t0)), (gap, t1 - t0)
        level, _, values = probe.wait_diagnostics(
            lambda lvl, msg, vals: vals.get("balance") == "done", timeout=10.0)
        assert values["balance"] == "done"
        assert float(values["balance residual drift [rad/s]"]) < 1e-2
        assert "applied" in values["balance result"]


def test_balance_service_without_a_pumped_cycle_fails_and_changes_nothing(tmp_path):
    # pump off: the standing wave decays, there is no drift to identify
    with RunningNode(tmp_path, {"publish_rate": 50.0, "excitation.ac_voltage": 0.0,
                                "defects.density_amplitude": 1e-5}) as run:
        probe = run.probe
        client = probe.node.create_client(Trigger, "/mrig_gyro/balance")
        assert client.wait_for_service(timeout_sec=10.0)
        reply = probe.result(client.call_async(Trigger.Request()), timeout=120.0)
        assert not reply.success
        assert "decays" in reply.message
        assert list(probe.get(["excitation.trim_voltages"])[0]) == [0.0, 0.0, 0.0, 0.0]
        _, _, values = probe.wait_diagnostics(
            lambda lvl, msg, vals: vals.get("balance") == "failed", timeout=10.0)
        assert values["balance"] == "failed"
