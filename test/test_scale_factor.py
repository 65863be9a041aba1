"""Second-order scale factor of the pumped ideal disk (issue 8 item 8, docs/model.md s. 7).

First-order averaging gives exactly eta Omega; the full modal ODE precesses at eta_eff Omega,
eta_eff = eta (1 + c).  The model predicts c from the averaged flow's left null vector
(leading order); checked here against (i) the all-orders periodic orbit of the full ODE
(Newton shooting + adjoint Floquet vector), (ii) the closed form of the quartic model and
(iii) a direct long integration of the full ODE, and the model's slow flow and prediction
are shown to carry it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_dynamics_averaging import scaled

from mrig_sim.dynamics.analytic import circular_components
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import orbital_elements_array
from mrig_sim.dynamics.precession import (
    gyroscopic_scale_correction,
    ideal_coefficients,
    ideal_limit_cycle,
)
from mrig_sim.dynamics.scale_factor import periodic_orbit_scale_factor, scale_factor_correction
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import modal_coefficients
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF


@pytest.mark.parametrize("model", ["exact", "quartic"])
def test_leading_order_is_the_periodic_orbit_value_at_table1(model):
    # all orders (full ODE's periodic orbit) against the leading-order formula: the next order
    # is O(eps) relative, eps = e P1 = 7.5e-5 here (measured 7e-6 / 8.5e-6); the shooting and
    # Floquet numerics (DOP853 rtol 1e-12 over one period, multipliers 1 - 5e-5) add ~1e-8.
    params = ParameterSet({**PHYSICS_NOISE_OFF, "electrostatics.model": model})
    gyro = GyroModel.from_parameters(params)
    ideal, steady, w0 = ideal_limit_cycle(gyro.basis, gyro.coefficients)
    lead = scale_factor_correction(ideal, steady, w0)
    orbit = periodic_orbit_scale_factor(ideal.system, steady)
    assert orbit.residual < 1e-11
    assert np.sort(np.abs(orbit.multipliers))[-1] == pytest.approx(1.0, abs=1e-10)  # rotation
    assert 5e-6 < lead < 5e-5                       # ~1.2e-5: 10x the RK4 budget (1e-6)
    assert orbit.correction == pytest.approx(lead, rel=1e-4)
    # the identity eta_eff = eta (1 - d Y) against the direct projection of the Coriolis
    # force (its error is w's: ~1e-12 / (1 - multiplier) ~ 1e-8 of eta)
    assert orbit.direct == pytest.approx(orbit.correction, abs=1e-8)
    # the model's slow flow and the analytic prediction carry the same number
    assert gyro.scale_factor_correction == pytest.approx(lead, rel=1e-12)
    assert np.allclose(gyro.flow.coriolis, (1.0 + lead) * SlowFlow.from_system(
        gyro.system).coriolis, rtol=1e-14, atol=0.0)
    pred = gyro.precession_prediction
    assert pred.scale_factor_correction == pytest.approx(lead, rel=1e-12)
    assert pred.eta == pytest.approx(gyro.coefficients.eta * (1.0 + lead), rel=1e-15)


def test_closed_form_of_the_quartic_model():
    # quartic electrostatics: the rotation drives the wave imbalance through the circulatory
    # part of the damping, q = -eta_eff Omega r / (2 nu omega), and the drift law of section
    # 7.1 turns q into precession: c = (r^2 / (8 nu^2)) [A8 + (k2/2) cos 2 phi
    # - 2 e P1 (1 + 3 r^2/4) sin phi / r^2].  Same quantity by another route: round-off only.
    gyro = GyroModel.from_parameters(ParameterSet({**PHYSICS_NOISE_OFF,
                                                   "electrostatics.model": "quartic"}))
    c = gyro.coefficients
    _, steady, _ = ideal_limit_cycle(gyro.basis, c)
    big_a, big_b = circular_components(steady)
    r = abs(big_a) + abs(big_b)
    phi = math.atan2((big_b * big_a.conjugate()).imag, (big_b * big_a.conjugate()).real)
    nu = 1.0 + 0.5 * c.detuning
    e = c.electrostatic
    _, p1, p2 = c.voltage_squared
    closed = r * r / (8.0 * nu * nu) * (c.cubic_total - 0.75 * e * p2 * math.cos(2.0 * phi)
                                        - 2.0 * e * p1 * (1.0 + 0.75 * r * r) * math.sin(phi)
                                        / (r * r))
    assert gyroscopic_scale_correction(gyro.basis, c) == pytest.approx(closed, rel=1e-8)


def test_no_pumped_cycle_no_correction():
    # below threshold there is no pumped standing wave: free oscillations keep eta exactly
    gyro = GyroModel.from_parameters(ParameterSet({**PHYSICS_NOISE_OFF,
                                                   "excitation.ac_voltage": 1.0}))
    assert gyro.rest_growth_rate < 0.0
    assert gyro.scale_factor_correction == 0.0
    assert gyro.flow.eta == gyro.coefficients.eta
    assert gyro.precession_prediction.scale_factor_correction == 0.0


def test_full_ode_precesses_at_eta_eff(table1_basis):
    # scaled problem (e P1 = 8e-3, 1/Q = 2e-3: the Table 1 ratio 1/Q / (e P1) ~ 0.2), from the
    # full ODE's own periodic orbit, Omega/omega = 1e-3, 4000 tau (~20 s).  Switching the rate
    # on leaves a transient that relaxes at 1/Q (quadrature) and 1/(2Q): measured from the
    # second half of the run it biases the rate by 2e-3 of c (1e-2 over the last three
    # quarters, 5e-4 over the last quarter); DOP853 at rtol 1e-10: < 1e-7 of the rate.
    # Tolerance 1 % of c; the first-order value (c = 0) is 100 % off.
    eps = 8e-3
    base = modal_coefficients(table1_basis, 2000.0, Excitation(10.0, 4.0), Defects())
    coeffs = scaled(table1_basis, damping=eps / 4.0, dc=10.0, ac=4.0,
                    electro_scale=eps / (base.electrostatic * base.voltage_squared[1]))
    system = ModalSystem.from_coefficients(ideal_coefficients(table1_basis, coeffs))
    ideal, steady, w0 = ideal_limit_cycle(table1_basis, coeffs)
    predicted = scale_factor_correction(ideal, steady, w0)
    orbit = periodic_orbit_scale_factor(system, steady)
    assert orbit.correction == pytest.approx(predicted, rel=3 * eps)   # next order: O(eps)
    rate_hat, nu = 1e-3, system.nu
    period = 2.0 * math.pi / nu
    taus = period * np.arange(int(4000.0 / period) + 1)     # stroboscopic: no ripple
    sol = solve_ivp(lambda t, y: system.full_rhs(t, y, rate_hat), (0.0, taus[-1]),
                    orbit.orbit, t_eval=taus, rtol=1e-10, atol=1e-13, method="DOP853")
    c, s = np.cos(nu * taus), np.sin(nu * taus)
    yc, ys, dyc, dys = sol.y
    theta = orbital_elements_array(np.stack(
        [yc * c - dyc / nu * s, yc * s + dyc / nu * c, ys * c - dys / nu * s,
         ys * s + dys / nu * c], axis=1))["theta"]
    half = len(taus) // 2
    measured = (theta[-1] - theta[half]) / (taus[-1] - taus[half]) / (system.eta * rate_hat)
    assert measured - 1.0 == pytest.approx(predicted, rel=1e-2)
    # the slow flow with the correction precesses at exactly that rate (ideal disk)
    flow = SlowFlow.from_system(system).with_gyroscopic_scale(1.0 + predicted)
    x = steady
    a, m, b, n = x
    rate = float(np.array([-b, -n, a, m]) @ flow.rhs(x, rate_hat * system.omega)) / float(
        a * a + m * m + b * b + n * n)
    assert rate / (system.eta * rate_hat * system.omega) - 1.0 == pytest.approx(predicted,
                                                                                 rel=1e-9)
