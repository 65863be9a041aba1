"""The gap harmonic's drift under whole-angle control (docs/model.md 17.9): the closed form
``control_design.gap_drift`` against the slow flow integrated under the loops (an independent
computation: the averaged exact-electrostatics flow plus the loop states, RK4), over gap
amplitudes, angles and set-points; a density split alone leaves no drift under the loops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrig_sim.dynamics.analytic import rotate_state
from mrig_sim.dynamics.control_design import adler_sum, gap_drift
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import orbital_elements
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import build_parameters

REALISTIC = "config/realistic.yaml"
#: the preset's gap harmonic alone: no other defect, no trims
GAP_ALONE = ["defects.density_amplitude=0", "defects.stiffness_amplitude=0",
             "defects.damping_mismatch=0", "excitation.trim_voltages=[0.0, 0.0, 0.0, 0.0]"]
SETTLE, WINDOW, DT = 0.2, 1.0, 1e-3       # s: the loops settle in ~10 ms (k_Q = 1000 1/s)


def _model(extra) -> GyroModel:
    return GyroModel.from_parameters(build_parameters(REALISTIC, list(extra)))


def _drift(model: GyroModel, theta0: float) -> float:
    """Modal drift [rad/s] at rest of the slow flow under the loops, started at the ideal
    operating point turned to ``theta0``: slope of the unwrapped angle after SETTLE."""
    law = model.control
    stepper = SlowFlowStepper(model.flow, rotate_state(np.array(law.operating_point), theta0),
                              max_step=model.max_step)
    stepper.set_control(law, np.array([law.setpoint, 0.0, law.operating_pump, 0.0]))
    t, unwrapped, prev, ts, ths = 0.0, 0.0, None, [], []
    while t < SETTLE + WINDOW - 1e-12:
        stepper.step(DT, 0.0)
        t += DT
        th = orbital_elements(stepper.state).wrapped_angle
        unwrapped = th if prev is None else unwrapped + (th - prev) - math.pi * round(
            (th - prev) / math.pi)
        prev = th
        if t > SETTLE:
            ts.append(t)
            ths.append(unwrapped)
    return float(np.polyfit(ts, ths, 1)[0])


def _measured_law(model: GyroModel, samples: int = 8) -> tuple[float, float, float]:
    """(F, theta*, largest other harmonic) of the simulated drift at ``samples`` angles."""
    ang = np.linspace(0.0, math.pi, samples, endpoint=False)
    drift = np.array([_drift(model, float(a)) for a in ang])
    basis = np.column_stack([np.ones_like(ang), np.cos(2 * ang), np.sin(2 * ang),
                             np.cos(4 * ang), np.sin(4 * ang)])
    c = np.linalg.lstsq(basis, drift, rcond=None)[0]
    return (math.hypot(c[1], c[2]), 0.5 * math.atan2(-c[1], c[2]) % math.pi,
            max(abs(c[0]), math.hypot(c[3], c[4])))


@pytest.mark.parametrize("extra", [
    GAP_ALONE,                                                        # preset: g = 1e-5 at 0.4
    GAP_ALONE + ["defects.gap_amplitude=3e-5", "defects.gap_angle=-1.3"],
    GAP_ALONE + ["defects.gap_amplitude=3e-5", "defects.gap_angle=2.2",
                 "control.amplitude_setpoint=0.4"],                   # u_A* = -0.171
])
def test_gap_drift_matches_the_slow_flow_under_the_loops(extra):
    model = _model(extra)
    f_pred, th_pred = gap_drift(model)
    f, th, other = _measured_law(model)
    # first order in g: the residual is O(g^2) (measured 5e-6, 4.5e-5, 5e-4 relative at
    # g = 1e-5, 3e-5, 1e-4); 5e-4 covers g <= 3e-5
    assert f == pytest.approx(f_pred, rel=5e-4)
    assert abs((th - th_pred + math.pi / 2) % math.pi - math.pi / 2) < 1e-3
    # the 4 theta harmonic is O(g^2) too: 2.1e-3, 6.3e-3 of F at g = 1e-5, 3e-5
    assert other < 1e-2 * f


def test_gap_drift_in_the_small_amplitude_limit_is_lynchs_with_three_g():
    """r_set -> 0: h -> 3/4 and the energy balance of the pumped cycle make the gap's pumped
    anisotropy an anisotropic negative damping of mismatch 3 g (17.9):
    F_g -> 3 omega g / (4 Q) at theta_g = -phi_g / 2 (modal)."""
    model = _model(GAP_ALONE + ["control.amplitude_setpoint=0.02"])
    c = model.coefficients
    f, th = gap_drift(model)
    # the correction is O(r^2) (1.7 % at the preset's 0.445): 1.2e-5 at r = 0.02
    assert f == pytest.approx(3.0 * c.omega * 1e-5 * float(np.mean(c.damping)) / 4.0,
                              rel=1e-4)
    assert th == pytest.approx(-0.2 % math.pi, abs=1e-12)


def test_density_split_alone_leaves_no_drift_under_the_loops():
    """delta_rho = 8e-5 (a 135 Hz split, no trims): M^-1 times the isotropic force of the
    cycle is position-like on the resonant harmonic, so the loops leave no drift (17.9);
    the law predicts 0, the simulated drift stays below 1e-6 rad/s (measured 6e-8, second
    order in the split) against the preset gap's 3.2e-3."""
    model = _model(["defects.gap_amplitude=0", "defects.stiffness_amplitude=0",
                    "defects.damping_mismatch=0",
                    "excitation.trim_voltages=[0.0, 0.0, 0.0, 0.0]"])
    assert model.precession_prediction.drift_amplitude == 0.0
    drift = [_drift(model, float(a)) for a in np.linspace(0.0, math.pi, 4, endpoint=False)]
    assert max(abs(d) for d in drift) < 1e-6


def test_realistic_preset_slow_flow_follows_lynch_plus_gap():
    """The whole preset (density, stiffness, trims, gap, damping) deterministically: the
    law's vector sum within 0.5 % (measured 0.17 %: cross terms of the gap with the
    balanced split, second order) and 3 mrad (measured 1.2 mrad)."""
    model = _model([])
    pred = model.precession_prediction
    f, th, _ = _measured_law(model)
    assert f == pytest.approx(pred.drift_amplitude, rel=5e-3)
    assert abs(th - pred.drift_angle) < 3e-3
    c = model.coefficients
    lynch = (c.omega * 1e-5 * float(np.mean(c.damping)) / 4.0, 3 * 0.9 % math.pi)
    assert (pred.drift_amplitude, pred.drift_angle) == pytest.approx(
        adler_sum(lynch, gap_drift(model)), rel=1e-12)
    assert pred.eta == model.readout_eta
