"""The analytic precession rate of the pumped gyro (issue 8 item 1): the pumped drift law and
the Adler reduction of every defect kind, against simulation over whole Adler periods."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrig_sim.dynamics.analytic import instantaneous_precession_rate
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import orbital_elements, whole_turn_mean_rate
from mrig_sim.dynamics.precession import pumped_precession_rate
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.run import simulate

#: steady pumped amplitude at the defaults (exact electrostatics): start on the limit cycle
STEADY = 0.4493
#: the paper's electrostatics (the closed-form drift law of section 7.1 is for it)
QUARTIC = ParameterSet({"electrostatics.model": "quartic"})

CASES = {
    "density": {"defects.density_amplitude": 3e-7, "defects.density_angle": 0.3},
    "stiffness": {"defects.stiffness_amplitude": 3.3e-6, "defects.stiffness_angle": -1.0},
    "gap": {"defects.gap_amplitude": 4e-4, "defects.gap_angle": 1.0},
    "damping": {"defects.damping_mismatch": 2.6e-2, "defects.damping_angle": 0.2},
    "density+damping": {"defects.density_amplitude": 2e-7, "defects.density_angle": 0.3,
                        "defects.damping_mismatch": 1.5e-2, "defects.damping_angle": -0.4},
    "stiffness+gap": {"defects.stiffness_amplitude": 2e-6, "defects.stiffness_angle": 0.5,
                      "defects.gap_amplitude": 3e-4, "defects.gap_angle": -2.0},
}


def measured(params: ParameterSet, rate: float, duration: float) -> dict:
    res = simulate(params, parse_profile(f"constant:{rate}"), duration, 200.0)
    assert res.status == "ok"
    return res.summary


def test_pumped_drift_law_is_the_averaged_flow():
    # closed form (docs/model.md 7.1, quartic electrostatics) against the exact rate of the
    # averaged vector field; relative 1e-8: the flow's coefficients come from a 32-point
    # quadrature (round-off 1e-12 on terms that cancel by ~1e3 at small q).  The closed form
    # is that of the first-order averaged flow (eta Omega), so it is compared with the flow
    # before the second-order scale factor (docs/model.md s. 7) is put on its Coriolis term.
    model = GyroModel.from_parameters(QUARTIC)
    first_order = SlowFlow.from_system(model.system)
    rng = np.random.default_rng(8)
    for _ in range(20):
        x = rng.normal(size=4) * rng.uniform(0.05, 0.4)
        for rate in (0.0, 7.0):
            exact = instantaneous_precession_rate(first_order, x, rate)
            assert pumped_precession_rate(model.coefficients, rate, x) == pytest.approx(
                exact, rel=1e-8, abs=1e-9)


def test_pump_quadrature_coupling_opposes_eq_4_7():
    # near the pumped limit cycle (q small) the pump term is ~ -2.6x the A8 term of (4.7)
    model = GyroModel.from_parameters(QUARTIC)
    res = simulate(QUARTIC.updated({"initial.amplitude": 0.5097}),
                   parse_profile("constant:0"), 0.2, 1000.0)
    x = res.state[-1] + np.array([0.0, 0.0, 0.0, 2e-3])    # add a little quadrature
    c = model.coefficients
    el = orbital_elements(x)
    a8_term = -0.25 * c.omega * c.cubic_total * el.major * el.quadrature / (1 + c.detuning / 2)
    total = pumped_precession_rate(c, 0.0, x)
    pump_term = total - a8_term
    assert -3.0 < pump_term / a8_term < -2.0              # measured -2.58


@pytest.mark.parametrize("kind", sorted(CASES))
def test_adler_prediction_matches_simulated_mean_rates(kind):
    params = ParameterSet({**CASES[kind], "initial.amplitude": STEADY})
    pred = GyroModel.from_parameters(params).precession_prediction
    # F(theta) is a pure sin 2(theta - theta*) up to second-order terms (~g relative for the
    # gap's D^-k weights: 6e-5 at g = 4e-4)
    assert pred.drift_amplitude > 1.0 and pred.residual < 1e-3 * pred.drift_amplitude
    # above lock-in: whole Adler periods (the summary measures over whole half-turns of
    # theta in the second half of the run).  First-order reduction: error ~ (F / transverse
    # relaxation rate ~ 300 1/s) -> 6e-5 (single kinds) .. 3e-3 (two kinds) measured.
    for factor in (1.5, 3.0):
        rate = factor * pred.lock_in_rate
        s = measured(params, rate, max(4.0, 8.0 * pred.adler_period(rate)))
        assert s["rate_segment"]["half_turns"] >= 3
        assert s["measured_precession_rate_rad_s"] == pytest.approx(
            s["analytic_precession_rate_rad_s"], rel=5e-3)
        assert s["analytic_precession_rate_rad_s"] == pytest.approx(
            math.copysign(math.sqrt((pred.eta * rate) ** 2 - pred.drift_amplitude ** 2),
                          pred.eta * rate), rel=1e-12)
        assert s["lock_in_rate_rad_s"] == pytest.approx(pred.lock_in_rate, rel=1e-12)
    # below lock-in: locked, the rate relaxes to 0 (at 2 sqrt(F^2 - (eta Omega)^2) ~ 3 1/s:
    # after 4 s below 1e-4 of eta Omega)
    rate = 0.5 * pred.lock_in_rate
    s = measured(params, rate, 8.0)
    assert s["analytic_precession_rate_rad_s"] == 0.0
    assert abs(s["measured_precession_rate_rad_s"]) < 1e-4 * abs(pred.eta * rate)


def test_damping_mismatch_mean_rate_is_lynchs():
    q, delta = 68230.0, 1e-2
    params = ParameterSet({"defects.damping_mismatch": delta, "defects.damping_angle": 0.7,
                           "initial.amplitude": STEADY})
    model = GyroModel.from_parameters(params)
    pred = model.precession_prediction
    f_lynch = model.coefficients.omega * delta / (4 * q)
    assert pred.drift_amplitude == pytest.approx(f_lynch, rel=1e-9)
    eta = pred.eta
    for rate in (3.0, -6.0):
        s = measured(params, rate, max(4.0, 8.0 * pred.adler_period(rate)))
        ratio = s["measured_precession_rate_rad_s"] / (eta * rate)
        assert ratio == pytest.approx(math.sqrt(1 - (f_lynch / (eta * rate)) ** 2), rel=5e-4)
    s = measured(params, 0.8 * f_lynch / abs(eta), 8.0)
    assert abs(s["measured_precession_rate_rad_s"]) < 1e-4 * f_lynch


def test_whole_turn_mean_rate_removes_the_window_bias():
    # Adler's equation, integrated numerically; its exact mean rate is -sqrt(a^2 - f^2)
    a, f = -3.0, 2.0
    t = np.linspace(0.0, 10.0, 200001)
    theta = np.empty_like(t)
    theta[0] = 0.3
    h = t[1] - t[0]
    for i in range(len(t) - 1):          # RK2 is enough at h = 5e-5 (error ~1e-9)
        k1 = a + f * math.sin(2 * theta[i])
        k2 = a + f * math.sin(2 * (theta[i] + h * k1))
        theta[i + 1] = theta[i] + 0.5 * h * (k1 + k2)
    mean = -math.sqrt(a * a - f * f)
    rate, turns = whole_turn_mean_rate(t[100000:], theta[100000:])
    assert turns >= 3 and rate == pytest.approx(mean, rel=1e-6)
    biased = np.polyfit(t[100000:130000], theta[100000:130000], 1)[0]
    assert abs(biased / mean - 1) > 1e-3          # a window of 1.5 s is biased
