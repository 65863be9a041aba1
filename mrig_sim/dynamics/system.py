"""The dimensionless modal equations (paper eq. 2.19) as fast numeric arrays.

``ModalSystem`` is built once per parameter change from
:class:`mrig_sim.resonator.reduction.ModalCoefficients` and holds everything the fast ODE and
the slow flow need::

    q'' = -M^-1 [ (1/Q) q' + (Omega/omega) Gamma q' + (K - e V^2(tau)) q + F3(q, tau) ]
    F3(q, tau) = grad P4(q) - 1.5 e V^2(tau) |q|^2 q
    V^2(tau)   = P0 + P1 sin(2 psi) + P2 cos(4 psi),    psi = nu tau,  nu = 1 + sigma1/2

with ``tau = omega t`` and ``q = (C, S)`` the rim displacements over the gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mrig_sim.resonator.reduction import ModalCoefficients

J = np.array([[0.0, 1.0], [-1.0, 0.0]])


def cubic_force_tensor(quartic: np.ndarray) -> np.ndarray:
    """Symmetric tensor T (2,2,2,2) with grad P4(q)_i = T_ijkl q_j q_k q_l."""
    c40, c31, c22, c13, c04 = (float(v) for v in quartic)
    t = np.zeros((2, 2, 2, 2))
    # P4 = sum_jklm P_jklm q_j q_k q_l q_m (symmetric) -> grad_i = 4 P_iklm q_k q_l q_m
    p = np.zeros((2, 2, 2, 2))
    by_count = {4: c40, 3: c31, 2: c22, 1: c13, 0: c04}   # number of C indices -> coefficient
    multiplicity = {4: 1, 3: 4, 2: 6, 1: 4, 0: 1}
    for idx in np.ndindex(2, 2, 2, 2):
        n_c = 4 - sum(idx)
        p[idx] = by_count[n_c] / multiplicity[n_c]
    t[:] = 4.0 * p
    return t


ISOTROPIC_CUBIC = np.zeros((2, 2, 2, 2))
for _i in range(2):
    for _j in range(2):
        # |q|^2 q_i = q_j q_j q_i, symmetrised over (j, j, i)
        for _perm in ((_j, _j, _i), (_j, _i, _j), (_i, _j, _j)):
            ISOTROPIC_CUBIC[(_i,) + _perm] += 1.0 / 3.0


@dataclass(frozen=True)
class ModalSystem:
    """Numeric form of one configuration of the modal equations (see module docstring)."""

    omega: float
    mode_number: int
    eta: float
    mass_inverse: np.ndarray
    stiffness: np.ndarray
    damping: float
    electrostatic: float
    voltage_squared: tuple[float, float, float]
    geometric_cubic: np.ndarray      # T for grad P4
    detuning: float
    coefficients: ModalCoefficients

    @classmethod
    def from_coefficients(cls, coeffs: ModalCoefficients) -> ModalSystem:
        return cls(omega=coeffs.omega, mode_number=coeffs.mode_number, eta=coeffs.eta,
                   mass_inverse=coeffs.mass_inverse, stiffness=np.array(coeffs.stiffness),
                   damping=coeffs.damping, electrostatic=coeffs.electrostatic,
                   voltage_squared=coeffs.voltage_squared,
                   geometric_cubic=cubic_force_tensor(coeffs.quartic),
                   detuning=coeffs.detuning, coefficients=coeffs)

    @property
    def nu(self) -> float:
        """Frequency of the slow-flow frame in units of omega: 1 + sigma1/2."""
        return 1.0 + 0.5 * self.detuning

    def voltage_squared_at(self, psi: np.ndarray | float) -> np.ndarray | float:
        """V^2 [V^2] at fast phase psi = nu tau (pump phase 2 psi)."""
        p0, p1, p2 = self.voltage_squared
        return p0 + p1 * np.sin(2.0 * psi) + p2 * np.cos(4.0 * psi)

    def cubic_tensor_at(self, volt2: float) -> np.ndarray:
        """Tensor of F3 at a given V^2."""
        return self.geometric_cubic - 1.5 * self.electrostatic * volt2 * ISOTROPIC_CUBIC

    def full_rhs(self, tau: float, y: np.ndarray, rate_hat: float) -> list[float]:
        """d/dtau of y = (C, S, C', S') for the dimensionless base rate Omega/omega.

        Scalar arithmetic (this is called ~40 times per fast period by solve_ivp).
        """
        c, s, dc, ds = (float(v) for v in y)
        p0, p1, p2 = self.voltage_squared
        psi = self.nu * tau
        volt2 = p0 + p1 * math.sin(2.0 * psi) + p2 * math.cos(4.0 * psi)
        g = self._geometric_monomials
        el = -1.5 * self.electrostatic * volt2
        c3, c2s, cs2, s3 = c * c * c, c * c * s, c * s * s, s * s * s
        f_c = g[0] * c3 + g[1] * c2s + g[2] * cs2 + g[3] * s3 + el * (c3 + cs2)
        f_s = g[4] * c3 + g[5] * c2s + g[6] * cs2 + g[7] * s3 + el * (c2s + s3)
        k = self.stiffness
        soft = self.electrostatic * volt2
        gyro = 2.0 * self.eta * rate_hat
        f_c += self.damping * dc + gyro * ds + (k[0, 0] - soft) * c + k[0, 1] * s
        f_s += self.damping * ds - gyro * dc + k[1, 0] * c + (k[1, 1] - soft) * s
        mi = self.mass_inverse
        return [dc, ds, -(mi[0, 0] * f_c + mi[0, 1] * f_s), -(mi[1, 0] * f_c + mi[1, 1] * f_s)]

    @cached_property
    def _geometric_monomials(self) -> tuple[float, ...]:
        """grad P4 on (C^3, C^2 S, C S^2, S^3) for the C and the S component."""
        t = self.geometric_cubic
        out = []
        for i in range(2):
            out += [t[i, 0, 0, 0], 3.0 * t[i, 0, 0, 1], 3.0 * t[i, 0, 1, 1], t[i, 1, 1, 1]]
        return tuple(float(v) for v in out)
