"""DC-bias voltage noise: Stratonovich multiplicative noise dF/dW o dW in the slow flow."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.noise import pumped_steady_state, voltage_sensitivity
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF, GyroCore

V_N = 2e-4     # V/Hz^0.5, large enough to see in 10 s; small enough for the linear regime


def test_sensitivity_is_the_derivative_of_the_flow():
    """dF/dW against the vector fields at W -+ 0.1 V (fixed pump frequency): quadratic in W,
    so the central difference is exact up to round-off: the flows (~3e3 1/s) differenced at
    eps = 1e-3 V lose ~1e-16 x 3e3 / 1e-3 ~ 1e-9 relative; 1e-8 asserted."""
    m = GyroModel.from_parameters(ParameterSet())
    det = {"excitation.detuning_mode": "fixed", "excitation.detuning": m.coefficients.detuning}
    lo = GyroModel.from_parameters(ParameterSet({**det, "excitation.dc_voltage": 9.9}))
    hi = GyroModel.from_parameters(ParameterSet({**det, "excitation.dc_voltage": 10.1}))
    x = np.array([0.3, -0.1, 0.2, 0.05])
    fd = (hi.flow.rhs(x, 0.0) - lo.flow.rhs(x, 0.0)) / 0.2
    assert np.allclose(voltage_sensitivity(m).rhs(x, 0.0), fd, rtol=1e-8, atol=0.0)


def test_amplitude_noise_matches_the_linear_noise_prediction_and_the_angle_is_untouched():
    """Ideal disk at rest, only voltage noise: the pattern angle does not move (the noise
    commutes with rotations), the amplitude fluctuates with the standard deviation of the
    linearised SDE (Lyapunov equation in the C-mode plane, J P + P J^T + b b^T = 0).
    10 s at 200 Hz with a ~5 ms correlation time: ~1000 independent samples, 2-3 % standard
    error of the standard deviation; 8 % asserted."""
    params = ParameterSet({**PHYSICS_NOISE_OFF, "publish_rate": 200.0, "seed": 3,
                           "excitation.voltage_noise_density": V_N})
    core = GyroCore(params)
    r, angle = [], []
    for k in range(2200):
        core.advance(5e-3, 0.0)
        s = core.sample()
        if k >= 200:
            r.append(s.reading.major)
            angle.append(s.reading.estimated_angle)
    m = core.model
    x = pumped_steady_state(m.flow)
    b = voltage_sensitivity(m).rhs(x, 0.0) * V_N / math.sqrt(2.0)
    jac = m.flow.jacobian(x, 0.0)
    p = solve_continuous_lyapunov(jac[:2, :2], -np.outer(b[:2], b[:2]))
    u = x[:2] / np.linalg.norm(x)
    predicted = math.sqrt(u @ p @ u)
    assert np.std(r) == pytest.approx(predicted, rel=0.08)
    assert np.max(np.abs(angle)) < 1e-9
    # seeded: the same seed gives the same bits
    again = GyroCore(params)
    for _ in range(50):
        again.advance(5e-3, 0.0)
    first = GyroCore(params)
    for _ in range(50):
        first.advance(5e-3, 0.0)
    assert np.array_equal(again.state, first.state)
