"""``mrig-sim figures``: PNGs are real images, and figures.json agrees with independent numbers.

The tongue centre, edges and threshold are checked against the closed forms written out here
(not through the model's helpers), and the FRF amplitude at the working point against a direct
simulation of the slow flow.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mrig_sim.analysis import figures
from mrig_sim.cli.main import main
from mrig_sim.dynamics.limit_cycle import measure_precession
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet


def _p0_p1(w: float, dw: float) -> tuple[float, float]:
    """Mean and first harmonic of V^2 for V = W + dW M(t), M the 0/1 square wave (the default
    exact meander: V^2 = W^2 + (2 W dW + dW^2) M, M = 1/2 + (2/pi) sin + ...)."""
    p0 = w * w + w * dw + dw * dw / 2.0
    p1 = 4.0 * w * dw / math.pi + 2.0 * dw * dw / math.pi
    return p0, p1


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    rc = main(["figures", "--quick", "--only", "17,18", "--out", str(out)])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def coeffs():
    return GyroModel.from_parameters(ParameterSet()).coefficients


def test_pngs_are_non_trivial_images(quick_run):
    import matplotlib.image as mpimg

    for name in (figures.FILE_NAMES[17], figures.FILE_NAMES[18]):
        path = quick_run / name
        assert path.is_file(), name
        assert path.stat().st_size > 20_000, name
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[0] >= 400 and img.shape[1] >= 800, img.shape
        gray = img[..., :3].mean(axis=2)
        assert float(gray.var()) > 1e-3, f"{name} looks blank"
        assert float(np.mean(gray < 0.9)) > 0.02, f"{name} has almost no ink"
    assert not (quick_run / figures.FILE_NAMES[21]).exists()      # --only respected


def test_notes_file(quick_run):
    notes = figures.figure_notes(quick_run)
    assert notes == json.loads((quick_run / figures.NOTES_FILE).read_text())
    assert notes["quick"] is True
    assert set(notes["figures"]) == {"17", "18"}
    assert notes["timing_s"]["total"] > 0


def test_tongue_centre_and_edges_match_closed_form(quick_run, coeffs):
    fig = figures.figure_notes(quick_run)["figures"]["17"]
    e = coeffs.electrostatic
    p0, p1 = _p0_p1(10.0, 4.0)
    assert fig["at"] == {"dc_voltage_V": 10.0, "ac_voltage_V": 4.0}
    # delta = 0 at the centre: 1 - nu^2 = e P0; to first order sigma1 = -e P0
    assert fig["tongue_center_detuning"] == pytest.approx(2.0 * math.sqrt(1.0 - e * p0) - 2.0,
                                                          rel=1e-12)
    assert fig["tongue_center_detuning"] == pytest.approx(-e * p0, rel=2e-4)
    f_hz = coeffs.omega / (2.0 * math.pi)
    assert fig["tongue_center_hz"] == pytest.approx((2.0 - e * p0) * f_hz, abs=1.0)
    # on both edges (e P1 / (4 nu))^2 = delta^2 + (1 / (2 Q))^2  (eq. 4.12)
    q_inv = 1.0 / ParameterSet()["resonator.quality_factor"]
    for sigma in fig["tongue_edges_detuning"]:
        nu = 1.0 + 0.5 * sigma
        delta = ((1.0 - nu * nu) - e * p0) / (2.0 * nu)
        assert (e * p1 / (4.0 * nu)) ** 2 == pytest.approx(delta ** 2 + (0.5 * q_inv) ** 2,
                                                           rel=1e-9)
    # half-width ~ 2 sqrt((e P1/4)^2 - (1/2Q)^2) in sigma1
    half = 2.0 * math.sqrt((e * p1 / 4.0) ** 2 - (0.5 * q_inv) ** 2)
    assert fig["tongue_width_detuning"] == pytest.approx(2.0 * half, rel=1e-3)
    lo, hi = fig["tongue_edges_hz"]
    assert lo < fig["tongue_center_hz"] < hi


def test_threshold_matches_e_p1_equals_2_over_q(quick_run, coeffs):
    fig = figures.figure_notes(quick_run)["figures"]["17"]
    e = coeffs.electrostatic
    q = ParameterSet()["resonator.quality_factor"]
    # e P1 = 2 / Q with P1 = 4 W dW / pi + 2 dW^2 / pi, W = 10 V  ->  quadratic in dW
    a, b, c = 2.0 / math.pi, 40.0 / math.pi, -2.0 / (q * e)
    closed = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    assert fig["threshold_ac_voltage_V"] == pytest.approx(closed, rel=1e-3)
    assert fig["closed_form_threshold_ac_voltage_V"] == pytest.approx(closed, rel=1e-12)
    w10 = fig["curves_ac"]["10"]
    assert w10["threshold_ac_voltage_V"] == pytest.approx(closed, rel=1e-3)
    # the transition curve sampled on the frequency grid never dips below the tip
    assert w10["transition_grid_min_V"] >= w10["threshold_ac_voltage_V"] * (1.0 - 1e-9)
    # more DC voltage, lower threshold
    th = [fig["curves_ac"][f"{w:g}"]["threshold_ac_voltage_V"] for w in figures.FIG17_VOLTAGES]
    assert all(x > y for x, y in zip(th, th[1:]))


def test_frf_matches_simulated_steady_amplitude(quick_run):
    fig = figures.figure_notes(quick_run)["figures"]["18"]
    wp = fig["working_point"]
    stable = [b["amplitude"] for b in wp["amplitudes"] if b["stable"]]
    assert len(stable) == 1
    model = GyroModel.from_parameters(ParameterSet())      # tongue centre, W = 10, dW = 4
    stepper = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    stepper.step(0.4, 0.0)
    a, m, _, _ = stepper.state
    assert math.hypot(a, m) == pytest.approx(stable[0], rel=1e-6)
    for panel in ("a", "b"):
        for row in fig[panel].values():
            if row["stable_range_hz"] is not None:
                assert 0.0 < row["peak_amplitude"] <= 1.0


def test_measure_precession_ideal_and_locked():
    params = ParameterSet()
    ideal = GyroModel.from_parameters(params)
    res = measure_precession(ideal, 10.0, settle=0.2, half_turns=1, max_window=2.0)
    assert res["status"] == "ok" and res["half_turns"] == 1
    # ideal disk: the modal rate over eta Omega is exactly 1 + c, the second-order scale
    # factor the slow flow carries (docs/model.md s. 7)
    assert res["ratio"] == pytest.approx(1.0 + ideal.scale_factor_correction, abs=1e-9)
    assert res["window_s"] == pytest.approx(math.pi / abs(ideal.readout_eta * 10.0),
                                            rel=1e-6)
    defective = GyroModel.from_parameters(params.updated({"defects.density_amplitude": 3e-7}),
                                          basis=ideal.basis)
    res = measure_precession(defective, 2.0, settle=0.5, half_turns=1, max_window=3.0)
    assert res["locked"] and res["half_turns"] == 0
    assert abs(res["rate"]) < 1e-3 * abs(defective.coefficients.eta * 2.0)


def test_bad_only_is_an_error(tmp_path, capsys):
    assert main(["figures", "--only", "19", "--out", str(tmp_path)]) == 2
    assert "no figure 19" in capsys.readouterr().err
