"""``mrig-sim characterize``: the report's numbers agree with the closed forms where they exist,
on the default (ideal) device and on a defective one, within the documented time."""

from __future__ import annotations

import json
import math
import time

import pytest

from mrig_sim.cli.main import main


def _characterize(tmp_path, capsys, extra=()):
    out = tmp_path / "report"
    start = time.perf_counter()
    assert main(["characterize", "--out", str(out), "--quiet", *extra]) == 0
    elapsed = time.perf_counter() - start
    capsys.readouterr()
    for name in ("report.md", "report.json", "allan.png", "scale_factor.png"):
        assert (out / name).stat().st_size > 0
    return json.loads((out / "report.json").read_text()), elapsed


def test_default_device(tmp_path, capsys):
    rep, elapsed = _characterize(tmp_path, capsys)
    assert elapsed < 300.0                       # documented: about a minute, < 5 min
    a = rep["allan"]
    # 60 s at 100 Hz, fit over tau up to 6 s: ~10 % scatter of the fitted N
    assert a["arw_deg_rt_h"] == pytest.approx(a["predicted_arw_deg_rt_h"], rel=0.2)
    sf = rep["scale factor"]
    # closed form 1 (eta Omega / eta); the noise moves a 1-s slope by ~1e-5 rad/s
    assert sf["scale_factor"] == pytest.approx(1.0, abs=1e-5)
    assert sf["max_error_vs_closed_form_rad_s"] < 1e-4
    assert rep["lock-in"]["closed_form_rad_s"] == 0.0
    assert rep["lock-in"]["scale_factor_at_0.01_rad_s"] == pytest.approx(1.0, abs=0.02)
    to = rep["turn-on"]
    # 5 seeds: the sample standard deviation (4 dof) lies within 0.3..2.5 x sigma at ~3 sigma
    assert 0.3 < to["repeatability_deg_h"] / to["expected_deg_h"] < 2.5
    assert rep["step"]["delay_to_90_percent_s"] == pytest.approx(1e-3, rel=1e-6)
    assert abs(rep["temperature"]["scale_factor_tc_ppm_k"]) < 1.0


def test_defective_device_lock_in_and_bias_vs_angle(tmp_path, capsys):
    """delta_rho = 3e-7 at 0.3 rad: lock-in bracketed around the phase reduction's F0/|eta|
    (4.823 rad/s, exact electrostatics) and the 2 theta harmonic of the bias within 5 % of the reduction."""
    rep, _ = _characterize(tmp_path, capsys, ["--set", "defects.density_amplitude=3e-7",
                                              "--set", "defects.density_angle=0.3"])
    li = rep["lock-in"]
    assert li["closed_form_rad_s"] == pytest.approx(4.823, rel=2e-3)
    assert li["locked_at"] and li["free_at"]
    assert max(li["locked_at"]) < li["closed_form_rad_s"] < min(li["free_at"])
    ba = rep["bias vs angle"]
    assert ba["harmonic_2theta_deg_h"] == pytest.approx(ba["closed_form_2theta_deg_h"], rel=0.05)
    assert ba["harmonic_4theta_deg_h"] < 0.05 * ba["harmonic_2theta_deg_h"]
    sf = rep["scale factor"]
    # far above lock-in (20, 50 rad/s) Adler's mean rate holds to ~2e-3 (model.md section 7)
    for w, m, c in zip(sf["rates_rad_s"], sf["measured_rad_s"], sf["closed_form_rad_s"],
                       strict=True):
        if abs(w) >= 20:
            assert m == pytest.approx(c, rel=3e-3)


# --- realistic preset under whole-angle control (config/realistic.yaml, docs/model.md 15.1) ---

REALISTIC = "config/realistic.yaml"


@pytest.fixture(scope="module")
def realistic(tmp_path_factory):
    out = tmp_path_factory.mktemp("realistic") / "report"
    start = time.perf_counter()
    assert main(["characterize", "--config", REALISTIC, "--out", str(out), "--quiet"]) == 0
    elapsed = time.perf_counter() - start
    return json.loads((out / "report.json").read_text()), elapsed


def _model(extra=()):
    from mrig_sim.dynamics.model import GyroModel
    from mrig_sim.params import build_parameters

    params = build_parameters(REALISTIC, list(extra))
    return params, GyroModel.from_parameters(params)


