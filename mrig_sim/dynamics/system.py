"""The dimensionless modal equations (paper eq. 2.19) as fast numeric arrays.

``ModalSystem`` is built once per parameter change from
:class:`mrig_sim.resonator.reduction.ModalCoefficients` and holds everything the fast ODE and
the slow flow need::

    q'' = -M^-1 [ D q' + (Omega/omega) Gamma q' + (K - e V^2(tau) E2) q + F3(q, tau) ]
    F3(q, tau) = grad P4(q) - e V^2(tau) grad P_e(q)

(``D`` the damping matrix, (1/Q) I without mismatch; ``E2`` and ``P_e`` the electrostatic
forms, ``I`` and (3/8)|q|^4 for a uniform gap, so that ``grad P_e = 1.5 |q|^2 q``)
    V^2(tau)   = P0 + P1 sin(2 psi) + P2 cos(4 psi),    psi = nu tau,  nu = 1 + sigma1/2

with ``tau = omega t`` and ``q = (C, S)`` the rim displacements over the gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mrig_sim.resonator.reduction import ModalCoefficients

from .exact_electrostatics import channel_gradient, gap_gradient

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
    damping_matrix: np.ndarray       # D (2x2)
    electrostatic_quadratic: np.ndarray   # E2 (2x2)
    electrostatic_cubic: np.ndarray  # T for grad P_e (quartic model)
    electrostatics_model: str = "quartic"
    meander_harmonics: tuple[float, ...] = ()   # P3, P5, ... of sin(k Lambda t), k = 3, 5
    gap: tuple[float, float] = (0.0, 0.0)       # g cos phi_g, g sin phi_g
    channels: tuple = ()                        # trims' rim harmonics (ElectrodeChannel)

    @classmethod
    def from_coefficients(cls, coeffs: ModalCoefficients) -> ModalSystem:
        e2, pe = coeffs.electrostatic_forms
        return cls(omega=coeffs.omega, mode_number=coeffs.mode_number, eta=coeffs.eta,
                   mass_inverse=coeffs.mass_inverse, stiffness=np.array(coeffs.stiffness),
                   damping=coeffs.damping, electrostatic=coeffs.electrostatic,
                   voltage_squared=coeffs.voltage_squared,
                   geometric_cubic=cubic_force_tensor(coeffs.quartic),
                   detuning=coeffs.detuning, coefficients=coeffs,
                   damping_matrix=coeffs.damping_matrix, electrostatic_quadratic=e2,
                   electrostatic_cubic=cubic_force_tensor(pe),
                   electrostatics_model=coeffs.electrostatics_model,
                   meander_harmonics=tuple(coeffs.meander_harmonics),
                   gap=(coeffs.gap_amplitude * math.cos(coeffs.gap_angle),
                        coeffs.gap_amplitude * math.sin(coeffs.gap_angle)),
                   channels=tuple(coeffs.electrode_channels))

    @property
    def exact(self) -> bool:
        """True for the exact electrostatic force (``electrostatics.model: exact``)."""
        return self.electrostatics_model == "exact"

    @property
    def nu(self) -> float:
        """Frequency of the slow-flow frame in units of omega: 1 + sigma1/2."""
        return 1.0 + 0.5 * self.detuning

    def voltage_squared_at(self, psi: np.ndarray | float) -> np.ndarray | float:
        """V^2 [V^2] at fast phase psi = nu tau (pump phase 2 psi)."""
        p0, p1, p2 = self.voltage_squared
        out = p0 + p1 * np.sin(2.0 * psi) + p2 * np.cos(4.0 * psi)
        for j, pk in enumerate(self.meander_harmonics):   # sin(k Lambda t), k = 3, 5, ...
            out = out + pk * np.sin(2.0 * (2 * j + 3) * psi)
        return out

    @staticmethod
    def channel_voltage_squared_at(channel, psi: np.ndarray | float) -> np.ndarray | float:
        """v_m [V^2] of one trim rim harmonic at fast phase psi (same time basis as V^2)."""
        p0, p1, p2 = channel.voltage_squared
        out = p0 + p1 * np.sin(2.0 * psi) + p2 * np.cos(4.0 * psi)
        for j, pk in enumerate(channel.higher):
            out = out + pk * np.sin(2.0 * (2 * j + 3) * psi)
        return out

    def trim_linear_at(self, psi: np.ndarray) -> np.ndarray:
        """sum_m v_m(psi) H_m (s, 2, 2) [V^2]: the trims' linear electrostatic part."""
        out = np.zeros((len(psi), 2, 2))
        for ch in self.channels:
            out += self.channel_voltage_squared_at(ch, psi)[:, None, None] * ch.hessian[None]
        return out

    def trim_cubic_tensor_at(self, psi: float) -> np.ndarray:
        """sum_m v_m(psi) T_m: cubic force tensor of the trims' quartic co-energy (quartic
        model)."""
        out = np.zeros((2, 2, 2, 2))
        for ch in self.channels:
            out += self.channel_voltage_squared_at(ch, psi) * cubic_force_tensor(ch.quartic)
        return out

    def cubic_tensor_at(self, volt2: float) -> np.ndarray:
        """Tensor of F3 at a given V^2."""
        return self.geometric_cubic - self.electrostatic * volt2 * self.electrostatic_cubic

    def full_rhs(self, tau: float, y: np.ndarray, rate_hat: float) -> list[float]:
        """d/dtau of y = (C, S, C', S') for the dimensionless base rate Omega/omega.

        Scalar arithmetic (this is called ~40 times per fast period by solve_ivp).
        """
        c, s, dc, ds = (float(v) for v in y)
        psi = self.nu * tau
        p0, p1, p2 = self.voltage_squared
        volt2 = p0 + p1 * math.sin(2.0 * psi) + p2 * math.cos(4.0 * psi)
        for j, pk in enumerate(self.meander_harmonics):
            volt2 += pk * math.sin(2.0 * (2 * j + 3) * psi)
        g = self._geometric_monomials
        el = -self.electrostatic * volt2
        c3, c2s, cs2, s3 = c * c * c, c * c * s, c * s * s, s * s * s
        f_c = g[0] * c3 + g[1] * c2s + g[2] * cs2 + g[3] * s3
        f_s = g[4] * c3 + g[5] * c2s + g[6] * cs2 + g[7] * s3
        if self.exact:            # e V^2 grad Phi, exact in q (first order in the gap)
            fe_c, fe_s = gap_gradient(c, s, self.gap[0], self.gap[1])
            f_c += el * fe_c
            f_s += el * fe_s
            k = self.stiffness
            for ch in self.channels:      # trims' rim harmonics (docs/model.md 3.8)
                vm = -self.electrostatic * self.channel_voltage_squared_at(ch, psi)
                fm_c, fm_s = channel_gradient(ch.order, ch.sine, c, s)
                f_c += vm * fm_c
                f_s += vm * fm_s
        else:
            ge = self._electrostatic_monomials
            f_c += el * (ge[0] * c3 + ge[1] * c2s + ge[2] * cs2 + ge[3] * s3)
            f_s += el * (ge[4] * c3 + ge[5] * c2s + ge[6] * cs2 + ge[7] * s3)
            k = self.stiffness - self.electrostatic * volt2 * self.electrostatic_quadratic
            if self.channels:             # trims' rim harmonics, truncated at quartic order
                k = k - self.electrostatic * self.trim_linear_at(np.array([psi]))[0]
                t = self.trim_cubic_tensor_at(psi)
                qv = np.array([c, s])
                ft = -self.electrostatic * np.einsum("ijkl,j,k,l->i", t, qv, qv, qv)
                f_c += float(ft[0])
                f_s += float(ft[1])
        d = self.damping_matrix
        gyro = 2.0 * self.eta * rate_hat
        f_c += d[0, 0] * dc + d[0, 1] * ds + gyro * ds + k[0, 0] * c + k[0, 1] * s
        f_s += d[1, 0] * dc + d[1, 1] * ds - gyro * dc + k[1, 0] * c + k[1, 1] * s
        mi = self.mass_inverse
        return [dc, ds, -(mi[0, 0] * f_c + mi[0, 1] * f_s), -(mi[1, 0] * f_c + mi[1, 1] * f_s)]

    @cached_property
    def _geometric_monomials(self) -> tuple[float, ...]:
        """grad P4 on (C^3, C^2 S, C S^2, S^3) for the C and the S component."""
        return _monomials(self.geometric_cubic)

    @cached_property
    def _electrostatic_monomials(self) -> tuple[float, ...]:
        """grad P_e on (C^3, C^2 S, C S^2, S^3) for the C and the S component."""
        return _monomials(self.electrostatic_cubic)


def _monomials(t: np.ndarray) -> tuple[float, ...]:
    out = []
    for i in range(2):
        out += [t[i, 0, 0, 0], 3.0 * t[i, 0, 0, 1], 3.0 * t[i, 0, 1, 1], t[i, 1, 1, 1]]
    return tuple(float(v) for v in out)
