"""``mrig-sim characterize``: the report's numbers agree with the closed forms where they exist,
on the default (ideal) device and on a defective one, within the documented time."""

from __future__ import annotations

import json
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
