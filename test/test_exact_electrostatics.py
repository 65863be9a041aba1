"""Exact electrostatics and the exact meander (issue 8 items 2 and 3).

Independent checks: the closed-form force against direct quadrature of the co-energy over the
rim; the exact meander harmonics against a numerical Fourier analysis of the square wave; the
averaged slow flow with the exact force against the fast modal ODE with the same force on a
scaled problem (first-order averaging: O(epsilon)); the quartic model reproduces the numbers
of the paper's truncation.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from test_dynamics_averaging import compare, scaled

from mrig_sim.dynamics.exact_electrostatics import gap_gradient
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import (
    exact_meander_harmonics,
    meander_voltage_harmonics,
    modal_coefficients,
)


@pytest.mark.parametrize("c,s,g,phig", [(0.3, -0.25, 0.0, 0.0), (0.6, 0.5, 0.0, 0.0),
                                        (0.3, -0.25, 1e-3, 0.7), (-0.5, 0.4, 2e-3, -2.0)])
def test_exact_force_is_the_co_energy_gradient(c, s, g, phig):
    # grad Phi = (1/2pi) int (cos n phi, sin n phi) / (D - x)^2 dphi, by a 4096-point
    # trapezoidal sum (spectrally accurate: the integrand is analytic and periodic); the closed
    # form is exact for g = 0 and first order in g: the difference is O(g^2), its
    # coefficient growing towards the gap (~R^-5): below 20 g^2 |grad Phi| for s <= 0.65
    n = 3
    phi = np.linspace(0.0, 2 * np.pi, 4096, endpoint=False)
    gap = 1 + g * np.cos(2 * n * phi + phig)
    x = c * np.cos(n * phi) + s * np.sin(n * phi)
    direct = (np.mean(np.cos(n * phi) / (gap - x) ** 2), np.mean(np.sin(n * phi) / (gap - x) ** 2))
    closed = gap_gradient(c, s, g * math.cos(phig), g * math.sin(phig))
    tol = 1e-12 if g == 0 else 20 * g * g * max(abs(v) for v in direct)
    assert closed == pytest.approx(direct, abs=tol)
    if g:   # and the gap term itself is resolved (not only the ideal part)
        ideal = gap_gradient(c, s, 0.0, 0.0)
        assert max(abs(direct[0] - ideal[0]), abs(direct[1] - ideal[1])) > 20 * tol


def test_exact_meander_harmonics():
    w, dw = 10.0, 4.0
    t = np.linspace(0.0, 1.0, 2 ** 16, endpoint=False)          # one period of Lambda
    volt = w + dw * (t < 0.5)                                   # M = 1 on the first half
    v2 = volt ** 2
    (p0, p1, p2), higher = exact_meander_harmonics(w, dw)
    assert p0 == pytest.approx(np.mean(v2), rel=1e-12)
    for k, pk in zip((1, 3, 5, 7), (p1, *higher), strict=True):
        assert pk == pytest.approx(2 * np.mean(v2 * np.sin(2 * np.pi * k * t)), rel=1e-6)
    assert p2 == 0.0 and abs(2 * np.mean(v2 * np.cos(4 * np.pi * t))) < 1e-9
    # against the paper's first-harmonic expansion: P1 equal, P0 and P2 differ
    q0, q1, q2 = meander_voltage_harmonics(w, dw)
    assert q1 == pytest.approx(p1, rel=1e-14)
    assert p0 - q0 == pytest.approx(dw * dw * (0.25 - 2 / math.pi ** 2), rel=1e-12)
    assert q2 == pytest.approx(-2 * dw * dw / math.pi ** 2)


def test_quartic_reproduces_the_paper_model_and_exact_differs():
    quartic = GyroModel.from_parameters(ParameterSet({"electrostatics.model": "quartic"}))
    exact = GyroModel.from_parameters(ParameterSet())
    assert exact.coefficients.electrostatics_model == "exact"      # the default
    r_q = quartic.precession_prediction.cycle_amplitude
    r_e = exact.precession_prediction.cycle_amplitude
    assert r_q == pytest.approx(0.5097, abs=5e-5)
    assert r_e == pytest.approx(0.4493, abs=5e-5)
    assert quartic.coefficients.voltage_squared == pytest.approx((147.2423, 61.1155, -3.2423),
                                                                 abs=1e-4)


def test_exact_averaged_flow_against_the_full_ode(table1_basis):
    # free oscillation on an elliptic orbit (r = 0.55, q = 0.15) under a static voltage with
    # e P0 = 2e-3 (epsilon): the nonlinear electrostatic force precesses the orbit.  The
    # averaged exact flow follows the full ODE with the exact force within O(epsilon) while
    # the quartic flow, run against the same full ODE, is off by the truncation (the
    # beyond-quartic force is ~30 % of the cubic one at this amplitude).
    base = modal_coefficients(table1_basis, 1e4, Excitation(10.0, 0.0), Defects())
    scale = 2e-3 / (base.electrostatic * base.voltage_squared[0])
    coeffs = scaled(table1_basis, damping=1e-4, electro_scale=scale, dc=10.0,
                    quartic_scale=0.0)
    assert coeffs.electrostatics_model == "exact"
    x0 = np.array([0.55, 0.0, 0.0, 0.15])        # A = (a+n)/2 = 0.35, B = (a-n)/2 = 0.2
    avg, full, _ = compare(coeffs, x0, 0.0, 3000.0)
    turned = abs(full["theta"][-1] - full["theta"][0])
    assert turned > 0.2                          # 0.24 rad
    eps = 2e-3
    assert np.max(np.abs(full["r"] - avg["r"])) < 3 * eps * 0.55
    assert np.max(np.abs(full["q"] - avg["q"])) < 3 * eps * 0.55
    err_exact = np.max(np.abs(full["theta"] - avg["theta"]))
    assert err_exact < 3 * eps * turned
    from dataclasses import replace

    avg_q, _, _ = compare(replace(coeffs, electrostatics_model="quartic"), x0, 0.0, 3000.0,
                          samples=41)
    err_quartic = np.max(np.abs(full["theta"] - avg_q["theta"]))
    assert err_quartic > 10 * err_exact


def test_unknown_electrostatics_model_is_rejected():
    out = subprocess.run([sys.executable, "-m", "mrig_sim.cli.main", "coefficients", "--set",
                          "electrostatics.model=cubic"], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "electrostatics.model" in lines[0]


@pytest.mark.parametrize("setting,name", [
    ("defects.damping_mismatch=-0.1", "defects.damping_mismatch"),
    ("defects.damping_mismatch=nan", "defects.damping_mismatch"),
    ("defects.gap_amplitude=-1e-3", "defects.gap_amplitude"),
    ("defects.gap_amplitude=nan", "defects.gap_amplitude"),
    ("defects.density_amplitude=-1e-7", "defects.density_amplitude"),
    ("defects.gap_angle=inf", "defects.gap_angle"),
])
def test_bad_defect_values_exit_2_naming_the_parameter(setting, name, capsys):
    from mrig_sim.cli.main import main

    assert main(["simulate", "--rate-profile", "constant:1", "--duration", "0.01", "--set",
                 setting]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name in err[0] and err[0].startswith("mrig-sim: error:")
