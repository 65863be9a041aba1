"""The in-plane eigenproblem of the free annulus (mrig_sim.resonator.eigen) against physics.

Reference values come from an independent Rayleigh-Ritz discretisation of the energies
(test/independent/ritz_disk.py: Legendre polynomials in r, Fourier harmonics in phi, Gauss and
trapezoidal quadrature, scipy.linalg.eigh), from the thin-ring formula (paper eq. 3.9) and from
Table 1 of the paper.  Run with ``-s`` to see the printed tables.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from independent.ritz_disk import ideal_lambda, omega_from_lam

from mrig_sim.resonator.eigen import solve_modes
from mrig_sim.params import ParameterError
from mrig_sim.resonator.parameters import Geometry, Material
from mrig_sim.resonator.reduction import reduce_structure

A = 420e-6                                  # Table 1 outer radius [m]
TABLE1_F = 4.5313e6                         # Table 1 frequency [Hz] (5 significant digits)
MATERIAL = Material()                       # E = 170 GPa, nu = 0.266, rho = 2329 kg/m^3
NU = MATERIAL.poisson_ratio
RITZ_DEGREE = 20


@functools.lru_cache(maxsize=None)
def bvp(beta: float, n: int = 3, tolerance: float | None = None):
    geometry = Geometry(inner_radius=beta * A)
    if tolerance is None:
        return solve_modes(geometry, MATERIAL, n)
    return solve_modes(geometry, MATERIAL, n, tolerance=tolerance)


@functools.lru_cache(maxsize=None)
def ritz(beta: float, n: int = 3, degree: int = RITZ_DEGREE):
    return ideal_lambda(beta, NU, n, degree)


def ring_omega(beta: float, n: int) -> float:
    """Paper eq. 3.9: inextensional thin ring, I = h t^3 / 12, S = h t (h cancels)."""
    b = beta * A
    t, radius = A - b, 0.5 * (A + b)
    e, rho = MATERIAL.youngs_modulus, MATERIAL.density
    return (n * (n * n - 1) / math.sqrt(n * n + 1)
            * math.sqrt(e * t ** 2 / 12.0 / (rho * radius ** 4)))


def ritz_eta(beta: float, n: int) -> float:
    _, model, vec = ritz(beta, n)
    xg, wg = np.polynomial.legendre.leggauss(60)
    x = 0.5 * (1 - beta) * xg + 0.5 * (1 + beta)
    w = 0.5 * (1 - beta) * wg
    uu, _, vv, _ = model.radial_shape(vec, x)
    return float(2 * np.sum(w * x * uu * vv) / np.sum(w * x * (uu ** 2 + vv ** 2)))


# ------------------------------------------------------------------------------- Table 1

def test_table1_frequency():
    mode = bvp(0.5)
    print(f"\nTable 1: f = {mode.frequency_hz:.1f} Hz (paper 4.5313 MHz), "
          f"lam = {mode.eigenvalue:.12f}, {len(mode.mesh)} mesh nodes")
    # The paper quotes 5 digits: 0.05 % is far above its rounding (1e-5) and any solver error.
    assert abs(mode.frequency_hz / TABLE1_F - 1.0) < 5e-4
    assert mode.frequency_hz == pytest.approx(mode.omega / (2 * math.pi), rel=1e-15)
    lam_def = MATERIAL.density * (1 - NU ** 2) * mode.omega ** 2 * A ** 2 / MATERIAL.youngs_modulus
    assert mode.eigenvalue == pytest.approx(lam_def, rel=1e-13)


def test_ritz_converged_in_degree():
    """The reference itself: the Ritz eigenvalue is converged to ~1e-12 for degree >= 12.

    (The solution is analytic on [b, a] with its nearest singularity at r = 0, so Legendre
    coefficients decay geometrically; by degree 12 the truncation error is below roundoff.)
    """
    values = [ritz(0.5, 3, deg)[0] for deg in (12, 16, 20, 28)]
    assert max(values) - min(values) < 1e-11 * values[-1]
    coarse = ritz(0.5, 3, 6)[0]                  # and a coarse one is visibly worse, from above
    assert coarse > values[-1] * (1 + 1e-7)


def test_ritz_agrees_with_bvp_table1():
    mode = bvp(0.5)
    lam_ritz = ritz(0.5)[0]
    rel = mode.eigenvalue / lam_ritz - 1.0
    omega_ritz = omega_from_lam(lam_ritz, A, MATERIAL.youngs_modulus, NU, MATERIAL.density)
    print(f"\nRitz (degree {RITZ_DEGREE}) f = {omega_ritz / 2 / math.pi:.6f} Hz, "
          f"BVP - Ritz: {rel:+.2e} (relative, eigenvalue)")
    assert abs(rel) < 1e-6                       # the requirement
    # what the numerics actually give: solve_bvp's collocation residual tolerance is 1e-9,
    # the eigenvalue error is of that order or below; the Ritz value is good to ~1e-12.
    assert abs(rel) < 1e-9
    # and tightening solve_bvp's tolerance moves it onto the Ritz value (so Ritz is the more
    # accurate of the two, and the residual difference is the BVP's discretisation error)
    tight = bvp(0.5, 3, 1e-11)
    assert abs(tight.eigenvalue / lam_ritz - 1.0) < 1e-11


@pytest.mark.parametrize("n,beta", [(3, 0.3), (3, 0.7), (3, 0.9), (3, 0.99), (2, 0.5),
                                    (2, 0.95), (4, 0.5), (4, 0.9)])
def test_ritz_agrees_with_bvp_other_geometries(n, beta):
    lam_ritz = ritz(beta, n)[0]
    rel = bvp(beta, n).eigenvalue / lam_ritz - 1.0
    # observed <= 1e-10 (thin rings: the small eigenvalue ~ (t/R)^2 magnifies solve_bvp's
    # absolute residual); 1e-8 leaves margin and is still 100x inside the 1e-6 requirement.
    assert abs(rel) < 1e-8, rel


# --------------------------------------------------------------------------- mode shape

@pytest.mark.parametrize("n,beta", [(3, 0.5), (2, 0.3), (4, 0.9)])
def test_normalisation_and_free_rims(n, beta):
    mode = bvp(beta, n)
    b = beta * A
    uu, du, vv, dv = mode.evaluate(np.array([A, b]))
    assert uu[0] == pytest.approx(1.0, abs=1e-12)
    # plane stress, u = U cos, v = V sin:
    #   sigma_r ~ eps_r + nu eps_phi = U' + nu (U + n V) / r
    #   tau     ~ gamma = (du/dphi)/r + dv/dr - v/r  ->  V' - (V + n U) / r
    # in units of the strain scale 1/a; solve_bvp enforces its BCs at the end nodes, so these
    # are at roundoff (1e-12 allows for the 1/r and derivative scaling).
    r = np.array([A, b])
    sigma = (du + NU * (uu + n * vv) / r) * A
    tau = (dv - (vv + n * uu) / r) * A
    assert np.max(np.abs(sigma)) < 1e-12
    assert np.max(np.abs(tau)) < 1e-12


@pytest.mark.parametrize("n,beta", [(3, 0.5), (2, 0.3), (4, 0.9), (3, 0.95)])
def test_mode_shape_matches_ritz(n, beta):
    mode = bvp(beta, n)
    _, model, vec = ritz(beta, n)
    x = np.linspace(beta, 1.0, 401)
    ur, dur, vr, dvr = model.radial_shape(vec, x)            # normalised U(a) = 1
    ub, dub, vb, dvb = mode.evaluate(x * A)
    # observed: values 1e-12..6e-10, derivatives (dimensionless, d/dx) 1e-11..2e-7 (the
    # largest at b/a = 0.3 where the Legendre series of U' converges slowest); the
    # requirement is ~1e-5 on the shape.
    assert np.max(np.abs(ur - ub)) < 1e-8
    assert np.max(np.abs(vr - vb)) < 1e-8
    assert np.max(np.abs(dur - dub * A)) < 1e-5
    assert np.max(np.abs(dvr - dvb * A)) < 1e-5


@pytest.mark.parametrize("n,beta", [(3, 0.5), (2, 0.3), (4, 0.9)])
def test_eta_matches_ritz(n, beta):
    eta = reduce_structure(Geometry(inner_radius=beta * A), MATERIAL, n, bvp(beta, n)).eta
    # both integrate 2 int r U V / int r (U^2 + V^2) of shapes that agree to ~1e-10
    assert eta == pytest.approx(ritz_eta(beta, n), rel=1e-8)


@pytest.mark.parametrize("n,beta", [(3, 0.999), (2, 0.996)])
def test_very_thin_ring_is_refused(n, beta):
    """Beyond b/a = 0.99 the 24-point Chebyshev seed loses the flexural eigenvalue (~(t/R)^2)
    to round-off and would seed the extensional branch: such rings are refused up front."""
    with pytest.raises(ParameterError, match=r"geometry.inner_radius.*0\.99"):
        bvp(beta, n)


@pytest.mark.parametrize("n", [2, 3, 4, 6, 12, 20])
def test_lowest_branch_up_to_the_ratio_limit(n):
    lam_ritz = ritz(0.99, n, 8)[0]
    assert bvp(0.99, n).eigenvalue == pytest.approx(lam_ritz, rel=1e-6)


# ------------------------------------------------------------------------ thin-ring limit

THIN = (0.9, 0.95, 0.98, 0.99)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_thin_ring_limit(n):
    """f -> ring formula (eq. 3.9) and |eta| -> 2n/(n^2+1), both with an O((t/R)^2) error.

    The ring model neglects shear, rotary inertia and the radial variation over the width t,
    each a relative correction ~ (n t / R)^2, so (f / f_ring - 1) / (t/R)^2 must tend to a
    constant.  Checked: the normalised errors at b/a = 0.9, 0.95, 0.98 are within 10 % of
    the one at 0.99 and approach it monotonically.
    """
    eta_ring = 2 * n / (n * n + 1)
    f_err, eta_err, eps2 = [], [], []
    for beta in THIN:
        b = beta * A
        mode = bvp(beta, n)
        eta = reduce_structure(Geometry(inner_radius=b), MATERIAL, n, mode).eta
        f_err.append(mode.omega / ring_omega(beta, n) - 1.0)
        # inextensional ring: V = -U/n on the mid-line (across the width V varies linearly,
        # by the cross-section rotation ~ t/R); the mid-line error is (n t/R)^2 / 30..80 here
        uu, _, vv, _ = mode.evaluate(np.array([0.5 * (A + b)]))
        assert abs(n * vv[0] / uu[0] + 1.0) < 0.1 * (n * (A - b) / (0.5 * (A + b))) ** 2
        eta_err.append(abs(eta) / eta_ring - 1.0)
        eps2.append(((A - b) / (0.5 * (A + b))) ** 2)
    f_norm = np.array(f_err) / np.array(eps2)
    eta_norm = np.array(eta_err) / np.array(eps2)
    print(f"\nn={n}: b/a {THIN}\n  f/f_ring - 1      = {np.array(f_err)}"
          f"\n  / (t/R)^2         = {f_norm}\n  |eta|/eta_ring - 1 = {np.array(eta_err)}"
          f"\n  / (t/R)^2         = {eta_norm}")
    assert abs(f_err[-1]) < 0.01 and abs(eta_err[-1]) < 0.01
    for norm in (f_norm, eta_norm):
        assert np.all(np.abs(norm / norm[-1] - 1.0) < 0.10)
        assert np.all(np.diff(np.abs(norm - norm[-1])) <= 0)        # monotonic approach
    assert np.all(np.diff(np.abs(f_err)) < 0)                          # error decreasing


def test_frequency_and_eta_versus_radius_ratio():
    """Report f and eta versus b/a (paper Fig. 4/16) and locate the extremum of eta."""
    betas = np.round(np.arange(0.3, 0.901, 0.05), 3)
    rows = []
    for beta in betas:
        mode = bvp(float(beta))
        eta = reduce_structure(Geometry(inner_radius=float(beta) * A), MATERIAL, 3, mode).eta
        rows.append((beta, mode.frequency_hz, eta))
    print("\n  b/a    f [MHz]     eta")
    for beta, f, eta in rows:
        print(f"  {beta:.2f}  {f / 1e6:9.5f}  {eta:+.5f}")
    f = np.array([row[1] for row in rows])
    eta = np.array([row[2] for row in rows])
    assert np.all(np.diff(f) < 0)            # f falls monotonically as the ring thins
    # eta (negative in this convention) is not monotonic: |eta| has a minimum inside the range
    k = int(np.argmin(np.abs(eta)))
    assert 0 < k < len(eta) - 1
    from scipy.optimize import minimize_scalar

    def abs_eta(beta):
        g = Geometry(inner_radius=beta * A)
        return abs(reduce_structure(g, MATERIAL, 3).eta)

    best = minimize_scalar(abs_eta, bounds=(betas[k - 1], betas[k + 1]), method="bounded",
                           options={"xatol": 1e-4})
    print(f"  min |eta| = {best.fun:.5f} at b/a = {best.x:.4f} (thin ring: 0.6)")
    assert 0.4 < best.x < 0.6                # "an extremum near 0.5" (paper Fig. 16)
