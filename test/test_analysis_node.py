"""A bag recorded by the running node and a batch bag of the same profile agree within the
statistical rule of :mod:`mrig_sim.analysis.compare` (node process in the loopback-only
network namespace, stopped with SIGINT)."""

from __future__ import annotations

import math
import os
import signal
import time

import pytest

from mrig_sim.analysis.analyze import analyze
from mrig_sim.analysis.bagdata import read_bag
from mrig_sim.analysis.compare import compare_bags
from mrig_sim.cli.main import main
from mrig_sim.params import ParameterSet
from mrig_sim.recording.batch import write_batch_bag
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF

pytestmark = pytest.mark.ros

PROFILE = "steps:0@0,1@0.8,-0.5@1.8"
RUN_S = 2.8


@pytest.fixture(scope="module")
def node_bag(tmp_path_factory):
    if os.environ.get("MRIG_SIM_NETNS") != "1":
        pytest.fail("ROS tests must run inside tools/run_tests.sh (loopback-only netns)")
    from mrig_sim.node.harness import NodeProcess, write_params_file  # noqa: PLC0415

    root = tmp_path_factory.mktemp("node")
    bag = root / "node_bag"
    # time.max_jump 1 s: a stall of the (shared, loaded) test machine is integrated in full
    # instead of being clamped, so that only timing jitter separates the two bags
    params = write_params_file(root / "p.yaml", {
        **PHYSICS_NOISE_OFF, "publish_rate": 100.0, "rate_input.source": "profile", "rate_input.profile": PROFILE,
        "recording.enabled": True, "recording.path": str(bag), "time.max_jump": 1.0})
    with NodeProcess(params) as proc:
        assert proc.wait_for_output("mrig_gyro up", timeout=30.0), proc.output()
        time.sleep(RUN_S)
        assert proc.stop(signal.SIGINT, timeout=15.0) == 0, proc.output()
    assert (bag / "metadata.yaml").is_file()
    return bag


@pytest.fixture(scope="module")
def batch_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("batch") / "batch_bag"
    write_batch_bag(path, ParameterSet({**PHYSICS_NOISE_OFF, "time.max_jump": 1.0}), parse_profile(PROFILE), RUN_S,
                    100.0)
    return path


def test_node_bag_analysis(node_bag):
    data = read_bag(node_bag)
    assert data.source == "node" and data.samples > 0.8 * RUN_S * 100
    rep = analyze(data).report
    assert [s["true_rate_rad_s"] for s in rep["segments"]] == [0.0, 1.0, -0.5]
    for s in rep["segments"]:
        if s["true_rate_rad_s"]:
            assert s["measured_precession_rate_rad_s"] == pytest.approx(
                s["analytic_precession_rate_rad_s"], rel=1e-6)
        assert abs(s["angle_error_rad"]) < 1e-6
    assert rep["summary"]["true_angle_rule"].startswith("profile")
    assert rep["summary"]["clamped_intervals"] == []


def test_node_and_batch_bags_agree_statistically(node_bag, batch_bag, capsys):
    rep = compare_bags(node_bag, batch_bag)
    assert rep["mode"] == "statistical" and rep["sources"] == ["node", "simulate"]
    assert rep["passed"], rep
    assert len(rep["segments"]) == 3
    rate = rep["segments"][1]["statistics"]["measured_precession_rate_rad_s"]
    assert math.isclose(rate["value"], rate["reference"], rel_tol=1e-6)
    assert main(["compare", str(node_bag), str(batch_bag)]) == 0
    assert "PASS" in capsys.readouterr().out


def test_statistical_rule_detects_a_one_percent_dc_voltage_change(node_bag, tmp_path):
    other = tmp_path / "dc"
    write_batch_bag(other, ParameterSet({**PHYSICS_NOISE_OFF, "time.max_jump": 1.0, "excitation.dc_voltage": 10.1}),
                    parse_profile(PROFILE), RUN_S, 100.0)
    rep = compare_bags(node_bag, other)
    assert not rep["passed"]
    assert [p["name"] for p in rep["parameters"]] == ["excitation.dc_voltage"]
    rep = compare_bags(node_bag, other, ignore_parameters=True)
    assert not rep["passed"]                               # the steady energy moved ~1 %
    assert rep["worst_difference"]["statistic"] == "energy_mean"
