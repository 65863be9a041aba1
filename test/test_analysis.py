"""``mrig-sim analyze``: segments, measured vs analytic precession (eq. 4.7), drift signs,
parameter epochs, JSON, plots and tolerance gating, on batch bags."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mrig_sim.analysis.analyze import (
    RAD_S_TO_DEG_H,
    analyze,
    epoch_settings,
    find_segments,
    true_angle,
)
from mrig_sim.analysis.bagdata import read_bag
from mrig_sim.cli.main import main
from mrig_sim.params import ParameterSet
from mrig_sim.recording.batch import write_batch_bag
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF

#: the keys the issue asks for in every segment
SEGMENT_KEYS = {"t_start", "t_end", "true_rate_rad_s", "measured_precession_rate_rad_s",
                "analytic_precession_rate_rad_s", "analytic_linear_rate_rad_s", "drift_rad_s",
                "drift_deg_h", "scale_factor", "angle_error_rad", "parameters"}
STEPS = "steps:0@0,2@0.5,-3@1.0,0@1.5,0.7@2.0"


@pytest.fixture(scope="module")
def ideal(tmp_path_factory):
    path = tmp_path_factory.mktemp("ideal") / "bag"
    write_batch_bag(path, ParameterSet(PHYSICS_NOISE_OFF), parse_profile(STEPS, 2.5), 2.5, 100.0)
    return path


def test_ideal_disk_precesses_at_the_analytic_rate(ideal):
    """Ideal disk: the measured modal rate equals the analytic eta_eff Omega (the pumped
    wave's second-order scale factor, docs/model.md s. 7: c = 1.24e-5) to the 1e-6 the
    dynamics tests established; the readout is calibrated on eta_eff: scale factor 1, angle
    error ~0."""
    rep = analyze(read_bag(ideal)).report
    segs = rep["segments"]
    assert [s["true_rate_rad_s"] for s in segs] == [0.0, 2.0, -3.0, 0.0, 0.7]
    assert [(s["t_start"], s["t_end"]) for s in segs] == [
        (0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 2.5)]
    eta = rep["summary"]["eta"]
    assert eta == pytest.approx(-0.54, abs=1e-3)
    for s in segs:
        assert SEGMENT_KEYS <= set(s)
        meas, ana = s["measured_precession_rate_rad_s"], s["analytic_precession_rate_rad_s"]
        c = s["scale_factor_correction"]
        assert 1e-5 < c < 1.5e-5
        assert s["analytic_linear_rate_rad_s"] == pytest.approx(
            eta * (1.0 + c) * s["true_rate_rad_s"], rel=1e-15, abs=1e-300)
        assert abs(s["analytic_nonlinear_rate_rad_s"]) < 1e-9
        if s["true_rate_rad_s"] == 0.0:
            # after a rate step the orbit's small q (~ eta Omega / relaxation rate) relaxes and
            # turns the pattern a little: ~3e-9 rad/s left in the window (exact model)
            assert abs(meas) < 1e-8 and s["scale_factor"] is None
        else:
            assert meas == pytest.approx(ana, rel=1e-6)
            assert s["scale_factor"] == pytest.approx(1.0, abs=1e-6)
            # against the nominal eta the modal rate is 1 + c
            assert meas / (eta * s["true_rate_rad_s"]) == pytest.approx(1.0 + c, abs=1e-6)
        assert abs(s["drift_rad_s"]) < 1e-6 * max(1.0, abs(s["true_rate_rad_s"]))
        assert s["drift_deg_h"] == pytest.approx(s["drift_rad_s"] * RAD_S_TO_DEG_H)
        assert abs(s["angle_error_rad"]) < 1e-6
        assert s["parameters"]["excitation.dc_voltage"] == 10.0
    summary = rep["summary"]
    assert summary["final_true_angle_rad"] == pytest.approx(2 * 0.5 - 3 * 0.5 + 0.7 * 0.5)
    assert summary["source"] == "simulate" and summary["passed"] is True
    assert summary["true_angle_rule"].startswith("profile")


def test_true_angle_rules_agree_on_the_output_grid(ideal):
    """The exact profile integral and the held recorded rate agree when the steps fall on
    the output grid (the rule used for node bags with topic input)."""
    data = read_bag(ideal)
    exact, rule = true_angle(data)
    held = np.concatenate([[0.0], np.cumsum(data.true_rate[1:] * np.diff(data.t))])
    assert rule.startswith("profile")
    assert np.max(np.abs(exact - held)) < 1e-12


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_large_quadrature_drifts_as_eq_4_7_with_the_right_sign(tmp_path, sign):
    """Free oscillations (no pump, W = 5 V, Q = 1e12, detuning 0: the setting of eq. 4.7) on
    an elliptic orbit r = 0.45, q = +-0.15: the nonlinear term dominates, the measured rate
    matches (4.7) to 1e-6 and the drift has the sign of -(omega A8 / 4) r q / eta.
    (With detuning 0 the static softening turns A and B at +-435 rad/s in the averaging
    frame; RK4 needs max_step 5e-5 s for 1e-6 -- the default 2.5e-4 s gives 1.6e-5.)"""
    params = ParameterSet({**PHYSICS_NOISE_OFF, "excitation.ac_voltage": 0.0, "excitation.dc_voltage": 5.0,
                           "electrostatics.model": "quartic",      # (4.7) is the quartic law
                           "resonator.quality_factor": 1e12, "integration.max_step": 5e-5,
                           "excitation.detuning_mode": "fixed", "excitation.detuning": 0.0})
    x0 = [0.45, 0.0, 0.0, 0.15 * sign]          # A = (a+n)/2, B = (a-n)/2: q = |A| - |B|
    write_batch_bag(tmp_path / "bag", params, parse_profile("steps:0@0,10@0.2"), 0.4, 200.0,
                    initial_state=x0)
    rep = analyze(read_bag(tmp_path / "bag")).report
    a8 = rep["summary"]["cubic_total_A8"]
    eta = rep["summary"]["eta"]
    assert a8 < 0
    for s in rep["segments"]:
        assert s["quadrature_mean"] == pytest.approx(0.15 * sign, rel=1e-4)
        nonlinear = s["analytic_nonlinear_rate_rad_s"]
        assert abs(nonlinear) > 10.0                                   # 12.7 rad/s
        assert np.sign(nonlinear) == sign                              # -(A8 < 0) r q
        assert s["measured_precession_rate_rad_s"] == pytest.approx(
            s["analytic_precession_rate_rad_s"], rel=1e-6)
        expected_sign = np.sign(nonlinear / eta)                       # eta < 0
        assert np.sign(s["drift_rad_s"]) == expected_sign == -sign
        assert s["drift_rad_s"] == pytest.approx(s["analytic_drift_rad_s"], rel=1e-5)
        assert abs(s["unexplained_drift_rad_s"]) < 1e-5 * abs(s["drift_rad_s"])
    assert np.sign(rep["segments"][-1]["angle_error_rad"]) == -sign


@pytest.mark.parametrize("rate", [60.0, -60.0])
def test_defect_drift_has_the_sign_of_the_lock_in_deficit(tmp_path, rate):
    """A density defect pulls the pattern towards its axis: above the lock-in rate the pattern
    lags (|measured| < |eta Omega|), so the rate output is too small and the drift has the
    sign opposite to the rate; eq. (4.7) does not explain it, the Adler prediction does (to
    second order in F / (transverse relaxation rate ~ 300 1/s): 2 % of the drift here)."""
    params = ParameterSet({**PHYSICS_NOISE_OFF, "defects.density_amplitude": 1e-6})
    write_batch_bag(tmp_path / "bag", params, parse_profile(f"constant:{rate}"), 1.5, 200.0)
    rep = analyze(read_bag(tmp_path / "bag")).report
    (s,) = rep["segments"]
    assert abs(s["measured_precession_rate_rad_s"]) < abs(s["analytic_linear_rate_rad_s"])
    assert np.sign(s["drift_rad_s"]) == -np.sign(rate)
    assert 0.0 < -s["drift_rad_s"] / rate < 0.1                # deficit of a few percent
    assert 0.0 < s["scale_factor"] < 1.0
    assert abs(s["unexplained_drift_rad_s"]) < 0.05 * abs(s["drift_rad_s"])
    paper_unexplained = (s["measured_precession_rate_rad_s"]
                         - s["paper_precession_rate_rad_s"]) / rep["summary"]["eta"]
    assert abs(paper_unexplained) > 0.5 * abs(s["drift_rad_s"])
    assert s["analytic_law"] == "adler" and s["lock_in_rate_rad_s"] == pytest.approx(16.08,
                                                                                   rel=1e-2)
    assert np.sign(s["angle_error_rad"]) == -np.sign(rate)
    assert s["parameters"]["defects.density_amplitude"] == 1e-6


def test_parameter_epochs_split_segments(tmp_path):
    """A recorded parameter change starts a new epoch: same rate, two segments, each with its
    own parameters; a defect switched on mid-run shows up as drift only after it."""
    write_batch_bag(tmp_path / "bag", ParameterSet(PHYSICS_NOISE_OFF), parse_profile("constant:20"), 1.5, 100.0,
                    changes=[(0.5, {"excitation.dc_voltage": 11.0}),
                             (1.0, {"defects.density_amplitude": 1e-6})])
    data = read_bag(tmp_path / "bag")
    assert [e.time for e in data.events] == [0.0, 0.5, 1.0]
    segs = find_segments(data)
    assert [(s.start, s.end, s.epoch) for s in segs] == [(0.0, 0.5, 0), (0.5, 1.0, 1),
                                                         (1.0, 1.5, 2)]
    rep = analyze(data).report
    s0, s1, s2 = rep["segments"]
    assert s0["parameters"]["excitation.dc_voltage"] == 10.0
    assert s1["parameters"]["excitation.dc_voltage"] == 11.0
    assert s2["parameters"]["defects.density_amplitude"] == 1e-6
    assert abs(s1["drift_rad_s"]) < 1e-5 and abs(s2["drift_rad_s"]) > 1e-2
    assert rep["summary"]["epochs"] == 3


def test_cli_json_plots_and_tolerances(ideal, tmp_path, capsys):
    plots = tmp_path / "plots"
    assert main(["analyze", str(ideal), "--json", "--plots", str(plots),
                 "--tolerance", "drift_deg_h=1", "--tolerance", "angle_error_rad=1e-5",
                 "--tolerance", "precession_rel_error=1e-6"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert set(rep) == {"segments", "summary"}
    assert all(c["ok"] for c in rep["summary"]["tolerances"])
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["bag_angle.png", "bag_drift.png", "bag_energy_quadrature.png",
                     "bag_precession.png"]
    for p in plots.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    assert rep["summary"]["plots"] == [str(plots / n) for n in (
        "bag_angle.png", "bag_precession.png", "bag_energy_quadrature.png", "bag_drift.png")]
    # the table
    assert main(["analyze", str(ideal)]) == 0
    out = capsys.readouterr().out
    assert "measured" in out and "deg/h" in out and out.count("\n") > 8
    # a limit that the run exceeds -> exit 1 (CI gate), with the offending segment named
    assert main(["analyze", str(ideal), "--tolerance", "angle_error_rad=1e-15"]) == 1
    assert "EXCEEDED" in capsys.readouterr().out
    # unknown tolerance name -> exit 2, one line
    assert main(["analyze", str(ideal), "--tolerance", "speed=3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrig-sim: error: --tolerance") and "drift_deg_h" in err


def test_namespaced_bag_and_settle_option(tmp_path):
    """Topics are found by suffix (a node in a namespace); --settle moves the fit window."""
    write_batch_bag(tmp_path / "bag", ParameterSet(PHYSICS_NOISE_OFF), parse_profile("constant:1"), 1.0, 50.0,
                    namespace="/robot")
    data = read_bag(tmp_path / "bag")
    assert data.names["imu"] == "/robot/imu" and data.node_name == "/robot/mrig_gyro"
    a = analyze(data, settle=0.0).report["segments"][0]
    b = analyze(data, settle=0.8).report["segments"][0]
    assert a["fit_samples"] == 51 and b["fit_samples"] == 11
    assert math.isclose(a["measured_precession_rate_rad_s"], b["measured_precession_rate_rad_s"],
                        rel_tol=1e-6)
    with pytest.raises(ValueError, match="settle"):
        analyze(data, settle=1.0)


def test_demo_batch_form(tmp_path, capsys, monkeypatch):
    """``mrig-sim demo``: 20 s steps profile (zero and both signs) -> bag, table, plot files."""
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "batch_bag" in text and "deg/h" in text
    plots = [line.split("plot: ", 1)[1] for line in text.splitlines()
             if line.startswith("plot: ")]
    assert len(plots) == 4 and all(Path(p).is_file() for p in plots)
    rep = analyze(read_bag(out / "batch_bag")).report
    rates = [s["true_rate_rad_s"] for s in rep["segments"]]
    assert 0.0 in rates and min(rates) < 0 < max(rates) and rep["summary"]["duration_s"] == 20
    # the node form refuses to start DDS outside the loopback-only namespace
    monkeypatch.delenv("MRIG_SIM_NETNS", raising=False)
    assert main(["demo", "--node", "--out", str(out), "--quiet"]) == 2
    assert "network namespace" in capsys.readouterr().err


def test_trims_and_control_mode_per_epoch(tmp_path, capsys):
    """analyze names each epoch's trims and control mode (issue 9 item 7); a trim change
    starts an epoch; a bag without control.mode reads as open_loop."""
    write_batch_bag(tmp_path / "bag", ParameterSet(PHYSICS_NOISE_OFF),
                    parse_profile("constant:20"), 1.0, 100.0,
                    changes=[(0.5, {"excitation.trim_voltages": [0.1, 0.0, -0.1, 0.0]})])
    rep = analyze(read_bag(tmp_path / "bag")).report
    eps = rep["summary"]["epoch_settings"]
    assert [(e["index"], e["t_start"], e["trim_voltages"]) for e in eps] == [
        (0, 0.0, [0.0, 0.0, 0.0, 0.0]), (1, 0.5, [0.1, 0.0, -0.1, 0.0])]
    expected_mode = "open_loop"
    if "control.mode" in ParameterSet({}).as_dict():     # recorded once the loops exist
        expected_mode = ParameterSet({})["control.mode"]
    assert {e["control_mode"] for e in eps} == {expected_mode}
    s0, s1 = rep["segments"]
    assert s0["trim_voltages"] == [0.0] * 4 and s1["trim_voltages"] == [0.1, 0.0, -0.1, 0.0]
    assert s1["control_mode"] == expected_mode
    assert main(["analyze", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    assert ("epoch 1 from t = 0.500 s: trims [+0.1000, +0.0000, -0.1000, +0.0000] V, "
            "control") in out
    # a bag recorded before control.mode existed
    assert epoch_settings({"excitation.trim_voltages": [1, 2, 3, 4]}) == {
        "trim_voltages": [1.0, 2.0, 3.0, 4.0], "control_mode": "open_loop"}
