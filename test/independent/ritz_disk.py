"""Independent Rayleigh-Ritz solver for the in-plane vibration of a free annulus (plane stress).

Written from the energies only; nothing from ``mrig_sim`` is used.

Dimensionless variables: ``x = r / a`` on ``[beta, 1]`` (``beta = b / a``), ``E0 = rho0 = 1``.
With ``u`` radial and ``v`` tangential (counter-clockwise) the linear plane-stress strains are::

    eps_rr = du/dx,   eps_pp = (u + dv/dphi) / x,   gamma = (du/dphi) / x + dv/dx - v / x

and the energies (the height ``h`` and ``E0 a^0`` factors cancel in the Rayleigh quotient)::

    2 U_s = Int e(phi)/(1 - nu^2) [eps_rr^2 + eps_pp^2 + 2 nu eps_rr eps_pp
                                   + (1 - nu)/2 gamma^2] x dx dphi
    2 T / w^2 = Int q(phi) (u^2 + v^2) x dx dphi

with ``e = 1 + d_E cos(2 n phi + phi_E)`` and ``q = 1 + d_rho cos(2 n phi + phi_rho)``.  The
eigenvalue of ``K c = mu M c`` is ``mu = rho0 omega^2 a^2 / E0``; :attr:`RitzDisk.lam` returns
``lam = (1 - nu^2) mu``, the normalisation used by ``mrig_sim.resonator.eigen``.

Trial functions: ``P_j(xi)`` (Legendre, ``j = 0..degree``, ``xi`` the radius mapped to
``[-1, 1]``) times a Fourier harmonic ``N = m n`` of one of two families::

    family "C":  u = P_j cos(N phi),   v = P_j sin(N phi)       (one coefficient each)
    family "S":  u = P_j sin(N phi),   v = -P_j cos(N phi)

The ideal disk decouples by harmonic and family (one harmonic, family "C" is the textbook
problem).  The ``2 n`` defect harmonics couple ``n`` with ``3 n`` (and ``3 n`` with ``5 n``) and
the two families, so the split pair is obtained with ``harmonics=(1, 3, 5)`` and both families.

Quadrature: Gauss-Legendre in ``x`` and the trapezoidal rule in ``phi`` on ``N_phi`` points,
which is exact for trigonometric polynomials of degree ``< N_phi``; the largest degree in an
integrand is ``2 n max(harmonics) + 2 n``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numpy.polynomial import legendre


class RitzDisk:
    """Rayleigh-Ritz model of the free annulus.

    Args:
        inner_ratio: beta = b / a, 0 < beta < 1.
        poisson_ratio: nu.
        mode_number: n (the working harmonic; the others are multiples m n).
        degree: highest Legendre degree of the radial expansion.
        harmonics: multiples m of n to include (1 for the ideal disk; 1, 3, 5 with defects).
        families: "C" and/or "S" (see the module docstring).
        density_defect, modulus_defect: (amplitude, angle) of the 2n-th harmonic.
        radial_points: Gauss-Legendre points in x (default degree + 40, see the module notes).
    """

    def __init__(self, inner_ratio: float, poisson_ratio: float, mode_number: int,
                 degree: int = 24, harmonics: tuple[int, ...] = (1,),
                 families: tuple[str, ...] = ("C",),
                 density_defect: tuple[float, float] = (0.0, 0.0),
                 modulus_defect: tuple[float, float] = (0.0, 0.0),
                 radial_points: int | None = None) -> None:
        self.beta = float(inner_ratio)
        self.nu = float(poisson_ratio)
        self.n = int(mode_number)
        self.degree = int(degree)
        self.harmonics = tuple(int(m) for m in harmonics)
        self.families = tuple(families)
        n_r = radial_points or self.degree + 40
        n_phi = 4 * self.n * (max(self.harmonics) + 1) + 8   # > 2 n max(m) + 2 n: exact
        xi, wxi = legendre.leggauss(n_r)
        half = 0.5 * (1.0 - self.beta)
        self._jac = 1.0 / half                          # d xi / dx
        x = 0.5 * (1.0 + self.beta) + half * xi
        phi = 2.0 * math.pi * np.arange(n_phi) / n_phi
        self.x, self.phi = x, phi

        eye = np.eye(self.degree + 1)
        p = legendre.legvander(xi, self.degree)                                 # (n_r, J)
        dp = np.stack([legendre.legval(xi, legendre.legder(eye[j])) for j in
                       range(self.degree + 1)], axis=1) * self._jac              # d/dx

        # basis list and per-basis fields on the (x, phi) grid, flattened
        labels, err, epp, gam, uval, vval = [], [], [], [], [], []
        xx = x[:, None]
        for m in self.harmonics:
            big_n = m * self.n
            cos_t, sin_t = np.cos(big_n * phi)[None, :], np.sin(big_n * phi)[None, :]
            for fam in self.families:
                if fam == "C":
                    tu, tu_p = cos_t, -big_n * sin_t          # u-angular factor, d/dphi
                    tv, tv_p = sin_t, big_n * cos_t
                elif fam == "S":
                    tu, tu_p = sin_t, big_n * cos_t
                    tv, tv_p = -cos_t, big_n * sin_t
                else:
                    raise ValueError(f"unknown family {fam!r}")
                for j in range(self.degree + 1):
                    rr, drr = p[:, j][:, None], dp[:, j][:, None]
                    # u-component: u = R T_u
                    labels.append((m, fam, "u", j))
                    err.append(drr * tu)
                    epp.append(rr * tu / xx)
                    gam.append(rr * tu_p / xx)
                    uval.append(rr * tu)
                    vval.append(np.zeros((n_r, n_phi)))
                for j in range(self.degree + 1):
                    rr, drr = p[:, j][:, None], dp[:, j][:, None]
                    # v-component: v = R T_v
                    labels.append((m, fam, "v", j))
                    err.append(np.zeros((n_r, n_phi)))
                    epp.append(rr * tv_p / xx)
                    gam.append(drr * tv - rr * tv / xx)
                    uval.append(np.zeros((n_r, n_phi)))
                    vval.append(rr * tv)
        self.labels = labels
        flat = [np.array([f.ravel() for f in arr]) for arr in (err, epp, gam, uval, vval)]
        e_rr, e_pp, g_rp, u_v, v_v = flat

        d_rho, p_rho = density_defect
        d_e, p_e = modulus_defect
        two_n_phi = 2 * self.n * phi
        q_phi = 1.0 + d_rho * np.cos(two_n_phi + p_rho)
        e_phi = 1.0 + d_e * np.cos(two_n_phi + p_e)
        base = (wxi * half * x)[:, None] * (2.0 * math.pi / n_phi)       # x dx dphi
        w_e = (base * e_phi[None, :]).ravel()
        w_q = (base * q_phi[None, :]).ravel()
        nu = self.nu

        def form(f1: np.ndarray, f2: np.ndarray, w: np.ndarray) -> np.ndarray:
            return (f1 * w) @ f2.T

        cross = form(e_rr, e_pp, w_e)
        k_mat = (form(e_rr, e_rr, w_e) + form(e_pp, e_pp, w_e) + nu * (cross + cross.T)
                 + 0.5 * (1.0 - nu) * form(g_rp, g_rp, w_e)) / (1.0 - nu * nu)
        m_mat = form(u_v, u_v, w_q) + form(v_v, v_v, w_q)
        self.stiffness = 0.5 * (k_mat + k_mat.T)
        self.mass = 0.5 * (m_mat + m_mat.T)
        self._p_rim = legendre.legvander(np.array([1.0]), self.degree)[0]   # P_j(xi = 1)

    # ------------------------------------------------------------------------------ solve
    def solve(self, count: int = 4) -> tuple[np.ndarray, np.ndarray]:
        """Lowest ``count`` eigenvalues ``lam = (1 - nu^2) rho omega^2 a^2 / E`` and vectors.

        ``eigh``'s eigenvalues carry a normwise backward error ``eps ||K||``, and ``||K||`` (the
        highest radial polynomial's stretching stiffness, ~ (degree^2 a / (a - b))^2) exceeds
        the working eigenvalue by up to ~1e10 for thin rings, so they are only good to ~1e-6
        there.  The eigenvectors' errors, however, enter the Rayleigh quotient at second
        order, and ``c^T K c`` from the entrywise-accurate matrices has only the cancellation
        error ``eps |c|^T |K| |c|``.  So the returned eigenpairs are those of a final
        Rayleigh-Ritz step in the span of ``eigh``'s vectors (also resolves a near-degenerate
        pair); the tests show ~1e-12 agreement at every degree from 6 to 40 (b/a 0.5 ... 0.99).
        """
        _, vec = scipy.linalg.eigh(self.stiffness, self.mass, subset_by_index=[0, count - 1])
        k_p = vec.T @ self.stiffness @ vec
        m_p = vec.T @ self.mass @ vec
        mu, small = scipy.linalg.eigh(0.5 * (k_p + k_p.T), 0.5 * (m_p + m_p.T))
        return (1.0 - self.nu ** 2) * mu, vec @ small

    def index(self, m: int, fam: str, comp: str) -> np.ndarray:
        """Positions of the radial coefficients of (harmonic m n, family, component)."""
        return np.array([i for i, lab in enumerate(self.labels) if lab[:3] == (m, fam, comp)])

    def rim_harmonic(self, vec: np.ndarray) -> tuple[float, float]:
        """(A, B) of the radial rim displacement's n-th harmonic, u(a) ~ A cos n phi + B sin n phi."""
        out = []
        for fam in ("C", "S"):
            if fam in self.families:
                out.append(float(self._p_rim @ vec[self.index(1, fam, "u")]))
            else:
                out.append(0.0)
        return out[0], out[1]

    def antinode_angle(self, vec: np.ndarray) -> float:
        """Physical angle [rad, in [-pi/(2n), pi/(2n))] of the mode's radial rim antinode.

        u(a, phi) ~ A cos n phi + B sin n phi = R cos(n (phi - phi0)), phi0 = atan2(B, A) / n,
        defined modulo pi / n (the antinodes of either sign).
        """
        a_c, b_s = self.rim_harmonic(vec)
        modal = math.atan2(b_s, a_c)
        modal = (modal + math.pi / 2) % math.pi - math.pi / 2
        return modal / self.n

    def radial_shape(self, vec: np.ndarray, x: np.ndarray, m: int = 1, fam: str = "C",
                     normalise: bool = True):
        """U, dU/dx, V, dV/dx of (harmonic m n, family) at radii x (x = r/a).

        For family "C": u = U cos, v = V sin; for "S": u = U sin, v = -V cos.  With
        ``normalise`` the shape is scaled to U(1) = 1.
        """
        xi = (2.0 * np.asarray(x, dtype=float) - (1.0 + self.beta)) / (1.0 - self.beta)
        cu, cv = vec[self.index(m, fam, "u")], vec[self.index(m, fam, "v")]
        scale = float(self._p_rim @ cu) if normalise else 1.0
        uu, vv = legendre.legval(xi, cu) / scale, legendre.legval(xi, cv) / scale
        du = legendre.legval(xi, legendre.legder(cu)) * self._jac / scale
        dv = legendre.legval(xi, legendre.legder(cv)) * self._jac / scale
        return uu, du, vv, dv


def omega_from_lam(lam: float, outer_radius: float, youngs_modulus: float, poisson_ratio: float,
                   density: float) -> float:
    """Angular frequency [rad/s] from ``lam = rho (1 - nu^2) omega^2 a^2 / E``."""
    return math.sqrt(lam * youngs_modulus / (density * (1.0 - poisson_ratio ** 2))) / outer_radius


def ideal_lambda(inner_ratio: float, poisson_ratio: float, mode_number: int,
                 degree: int = 24) -> tuple[float, RitzDisk, np.ndarray]:
    """Lowest eigenvalue of the ideal disk in harmonic n (family C), the model and its vector."""
    model = RitzDisk(inner_ratio, poisson_ratio, mode_number, degree=degree)
    lam, vec = model.solve(1)
    return float(lam[0]), model, vec[:, 0]
