"""Thermomechanical noise: fluctuation-dissipation force in the fast ODE and the slow-flow SDE,
the angle random walk it produces, and its independence of step and output rate."""

from __future__ import annotations

import math

import allantools
import numpy as np
import pytest

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.noise import (
    fast_force_covariance,
    integrate_fast_with_noise,
    predicted_thermal_arw,
    slow_flow_diffusion,
    thermal_displacement_variance,
)
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore

#: thermal noise only (the readout chain's white angle noise would bias a short-tau fit)
THERMAL_ONLY = {"noise.readout": False}


def _equilibrium_params(quality_factor: float) -> ParameterSet:
    # no pump (dW = 0): the rest state is stable and the modes reach thermal equilibrium
    return ParameterSet({"excitation.ac_voltage": 0.0, "resonator.quality_factor": quality_factor,
                         "initial.amplitude": 1e-9})


def test_fast_ode_reaches_equipartition():
    """Full modal ODE with the FDT force: <C^2> = <S^2> = k_B T / (m omega^2 d^2 k_eff).

    Q = 50 so that the energy decorrelates within 2Q = 100 tau; 4000 fast periods give ~250
    independent energy samples per mode, a relative standard deviation of the time mean of
    ~1/sqrt(500) = 4.5 % for C and S together: 15 % is more than 3 sigma."""
    params = _equilibrium_params(50.0)
    model = GyroModel.from_parameters(params)
    system = model.system
    gap, temp, mass = model.config.geometry.gap, 300.0, model.coefficients.modal_mass
    eps = thermal_displacement_variance(system, gap, temp, mass)
    chol = np.linalg.cholesky(fast_force_covariance(system, gap, temp, mass, 1.0))
    rng = np.random.default_rng(11)
    y = np.zeros(4)
    period = 2.0 * math.pi
    tau = 0.0
    samples = []
    for k in range(4300):
        # 16 RK4 steps per period: numerical dissipation ~ 4e-4 per period << 2 pi / Q = 0.13
        y = integrate_fast_with_noise(system, y, tau, tau + period, 0.0, 0.0, chol, rng,
                                      steps_per_period=16)
        tau += period
        if k >= 300:                              # 300 periods = 19 Q: started from rest
            samples.append((y[0] ** 2, y[1] ** 2))
    k_eff = 1.0 - system.electrostatic * system.voltage_squared[0]
    ratio = np.mean(samples) / (eps / k_eff)
    assert ratio == pytest.approx(1.0, abs=0.15)


def test_slow_flow_sde_reaches_equipartition():
    """The averaged SDE gives each of a, m, b, n the stationary variance eps_T / nu^2 (the
    slow amplitudes of a free mode of energy k_B T): same physics as the fast ODE above.
    Q = 68230: relaxation 4.8 ms; 6 s give ~600 independent samples per variable (2400 in
    all): 2 % standard deviation, 8 % asserted."""
    params = _equilibrium_params(68230.0)
    model = GyroModel.from_parameters(params)
    gap, mass = model.config.geometry.gap, model.coefficients.modal_mass
    eps = thermal_displacement_variance(model.system, gap, 300.0, mass)
    stepper = SlowFlowStepper(model.flow, np.zeros(4), model.max_step)
    stepper.set_diffusion(slow_flow_diffusion(model.system, gap, 300.0, mass),
                          np.random.default_rng(3))
    xs = []
    for k in range(6500):
        stepper.step(1e-3, 0.0)
        if k >= 500:
            xs.append(stepper.state_tuple)
    var = np.mean(np.square(xs)) * model.system.nu ** 2
    k_eff = 1.0 - model.system.electrostatic * model.system.voltage_squared[0]
    assert var / (eps / k_eff) == pytest.approx(1.0, abs=0.08)


