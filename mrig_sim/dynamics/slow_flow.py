"""Averaged slow flow in the Cartesian amplitudes x = (a, m, b, n) (paper eqs. 4.17-4.18).

Krylov-Bogolyubov averaging with ``psi = nu tau``, ``nu = 1 + sigma1/2``::

    C = a cos psi + m sin psi,     C' = nu (-a sin psi + m cos psi)
    S = b cos psi + n sin psi,     S' = nu (-b sin psi + n cos psi)

Writing the modal equations as ``q'' + nu^2 q = g(q, q', psi)`` the first-order averaged
equations are (docs/model.md, section 4)::

    a' = -<g_C sin psi>/nu,  m' = <g_C cos psi>/nu,  b' = -<g_S sin psi>/nu,  n' = <g_S cos psi>/nu

where ``<.>`` is the mean over one period of ``psi``.  Every term of ``g`` is a polynomial of
degree <= 3 in ``x`` times a trigonometric polynomial of degree <= 7 in ``psi``, so the mean is
computed *exactly* by the trapezoidal rule on 32 points.  The result is a cubic vector field::

    dx/dt = omega L0 x + Omega L1 x + omega N(x)          [1/s]

``L1`` (the Coriolis part, per rad/s of base rate) is kept apart so that a new rate costs
nothing; every other parameter change rebuilds the three arrays in about a millisecond.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from .exact_electrostatics import PSI_POINTS, exact_flow_rhs, pack_coefficients, psi_grid
from .system import J, ModalSystem

PHASE_POINTS = 32
#: the 20 cubic monomials x_i x_j x_k, i <= j <= k
MONOMIALS = tuple(itertools.combinations_with_replacement(range(4), 3))
_MI = np.array([m[0] for m in MONOMIALS])
_MJ = np.array([m[1] for m in MONOMIALS])
_MK = np.array([m[2] for m in MONOMIALS])


@dataclass(frozen=True)
class ExactPart:
    """Data of the exact electrostatic force's fast-phase mean (``electrostatics: exact``).

    ``weight[i] = omega e V^2(psi_i) / (N nu)`` [1/s]; ``hessian`` = E2 (its linear part is in
    ``SlowFlow.linear``); ``gap`` = (g cos phi_g, g sin phi_g).
    """

    cos_psi: np.ndarray
    sin_psi: np.ndarray
    weight: np.ndarray
    mass_inverse: np.ndarray
    hessian: np.ndarray
    gap: np.ndarray
    channels: tuple = ()     # (order, sine, H_m, weight_m per psi point) of the trims


@dataclass(frozen=True)
class SlowFlow:
    """The averaged vector field of one configuration, in physical time.

    Attributes:
        linear: omega L0 (4x4) [1/s].
        coriolis: L1 (4x4) [1 per rad of base rotation].
        cubic: omega N on the 20 monomials of :data:`MONOMIALS` (4x20) [1/s].
        omega, nu: as in :class:`ModalSystem`.
        eta: ``system.eta`` times the gyroscopic scale (:meth:`with_gyroscopic_scale`).
    """

    linear: np.ndarray
    coriolis: np.ndarray
    cubic: np.ndarray
    omega: float
    eta: float
    nu: float
    system: ModalSystem
    exact: ExactPart | None = None

    @classmethod
    def from_system(cls, system: ModalSystem) -> SlowFlow:
        """Average ``system`` over the fast phase (exact quadrature, see module docstring)."""
        grid = _phase_grid(system.nu)
        l0, l1 = _averaged_linear(system, grid)
        psi, phi, _, proj = grid
        volt2 = system.voltage_squared_at(psi)
        if system.exact:    # electrostatic force beyond the linear part: ExactPart
            tensors = np.array([system.geometric_cubic] * len(psi))
        else:
            tensors = np.array([system.cubic_tensor_at(v) for v in volt2])   # (s, 2,2,2,2)
            if system.channels:     # trims' rim harmonics (quartic truncation)
                tensors = tensors - system.electrostatic * np.array(
                    [system.trim_cubic_tensor_at(p) for p in psi])
        full = -np.einsum("spi,ij,sjklm,ska,slb,smc->pabc", proj, system.mass_inverse, tensors,
                          phi, phi, phi, optimize=True) / PHASE_POINTS
        cubic = np.zeros((4, len(MONOMIALS)))
        for col, mono in enumerate(MONOMIALS):
            for perm in set(itertools.permutations(mono)):
                cubic[:, col] += full[(slice(None),) + perm]
        w = system.omega
        flow = cls(linear=w * l0, coriolis=l1, cubic=w * cubic, omega=w, eta=system.eta,
                   nu=system.nu, system=system)
        if system.exact:
            exact_psi, cos_psi, sin_psi = psi_grid(PSI_POINTS)
            weight = (w * system.electrostatic * system.voltage_squared_at(exact_psi)
                      / (PSI_POINTS * system.nu))
            object.__setattr__(flow, "exact", ExactPart(
                cos_psi=cos_psi, sin_psi=sin_psi, weight=np.ascontiguousarray(weight),
                mass_inverse=np.ascontiguousarray(system.mass_inverse),
                hessian=np.ascontiguousarray(system.electrostatic_quadratic),
                gap=np.array(system.gap, dtype=float),
                channels=tuple(
                    (ch.order, ch.sine, np.array(ch.hessian), np.ascontiguousarray(
                        w * system.electrostatic * system.channel_voltage_squared_at(
                            ch, exact_psi) / (PSI_POINTS * system.nu)))
                    for ch in system.channels)))
        return flow

    def with_gyroscopic_scale(self, factor: float) -> SlowFlow:
        """The same flow with the Coriolis part (and ``eta``) times ``factor``: the
        second-order scale factor eta_eff/eta of the pumped disk (docs/model.md section 7,
        :mod:`~mrig_sim.dynamics.scale_factor`).  ``system`` (the full ODE) is unchanged."""
        factor = float(factor)
        if factor == 1.0:
            return self
        return replace(self, coriolis=self.coriolis * factor, eta=self.eta * factor)

    def __getstate__(self) -> dict:
        """Pickle without the compiled kernel (a closure; rebuilt on demand)."""
        state = dict(self.__dict__)
        state.pop("_kernel", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    def kernel(self):
        """Cached :meth:`_build_kernel`."""
        if "_kernel" not in self.__dict__:
            self.__dict__["_kernel"] = self._build_kernel()
        return self.__dict__["_kernel"]

    def _build_kernel(self):
        """``(x0, x1, x2, x3, rate) -> (dx0, dx1, dx2, dx3)`` [1/s] with the exact force
        (numba-compiled, :func:`~mrig_sim.dynamics.exact_electrostatics.exact_flow_rhs`);
        None for the quartic model (the stepper compiles the polynomial itself)."""
        if self.exact is None:
            return None
        coef = self.exact_coefficients()
        kernel = exact_flow_rhs

        def rhs(x0: float, x1: float, x2: float, x3: float, rate: float):
            return kernel(x0, x1, x2, x3, rate, coef)

        rhs(0.0, 0.0, 0.0, 0.0, 0.0)    # load the compiled kernel now (first call per process
        #                                 ~0.3 s: at model build, not in the first node step)
        return rhs

    def exact_coefficients(self) -> np.ndarray:
        """The packed vector of :func:`~mrig_sim.dynamics.exact_electrostatics.exact_flow_rhs`
        (cached): as the stepper's compiled polynomial, coefficients below 1e-11 of the
        largest of their kind are quadrature round-off of exact zeros (e.g. C-S couplings that
        the symmetry forbids) and are dropped."""
        if "_exact_coef" not in self.__dict__:
            from .terms import cleaned  # noqa: PLC0415 - terms imports exact_electrostatics

            ex = self.exact
            self.__dict__["_exact_coef"] = pack_coefficients(
                cleaned(self.linear), cleaned(self.coriolis), cleaned(self.cubic),
                cleaned(ex.mass_inverse), cleaned(ex.hessian), ex.gap, ex.cos_psi,
                ex.sin_psi, ex.weight, ex.channels)
        return self.__dict__["_exact_coef"]

    def packed(self) -> np.ndarray:
        """The packed coefficient vector of the compiled kernel (cached,
        :func:`mrig_sim.dynamics.terms.pack_flow`)."""
        if "_packed" not in self.__dict__:
            from .terms import pack_flow  # noqa: PLC0415

            self.__dict__["_packed"] = pack_flow(self)
        return self.__dict__["_packed"]

    def rhs(self, x: np.ndarray, rate: float) -> np.ndarray:
        """dx/dt [1/s] at state x for the base rate ``rate`` [rad/s]."""
        x = np.asarray(x, dtype=float)
        if self.exact is not None:
            return np.array(self.kernel()(float(x[0]), float(x[1]), float(x[2]), float(x[3]),
                                          float(rate)))
        mono = x[_MI] * x[_MJ] * x[_MK]
        return (self.linear + rate * self.coriolis) @ x + self.cubic @ mono

    def jacobian(self, x: np.ndarray, rate: float) -> np.ndarray:
        """d(rhs)/dx (4x4) [1/s] (exact model: central differences, h = 1e-6, relative
        error ~1e-10)."""
        x = np.asarray(x, dtype=float)
        if self.exact is not None:
            f = self.kernel()
            jac = np.empty((4, 4))
            for k in range(4):
                hk = 1e-6
                xp, xm = x.copy(), x.copy()
                xp[k] += hk
                xm[k] -= hk
                jac[:, k] = (np.array(f(*xp, rate)) - np.array(f(*xm, rate))) / (2.0 * hk)
            return jac
        jac = self.linear + rate * self.coriolis
        eye = np.eye(4)
        dmono = (eye[_MI] * (x[_MJ] * x[_MK])[:, None] + eye[_MJ] * (x[_MI] * x[_MK])[:, None]
                 + eye[_MK] * (x[_MI] * x[_MJ])[:, None])               # (20, 4)
        return jac + self.cubic @ dmono

    def spectral_radius_bound(self, amplitude: float, rate: float) -> float:
        """Upper bound [1/s] of |eigenvalue| of the Jacobian for |x| <= amplitude (quartic
        model; the exact model adds the electrostatic part's bound at that amplitude)."""
        bound = self._polynomial_radius_bound(amplitude, rate)
        if self.exact is not None and amplitude < 1.0:
            # |d(grad Phi - q)/dq| <= (1 + 2 s^2)/(1 - s^2)^(5/2) - 1 (g = 0) at s = amplitude
            s2 = amplitude * amplitude
            bound += float(np.max(np.abs(self.exact.weight))) * PSI_POINTS * (
                (1.0 + 2.0 * s2) / (1.0 - s2) ** 2.5 - 1.0) * float(
                np.linalg.norm(self.exact.mass_inverse, 2))
        return bound

    def _polynomial_radius_bound(self, amplitude: float, rate: float) -> float:
        """Upper bound [1/s] of |eigenvalue| of the Jacobian for |x| <= amplitude."""
        lin = np.linalg.norm(self.linear + rate * self.coriolis, 2)
        cub = 3.0 * np.sum(np.abs(self.cubic)) * amplitude ** 2
        return float(lin + cub)


def _phase_grid(nu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """psi samples and the maps q = Phi x, q' = nu dPhi x, x' = proj g (per sample)."""
    psi = 2.0 * math.pi * np.arange(PHASE_POINTS) / PHASE_POINTS
    cos, sin = np.cos(psi), np.sin(psi)
    zero = np.zeros_like(psi)
    phi = np.array([[cos, sin, zero, zero], [zero, zero, cos, sin]]).transpose(2, 0, 1)
    dphi = np.array([[-sin, cos, zero, zero], [zero, zero, -sin, cos]]).transpose(2, 0, 1)
    proj = np.array([[-sin, zero], [cos, zero], [zero, -sin], [zero, cos]]).transpose(
        2, 0, 1) / nu
    return psi, phi, dphi, proj


def _averaged_linear(system: ModalSystem, grid=None) -> tuple[np.ndarray, np.ndarray]:
    """Dimensionless (L0, L1): linear part and Coriolis part per unit Omega/omega."""
    nu = system.nu
    psi, phi, dphi, proj = grid if grid is not None else _phase_grid(nu)
    minv = system.mass_inverse
    volt2 = system.voltage_squared_at(psi)
    eye = np.eye(2)
    lin_q = nu * nu * eye[None] - np.einsum(
        "ij,sjk->sik", minv, system.stiffness[None] - system.electrostatic
        * (volt2[:, None, None] * system.electrostatic_quadratic[None]
           + system.trim_linear_at(psi)))
    lin_dq = -nu * (minv @ system.damping_matrix)
    l0 = np.mean(np.einsum("spi,sij,sja->spa", proj, lin_q, phi)
                 + np.einsum("spi,ij,sja->spa", proj, lin_dq, dphi), axis=0)
    l1_dq = -nu * (minv @ (2.0 * system.eta * J))
    l1 = np.mean(np.einsum("spi,ij,sja->spa", proj, l1_dq, dphi), axis=0)
    return l0, l1


def rest_growth_rate(system: ModalSystem) -> float:
    """Largest real part [1/s] of the linearised slow flow at rest on a fixed base.

    Positive: the rest state is unstable (inside the parametric tongue, oscillation builds
    up); negative: any oscillation decays.
    """
    l0, _ = _averaged_linear(system)
    return float(system.omega * np.max(np.linalg.eigvals(l0).real))
