"""The trims' pumped 2n rim harmonic under whole-angle control (docs/model.md 17.10): with one
meander amplitude for all groups (``excitation.isotropic_pump: false``) the groups' pump
coefficients differ and the pump turns the controlled pattern.  The closed form
``control_design.pump_anisotropy_drift`` against the slow flow integrated under the loops (an
independent computation: the averaged exact-electrostatics flow with the trims' channels plus
the loop states, RK4, deterministic, placed angles), and the realistic preset's lock-in."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_gap_drift import _model, closed_loop_track

from mrig_sim.dynamics.control_design import pump_anisotropy_drift, whole_angle_prediction
from mrig_sim.dynamics.model import GyroModel

#: the trims alone on the realistic preset, with the common meander amplitude
TRIMS_ALONE = ["defects.density_amplitude=0", "defects.stiffness_amplitude=0",
               "defects.damping_mismatch=0", "defects.gap_amplitude=0",
               "excitation.isotropic_pump=false"]
#: s: window of the drift slope; short, so the pattern turns < 0.05 rad in it at 20 mV
WINDOW = 0.3


def _trimmed(trims, *extra) -> GyroModel:
    return _model(TRIMS_ALONE + [f"excitation.trim_voltages={list(trims)}", *extra])


def _measured_law(model: GyroModel, samples: int = 8) -> tuple[float, float, float]:
    """(F, theta*, largest other harmonic) of the simulated drift at rest, each slope fitted
    against the window's mean angle (the pattern moves during the window)."""
    ang, drift = [], []
    for a in np.linspace(0.0, math.pi, samples, endpoint=False):
        t, th = closed_loop_track(model, float(a), 0.0, WINDOW)
        ang.append(float(np.mean(th)))
        drift.append(float(np.polyfit(t, th, 1)[0]))
    ang = np.array(ang)
    basis = np.column_stack([np.ones_like(ang), np.cos(2 * ang), np.sin(2 * ang),
                             np.cos(4 * ang), np.sin(4 * ang)])
    c = np.linalg.lstsq(basis, np.array(drift), rcond=None)[0]
    return (math.hypot(c[1], c[2]), 0.5 * math.atan2(-c[1], c[2]) % math.pi,
            max(abs(c[0]), math.hypot(c[3], c[4])))


def test_pump_anisotropy_vanishes_with_equal_trims_or_the_isotropic_pump():
    assert pump_anisotropy_drift(_trimmed([0.0] * 4)) == (0.0, 0.0)
    assert pump_anisotropy_drift(_trimmed([0.02] * 4)) == (0.0, 0.0)   # no channel at all
    # isotropic pump, exact meander: every group's pump coefficient is c_bar (17.4), the
    # channels' pumped parts are round-off (the same trims give 0.0844 rad/s without it)
    iso = _trimmed([0.01, -0.005, -0.01, 0.005], "excitation.isotropic_pump=true")
    assert pump_anisotropy_drift(iso)[0] < 1e-12
    # and the slow flow under the loops does not drift either (measured 2.2e-9 rad/s, the
    # static channels' second-order remainder, against 0.0844 with the common meander)
    assert _measured_law(iso)[0] < 1e-6
    # the preset's balancing trims (~2 V) under its isotropic pump: 1e-15 against 17 rad/s
    assert pump_anisotropy_drift(_model([]))[0] < 1e-12


# (trims [V], measured relative error of F_p): 1 mV: 3.4e-7; 20 mV: 1.5e-4 (the second-order
# terms grow as the square of the trim, 20^2 x 3.4e-7 = 1.4e-4); angles within 6e-5 rad.
@pytest.mark.parametrize("trims", [
    [0.001, 0.0, -0.001, 0.0],
    [0.01, -0.005, -0.01, 0.005],
    [0.0, 0.02, 0.0, -0.02],
    [0.015, -0.004, 0.003, 0.012],
])
def test_pump_anisotropy_drift_matches_the_slow_flow_under_the_loops(trims):
    model = _trimmed(trims)
    f_pred, th_pred = pump_anisotropy_drift(model)
    f_sim, th_sim, other = _measured_law(model)
    assert f_pred > 5e-3                 # the term is there: >= 7.5e-3 rad/s per mV of trim
    # 1e-3: 7 x the largest measured (20 mV) residual, second order in the trims
    assert f_sim == pytest.approx(f_pred, rel=1e-3)
    assert abs((th_sim - th_pred + 0.5 * math.pi) % math.pi - 0.5 * math.pi) < 1e-3
    # the mean and the 4 theta harmonic (second order, and the window's motion): < 3 % of F
    assert other < 0.03 * f_pred
    # the law carries it: trims alone, no damping mismatch, no gap -> F = F_p
    law = whole_angle_prediction(model)
    assert law.drift_amplitude == pytest.approx(f_pred, rel=1e-12)


def _mean_rate(t: np.ndarray, th: np.ndarray) -> float:
    """Mean rate [rad/s] over the whole half-turns of the unwrapped angle (0 when locked)."""
    k = np.floor((th - th[0]) / math.pi * np.sign(th[-1] - th[0]))
    turns = int(k[-1])
    if turns < 2:
        return 0.0
    t1 = t[int(np.argmax(k >= 1))]
    t2 = t[int(np.argmax(k >= turns))]
    return float(math.copysign((turns - 1) * math.pi / (t2 - t1), th[-1] - th[0]))


@pytest.mark.slow
def test_realistic_preset_with_the_common_meander_locks_at_the_predicted_rate():
    """Preset (balancing trims of ~1-2 V, gap, density, stiffness, damping) with
    isotropic_pump false: the law's lock-in F/|eta| = 31.6 rad/s (was 7.7e-3 without the
    pump term).  Measured: locked at 32.5 rad/s (CLI, 10 s), 3.17 rad/s at 33: lock-in
    32.75 +- 0.25, 3.7 % above the law -- trims 100 x the small-trim cases, second order."""
    model = _model(["excitation.isotropic_pump=false"])
    law = whole_angle_prediction(model)
    eta = abs(law.eta)
    lock_in = law.drift_amplitude / eta
    assert 30.0 < lock_in < 33.0
    angle = law.drift_angle
    t, th = closed_loop_track(model, angle, 0.9 * lock_in, 1.0)
    assert abs(th[-1] - th[0]) < 0.5 * math.pi          # locked below the lock-in
    rate = 1.15 * lock_in
    t, th = closed_loop_track(model, angle, rate, 4.0)
    measured = _mean_rate(t, th)
    assert measured != 0.0                              # turns above it
    # F from Adler's mean rate sqrt((eta Omega)^2 - F^2): 5 % (measured 2 %, second order)
    f_meas = math.sqrt((eta * rate) ** 2 - measured ** 2)
    assert f_meas == pytest.approx(law.drift_amplitude, rel=0.05)
