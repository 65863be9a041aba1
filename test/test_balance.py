"""``mrig-sim balance`` (issue 9 item 2; docs/model.md 7.3): group trims that null the Adler
drift amplitude of the split on the pumped limit cycle, for each conservative defect kind at
arbitrary angles and combined; the balanced disk against simulation."""

from __future__ import annotations

import json
import math

import pytest

from mrig_sim.cli.main import main
from mrig_sim.dynamics.balance import balance
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.run import simulate

CASES = {
    "density": {"defects.density_amplitude": 1e-4, "defects.density_angle": 0.7},
    "stiffness": {"defects.stiffness_amplitude": 1e-4, "defects.stiffness_angle": -1.3},
    "gap": {"defects.gap_amplitude": 1e-4, "defects.gap_angle": 2.2},
    "combined": {"defects.density_amplitude": 3e-5, "defects.density_angle": 0.7,
                 "defects.stiffness_amplitude": 8e-5, "defects.stiffness_angle": 2.0,
                 "defects.gap_amplitude": 5e-5, "defects.gap_angle": -0.4,
                 "defects.damping_mismatch": 1e-5, "defects.damping_angle": 0.3},
}


def balanced(values: dict):
    params = ParameterSet(values)
    model = GyroModel.from_parameters(params)
    return params, model, balance(model.basis, model.config)


@pytest.mark.parametrize("kind", sorted(CASES))
def test_balance_nulls_the_drift_amplitude(kind):
    params, model, res = balanced(CASES[kind])
    assert res.drift_amplitude_before_rad_s > 0.5
    # Newton on the full computation: the floor is the phase reduction's round-off (~1e-10
    # relative: central-difference Jacobian of the exact kernel, h = 1e-6)
    assert res.drift_amplitude_after_rad_s < 1e-6 * res.drift_amplitude_before_rad_s
    # independent: a model built from the parameters with those trims (damping mismatch
    # included) has only the damping mismatch's Lynch drift left (first order: they add)
    check = GyroModel.from_parameters(params.updated({
        "excitation.trim_voltages": res.trim_voltages})).precession_prediction
    assert abs(check.drift_amplitude - res.damping_drift_amplitude_rad_s) < (
        1e-6 * res.drift_amplitude_before_rad_s)
    # the trade-off: nulling the drift leaves a small-amplitude split and vice versa
    assert 0.005 < abs(res.split_after_hz / res.split_before_hz) < 0.1
    assert res.split_null_split_after_hz < 1e-9 * res.split_before_hz
    assert res.split_null_drift_amplitude_rad_s > 1e3 * res.drift_amplitude_after_rad_s
    if kind == "combined":      # Lynch's damping drift omega delta / (4 Q) is reported apart
        assert res.damping_drift_amplitude_rad_s == pytest.approx(
            model.coefficients.omega * 1e-5 / (4 * 68230.0), rel=1e-6)


def test_principal_axis_before_is_the_defect_axis():
    # density harmonic cos(2 n phi + phi_rho): heavier axis at phi = -phi_rho/(2n) -> lower mode
    params, _, res = balanced({"defects.density_amplitude": 1e-5, "defects.density_angle": 0.7})
    assert res.principal_axis_before_rad == pytest.approx(-0.7 / 6.0, abs=1e-9)


def test_balanced_disk_precesses_at_eta_omega():
    # delta_rho = 1e-6: unbalanced F = 9 rad/s >> |eta Omega| = 0.54 rad/s at Omega = 1 rad/s
    # (locked).  Balanced, the residual drift (second order, and the 6n rim harmonic) is
    # ~0.017 rad/s: mean rate = eta Omega (1 - O((0.017/0.54)^2 / 2)) = within 5e-4.
    values = {"defects.density_amplitude": 1e-6, "defects.density_angle": 0.7,
              "initial.amplitude": 0.4493}
    params, _, res = balanced(values)
    eta = -0.5399985
    locked = simulate(params, parse_profile("constant:1.0"), 8.0, 200.0).summary
    assert abs(locked["measured_precession_rate_rad_s"]) < 1e-3 * abs(eta)
    trimmed = params.updated({"excitation.trim_voltages": res.trim_voltages})
    run = simulate(trimmed, parse_profile("constant:1.0"), 14.0, 200.0)
    s = run.summary
    assert run.status == "ok" and s["rate_segment"]["half_turns"] >= 1
    assert s["measured_precession_rate_rad_s"] / eta == pytest.approx(1.0, abs=1e-3)


def test_cli_balance_json(capsys):
    code = main(["balance", "--json", "--set", "defects.stiffness_amplitude=2e-5",
                 "--set", "defects.stiffness_angle=0.4"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("trim_voltages", "split_before_hz", "split_after_hz",
                "drift_amplitude_before_rad_s", "drift_amplitude_after_rad_s",
                "principal_axis_before_rad"):
        assert key in out
    assert len(out["trim_voltages"]) == 4 and all(math.isfinite(t) for t in out["trim_voltages"])
    assert out["drift_amplitude_after_rad_s"] < 1e-6 * out["drift_amplitude_before_rad_s"]
    assert out["can_null_split_and_drift"] is False


def test_balance_with_ideal_disk_needs_no_trims():
    _, _, res = balanced({})
    assert res.trim_voltages == (0.0, 0.0, 0.0, 0.0) and res.drift_amplitude_before_rad_s < 1e-9


def test_balance_config_roundtrip():
    cfg = ResonatorConfig.from_parameters(ParameterSet(CASES["gap"]))
    assert cfg.excitation.trim_voltages == (0.0, 0.0, 0.0, 0.0)


def test_presets():
    from pathlib import Path

    from mrig_sim.params import build_parameters
    from mrig_sim.params.schema import SPECS, defaults

    root = Path(__file__).resolve().parents[1] / "config"
    paper = build_parameters(root / "paper.yaml")
    assert all(paper[s.name] == defaults()[s.name] for s in SPECS)
    fab = build_parameters(root / "as_fabricated.yaml")
    for name in ("density", "stiffness", "gap"):
        assert 1e-5 <= fab[f"defects.{name}_amplitude"] <= 1e-4
    assert fab["defects.damping_mismatch"] == 1e-5
    # its trims are balance's answer for its defects (to Newton's precision)
    model = GyroModel.from_parameters(fab)
    res = balance(model.basis, model.config)
    assert max(abs(a - b) for a, b in zip(res.trim_voltages, fab["excitation.trim_voltages"],
                                          strict=True)) < 1e-6
    assert abs(model.precession_prediction.drift_amplitude
               - res.damping_drift_amplitude_rad_s) < 1e-6 * res.drift_amplitude_before_rad_s
