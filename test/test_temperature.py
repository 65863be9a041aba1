"""Temperature as a live parameter: E(T) and Q(T) through their coefficients (so trims go
stale), the thermal noise through T; bad combinations rejected."""

from __future__ import annotations

import math

import pytest

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.sensor.core import GyroCore


def test_frequency_and_q_follow_the_temperature_coefficients():
    """f ~ sqrt(E): f(T)/f(T_ref) = sqrt(1 + tc_E dT) (all stiffness terms scale with E, the
    mode shapes do not change); Q(T) = Q0 (1 + tc_Q dT)."""
    ref = GyroModel.from_parameters(ParameterSet())
    warm = GyroModel.from_parameters(ParameterSet({"environment.temperature": 350.0}))
    tc_e, tc_q = -60e-6, -1.0 / 300.0
    assert warm.coefficients.omega / ref.coefficients.omega == pytest.approx(
        math.sqrt(1.0 + tc_e * 50.0), rel=1e-9)
    assert 1.0 / warm.coefficients.damping == pytest.approx(68230.0 * (1.0 + tc_q * 50.0),
                                                            rel=1e-12)
    same = GyroModel.from_parameters(ParameterSet({"environment.temperature": 350.0,
                                                   "environment.reference_temperature": 350.0}))
    assert same.coefficients.omega == ref.coefficients.omega


def test_a_live_temperature_change_rebuilds_and_a_fixed_trim_goes_stale():
    """Pump trimmed to the 300 K tongue centre (fixed detuning); at 301 K the -30 ppm/K
    frequency shift (136 Hz of natural frequency, 272 Hz of pump detuning) moves the tongue
    away (half-width 156 Hz of pump): the rest state stops growing."""
    base = GyroModel.from_parameters(ParameterSet())
    trimmed = ParameterSet({"excitation.detuning_mode": "fixed",
                            "excitation.detuning": base.coefficients.detuning})
    core = GyroCore(trimmed)
    assert core.model.rest_growth_rate > 0
    warm = core.validate({"environment.temperature": 301.0})
    assert GyroCore.needs_rebuild(core.params, warm)           # off the timer thread
    core.apply(warm)
    assert core.model.coefficients.omega < base.coefficients.omega
    assert core.model.rest_growth_rate < 0                     # the trim is stale
    # the tongue-centre mode (the drive PLL) follows the temperature: the growth rate moves
    # only through Q (-1/300 per K: damping +0.33 % of 208.6 1/s = 0.7 1/s)
    tracked = GyroModel.from_parameters(ParameterSet({"environment.temperature": 301.0}))
    assert tracked.rest_growth_rate == pytest.approx(base.rest_growth_rate - 208.6 / 299.0,
                                                     abs=0.05)


def test_non_positive_modulus_or_q_is_rejected():
    with pytest.raises(ParameterError, match="environment.temperature"):
        ParameterSet({"environment.temperature": 1900.0, "resonator.quality_factor_tc": -0.01})
    core = GyroCore()
    with pytest.raises(ParameterError, match="material.youngs_modulus_tc"):
        core.validate({"material.youngs_modulus_tc": 0.01, "environment.temperature": 0.0,
                       "environment.reference_temperature": 1000.0})
