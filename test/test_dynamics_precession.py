"""Precession of the standing wave: ideal linear disk, nonlinear drift (eq. 4.7), parametric
excitation on ideal and defective disks."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mrig_sim.dynamics.analytic import free_precession_rate
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import PatternAngleUnwrapper, orbital_elements
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import modal_coefficients
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.run import simulate
from mrig_sim.sensor.core import PHYSICS_NOISE_OFF


def run_theta(flow, x0, rate, duration, dt=1e-3):
    st = SlowFlowStepper(flow, x0)
    unwrap = PatternAngleUnwrapper(orbital_elements(x0).wrapped_angle)
    ts, th, rq = [0.0], [unwrap.value], []
    for i in range(int(round(duration / dt))):
        st.step(dt, rate)
        el = orbital_elements(st.state)
        ts.append((i + 1) * dt)
        th.append(unwrap.update(el.wrapped_angle))
        rq.append(el.major * el.quadrature)
    return np.array(ts), np.array(th), np.array(rq), st


def test_free_precession_of_the_ideal_linear_disk(table1_basis):
    # no voltages, no nonlinearity (A8 = 0): the pattern precesses at eta * Omega exactly
    coeffs = replace(modal_coefficients(table1_basis, 68230.0, Excitation(0.0, 0.0, 0.0, "fixed"),
                                        Defects()), quartic=np.zeros(5))
    flow = SlowFlow.from_system(ModalSystem.from_coefficients(coeffs))
    rate = 3.0
    x0 = np.array([0.3, 0.0, 0.0, 0.0])
    t, theta, _, _ = run_theta(flow, x0, rate, 0.5)
    modal_rate = np.polyfit(t, theta, 1)[0]
    assert modal_rate == pytest.approx(coeffs.eta * rate, rel=1e-6)
    bryan = table1_basis.eta / 3
    assert modal_rate / 3 == pytest.approx(bryan * rate, rel=1e-6)       # physical angle
    estimate = (theta - theta[0]) / coeffs.eta
    assert estimate[-1] == pytest.approx(rate * t[-1], rel=1e-6)        # = true angle


def test_nonlinear_drift_matches_eq_4_7(table1_basis):
    # free oscillations (W = 5 V static, no pump) on an elliptic orbit: q != 0 drifts
    coeffs = modal_coefficients(table1_basis, 1e12, Excitation(5.0, 0.0, 0.0, "fixed"),
                                Defects(), electrostatics_model="quartic")   # (4.7): quartic
    flow = SlowFlow.from_system(ModalSystem.from_coefficients(coeffs))
    big_a, big_b = 0.3, 0.15                      # |A|, |B|: r = 0.45, q = 0.15
    x0 = np.array([big_a + big_b, 0.0, 0.0, big_a - big_b])   # A = (a+n)/2, B = (a-n)/2
    el = orbital_elements(x0)
    assert (el.major, el.quadrature) == pytest.approx((0.45, 0.15))
    for rate in (0.0, 10.0):
        t, theta, rq, _ = run_theta(flow, x0, rate, 0.2, dt=1e-4)
        measured = np.polyfit(t, theta, 1)[0]
        # (4.7) on the mean r q of the window (r q decays by omega/Q t ~ 6e-6 over it)
        expected = free_precession_rate(coeffs, rate, 1.0, float(np.mean(rq)))
        assert abs(expected - coeffs.eta * rate) > 10.0         # the nonlinear term dominates
        assert np.ptp(rq) < 1e-5 * rq[0]        # r q conserved up to damping omega/Q t ~ 6e-6
        assert measured == pytest.approx(expected, rel=1e-6)  # decay within the window ~6e-6


def test_default_configuration_sustains_a_precessing_standing_wave():
    params = ParameterSet(PHYSICS_NOISE_OFF)
    res = simulate(params, parse_profile("constant:10"), 0.5, 1000.0)
    assert res.status == "ok"
    assert res.major[-1] > 0.3 and abs(res.quadrature[-1]) < 1e-9
    # the pumped wave precesses at eta_eff Omega (second-order scale factor, docs/model.md
    # s. 7, c = 1.24e-5 here); the readout is calibrated on eta_eff, so the angle output is
    # the true angle (RK4: 1e-6)
    c = res.model.scale_factor_correction
    assert 1e-5 < c < 1.5e-5
    assert res.summary["measured_precession_rate_rad_s"] == pytest.approx(
        res.model.coefficients.eta * (1.0 + c) * 10.0, rel=1e-6)
    assert res.estimated_angle[-1] == pytest.approx(5.0, rel=1e-6)


@pytest.mark.parametrize("updates", [
    {"excitation.dc_voltage": 8.0}, {"excitation.dc_voltage": 14.0},
    {"excitation.ac_voltage": 2.5}, {"excitation.ac_voltage": 5.0}])
@pytest.mark.parametrize("rate", [-20.0, 2.0, 15.0])
def test_parametric_excitation_keeps_eta_eff_omega_on_the_ideal_disk(updates, rate):
    """Every term of the ideal disk's modal equations is invariant under a rotation of
    (C, S); in the frame turning at eta Omega the Coriolis term cancels exactly (first-order
    averaging), so the locked pumped wave precesses at one rate proportional to Omega; the
    slow flow carries the second-order scale factor eta_eff = eta (1 + c) of the pumped
    wave (docs/model.md, section 7; c ~ 1e-5, depends on W, dW).  The residual ~1e-9
    relative is the RK4 error."""
    params = ParameterSet(PHYSICS_NOISE_OFF).updated(updates)
    res = simulate(params, parse_profile(f"constant:{rate}"), 0.4, 500.0)
    assert res.status == "ok"
    c = res.model.scale_factor_correction
    assert 1e-6 < c < 1e-4
    ratio = res.summary["measured_precession_rate_rad_s"] / (res.model.coefficients.eta * rate)
    assert ratio == pytest.approx(1.0 + c, abs=1e-6)
    assert res.summary["analytic_precession_rate_rad_s"] == pytest.approx(
        res.summary["measured_precession_rate_rad_s"], rel=1e-6)


def mean_rate(params, rate, duration, settle):
    res = simulate(params, parse_profile(f"constant:{rate}"), duration, 200.0)
    sel = res.time >= settle
    return (res.modal_angle[sel][-1] - res.modal_angle[sel][0]) / (
        res.time[sel][-1] - res.time[sel][0]), res


def test_defects_lock_the_pattern_below_a_threshold_rate():
    """A density defect splits the pair; with the pump it pins the pattern to an axis when
    |eta Omega| is below a lock-in rate (Adler-like), and the mean rate tends to eta Omega
    well above it, the deficit falling like (lock-in / eta Omega)^2."""
    params = ParameterSet({**PHYSICS_NOISE_OFF, "defects.density_amplitude": 1e-6})
    eta = GyroModel.from_parameters(params).coefficients.eta
    locked, _ = mean_rate(params, 2.0, 2.0, 1.0)
    assert abs(locked) < 0.05 * abs(eta * 2.0)
    fast = [mean_rate(params, w, 3.0, 1.0)[0] / (eta * w) for w in (60.0, 120.0)]
    deficit = [1.0 - r for r in fast]
    assert 0.0 < deficit[1] < deficit[0] < 0.1
    assert deficit[0] / deficit[1] == pytest.approx(4.0, rel=0.35)


def test_status_decayed_below_threshold_and_contact_above():
    low = simulate(ParameterSet({**PHYSICS_NOISE_OFF, "excitation.ac_voltage": 1.0}), parse_profile("constant:1"),
                   0.2, 1000.0)
    assert low.status == "decayed" and "threshold" in low.message
    # exact electrostatics: bounded orbits up to dW ~ 20 V (r = 0.91); at 30 V pull-in
    high = simulate(ParameterSet({**PHYSICS_NOISE_OFF, "excitation.ac_voltage": 30.0}), parse_profile("constant:1"),
                    0.5, 1000.0)
    assert high.status == "contact" and "contact" in high.message
    assert high.summary["amplitude_max"] >= 1.0
    for arr in (high.state, high.estimated_angle, high.estimated_rate, high.energy):
        assert np.all(np.isfinite(arr))
    assert math.isfinite(high.summary["measured_precession_rate_rad_s"])


def steady_standing_wave(model):
    st = SlowFlowStepper(model.flow, model.initial_state())
    for _ in range(500):
        st.step(1e-3, 0.0)
    return st.state


def test_phase_reduction_explains_the_defect_drift():
    """theta' = eta Omega + F(theta), F from projecting the defect's vector field on the
    neutral direction of the ideal pumped limit cycle (analytic.phase_reduction).  F comes
    out as a pure sin 2(theta - theta_d) (Adler equation) with an amplitude proportional to the
    defect, and its mean rate -sign(eta Omega) sqrt((eta Omega)^2 - F0^2) matches the simulated
    one away from the lock-in bifurcation (first-order reduction: error O(F/relaxation rate))."""
    from mrig_sim.dynamics.analytic import phase_reduction

    params = ParameterSet(PHYSICS_NOISE_OFF)
    ideal = GyroModel.from_parameters(params)
    steady = steady_standing_wave(ideal)
    amps = []
    for d in (3e-7, 6e-7):
        model = GyroModel.from_parameters(params.updated({"defects.density_amplitude": d}),
                                          basis=ideal.basis)
        red = phase_reduction(ideal.flow, model.flow, steady)
        spectrum = np.abs(np.fft.rfft(red.drift)) / len(red.drift)
        assert spectrum[1] > 1e3 * max(spectrum[0], np.max(spectrum[2:]))   # pure sin 2 theta
        amps.append(2 * spectrum[1])
        if d == 3e-7:
            f0 = amps[0]
            assert red.lock_in_rate == pytest.approx(f0 / abs(ideal.coefficients.eta), rel=1e-3)
            for rate in (10.0, 20.0, 40.0):
                predicted = red.mean_rate(rate)
                eta_rate = ideal.coefficients.eta * rate
                adler = math.copysign(math.sqrt(eta_rate ** 2 - f0 ** 2), eta_rate)
                assert predicted == pytest.approx(adler, rel=1e-3)
                measured, _ = mean_rate(params.updated({"defects.density_amplitude": d}), rate,
                                        8.0, 2.0)
                assert measured == pytest.approx(predicted, rel=2e-3), rate
            assert red.mean_rate(0.9 * red.lock_in_rate) == 0.0
            locked, _ = mean_rate(params.updated({"defects.density_amplitude": d}),
                                  0.8 * red.lock_in_rate, 6.0, 2.0)
            assert abs(locked) < 1e-3
    assert amps[1] / amps[0] == pytest.approx(2.0, rel=1e-3)      # linear in the defect


def test_batch_readout_equals_the_node_core_readout():
    """simulate() (vectorised readout) and GyroCore (the node's streaming readout) give the
    same estimates for the same profile: one model, one readout formula."""
    from mrig_sim.sensor.core import GyroCore

    params = ParameterSet({**PHYSICS_NOISE_OFF, "defects.density_amplitude": 2e-7, "publish_rate": 200.0})
    res = simulate(params, parse_profile("steps:0@0,3@0.2,-2@0.6"), 1.0, 200.0)
    core = GyroCore(params)
    prof = parse_profile("steps:0@0,3@0.2,-2@0.6")
    angles, rates = [], []
    for k in range(1, len(res.time)):
        t0, t1 = res.time[k - 1], res.time[k]
        core.advance(t1 - t0, prof.rate(t0))
        s = core.sample()
        angles.append(s.reading.estimated_angle)
        rates.append(s.reading.estimated_rate)
    assert np.allclose(angles, res.estimated_angle[1:], rtol=0, atol=1e-12)
    assert np.allclose(rates, res.estimated_rate[1:], rtol=0, atol=1e-9)


@pytest.mark.parametrize("model,ac_voltage", [("quartic", 8.0), ("quartic", 6.0),
                                              ("exact", 30.0), ("exact", 12.0)])
def test_contact_status_and_amplitude_do_not_depend_on_the_pattern_angle(model, ac_voltage):
    # issue 8 item 7: the rim maximum is the major semi-axis r, whatever the orientation.
    # quartic: dW = 8 V overshoots to the gap (contact at every angle), 6 V stays inside;
    # exact: pull-in at 30 V, 12 V stays inside (r = 0.82).  The ideal disk is rotation
    # invariant, so the runs differ only by round-off of a rotated state (~1e-15 per step,
    # amplified by the build-up): the amplitude maximum agrees to 1e-8.
    angles = (0.0, 0.2618, float(np.random.default_rng(8).uniform(-math.pi, math.pi)))
    runs = [simulate(ParameterSet({**PHYSICS_NOISE_OFF, "excitation.ac_voltage": ac_voltage,
                                   "electrostatics.model": model,
                                   "initial.pattern_angle": ang}),
                     parse_profile("constant:0"), 0.3, 1000.0) for ang in angles]
    statuses = {r.status for r in runs}
    assert len(statuses) == 1
    contact = ac_voltage in (8.0, 30.0)
    assert statuses == ({"contact"} if contact else {"ok"})
    amax = [r.summary["amplitude_max"] for r in runs]
    # at pull-in (exact force ~ (1 - r^2)^(-3/2)) the overshoot of the first state beyond
    # the gap amplifies round-off: there the maxima agree to 1e-2 (measured 1.5e-3)
    assert max(amax) - min(amax) < (1e-2 if model == "exact" and contact else 1e-8)
    if contact:
        assert min(amax) >= 1.0
        assert len({len(r.time) for r in runs}) == 1         # contact at the same sample
