"""In-plane eigenproblem of a free annular disk (plane stress), paper section 3.1.

Displacements of a mode with circumferential wave number ``n`` (``mode_number``)::

    u(r, phi) = U(r) cos(n phi),      v(r, phi) = V(r) sin(n phi)

with ``u`` radial and ``v`` tangential (positive towards increasing ``phi``, counter-clockwise
about +z).  With ``x = r / a``, ``g = (1 - nu) / 2`` and the eigenvalue
``lam = rho (1 - nu^2) omega^2 a^2 / E`` the Navier equations reduce to (docs/model.md, section 2)::

    U'' + U'/x - (1 + g n^2) U/x^2 + (nu + g) n V'/x - (1 + g) n V/x^2   = -lam U
    g V'' + g V'/x - (g + n^2) V/x^2 - (g + nu) n U'/x - (1 + g) n U/x^2 = -lam V

with stress-free rims at ``x = b/a`` and ``x = 1``::

    sigma_r = 0:   U' + nu (U + n V)/x = 0
    tau_rphi = 0:  V' - (V + n U)/x = 0

The radial boundary-value problem is solved with :func:`scipy.integrate.solve_bvp`
(collocation, adaptive mesh) with ``lam`` as an unknown parameter and the normalisation
``U(a) = 1`` as the fifth boundary condition.  The lowest eigenvalue of the ``n`` branch is
picked by a coarse Chebyshev collocation of the same operator, which also provides the initial
guess.  The tests check the result against an independent Rayleigh-Ritz (Legendre polynomial)
discretisation of the energy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.integrate import solve_bvp

from .errors import EigenSolveError
from .parameters import Geometry, Material

#: relative tolerance passed to solve_bvp (residual of the collocation equations)
BVP_TOLERANCE = 1e-9
#: Chebyshev points of the seed solver (lowest-branch selection and initial guess)
SEED_POINTS = 24


@dataclass(frozen=True)
class ModeShape:
    """A solved mode of the ideal disk.

    Attributes:
        mode_number: circumferential wave number n.
        omega: natural angular frequency [rad/s].
        eigenvalue: dimensionless ``lam = rho (1 - nu^2) omega^2 a^2 / E``.
        outer_radius, inner_radius: a, b [m].
        mesh: final solve_bvp mesh in x = r/a.
        residual: largest relative collocation residual of the solution.
    """

    mode_number: int
    omega: float
    eigenvalue: float
    outer_radius: float
    inner_radius: float
    mesh: np.ndarray
    residual: float
    _solution: object = field(repr=False, compare=False)

    @property
    def frequency_hz(self) -> float:
        """Natural frequency f = omega / (2 pi) [Hz]."""
        return self.omega / (2.0 * math.pi)

    def evaluate(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return ``U, dU/dr, V, dV/dr`` at radii ``r`` [m] (U, V dimensionless, U(a) = 1).

        Derivatives are in 1/m.  ``r`` must lie in ``[b, a]``.
        """
        a = self.outer_radius
        x = np.asarray(r, dtype=float) / a
        y = self._solution.sol(x)
        return y[0], y[1] / a, y[2], y[3] / a


def _coefficients(x: np.ndarray, nu: float, n: int) -> dict[str, np.ndarray]:
    g = 0.5 * (1.0 - nu)
    return {
        "g": g,
        "uu1": 1.0 / x, "uu0": -(1.0 + g * n * n) / x**2,
        "uv1": (nu + g) * n / x, "uv0": -(1.0 + g) * n / x**2,
        "vv1": g / x, "vv0": -(g + n * n) / x**2,
        "vu1": -(g + nu) * n / x, "vu0": -(1.0 + g) * n / x**2,
    }


