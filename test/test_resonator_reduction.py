"""The Ritz reduction (mrig_sim.resonator.reduction) against independent derivations.

* Rayleigh quotient and symmetry facts of the ideal disk.
* A sympy derivation of the phi-integrals of the Green-Lagrange strain energy and of the
  kinetic energy, written from the deformation map (test/independent/symbolic_energy.py),
  integrated over r with the solver's eigenfunctions.
* Defect splitting against the independent Rayleigh-Ritz solver with the phi-dependent
  density / modulus (test/independent/ritz_disk.py, harmonics n, 3n, 5n, both families).
* Electrostatics: meander harmonics and the zero crossing of A8.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from independent import symbolic_energy as se
from independent.ritz_disk import RitzDisk, ideal_lambda, omega_from_lam
from scipy.optimize import brentq

from mrig_sim.resonator.parameters import Defects, Excitation, Geometry, Material
from mrig_sim.resonator.reduction import (
    EPSILON_0,
    meander_voltage_harmonics,
    modal_coefficients,
    reduce_structure,
)

MATERIAL = Material()
NU = MATERIAL.poisson_ratio
Q_TABLE1 = 68230.0
PARTS = {"ideal": "ideal", "cos": "cos_part", "sin": "sin_part"}
J = np.array([[0.0, 1.0], [-1.0, 0.0]])


@functools.lru_cache(maxsize=None)
def basis(beta: float = 0.5, n: int = 3):
    return reduce_structure(Geometry(inner_radius=beta * 420e-6), MATERIAL, n)


def coefficients(b, dr=0.0, pr=0.0, de=0.0, pe=0.0, w=10.0, dw=4.0):
    # the paper's model (quartic co-energy, first-harmonic meander): Table 1 comparisons
    return modal_coefficients(b, Q_TABLE1, Excitation(dc_voltage=w, ac_voltage=dw),
                              Defects(density_amplitude=dr, density_angle=pr,
                                      stiffness_amplitude=de, stiffness_angle=pe),
                              electrostatics_model="quartic")


# --------------------------------------------------------------------- ideal-disk facts

@pytest.mark.parametrize("beta,n", [(0.5, 3), (0.7, 2), (0.9, 4)])
def test_ideal_matrices(beta, n):
    b = basis(beta, n)
    # K / (m omega^2) with the solver's omega is the Rayleigh quotient of the solver's mode:
    # 1 up to the BVP's eigenvalue error (~1e-12) and the 48-point quadrature (~1e-14).
    assert np.allclose(b.stiffness.ideal, np.eye(2), rtol=0, atol=1e-9)
    assert np.allclose(b.mass.ideal, np.eye(2), rtol=0, atol=1e-12)
    assert np.allclose(b.gyroscopic.ideal, 2 * b.eta * J, rtol=0, atol=1e-12)
    # harmonic parts of the gyroscopic matrix vanish (odd harmonics after phi-integration)
    assert np.allclose(b.gyroscopic.cos_part, 0, atol=1e-12)
    assert np.allclose(b.gyroscopic.sin_part, 0, atol=1e-12)
    assert b.modal_mass == pytest.approx(math.pi * b.geometry.height * MATERIAL.density * b.t6,
                                         rel=1e-14)
    # cubic energy: zero by symmetry (odd harmonics of n phi).  The code stores it without
    # the d scaling; its natural size is sqrt(K * quartic / d^2) ~ 1e4, so 1e-8 is roundoff.
    scale = math.sqrt(np.max(np.abs(b.quartic.ideal))) / b.geometry.gap
    for part in PARTS.values():
        assert np.max(np.abs(getattr(b.cubic_energy, part))) < 1e-12 * scale
    # isotropy of the quartic energy: P4 = c (C^2 + S^2)^2
    c4, c3s, c2s2, cs3, s4 = b.quartic.ideal
    assert c4 > 0                                     # geometric hardening
    assert s4 == pytest.approx(c4, rel=1e-12)
    assert c2s2 == pytest.approx(2 * c4, rel=1e-12)
    assert abs(c3s) < 1e-12 * c4 and abs(cs3) < 1e-12 * c4
    zero = coefficients(b, w=0.0, dw=0.0)
    assert zero.cubic_geometric == pytest.approx(4 * c4, rel=1e-12)
    assert zero.cubic_total == zero.cubic_geometric


def test_defect_harmonic_structure():
    """Rotating the pattern by pi/(2n) maps C -> S and flips cos 2n phi: cos parts of the
    diagonal are antisymmetric, sin parts live off the diagonal (mass and stiffness)."""
    b = basis()
    for hs in (b.mass, b.stiffness):
        assert hs.cos_part[0, 0] == pytest.approx(-hs.cos_part[1, 1], rel=1e-12)
        assert abs(hs.cos_part[0, 1]) < 1e-14 and abs(hs.sin_part[0, 0]) < 1e-14
        assert hs.sin_part[0, 1] == pytest.approx(hs.cos_part[0, 0], rel=1e-12)
    # mass: (1/2) int r (U^2 - V^2) dr / T6, positive since the radial motion dominates
    assert b.mass.cos_part[0, 0] > 0


# ------------------------------------------------------------- independent symbolic check

def radial_integrals(b, n_points=80):
    """Gauss-Legendre nodes on [b, a] (a different rule from the code's 48 points)."""
    g = b.geometry
    xg, wg = np.polynomial.legendre.leggauss(n_points)
    r = 0.5 * (g.outer_radius - g.inner_radius) * xg + 0.5 * (g.outer_radius + g.inner_radius)
    w = 0.5 * (g.outer_radius - g.inner_radius) * wg
    fields = b.mode.evaluate(r)

    def integral(key):
        vals = se.lambdified(key)(*fields, r, b.mode_number, NU)
        return float(np.sum(w * np.broadcast_to(vals, r.shape)))
    t6 = float(np.sum(w * r * (fields[0] ** 2 + fields[2] ** 2)))
    return integral, t6


def test_symbolic_phi_integrals_are_exact_facts():
    # the cubic (C, S) terms vanish identically for every weight (no numerics involved)
    tables = se.strain_energy_tables()
    for wname in PARTS:
        assert all(sp_val == 0 for sp_val in tables[wname][3].values())
    # DESIGN.md 2.3 electrode moments: int x^2 = pi (C^2+S^2), int x^4 = (3 pi/4)(C^2+S^2)^2
    m2, m4 = se.rim_moments()
    c, s = se.C, se.S
    assert se.sp.simplify(m2 - se.sp.pi * (c ** 2 + s ** 2)) == 0
    assert se.sp.simplify(m4 - 3 * se.sp.pi / 4 * (c ** 2 + s ** 2) ** 2) == 0


@pytest.mark.parametrize("beta,n", [(0.5, 3), (0.7, 2), (0.9, 4), (0.2, 6)])
def test_against_symbolic_energies(beta, n):
    """Quartic, stiffness, mass and gyroscopic coefficients (ideal, cos, sin) to 1e-8.

    Both sides integrate the same eigenfunctions over r, with different Gauss rules (48 vs
    80 points; the integrands are smooth, both rules are converged to ~1e-14), so any
    difference is in the phi-integration or in the energy expressions.  Observed ~1e-14.
    """
    b = basis(beta, n)
    g = b.geometry
    integral, t6 = radial_integrals(b)
    h, d = g.height, g.gap
    m = math.pi * h * MATERIAL.density * t6
    w2 = b.omega ** 2
    ks = h * MATERIAL.youngs_modulus / (2 * (1 - NU ** 2)) / (m * w2)   # strain energy scale
    assert b.modal_mass == pytest.approx(m, rel=1e-12)
    for wname, part in PARTS.items():
        def strain(order, monom):
            return integral(("strain", wname, order, monom)) * ks

        quartic = np.array([strain(4, (4 - k, k)) for k in range(5)]) * d * d
        # U2 = (1/2) q^T K q  ->  K_CC = 2 [C^2],  K_CS = [C S]
        stiff = np.array([[2 * strain(2, (2, 0)), strain(2, (1, 1))],
                          [strain(2, (1, 1)), 2 * strain(2, (0, 2))]])

        def kin(kind, monom):
            return integral((kind, wname, None, monom)) * h * MATERIAL.density / m

        mass = np.array([[kin("mass", (2, 0)), 0.5 * kin("mass", (1, 1))],
                         [0.5 * kin("mass", (1, 1)), kin("mass", (0, 2))]])
        # T_cor = Omega sum g_ij q_i dq_j  ->  Lagrange: Omega (g^T - g) dq = -2 Omega g dq
        g_mat = np.array([[kin("coriolis", (1, 0, 1, 0)), kin("coriolis", (1, 0, 0, 1))],
                          [kin("coriolis", (0, 1, 1, 0)), kin("coriolis", (0, 1, 0, 1))]])
        gyro = -2.0 * g_mat
        for ours, hs in ((quartic, b.quartic), (stiff, b.stiffness), (mass, b.mass)):
            theirs = getattr(hs, part)
            # relative to the largest entry of this part (entries that vanish by symmetry
            # are compared on that scale too)
            scale = np.max(np.abs(theirs))
            assert scale > 0
            assert np.max(np.abs(ours - theirs)) < 1e-8 * scale, (wname, ours, theirs)
        # gyroscopic: 2 eta J for the ideal disk, identically zero harmonic parts
        assert np.max(np.abs(gyro - getattr(b.gyroscopic, part))) < 1e-8 * abs(b.eta), wname


def test_electrostatic_coefficient_independent():
    """e = eps0 h a pi / (m d^3 omega^2) from the co-energy's x^2 moment (see above), with
    omega from the Ritz solver and m from our own quadrature of the eigenfunctions."""
    b = basis()
    g = b.geometry
    _, t6 = radial_integrals(b)
    lam, _, _ = ideal_lambda(0.5, NU, 3)
    omega = omega_from_lam(lam, g.outer_radius, MATERIAL.youngs_modulus, NU, MATERIAL.density)
    m = math.pi * g.height * MATERIAL.density * t6
    e = EPSILON_0 * g.height * g.outer_radius * math.pi / (m * g.gap ** 3 * omega ** 2)
    assert b.electrostatic_per_volt2 == pytest.approx(e, rel=1e-9)
    # DESIGN.md 2.3: of order 1e-4 at the Table 1 voltages (mean V^2 ~ 150 V^2)
    c = coefficients(b)
    assert 1e-5 < c.static_softening < 1e-3
    f0, f1 = c.linear_frequencies(include_electrostatic=True)
    assert f0 == pytest.approx(b.omega * math.sqrt(1 - c.static_softening), rel=1e-12)
    assert f1 == pytest.approx(f0, rel=1e-12)


# ---------------------------------------------------------------------------- defects

@functools.lru_cache(maxsize=None)
def ritz_ideal_lambda(beta=0.5, n=3):
    return ideal_lambda(beta, NU, n)[0]


@functools.lru_cache(maxsize=None)
def ritz_pair(dr, pr, de, pe, beta=0.5, n=3):
    """Relative frequency shifts f/f0 - 1 of the split pair and the lower mode's antinode."""
    model = RitzDisk(beta, NU, n, degree=20, harmonics=(1, 3, 5), families=("C", "S"),
                     density_defect=(dr, pr), modulus_defect=(de, pe))
    lam, vec = model.solve(4)
    lam0 = ritz_ideal_lambda(beta, n)
    # the pair is the lowest two; the next modes are far above (3n harmonic, ~2.5 f0)
    assert lam[2] > 4 * lam0
    return np.sqrt(lam[:2] / lam0) - 1.0, model.antinode_angle(vec[:, 0])


def reduced_pair(dr, pr, de, pe):
    b = basis()
    c = coefficients(b, dr, pr, de, pe)
    return np.array(c.linear_frequencies()) / b.omega - 1.0, c.principal_axis()


def wrap(angle, n=3):
    """Angle difference modulo pi/n into [-pi/(2n), pi/(2n))."""
    p = math.pi / n
    return (angle + p / 2) % p - p / 2


def test_zero_defects_give_a_degenerate_pair():
    f0, f1 = coefficients(basis()).linear_frequencies()
    assert f0 == pytest.approx(f1, rel=1e-13)
    assert f0 == pytest.approx(basis().omega, rel=1e-12)


CASES = {
    "density": lambda d: (d, 0.7, 0.0, 0.0),
    "modulus": lambda d: (0.0, 0.0, d, -1.9),
    "both": lambda d: (d, 0.7, 0.5 * d, -1.9),
}
AMPLITUDES = (1e-3, 5e-4, 2.5e-4, 1e-4)


@pytest.mark.parametrize("case", list(CASES))
def test_defect_split_first_order(case):
    """The 2x2 reduction is degenerate first-order perturbation theory: its pair agrees with
    the full (Ritz) pair up to O(d^2), the coupling to 3n harmonics and other radial modes.

    Errors are relative frequency shifts; the Ritz reference is good to ~1e-12, so the
    d^2 scaling is visible down to d = 1e-4 (errors >= 1e-10 there).
    """
    errors, splits = [], []
    for d in AMPLITUDES:
        args = CASES[case](d)
        ritz_f, _ = ritz_pair(*args)
        red_f, _ = reduced_pair(*args)
        errors.append(np.max(np.abs(red_f - ritz_f)))
        splits.append(ritz_f[1] - ritz_f[0])
        assert red_f[0] < red_f[1]
        assert abs(red_f[1] - red_f[0] - splits[-1]) < 0.1 * splits[-1]   # first order
    errors, splits = np.array(errors), np.array(splits)
    print(f"\n{case}: d = {AMPLITUDES}\n  Ritz split (f1-f0)/f0 = {splits}"
          f"\n  max |reduced - Ritz| = {errors}\n  ratio per halving = "
          f"{errors[:-2] / errors[1:-1]}, error / d^2 = {errors / np.square(AMPLITUDES)}")
    # first order agreement: the error is a vanishing fraction of the split
    assert np.all(errors / splits < 20 * np.array(AMPLITUDES))
    # O(d^2): halving d divides the error by 4 (observed 4.00 +- 0.01)
    assert np.all(np.abs(errors[:-2] / errors[1:-1] - 4.0) < 0.2)
    norm = errors / np.square(AMPLITUDES)
    assert np.all(np.abs(norm / norm[0] - 1.0) < 0.05)


def test_defect_split_difference_is_third_order():
    """The second-order error is a common shift of both frequencies; the split itself is
    right to O(d^3) (density defect; errors 1e-9 .. 2e-11, above the Ritz noise ~1e-12)."""
    ds = (4e-3, 2e-3, 1e-3)
    err = []
    for d in ds:
        args = CASES["density"](d)
        ritz_f, _ = ritz_pair(*args)
        red_f, _ = reduced_pair(*args)
        err.append(abs((red_f[1] - red_f[0]) - (ritz_f[1] - ritz_f[0])))
    err = np.array(err)
    print(f"\nsplit error (density) for d = {ds}: {err}, ratios {err[:-1] / err[1:]}")
    assert np.all(err[:-1] / err[1:] > 6.0)


def test_principal_axis_single_defects():
    """Convention: the physical angle on the disk of the lower mode's radial antinode.

    Heavier where cos(2n phi + phi_rho) = 1, so the lower mode's antinode sits there:
    phi = -phi_rho / (2n).  Stiffer where cos(2n phi + phi_E) = 1, so the lower mode's
    antinode sits where it is softest: phi = (pi - phi_E) / (2n).  Both modulo pi/n.
    """
    n = 3
    for d in (1e-3, 1e-4):
        for pr in (0.7, -2.5, 3.0):
            _, ritz_angle = ritz_pair(d, pr, 0.0, 0.0)
            _, red_angle = reduced_pair(d, pr, 0.0, 0.0)
            assert abs(wrap(ritz_angle - (-pr / (2 * n)))) < 1e-9
            assert abs(wrap(red_angle - (-pr / (2 * n)))) < 1e-9
        for pe in (-1.9, 0.4):
            _, ritz_angle = ritz_pair(0.0, 0.0, d, pe)
            _, red_angle = reduced_pair(0.0, 0.0, d, pe)
            assert abs(wrap(ritz_angle - (math.pi - pe) / (2 * n))) < 1e-9
            assert abs(wrap(red_angle - (math.pi - pe) / (2 * n))) < 1e-9
            assert -math.pi / (2 * n) <= red_angle < math.pi / (2 * n)


def test_principal_axis_combined_defects():
    """With both defects the axis depends on their ratio; the reduced and the full axes
    differ at O(d) (the first-order axis is exact only as d -> 0)."""
    diffs = []
    for d in AMPLITUDES[:3]:
        args = CASES["both"](d)
        _, ritz_angle = ritz_pair(*args)
        _, red_angle = reduced_pair(*args)
        diffs.append(abs(wrap(red_angle - ritz_angle)))
    diffs = np.array(diffs)
    print(f"\naxis difference (both defects), d = {AMPLITUDES[:3]}: {diffs} rad")
    assert np.all(diffs < 0.02 * np.array(AMPLITUDES[:3]))
    assert np.all(np.abs(diffs[:-1] / diffs[1:] - 2.0) < 0.1)


# ----------------------------------------------------------------------- electrostatics

@pytest.mark.parametrize("w,dw", [(10.0, 4.0), (0.0, 3.0), (7.5, 0.0), (2.0, 11.0)])
def test_meander_harmonics_against_fourier_projection(w, dw):
    # V^2 is a trigonometric polynomial of degree 2: a 16-point trapezoidal rule is exact
    t = 2 * math.pi * np.arange(16) / 16
    v2 = (w + dw * (0.5 + 2.0 / math.pi * np.sin(t))) ** 2
    p0, p1, p2 = meander_voltage_harmonics(w, dw)
    assert p0 == pytest.approx(np.mean(v2), rel=1e-13, abs=1e-13)
    assert p1 == pytest.approx(2 * np.mean(v2 * np.sin(t)), rel=1e-13, abs=1e-12)
    assert p2 == pytest.approx(2 * np.mean(v2 * np.cos(2 * t)), rel=1e-13, abs=1e-12)
    # nothing else: no cos t, no sin 2t
    assert abs(np.mean(v2 * np.cos(t))) < 1e-12 * max(1.0, p0)
    assert abs(np.mean(v2 * np.sin(2 * t))) < 1e-12 * max(1.0, p0)


@pytest.mark.parametrize("dw", [0.0, 4.0])
def test_cubic_total_zero_crossing(dw):
    """A8 = A8g - (3/2) e P0 changes sign at the DC voltage where the electrostatic softening
    cancels the geometric hardening (Table 1)."""
    b = basis()

    def a8(w):
        return coefficients(b, w=w, dw=dw).cubic_total

    assert a8(0.0) > 0 > a8(20.0)
    w_star = brentq(a8, 0.0, 20.0, xtol=1e-12)
    # closed form: P0(W*) = A8g / (1.5 e), P0 = W^2 + W dW + dW^2/4 + 2 dW^2/pi^2
    p0_star = coefficients(b, w=0.0, dw=0.0).cubic_geometric / (1.5 * b.electrostatic_per_volt2)
    w_closed = -dw / 2 + math.sqrt(p0_star - 2 * dw ** 2 / math.pi ** 2)
    print(f"\nA8 = 0 at W = {w_star:.6f} V for dW = {dw} V (closed form {w_closed:.6f} V); "
          f"A8g = {coefficients(b, w=0, dw=0).cubic_geometric:.6e}, "
          f"e = {b.electrostatic_per_volt2:.6e} 1/V^2")
    assert w_star == pytest.approx(w_closed, rel=1e-9)
