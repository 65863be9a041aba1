"""Contact: voltages that drive the rim to the electrodes -> ERROR diagnostic, the node keeps
publishing finite messages, and ~/reset with sane voltages recovers."""

from __future__ import annotations

import math
import os
import time

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from mrig_sim.node.harness import RunningNode  # noqa: E402


def _numbers(msg):
    """Every float field of a published message (recursively, arrays included)."""
    out = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if isinstance(value, float):
            out.append(value)
        elif hasattr(value, "get_fields_and_field_types"):
            out.extend(_numbers(value))
        elif hasattr(value, "__len__") and not isinstance(value, (str, bytes)):
            for item in value:
                if isinstance(item, float):
                    out.append(item)
                elif hasattr(item, "get_fields_and_field_types"):
                    out.extend(_numbers(item))
                else:
                    out.append(float(item))
    return out


def test_contact_error_no_nan_and_reset(tmp_path):
    values = {"publish_rate": 50.0, "rate_input.source": "profile",
              "rate_input.profile": "constant:0.3"}
    with RunningNode(tmp_path, values) as run:
        probe = run.probe
        level, _, _ = probe.wait_diagnostics(lambda lv, m, kv: lv == "OK", 10.0)
        assert level == "OK"
        # exact electrostatics: bounded orbits up to dW ~ 20 V; 30 V drives the rim to the gap
        res = probe.set({"excitation.ac_voltage": 30.0})
        assert res[0].successful, res[0].reason
        level, message, kv = probe.wait_diagnostics(lambda lv, m, kv: lv == "ERROR", 5.0)
        assert level == "ERROR" and "contact" in message and kv["status"] == "contact"
        assert float(kv["contact amplitude [gap]"]) >= 0.99
        n = len(probe.messages["imu"])
        time.sleep(0.5)
        assert len(probe.messages["imu"]) >= n + 15                 # still publishing
        # reset alone does not help while the voltages still drive the rim to the gap ...
        assert probe.reset().success
        assert probe.wait_for("diagnostics", 1, 3.0)
        level, _, kv = probe.diagnostics()
        assert level == "ERROR" and kv["status"] == "contact"
        # ... with sane voltages and a reset the resonator recovers
        res = probe.set({"excitation.ac_voltage": 4.0})
        assert res[0].successful
        reply = probe.reset()
        assert reply.success and "re-initialised" in reply.message
        t_reset = time.monotonic()
        level, message, kv = probe.wait_diagnostics(
            lambda lv, m, kv: lv == "OK" and kv["status"] == "ok", 10.0)
        assert level == "OK", message
        assert abs(float(kv["estimated angle [rad]"])) <= 0.3 * (time.monotonic() - t_reset) + 0.05
        time.sleep(0.2)
        messages = {k: [m for _, m in v] for k, v in probe.messages.items()}
    for key, items in messages.items():
        assert items, key
        for msg in items:
            if key == "diagnostics":
                texts = [kv.value.lower() for st in msg.status for kv in st.values]
                assert not any(t in ("nan", "-nan", "inf", "-inf") for t in texts)
            else:
                assert all(math.isfinite(v) for v in _numbers(msg)), (key, msg)