def test_realistic_preset_rows_against_the_whole_angle_closed_forms(realistic):
    rep, elapsed = realistic
    assert elapsed < 300.0                    # documented: about a minute here
    assert rep["law"] == "whole_angle (Lynch + gap)"
    _, model = _model()
    c = model.coefficients
    # predicted columns are the closed-loop law on eta_eff, rebuilt here from its two terms:
    # Lynch's F = omega delta / (4 Q) at n phi_d and the gap's (17.9), in vector sum
    from mrig_sim.dynamics.control_design import adler_sum, gap_drift

    lynch = c.omega * 1e-5 / (4.0 * float(model.config.quality_factor))
    f, angle = adler_sum((lynch, 3 * 0.9 % math.pi), gap_drift(model))
    eta = abs(model.readout_eta)
    assert rep["lock-in"]["closed_form_rad_s"] == pytest.approx(f / eta, rel=1e-9)
    ba = rep["bias vs angle"]
    assert ba["closed_form_2theta_deg_h"] == pytest.approx(f / eta * 206264.806, rel=1e-6)
    assert ba["closed_form_drift_angle_rad"] == pytest.approx(angle, abs=1e-12)
    a = rep["allan"]
    # whole_angle_arw at the set-point 0.44465 (model.md 17.7: 4.5535e-6 at the open-loop
    # 0.4493, inversely proportional to r_set): 4.601e-6 rad/s^0.5 = 0.01582 deg/sqrt(h)
    assert a["predicted_arw_deg_rt_h"] == pytest.approx(4.5535e-6 * 0.4493 / 0.44465
                                                        * 180 / math.pi * 60, rel=2e-3)
    # 60 s at 100 Hz, fit over tau up to 6 s: ~10 % scatter of the fitted N (as the default)
    assert a["arw_deg_rt_h"] == pytest.approx(a["predicted_arw_deg_rt_h"], rel=0.2)
    assert a["predicted_bias_instability_deg_h"] == 0.0      # datasheet terms off here
    assert a["bias_sigma_deg_h"] < 0.5                        # 60-s bias: +-0.13 deg/h
    sf = rep["scale factor"]
    # closed form: Adler's mean rate over whole periods / eta_eff = 1 - 4e-8 (F^2 term).
    # Measured 1 + 4.5e-5, 14 ppm FS: the loops' residual, not in the first-order law
    # (model.md 15.1); these bounds are 2x the measured values, so a regression shows
    assert sf["closed_form_scale_factor"] == pytest.approx(1.0, abs=1e-7)
    assert abs(sf["scale_factor"] - sf["closed_form_scale_factor"]) < 1e-4
    assert sf["nonlinearity_ppm_fs"] < 30.0
    to = rep["turn-on"]
    # 5 seeds: the sample standard deviation (4 dof) lies within 0.3..2.5 x sigma at ~3 sigma
    assert 0.3 < to["repeatability_deg_h"] / to["expected_deg_h"] < 2.5
    assert rep["step"]["delay_to_90_percent_s"] == pytest.approx(1e-3, rel=1e-6)


def test_realistic_drift_law_without_the_gap_is_lynchs(realistic):
    """Without the gap defect the measured law of the preset (GyroCore, noise on) is Lynch's
    within 1 % (per-angle slope noise ~2e-6 of 1e-3 rad/s; measured 4e-4): the balanced
    density and stiffness splits and the trims leave no drift under the loops (17.9)."""
    from mrig_sim.analysis import characterize as ch

    params, model = _model(["defects.gap_amplitude=0"])
    pred, _ = ch.prediction(params)
    no_gap = ch.bias_vs_angle(params, pred, ch.SETTLE)
    assert no_gap["method"] == "placed angles at rest"
    assert no_gap["harmonic_2theta_deg_h"] == pytest.approx(
        no_gap["closed_form_2theta_deg_h"], rel=0.01)
    assert no_gap["drift_angle_rad"] == pytest.approx(no_gap["closed_form_drift_angle_rad"],
                                                      abs=0.01)


def test_realistic_bias_and_lock_in_agree_with_the_whole_angle_law(realistic):
    """Measured (GyroCore, every noise source) against Lynch + gap (17.9).  Budget of the
    1 % tolerances: the law's first-order residual in the 2 theta harmonic on this preset
    0.3 % (the slow flow, test_gap_drift), the fitted 4 theta harmonic and mean 0.2 % of F in
    max|drift|, the placed-angle slope noise ~2e-6 of 4.1e-3 rad/s.  The static bias, a 60-s
    slope along the Adler trajectory from theta* + pi/4, also sees the preset's 6 theta and
    8 theta drift harmonics (0.9 % and 0.6 % of F: second-order cross terms of the gap with
    the balanced split, not in the law; the deterministic slow flow gives the same +1.9 %),
    hence 3 %; its noise is +-0.13 of 1550 deg/h."""
    rep = realistic[0]
    ba, li, a = rep["bias vs angle"], rep["lock-in"], rep["allan"]
    assert ba["harmonic_2theta_deg_h"] == pytest.approx(ba["closed_form_2theta_deg_h"], rel=0.01)
    assert ba["drift_angle_rad"] == pytest.approx(ba["closed_form_drift_angle_rad"], abs=0.01)
    assert li["measured_rad_s"] == pytest.approx(li["closed_form_rad_s"], rel=0.01)
    assert a["bias_deg_h"] == pytest.approx(a["predicted_bias_deg_h"], rel=0.03)
