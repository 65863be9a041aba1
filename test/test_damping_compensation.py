"""Damping compensation under whole-angle control (issue 9 item 5; docs/model.md 17.8).

Expected values are predicted from the parameters: Lynch's damping drift F = omega delta /
(4 Q) and the true anisotropy (delta, n phi_d); the compensated loop must identify them from
its own pump command and cancel the drift.  The averaged compensation force is checked
against the full fast ODE on the scaled problem of test_control.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mrig_sim.dynamics import control as ctl
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import orbital_elements, orbital_elements_array
from mrig_sim.dynamics.precession import pumped_standing_wave
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.resonator.parameters import Defects

from test_control import scaled_coefficients

ANGLE = 0.2                       # physical damping axis phi_d [rad]; modal axis 3 phi_d


def compensated_run(delta: float, rate: float, converge: float, window: float,
                    compensate: bool = True):
    """1 ms steps at a constant rate from r = 0.4; returns (model, delta_hat and axis after
    ``converge`` s and at the end, drift theta' - eta Omega over the last ``window`` s, F)."""
    model = GyroModel.from_parameters(ParameterSet({
        "initial.amplitude": 0.4, "control.mode": "whole_angle",
        "defects.damping_mismatch": delta, "defects.damping_angle": ANGLE,
        "control.damping_compensation": compensate}))
    law = model.control
    st = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    st.set_control(law)
    for _ in range(round(converge * 1e3)):
        st.step(1e-3, rate)
    early = law.identified_damping(st.loop_state)
    drift = []
    for _ in range(round(window * 1e3)):
        st.step(1e-3, rate)
        drift.append(st.precession_rate(rate) - model.coefficients.eta * rate)
    assert st.status == "ok" and not law.saturated(st.loop_state)
    c = model.coefficients
    lynch = c.omega * delta * float(np.mean(c.damping)) / 4.0
    return model, early, law.identified_damping(st.loop_state), np.array(drift), lynch


@pytest.mark.parametrize("delta, rate, converge", [(1e-2, 5.0, 5.0), (1e-2, -5.0, 5.0),
                                                   (1e-4, 5.0, 9.0)])
def test_compensation_cancels_lynchs_drift(delta, rate, converge):
    # uncompensated the drift is Lynch's F sin 2(theta - 3 phi_d) (test_control); here the
    # loop identifies delta and the axis from u_A(theta) (LMS, gamma = 1/s) and cancels it.
    # Identification: within 1 % of delta 5 s after power-on for 1e-2 (measured 0.9989), 9 s
    # for 1e-4 (0.9991; 0.954 at 5 s: the start-up transient of u_A that passes the
    # identification gate |r_f - r_set| < 1e-3 r_set is no longer small against the 2-theta
    # signal G_d delta / 2 = 7.4e-6 and takes longer to forget).  The residual is the
    # identification's lag (the pump command follows the damping along the turning pattern
    # ~1.7 ms late: axis bias 0.0047 rad at |eta Omega| = 2.7 rad/s, a cos 2(theta - 3 phi_d)
    # residual 2 x 0.0047 F) plus a 4-theta harmonic of 0.002 F (second order in delta);
    # for 1e-4 a constant 0.0034 F is the eta_eff - eta scale-factor term (3.4e-5 rad/s).
    # Measured max |drift| (12 s runs) 0.0103 F (5 rad/s), 0.0102 F (-5), 0.0131 F (1e-4);
    # in these runs (3 s after 5 s / 9 s of identification) 0.0192 F, 0.0161 F, 0.0131 F:
    # asserted F / 40
    model, early, final, drift, lynch = compensated_run(delta, rate, converge, 3.0)
    assert early[0] == pytest.approx(delta, rel=1e-2)
    assert final[0] == pytest.approx(delta, rel=2e-3)
    # axis: lag bias ~ +-0.0047 rad (sign of the rotation), asserted 0.01 rad
    assert abs(final[1] - (3.0 * ANGLE) % math.pi) < 1e-2
    assert np.max(np.abs(drift)) < lynch / 40.0


def test_without_compensation_the_drift_is_lynchs():
    # the same run with compensation off: the drift amplitude is Lynch's F (within 1 %,
    # the quadrature loop's lag), so the factor above is against the uncompensated loop
    _, _, final, drift, lynch = compensated_run(1e-2, 5.0, 0.5, 3.0, compensate=False)
    assert math.isnan(final[0])
    assert np.max(np.abs(drift)) == pytest.approx(lynch, rel=1e-2)


def test_compensation_force_matches_full_ode(table1_basis):
    # the averaged pumped 2n-harmonic coupling against the full fast ODE on the scaled
    # problem (Q = 2000, e P1 = 4e-3): damping mismatch 0.25 with its modal axis at 45 deg to
    # the pattern (Lynch's rate delta/(4Q) = 3.1e-5 per tau there, the largest), both loops
    # working at the operating point, the identification preloaded with the true
    # anisotropy (gamma = 0) so that the compensation acts from the start (u_D = -0.196,
    # inside its limit 0.225).  First-order averaging: errors O(eps), eps = e P1 = 4e-3
    delta, phi_d = 0.25, -math.pi / 12.0
    ideal = SlowFlow.from_system(ModalSystem.from_coefficients(scaled_coefficients(
        table1_basis)))
    system = ModalSystem.from_coefficients(scaled_coefficients(
        table1_basis, Defects(damping_mismatch=delta, damping_angle=phi_d)))
    flow = SlowFlow.from_system(system)
    levels = ctl.group_levels(10.0, 4.0, (0.0, 0.0, 0.0, 0.0))
    kw = dict(setpoint=0.85 * np.linalg.norm(pumped_standing_wave(ideal)),
              amplitude_gain=1.0, quadrature_gain=1.0, filter_rate=1.0)
    probe = ctl.make_law(system, ideal, levels, 1.0, **kw)
    lam = abs(probe.quadrature_rate)
    kw.update(amplitude_gain=0.3 * lam, quadrature_gain=0.5 * lam, filter_rate=2.0 * lam)
    law = ctl.make_law(system, ideal, levels, 1.0, damping_compensation=True,
                       identification_rate=0.0, **kw)
    off = ctl.make_law(system, ideal, levels, 1.0, **kw)
    x0 = law.operating_point.copy()
    c0 = law.initial_loop_state(x0)
    c0[5:] = law.compensation[5] * 0.5 * delta * np.array([math.cos(6 * phi_d),
                                                            math.sin(6 * phi_d)])
    w, nu = system.omega, system.nu
    taus = np.linspace(0.0, 1500.0, 11)

    def averaged(lw):
        def rhs(_, z):
            d = np.array(ctl.control_rhs(*z, lw.packed))
            d[:4] += flow.rhs(z[:4], 0.0)
            return d / w
        sol = solve_ivp(rhs, (0.0, taus[-1]), np.concatenate([x0, c0]), t_eval=taus,
                        rtol=1e-11, atol=1e-14, method="DOP853")
        return orbital_elements_array(sol.y[:4].T), sol.y

    (ea, ya), (e_off, _) = averaged(law), averaged(off)
    assert abs(law.compensation_command(ya[:4, -1], ya[4:, -1])) > 0.19     # acting
    # uncompensated: Lynch's closed form tan(theta - 3 phi_d) = exp(2 F tau), F = delta/(4Q)
    lynch = 3.0 * phi_d + np.arctan(np.exp(2.0 * delta / (4.0 * 2000.0) * taus))
    theta0 = orbital_elements(x0).wrapped_angle
    assert theta0 == pytest.approx(0.0, abs=1e-12)
    turn_off = float(np.max(np.abs(e_off["theta"] - theta0)))
    assert np.max(np.abs(e_off["theta"] - lynch)) < 1e-2 * turn_off      # 0.047 rad turn
    # compensated, averaged: the pattern stays (first order: measured 2e-7 rad)
    assert np.max(np.abs(ea["theta"] - theta0)) < 1e-4 * turn_off
    y0 = np.concatenate([[x0[0], x0[2], nu * x0[1], nu * x0[3]], c0])
    full = solve_ivp(lambda t, y: ctl.full_controlled_rhs(system, law, t, y, 0.0),
                     (0.0, taus[-1]), y0, t_eval=taus, rtol=1e-10, atol=1e-12,
                     method="DOP853")
    psi = nu * taus
    c, s = np.cos(psi), np.sin(psi)
    yc, ys, dyc, dys = full.y[:4]
    ef = orbital_elements_array(np.stack([yc * c - dyc / nu * s, yc * s + dyc / nu * c,
                                          ys * c - dys / nu * s, ys * s + dys / nu * c], 1))
    # the full fast ODE with the same compensation force: the pattern stays too (measured
    # 9.6e-5 rad, 1/490 of the free turn; the O(eps) averaging error of test_control bounds
    # it by 5e-3 rad on a turning pattern) -- asserted 1/100 of the free turn
    assert np.max(np.abs(ef["theta"] - theta0)) < 1e-2 * turn_off
    eps, r0 = 4e-3, float(np.linalg.norm(x0))
    assert np.max(np.abs(ea["r"] - ef["r"])) < 3 * eps * r0
    assert np.max(np.abs(ea["q"] - ef["q"])) < 3 * eps * r0


def test_bad_values_name_the_parameter():
    with pytest.raises(ParameterError, match=r"control\.identification_rate"):
        ParameterSet({"control.identification_rate": -1.0})
    with pytest.raises(ParameterError, match=r"control\.damping_compensation"):
        ParameterSet({"control.damping_compensation": "maybe"})
    with pytest.raises(ParameterError, match=r"control\.damping_compensation"):
        GyroModel.from_parameters(ParameterSet({"control.damping_compensation": True}))


def _gap_drift_amplitude(compensate: bool) -> float:
    model = GyroModel.from_parameters(ParameterSet({
        "initial.amplitude": 0.4, "control.mode": "whole_angle", "defects.gap_amplitude": 3e-5,
        "defects.gap_angle": 0.4, "control.damping_compensation": compensate}))
    st = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    st.set_control(model.control)
    for _ in range(9000):
        st.step(1e-3, 5.0)
    drift = []
    for _ in range(3000):
        st.step(1e-3, 5.0)
        drift.append(st.precession_rate(5.0) - model.readout_eta * 5.0)
    return 0.5 * (max(drift) - min(drift))


@pytest.mark.xfail(strict=True, reason=(
    "open: the identification takes the gap harmonic's u_A(theta) ripple (docs/model.md 17.9) "
    "for damping anisotropy (delta_hat = 86 g, axis 1.37 rad) and its compensation turns the "
    "pattern: gap 3e-5 at 5 rad/s, measured drift amplitude 0.279 rad/s with compensation "
    "against 0.0096 without (29x worse); gap 1e-3 locks the pattern. Fails loudly (XPASS) "
    "once the identification separates the gap's part"))
def test_compensation_does_not_worsen_the_gap_drift():
    # no damping mismatch: the compensation has nothing to cancel and must not add drift
    # (10 % margin over the uncompensated run: the loops' lag; 12 s runs, 3 s window)
    assert _gap_drift_amplitude(True) <= 1.1 * _gap_drift_amplitude(False)
