"""The averaged slow flow against direct integration of the fast modal ODE (eq. 2.19).

The real disk has omega/Q ~ 1e-5 and e V^2 ~ 1e-4 relative to omega: a direct integration over
a slow time scale would take ~1e5 fast periods.  So the tests scale the small parameters of
the Table 1 reduction up to ~1e-3 (Q ~ 1e3, electrostatic and geometric terms, base rate),
keeping the structure of every term, and compare over a few thousand fast periods.  First-order
averaging has an O(epsilon) error: with epsilon ~ 1e-3 .. 5e-3 the tolerances below are a few
epsilon relative on amplitudes and a few epsilon x (elapsed slow phase) on the pattern angle.
The full solution is demodulated exactly (a = C cos psi - C'/nu sin psi, ...), so it carries the
O(epsilon) ripple of the fast terms as well.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mrig_sim.dynamics.orbital import orbital_elements_array, state_for_standing_wave
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import modal_coefficients, tongue_center_detuning


def scaled(basis, *, damping=1e-3, electro_scale=1.0, quartic_scale=1.0, defects=Defects(),
           dc=0.0, ac=0.0, tongue=True):
    coeffs = modal_coefficients(basis, 1.0 / damping, Excitation(dc, ac, 0.0, "fixed"), defects)
    coeffs = replace(coeffs, electrostatic=coeffs.electrostatic * electro_scale,
                     quartic=coeffs.quartic * quartic_scale)
    if tongue:
        coeffs = replace(coeffs, detuning=tongue_center_detuning(
            coeffs.mass, coeffs.stiffness, coeffs.static_softening))
    return coeffs


def compare(coeffs, x0, rate_hat, tau_end, samples=41):
    """(averaged elements, full elements) at common times tau."""
    system = ModalSystem.from_coefficients(coeffs)
    flow = SlowFlow.from_system(system)
    w, nu = system.omega, system.nu
    taus = np.linspace(0.0, tau_end, samples)
    avg = solve_ivp(lambda t, x: flow.rhs(x, rate_hat * w) / w, (0.0, tau_end), x0,
                    t_eval=taus, rtol=1e-11, atol=1e-14, method="DOP853")
    y0 = [x0[0], x0[2], nu * x0[1], nu * x0[3]]
    full = solve_ivp(lambda t, y: system.full_rhs(t, y, rate_hat), (0.0, tau_end), y0,
                     t_eval=taus, rtol=1e-10, atol=1e-12, method="DOP853")
    psi = nu * taus
    c, s = np.cos(psi), np.sin(psi)
    yc, ys, dyc, dys = full.y
    xf = np.stack([yc * c - dyc / nu * s, yc * s + dyc / nu * c,
                   ys * c - dys / nu * s, ys * s + dys / nu * c], axis=1)
    return orbital_elements_array(avg.y.T), orbital_elements_array(xf), system


def test_free_decay_on_fixed_base(table1_basis):
    coeffs = scaled(table1_basis, damping=2e-3, quartic_scale=0.0)
    x0 = state_for_standing_wave(0.2, 0.1, 3)
    avg, full, _ = compare(coeffs, x0, 0.0, 2000.0)
    # closed form of the averaged flow: r = r0 exp(-tau / (2 Q))
    assert np.allclose(avg["r"], 0.2 * np.exp(-np.linspace(0, 2000, 41) * 1e-3), rtol=1e-9)
    assert np.max(np.abs(full["r"] / avg["r"] - 1.0)) < 3e-3          # O(1/Q)
    assert np.max(np.abs(full["theta"] - avg["theta"])) < 1e-3
    assert np.max(np.abs(full["theta"] - 0.3)) < 1e-3                  # no precession


def test_parametric_build_up_to_steady_amplitude(table1_basis):
    # Q = 2000, W = 10 V, dW = 4 V with e scaled so that e P1 = 4e-3 (2x2/Q threshold x4)
    base = modal_coefficients(table1_basis, 2000.0, Excitation(10.0, 4.0), Defects())
    scale = 4e-3 / (base.electrostatic * base.voltage_squared[1])
    coeffs = scaled(table1_basis, damping=5e-4, electro_scale=scale, dc=10.0, ac=4.0)
    x0 = state_for_standing_wave(0.02, 0.0, 3, phase=-math.pi / 2)
    avg, full, _ = compare(coeffs, x0, 0.0, 9000.0, samples=31)
    assert avg["r"][-1] > 10 * avg["r"][0]           # it really built up (and rings down
    #                                                  towards the steady branch, see test_analytic)
    eps = 4e-3
    assert np.max(np.abs(full["r"] - avg["r"])) < 3 * eps * np.max(avg["r"])
    assert abs(full["r"][-1] / avg["r"][-1] - 1.0) < 3 * eps


def test_precession_on_rotating_base(table1_basis):
    coeffs = scaled(table1_basis, damping=1e-4, quartic_scale=0.0)
    rate_hat = 2e-3
    x0 = state_for_standing_wave(0.2, 0.0, 3)
    tau_end = 3000.0
    avg, full, system = compare(coeffs, x0, rate_hat, tau_end)
    expected = system.eta * rate_hat * np.linspace(0, tau_end, 41)
    assert np.max(np.abs(avg["theta"] - expected)) < 1e-9
    # precession rate from the full ODE: slope of theta, relative error O(epsilon)
    slope = np.polyfit(np.linspace(0, tau_end, 41), full["theta"], 1)[0]
    assert abs(slope / (system.eta * rate_hat) - 1.0) < 2e-3


@pytest.mark.parametrize("defects", [Defects(density_amplitude=2e-3, density_angle=0.4),
                                     Defects(stiffness_amplitude=2e-3, stiffness_angle=-1.0)])
def test_defective_disk(table1_basis, defects):
    coeffs = scaled(table1_basis, damping=5e-4, quartic_scale=100.0, defects=defects)
    x0 = state_for_standing_wave(0.2, 0.05, 3)
    avg, full, _ = compare(coeffs, x0, 1e-3, 3000.0)
    # the defects make a standing wave off the principal axes breathe into quadrature
    assert np.max(np.abs(avg["q"])) > 3e-3
    eps = 2e-3
    assert np.max(np.abs(full["r"] - avg["r"])) < 3 * eps * 0.2
    assert np.max(np.abs(full["q"] - avg["q"])) < 3 * eps * 0.2
    assert np.max(np.abs(full["theta"] - avg["theta"])) < 5e-3


def test_pumped_defective_disk_on_rotating_base(table1_basis):
    # issue 8 item 9: pump + defects (density, damping mismatch, gap) + rotation, from the
    # pumped limit cycle.  Q = 2000, e P1 = 4e-3 (epsilon ~ 4e-3); the defects drift the
    # pattern at F ~ 1e-3 per tau, the base rate is ~2x lock-in: over 4000 tau the pattern
    # turns by ~8 rad, unevenly (Adler).  Averaged and full ODE agree on the pattern angle to
    # a few epsilon of the turned angle and on the mean rate over whole half-turns to O(eps).
    from mrig_sim.dynamics.orbital import whole_turn_mean_rate
    from mrig_sim.dynamics.precession import (
        ideal_coefficients,
        predict_precession,
        pumped_standing_wave,
    )

    base = modal_coefficients(table1_basis, 2000.0, Excitation(10.0, 4.0), Defects())
    scale = 4e-3 / (base.electrostatic * base.voltage_squared[1])
    defects = Defects(density_amplitude=2e-3, density_angle=0.4, damping_mismatch=0.3,
                      damping_angle=0.2, gap_amplitude=5e-3, gap_angle=-1.0)
    coeffs = scaled(table1_basis, damping=5e-4, electro_scale=scale, dc=10.0, ac=4.0,
                    defects=defects)
    pred = predict_precession(table1_basis, coeffs)
    ideal = SlowFlow.from_system(ModalSystem.from_coefficients(
        ideal_coefficients(table1_basis, coeffs)))
    x0 = pumped_standing_wave(ideal)
    rate_hat = 2.0 * pred.lock_in_rate / coeffs.omega
    tau_end = 4000.0
    avg, full, _ = compare(coeffs, x0, rate_hat, tau_end, samples=201)
    taus = np.linspace(0.0, tau_end, 201)
    turned = abs(full["theta"][-1] - full["theta"][0])
    assert turned > 5.0
    eps = 4e-3
    assert np.max(np.abs(full["theta"] - avg["theta"])) < eps * turned
    assert np.max(np.abs(full["r"] - avg["r"])) < 3 * eps * pred.cycle_amplitude
    m_full, k_full = whole_turn_mean_rate(taus[50:], full["theta"][50:])
    m_avg, k_avg = whole_turn_mean_rate(taus[50:], avg["theta"][50:])
    assert k_full == k_avg >= 1
    assert m_full == pytest.approx(m_avg, rel=eps)