def _static_arw(extra: dict, rate: float = 200.0, duration: float = 40.0) -> tuple[float, float]:
    """(simulated ARW from the overlapping Allan deviation at tau = 0.1..1 s, predicted)."""
    params = ParameterSet({"publish_rate": rate, **THERMAL_ONLY, **extra})
    core = GyroCore(params)
    m = core.model
    pred = predicted_thermal_arw(m.flow, m.config.geometry.gap,
                                 float(params["environment.temperature"]),
                                 m.coefficients.modal_mass)["open_loop"]
    n = int(duration * rate)
    angle = np.empty(n)
    for k in range(n):
        core.advance(1.0 / rate, 0.0)
        angle[k] = core.sample().reading.estimated_angle
    angle = angle[int(1.0 * rate):]                # start-up: the wave settles within 0.2 s
    taus = np.array([0.1, 0.2, 0.5, 1.0])
    tau, adev, _, _ = allantools.oadev(angle, rate=rate, data_type="phase", taus=taus)
    return float(np.exp(np.mean(np.log(adev * np.sqrt(tau))))), pred


def test_static_arw_matches_the_derived_value():
    """Static run: ARW within 15 % of the phase-reduction value (39 s at 200 Hz: the
    overlapping ADEV at tau <= 1 s has a few % standard error; the log-mean over four taus
    averages them)."""
    sim, pred = _static_arw({"seed": 5})
    assert pred == pytest.approx(8.96e-6, rel=0.02)           # the derived number (model.md)
    assert sim == pytest.approx(pred, rel=0.15)


def test_arw_scales_as_sqrt_temperature():
    """T = 75 K vs 300 K: ratio 1/2 +- 15 % (different seeds: a statistical comparison).
    Both temperature coefficients set to 0, so only the noise moves."""
    no_tc = {"material.youngs_modulus_tc": 0.0, "resonator.quality_factor_tc": 0.0}
    hot, pred_hot = _static_arw({**no_tc, "seed": 21, "environment.temperature": 300.0})
    cold, pred_cold = _static_arw({**no_tc, "seed": 22, "environment.temperature": 75.0})
    assert pred_cold / pred_hot == pytest.approx(0.5, rel=1e-9)
    assert cold / hot == pytest.approx(0.5, rel=0.15)


@pytest.mark.parametrize("extra,rate", [({"seed": 9}, 100.0), ({"seed": 10}, 1000.0),
                                        ({"seed": 11, "integration.max_step": 1.25e-4}, 200.0)],
                         ids=["100Hz", "1kHz", "half-max-step"])
def test_arw_does_not_depend_on_output_rate_or_step(extra, rate):
    """Same ARW (within 15 % of the derived value) at 100 Hz and 1 kHz output and with the
    internal step halved: the increments scale with sqrt(h).  Different seeds: independent
    realisations (with one seed the 100 Hz and 1 kHz runs draw the same sub-step noise)."""
    sim, pred = _static_arw(extra, rate=rate, duration=30.0)
    assert sim == pytest.approx(pred, rel=0.15)


def test_seeded_and_switchable():
    """Same seed -> the same output bits; noise off -> the deterministic ODE."""
    def run(extra):
        core = GyroCore(ParameterSet({"publish_rate": 200.0, **extra}))
        out = []
        for _ in range(100):
            core.advance(5e-3, 1.0)
            s = core.sample()
            out.append((s.reading.estimated_angle, s.reading.estimated_rate))
        return out, core.state
    a, xa = run({"seed": 4})
    b, xb = run({"seed": 4})
    c, _ = run({"seed": 5})
    assert a == b and np.array_equal(xa, xb) and a != c
    off = {"noise.thermomechanical": False, "noise.readout": False}
    d, xd = run({**off, "seed": 4})
    e, xe = run({**off, "seed": 5})
    assert d == e and np.array_equal(xd, xe)
    model = GyroModel.from_parameters(ParameterSet(off))
    ref = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    for _ in range(100):
        ref.step(5e-3, 1.0)
    assert np.array_equal(ref.state, xd)