def _chebyshev(npts: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev-Gauss-Lobatto points on [-1, 1] (descending) and differentiation matrix."""
    k = np.arange(npts)
    xi = np.cos(np.pi * k / (npts - 1))
    c = np.ones(npts)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** k
    dx = xi[:, None] - xi[None, :]
    dmat = np.outer(c, 1.0 / c) / (dx + np.eye(npts))
    dmat -= np.diag(dmat.sum(axis=1))
    return xi, dmat


def _seed(beta: float, nu: float, n: int, npts: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Lowest eigenpair by Chebyshev collocation: (lam, x ascending, [U, V] at x)."""
    xi, d1 = _chebyshev(npts)
    x = beta + (1.0 - beta) * (xi + 1.0) / 2.0
    d1 = d1 * 2.0 / (1.0 - beta)
    d2 = d1 @ d1
    c = _coefficients(x, nu, n)
    diag = np.diag
    a_mat = np.block([
        [d2 + diag(c["uu1"]) @ d1 + diag(c["uu0"]), diag(c["uv1"]) @ d1 + diag(c["uv0"])],
        [diag(c["vu1"]) @ d1 + diag(c["vu0"]), c["g"] * d2 + diag(c["vv1"]) @ d1
         + diag(c["vv0"])],
    ])
    b_mat = -np.eye(2 * npts)
    eye = np.eye(npts)
    # boundary rows: radial equation rows carry sigma_r = 0, tangential rows tau = 0
    for row in (0, npts - 1):
        xr = x[row]
        a_mat[row, :] = np.concatenate([d1[row] + nu / xr * eye[row], nu * n / xr * eye[row]])
        a_mat[npts + row, :] = np.concatenate([-n / xr * eye[row], d1[row] - eye[row] / xr])
        b_mat[row, row] = 0.0
        b_mat[npts + row, npts + row] = 0.0
    lam, vec = scipy.linalg.eig(a_mat, b_mat)
    ok = np.isfinite(lam) & (np.abs(lam.imag) < 1e-8 * np.maximum(1.0, np.abs(lam.real))) \
        & (lam.real > 1e-9)
    if not np.any(ok):
        raise EigenSolveError(f"mode_number={n}: the Chebyshev seed found no positive eigenvalue")
    idx = np.flatnonzero(ok)[np.argmin(lam.real[ok])]
    v = vec[:, idx].real
    u_vals, v_vals = v[:npts], v[npts:]
    order = np.argsort(x)
    scale = u_vals[np.argmax(x)]
    return float(lam.real[idx]), x[order], np.vstack([u_vals[order], v_vals[order]]) / scale


def solve_modes(geometry: Geometry, material: Material, mode_number: int,
                tolerance: float = BVP_TOLERANCE) -> ModeShape:
    """Solve the lowest in-plane mode with wave number ``mode_number`` of the ideal disk.

    Returns a :class:`ModeShape` with U(a) = 1.  Raises :class:`EigenSolveError` if
    solve_bvp does not converge or converges to another branch than the seed's.
    """
    a, b = geometry.outer_radius, geometry.inner_radius
    nu, n = material.poisson_ratio, int(mode_number)
    beta = b / a
    lam0, x0, uv0 = _seed(beta, nu, n, SEED_POINTS)
    d1 = np.gradient(uv0, x0, axis=1, edge_order=2)
    y0 = np.vstack([uv0[0], d1[0], uv0[1], d1[1]])
    g = 0.5 * (1.0 - nu)

    def rhs(x: np.ndarray, y: np.ndarray, p: np.ndarray) -> np.ndarray:
        lam = p[0]
        uu, du, vv, dv = y
        c = _coefficients(x, nu, n)
        d2u = -lam * uu - c["uu1"] * du - c["uu0"] * uu - c["uv1"] * dv - c["uv0"] * vv
        d2v = (-lam * vv - c["vv1"] * dv - c["vv0"] * vv - c["vu1"] * du - c["vu0"] * uu) / g
        return np.vstack([du, d2u, dv, d2v])

    def bc(ya: np.ndarray, yb: np.ndarray, p: np.ndarray) -> np.ndarray:
        res = []
        for y, xr in ((ya, beta), (yb, 1.0)):
            uu, du, vv, dv = y
            res += [du + nu * (uu + n * vv) / xr, dv - (vv + n * uu) / xr]
        return np.array(res + [yb[0] - 1.0])

    sol = solve_bvp(rhs, bc, x0, y0, p=[lam0], tol=tolerance, max_nodes=20000)
    if not sol.success:
        raise EigenSolveError(f"solve_bvp did not converge for mode_number={n}, b/a={beta:.4g}: "
                              f"{sol.message}")
    lam = float(sol.p[0])
    if not abs(lam - lam0) < 0.05 * lam0:
        raise EigenSolveError(f"solve_bvp converged to lam={lam:.6g}, far from the lowest "
                              f"branch's seed {lam0:.6g} (mode_number={n}, b/a={beta:.4g})")
    e, rho = material.youngs_modulus, material.density
    omega = math.sqrt(lam * e / (rho * (1.0 - nu * nu))) / a
    return ModeShape(mode_number=n, omega=omega, eigenvalue=lam, outer_radius=a,
                     inner_radius=b, mesh=sol.x, residual=float(np.max(sol.rms_residuals)),
                     _solution=sol)
