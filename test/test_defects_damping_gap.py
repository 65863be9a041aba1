"""Damping mismatch and gap non-uniformity (issue 8 items 4 and 5).

Independent checks: the closed forms of the damping matrix and of the gap-weighted
electrostatic integrals, Lynch's whole-angle result for the damping drift
(F = (1/2) Delta(1/tau), 1/tau = omega/(2Q)), and direct integration of the fast modal ODE on a
scaled problem (small parameters ~1e-3, as in test_dynamics_averaging.py: first-order averaging
errors are O(epsilon)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrig_sim.dynamics.analytic import instantaneous_precession_rate
from mrig_sim.dynamics.orbital import state_for_standing_wave
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import (
    damping_matrix,
    electrostatic_forms,
    modal_coefficients,
)

from test_dynamics_averaging import compare, scaled


def test_damping_matrix_axes():
    q, delta, phid = 1000.0, 0.2, 0.13
    d = damping_matrix(q, delta, phid, 3)
    lam, vec = np.linalg.eigh(d)
    assert lam == pytest.approx([(1 - delta / 2) / q, (1 + delta / 2) / q], rel=1e-12)
    strong = vec[:, 1] * np.sign(vec[0, 1])
    assert strong == pytest.approx([math.cos(3 * phid), math.sin(3 * phid)], abs=1e-12)


def test_gap_forms_closed_form():
    # D = 1 + g cos(beta), beta = 2 n phi + phi_g:  <D^-3> = (1 + g^2/2)/(1-g^2)^(5/2),
    # <D^-3 cos beta> = -(3g/2)/(1-g^2)^(5/2) (standard integrals); E2 = <D^-3>(I) +
    # <D^-3 cos beta> R(-phi_g) since 2cos^2(n phi) = 1 + cos(2 n phi).
    g, phig = 0.3, 0.7
    e2, pe = electrostatic_forms(3, g, phig)
    m0 = (1 + g * g / 2) / (1 - g * g) ** 2.5
    m1 = -1.5 * g / (1 - g * g) ** 2.5
    rot = np.array([[math.cos(phig), -math.sin(phig)], [-math.sin(phig), -math.cos(phig)]])
    assert e2 == pytest.approx(m0 * np.eye(2) + m1 * rot, abs=1e-12)
    e2u, peu = electrostatic_forms(3)
    assert e2u == pytest.approx(np.eye(2), abs=1e-14)
    assert peu == pytest.approx([3 / 8, 0, 3 / 4, 0, 3 / 8], abs=1e-14)
    # the rotation average of P_e: (1/2pi) int x^4 <D^-5 ...>: isotropic part uses <D^-5>
    m5 = float(np.mean((1 + g * np.cos(np.linspace(0, 2 * np.pi, 4096, endpoint=False)))
                       ** -5))
    assert 1.5 * (pe[0] + pe[4]) + 0.5 * pe[2] == pytest.approx(1.5 * m5, rel=1e-10)


def test_gap_splits_the_pair_electrostatically(table1_basis):
    # first order in g: the static stiffness K - e P0 E2 splits by e P0 * 3 g / (1-g^2)^(5/2)
    g = 1e-3
    c = modal_coefficients(table1_basis, 68230.0, Excitation(10.0, 4.0), Defects(
        gap_amplitude=g, gap_angle=0.4), electrostatics_model="quartic")   # E2 exact in g
    lam = np.linalg.eigvalsh(c.static_stiffness_matrix)
    assert lam[1] - lam[0] == pytest.approx(c.electrostatic * c.voltage_squared[0] * 3 * g
                                            / (1 - g * g) ** 2.5, rel=1e-9)
    lo, hi = c.linear_frequencies(include_electrostatic=True)
    assert (hi - lo) == pytest.approx(0.5 * c.omega * (lam[1] - lam[0]), rel=1e-3)


def test_damping_drift_is_lynchs(table1_basis):
    # averaged flow, free standing wave: d theta/dt = F sin 2 (theta - n phi_d) with
    # F = (1/2) Delta(1/tau) = omega delta / (4 Q) (Lynch), to round-off.
    q, delta, phid = 68230.0, 1e-2, 0.1
    c = modal_coefficients(table1_basis, q, Excitation(0.0, 0.0, 0.0, "fixed"),
                           Defects(damping_mismatch=delta, damping_angle=phid))
    flow = SlowFlow.from_system(ModalSystem.from_coefficients(c))
    f_lynch = 0.5 * (c.omega * delta / (2 * q))
    for th in (0.05, 0.2, 0.5, 0.9):
        x = state_for_standing_wave(0.3, th, 3)
        expected = f_lynch * math.sin(2 * 3 * (th - phid))
        assert instantaneous_precession_rate(flow, x, 0.0) == pytest.approx(
            expected, rel=1e-9, abs=1e-12 * f_lynch)


def test_damping_mismatch_full_ode(table1_basis):
    # scaled: 1/Q = 1e-3, delta = 0.5 -> F = delta/(4Q) = 1.25e-4 per tau: over 4000 tau the
    # pattern turns by ~0.3 rad towards the weakly damped axis.  Averaging error O(1/Q).
    coeffs = scaled(table1_basis, damping=1e-3, quartic_scale=0.0,
                    defects=Defects(damping_mismatch=0.5, damping_angle=0.1))
    x0 = state_for_standing_wave(0.2, 0.25, 3)
    avg, full, _ = compare(coeffs, x0, 0.0, 4000.0)
    assert abs(avg["theta"][-1] - avg["theta"][0]) > 0.2          # it really turned
    eps = 1e-3
    assert np.max(np.abs(full["r"] - avg["r"])) < 3 * eps * 0.2
    assert np.max(np.abs(full["theta"] - avg["theta"])) < 1e-3         # measured 6e-5


def test_gap_defect_full_ode(table1_basis):
    # static voltage W = 10 V with e scaled so that e P0 = 2e-3, g = 0.2 at phi_g = 0.5:
    # the electrostatic split (~1.2e-3) makes an off-axis standing wave breathe into
    # quadrature; the cubic electrostatic term (anisotropic with g) acts at r = 0.2.
    base = modal_coefficients(table1_basis, 1e3, Excitation(10.0, 0.0), Defects())
    scale = 2e-3 / (base.electrostatic * base.voltage_squared[0])
    coeffs = scaled(table1_basis, damping=5e-4, electro_scale=scale, dc=10.0,
                    defects=Defects(gap_amplitude=0.2, gap_angle=0.5))
    x0 = state_for_standing_wave(0.2, 0.05, 3)
    avg, full, _ = compare(coeffs, x0, 0.0, 3000.0)
    assert np.max(np.abs(avg["q"])) > 1e-2
    eps = 2e-3
    assert np.max(np.abs(full["r"] - avg["r"])) < 3 * eps * 0.2
    assert np.max(np.abs(full["q"] - avg["q"])) < 3 * eps * 0.2
    assert np.max(np.abs(full["theta"] - avg["theta"])) < 5e-3


def test_coefficients_json_frequency_split_counts_the_gap(capsys):
    # a pure gap defect: no mechanical split, an electrostatic one of (1/2) omega e P0 3 g
    # (first order; both models agree to O(g)), reported by coefficients --json
    import json

    from mrig_sim.cli.main import main

    g = 1e-4
    assert main(["coefficients", "--json", "--set", f"defects.gap_amplitude={g}"]) == 0
    s = json.loads(capsys.readouterr().out)
    e, p0 = s["coefficients"]["electrostatic_per_volt2"], s["voltage_squared_V2"]["P0"]
    expected = 0.5 * s["omega_rad_s"] * e * p0 * 3 * g / (2 * math.pi)
    assert s["mechanical_frequency_split_hz"] == pytest.approx(0.0, abs=1e-6)
    assert s["frequency_split_hz"] == pytest.approx(expected, rel=2e-3)
    assert main(["coefficients", "--json", "--set", "defects.density_amplitude=3e-7"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["frequency_split_hz"] == pytest.approx(d["mechanical_frequency_split_hz"],
                                                    rel=1e-3)
