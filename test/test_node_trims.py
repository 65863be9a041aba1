"""excitation.trim_voltages on the node (issue 9 item 1): a DOUBLE_ARRAY parameter, declared
from the schema, live-settable, rejected (successful=false, nothing changes) when wrong."""

from __future__ import annotations

import math
import os

import pytest

pytestmark = pytest.mark.ros

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only network namespace, "
                "MRIG_SIM_NETNS=1)", pytrace=False)

from rcl_interfaces.msg import ParameterType  # noqa: E402

from mrig_sim.node.harness import RunningNode  # noqa: E402


def test_trim_voltages_parameter(tmp_path):
    with RunningNode(tmp_path, {"publish_rate": 50.0}) as run:
        probe = run.probe
        d = probe.describe(["excitation.trim_voltages"])[0]
        assert d.type == ParameterType.PARAMETER_DOUBLE_ARRAY
        assert "4 values" in d.description
        assert list(probe.get(["excitation.trim_voltages"])[0]) == [0.0, 0.0, 0.0, 0.0]
        res = probe.set({"excitation.trim_voltages": [1, 0, -1, 0]})    # integers: doubles
        assert res[0].successful, res[0].reason
        assert list(probe.get(["excitation.trim_voltages"])[0]) == [1.0, 0.0, -1.0, 0.0]
        res = probe.set({"excitation.trim_voltages": [0.5, 0.0, -0.5, 0.25]})
        assert res[0].successful, res[0].reason
        assert list(probe.get(["excitation.trim_voltages"])[0]) == [0.5, 0.0, -0.5, 0.25]
        for bad, fragment in (([1.0, 2.0], "expected 4 values"),
                              ([0.0, 0.0, 0.0, math.nan], "not finite"),
                              ([0.0, 0.0, 0.0, -10.5], "outside [0, 200] V")):
            res = probe.set({"excitation.trim_voltages": bad})
            assert not res[0].successful
            assert "excitation.trim_voltages" in res[0].reason and fragment in res[0].reason
            assert list(probe.get(["excitation.trim_voltages"])[0]) == [0.5, 0.0, -0.5, 0.25]


def test_trim_voltages_from_the_params_file(tmp_path):
    # an integer list in the params file is an INTEGER_ARRAY for rcl: accepted as doubles
    with RunningNode(tmp_path, {"publish_rate": 50.0,
                                "excitation.trim_voltages": [1, 0, -1, 0]}) as run:
        assert list(run.probe.get(["excitation.trim_voltages"])[0]) == [1.0, 0.0, -1.0, 0.0]
