"""Electrode groups and trim voltages (issue 9 item 1; docs/model.md section 3.8).

Independent checks: (i) the rim-harmonic decomposition and the closed-form co-energy
gradients against a direct phi-quadrature of the co-energy over the 24 electrodes (Gauss-
Legendre on each electrode's arc, where the integrand is smooth); (ii) the averaged flow with
trims against the full fast ODE on a scaled problem (as test_defects_damping_gap.py);
(iii) the parameter's validation in every input path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_dynamics_averaging import compare, scaled

from mrig_sim.dynamics.exact_electrostatics import channel_gradient, gap_gradient
from mrig_sim.dynamics.orbital import state_for_standing_wave
from mrig_sim.params import ParameterError, build_parameters
from mrig_sim.resonator.electrostatics import group_voltage_harmonics
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import modal_coefficients


def electrode_quadrature_gradient(q, group_v2, coverage, n=3, points=64):
    """(1/2pi) sum_j V_j^2/c int_arc_j (cos n phi, sin n phi)/(1 - x)^2 dphi (grad Phi)."""
    nodes, weights = np.polynomial.legendre.leggauss(points)
    half = coverage * math.pi / 24.0
    out = np.zeros(2)
    for j in range(24):
        phi = math.radians(15.0 * j) + half * nodes
        x = q[0] * np.cos(n * phi) + q[1] * np.sin(n * phi)
        w = weights * half / (1.0 - x) ** 2
        out += group_v2[j % 4] / coverage * np.array([np.sum(w * np.cos(n * phi)),
                                                      np.sum(w * np.sin(n * phi))])
    return out / (2.0 * math.pi)


def model_gradient(q, trims, coverage, dc=10.0):
    """Static (dW = 0) force per e of the model: mean V^2 grad Phi0 + sum_m v_m grad Phi_m."""
    volt2, _, channels = group_voltage_harmonics("exact", dc, 0.0, trims, 3, coverage)
    g = np.array(gap_gradient(q[0], q[1], 0.0, 0.0)) * volt2[0]
    for ch in channels:
        g += ch.voltage_squared[0] * np.array(channel_gradient(ch.order, ch.sine, q[0], q[1]))
    return g, channels


@pytest.mark.parametrize("coverage", [1.0, 0.8])
@pytest.mark.parametrize("amp", [0.05, 0.3, 0.5])
def test_rim_harmonics_match_the_electrode_quadrature(coverage, amp):
    trims = (1.3, -0.4, -2.1, 0.7)
    group_v2 = [(10.0 + t) ** 2 for t in trims]
    for angle in (0.0, 0.37, 1.9):
        q = amp * np.array([math.cos(angle), math.sin(angle)])
        model, channels = model_gradient(q, trims, coverage)
        # the uniform 24-harmonic (l = 4, equal weight on every group, zero at c = 1) is not
        # modelled (docs/model.md 3.3.1); add it here to show it is the only difference
        a4 = 2.0 * math.sin(math.pi * coverage) / (4.0 * math.pi * coverage)
        model = model + a4 * sum(group_v2) * np.array(channel_gradient(8, False, *q))
        direct = electrode_quadrature_gradient(q, group_v2, coverage)
        # dropped: k >= 10 harmonics (~k (s/(1+R))^(k-1) / 2^k: 1e-15 at s = 0.05, 1e-8 at
        # 0.3, 1e-6 at 0.5)
        tol = {0.05: 1e-12, 0.3: 1e-7, 0.5: 1e-5}[amp]
        assert np.max(np.abs(model - direct)) < tol * np.max(np.abs(direct)), (model, direct)
    assert sorted((c.order, c.sine) for c in channels) == [(2, False), (2, True), (4, False),
                                                          (6, False), (6, True)]


def test_equal_trims_are_a_dc_shift():
    volt2, higher, channels = group_voltage_harmonics("exact", 10.0, 4.0, (0.5,) * 4, 3, 1.0)
    ref, ref_higher, _ = group_voltage_harmonics("exact", 10.5, 4.0, (0.0,) * 4, 3, 1.0)
    assert channels == () and volt2 == ref and higher == ref_higher


def test_trim_split_closed_form(table1_basis):
    # linear split from the k = 2 channel: Delta(omega^2) = e sqrt(v_c^2 + v_s^2) with
    # v_c = w6 (V0^2 - V2^2), v_s = w6 (V1^2 - V3^2), w6 = (2/pi) sin(pi c/4)/c (static part)
    trims = (0.8, 0.0, -0.3, 0.25)
    c = modal_coefficients(table1_basis, 68230.0, Excitation(10.0, 4.0, trim_voltages=trims),
                           Defects())
    p0 = [(10 + t) ** 2 + (10 + t) * 4 + 8 for t in trims]      # exact meander P0 per group
    w6 = 2.0 / math.pi * math.sin(math.pi / 4.0)
    dlam = c.electrostatic * w6 * math.hypot(p0[0] - p0[2], p0[1] - p0[3])
    f1, f2 = c.linear_frequencies(include_electrostatic=True)
    lam = np.linalg.eigvalsh(c.static_stiffness_matrix)
    assert lam[1] - lam[0] == pytest.approx(dlam, rel=1e-12)
    assert (f2 - f1) == pytest.approx(c.omega * dlam / 2.0, rel=1e-4)    # sqrt linearised


@pytest.mark.parametrize("model", ["exact", "quartic"])
def test_trims_full_ode(table1_basis, model):
    # static W = 10 V, e scaled to e P0 = 2e-3; trims make a rim 2n harmonic of relative size
    # ~0.1 (split ~2e-4 per tau) plus the 4n and 6n harmonics; an off-axis standing wave at
    # r = 0.3 breathes into quadrature.  First-order averaging: errors O(eps) = a few 1e-3 r.
    trims = (2.0, -1.0, -1.5, 0.5)
    base = modal_coefficients(table1_basis, 1e3, Excitation(10.0, 0.0), Defects())
    scale = 2e-3 / (base.electrostatic * base.voltage_squared[0])
    coeffs = scaled(table1_basis, damping=5e-4, electro_scale=scale, dc=10.0)
    coeffs = coeffs.with_voltages(10.0, 0.0, trims)
    coeffs = coeffs if model == "exact" else type(coeffs)(**{
        **coeffs.__dict__, "electrostatics_model": "quartic"}).with_voltages(10.0, 0.0, trims)
    assert coeffs.electrode_channels
    x0 = state_for_standing_wave(0.3, 0.05, 3)
    avg, full, _ = compare(coeffs, x0, 0.0, 3000.0)
    assert np.max(np.abs(avg["q"])) > 1e-2          # the trims act
    eps = 2e-3
    assert np.max(np.abs(full["r"] - avg["r"])) < 3 * eps * 0.3
    assert np.max(np.abs(full["q"] - avg["q"])) < 3 * eps * 0.3
    assert np.max(np.abs(full["theta"] - avg["theta"])) < 5e-3


@pytest.mark.parametrize("text, fragment", [
    ("[0.0,1.0,2.0]", "expected 4 values, got 3"),
    ("[0.0,1.0,2.0,.nan]", "not finite"),
    ("[0.0,1.0,2.0,-11.0]", "outside [0, 200] V"),
    ("[0.0,1.0,2.0,191.0]", "outside [0, 200] V"),
    ("[0.0,1.0,2.0,x]", "not a number"),
    ("1.0", "expected a list of 4 floats"),
])
def test_bad_trims_are_rejected(text, fragment):
    with pytest.raises(ParameterError) as err:
        build_parameters(assignments=[f"excitation.trim_voltages={text}"])
    msg = str(err.value)
    assert msg.startswith("excitation.trim_voltages") and fragment in msg and "\n" not in msg


def test_trims_from_set_and_yaml(tmp_path):
    p = build_parameters(assignments=["excitation.trim_voltages=[0.0,1.2,0.0,-0.3]"])
    assert p["excitation.trim_voltages"] == (0.0, 1.2, 0.0, -0.3)
    cfg = tmp_path / "p.yaml"
    cfg.write_text("mrig_gyro:\n  ros__parameters:\n    excitation:\n"
                   "      trim_voltages: [0.5, 0, -1.0e-1, 2]\n")
    assert build_parameters(cfg)["excitation.trim_voltages"] == (0.5, 0.0, -0.1, 2.0)
    # the group voltage rule follows dc_voltage too
    with pytest.raises(ParameterError, match="excitation.trim_voltages"):
        build_parameters(cfg, ["excitation.dc_voltage=0.05"])


def test_cli_rejects_bad_trims(capsys):
    from mrig_sim.cli.main import main
    code = main(["coefficients", "--set", "excitation.trim_voltages=[1,2]"])
    assert code == 2
    err = capsys.readouterr().err
    assert "excitation.trim_voltages" in err and "expected 4 values" in err
