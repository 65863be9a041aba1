"""Analytic results of the averaged model (paper section 4; derivations in docs/model.md).

* :func:`free_precession_rate` -- eq. (4.7): ``dtheta/dt = eta Omega - (omega A8 / 4) r q``.
* :func:`instantaneous_precession_rate` -- ``dtheta/dt`` of any slow state, exactly, from the
  averaged vector field (``theta = arg(A B)/2``).
* :func:`tongue_margin`, :func:`transition_ac_voltage`, :func:`starting_ac_voltage` --
  principal parametric resonance of the ideal disk (eq. 4.12): the rest state is unstable iff
  ``(e P1 / (4 nu))^2 > delta^2 + (1/(2Q))^2``, ``delta = ((1 - nu^2) - e P0) / (2 nu)``.
* :func:`frequency_response` -- steady single-mode amplitudes on a fixed base versus detuning
  (eqs. 4.13-4.14) with the stability of each branch from the 4-D slow-flow Jacobian.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq

from mrig_sim.resonator.reduction import ModalCoefficients

from .slow_flow import MONOMIALS as _MONOS
from .slow_flow import SlowFlow
from .system import ModalSystem


def free_precession_rate(coeffs: ModalCoefficients, rate: float, major: float,
                         quadrature: float) -> float:
    """Modal pattern-angle rate [rad/s] of free oscillations, eq. (4.7).

    ``eta Omega - (omega A8 / 4) r q`` with ``A8`` the total cubic coefficient (geometric plus
    the static electrostatic part, :attr:`ModalCoefficients.cubic_total`).
    """
    return coeffs.eta * rate - 0.25 * coeffs.omega * coeffs.cubic_total * major * quadrature


def circular_components(x: np.ndarray) -> tuple[complex, complex]:
    """A = ((a + n) + i (b - m))/2 and B = ((a - n) + i (b + m))/2 of x = (a, m, b, n)."""
    a, m, b, n = (float(v) for v in x)
    return complex(a + n, b - m) / 2.0, complex(a - n, b + m) / 2.0


def instantaneous_precession_rate(flow: SlowFlow, x: np.ndarray, rate: float) -> float:
    """Exact d theta/dt [rad/s] of the slow state ``x`` under base rate ``rate`` [rad/s]."""
    big_a, big_b = circular_components(x)
    d_a, d_b = circular_components(flow.rhs(np.asarray(x, dtype=float), rate))
    return 0.5 * ((d_a / big_a).imag + (d_b / big_b).imag)


def tongue_margin(coeffs: ModalCoefficients) -> float:
    """Ideal-disk instability margin (e P1/(4 nu))^2 - delta^2 - (1/(2Q))^2 (> 0: unstable)."""
    nu = 1.0 + 0.5 * coeffs.detuning
    p0, p1, _ = coeffs.voltage_squared
    e = coeffs.electrostatic
    delta = ((1.0 - nu * nu) - e * p0) / (2.0 * nu)
    return (e * p1 / (4.0 * nu)) ** 2 - delta ** 2 - (0.5 * coeffs.damping) ** 2


def _with_voltages(coeffs: ModalCoefficients, dc: float, ac: float,
                   detuning: float) -> ModalCoefficients:
    return replace(coeffs.with_voltages(dc, ac), detuning=detuning)


def transition_ac_voltage(coeffs: ModalCoefficients, dc_voltage: float, detuning: float,
                          ac_max: float = 200.0) -> float:
    """Smallest dW [V] that destabilises the rest state at pump detuning ``detuning``.

    Returns ``nan`` when no dW up to ``ac_max`` does (outside every tongue).
    """
    def margin(ac: float) -> float:
        return tongue_margin(_with_voltages(coeffs, dc_voltage, ac, detuning))

    grid = np.linspace(0.0, ac_max, 801)
    values = [margin(v) for v in grid]
    for lo, hi, m_lo, m_hi in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True):
        if m_lo <= 0.0 < m_hi:
            return float(brentq(margin, lo, hi, xtol=1e-12))
    return math.nan


def starting_ac_voltage(coeffs: ModalCoefficients, dc_voltage: float) -> float:
    """Starting (threshold) dW [V] at the tongue centre: e P1 = 2 nu / Q, nu ~ 1.

    At the centre ``delta = 0``; with the pump tracking the softened frequency this is the
    smallest dW for which the rest state is unstable.
    """
    e, q_inv = coeffs.electrostatic, coeffs.damping

    def margin(ac: float) -> float:
        p0, p1, _ = coeffs.with_voltages(dc_voltage, ac).voltage_squared
        sigma = 2.0 * math.sqrt(1.0 - e * p0) - 2.0
        nu = 1.0 + 0.5 * sigma
        return e * p1 / (4.0 * nu) - 0.5 * q_inv

    if margin(0.0) > 0.0:
        return 0.0
    hi = 1.0
    while margin(hi) <= 0.0:
        hi *= 2.0
        if hi > 1e4:
            return math.nan
    return float(brentq(margin, 0.0, hi, xtol=1e-12))


@dataclass(frozen=True)
class BranchPoint:
    """One steady single-mode solution: detuning, amplitude (max |C|), stability."""

    detuning: float
    amplitude: float
    phase: float
    stable: bool


def _single_mode_fixed_points(flow: SlowFlow, samples: int = 721) -> list[tuple[float, float]]:
    """(amplitude, phase beta) of nonzero fixed points with S = 0: x = R (cos b, sin b, 0, 0).

    Polynomial (quartic) flow: exact 1-D root search over beta.  Exact electrostatics: the
    fixed points of the same system with the quartic force seed a Newton (hybrd) solve of
    (a', m') = 0 at b = n = 0 on the exact flow.
    """
    if flow.exact is not None:
        return _exact_fixed_points(flow, samples)
    return _polynomial_fixed_points(flow, samples)


def _exact_fixed_points(flow: SlowFlow, samples: int) -> list[tuple[float, float]]:
    from scipy.optimize import fsolve  # noqa: PLC0415

    seed_flow = SlowFlow.from_system(ModalSystem.from_coefficients(replace(
        flow.system.coefficients, electrostatics_model="quartic")))
    kernel = flow.kernel()
    out: list[tuple[float, float]] = []
    for amp, beta in _polynomial_fixed_points(seed_flow, samples):
        if amp >= 1.0:
            continue

        def residual(am: np.ndarray) -> list[float]:
            d = kernel(float(am[0]), float(am[1]), 0.0, 0.0, 0.0)
            return [d[0] / flow.omega, d[1] / flow.omega]

        sol, _, ier, _ = fsolve(residual, [amp * math.cos(beta), amp * math.sin(beta)],
                                full_output=True, xtol=1e-13)
        r = math.hypot(sol[0], sol[1])
        if ier != 1 or not 1e-6 < r < 1.0 or max(abs(v) for v in residual(sol)) > 1e-12:
            continue
        b = math.atan2(sol[1], sol[0]) % math.pi
        if sol[0] * math.cos(b) + sol[1] * math.sin(b) < 0:
            r = -r
        r = abs(r)
        if all(abs(r - a0) > 1e-9 or abs(b - b0) > 1e-7 for a0, b0 in out):
            out.append((r, b if math.hypot(r * math.cos(b) - sol[0],
                                           r * math.sin(b) - sol[1]) < 1e-9 else b + math.pi))
    return out


def _polynomial_fixed_points(flow: SlowFlow, samples: int = 721) -> list[tuple[float, float]]:
    lin, cub = flow.linear, flow.cubic

    def parts(beta: float) -> tuple[np.ndarray, np.ndarray]:
        xh = np.array([math.cos(beta), math.sin(beta), 0.0, 0.0])
        mono = np.array([xh[i] * xh[j] * xh[k] for i, j, k in _MONOS])
        return lin @ xh, cub @ mono

    def g(beta: float) -> float:
        lx, nx = parts(beta)
        return float(lx[0] * nx[1] - lx[1] * nx[0])

    betas = np.linspace(0.0, math.pi, samples)
    vals = [g(b) for b in betas]
    out = []
    for lo, hi, g_lo, g_hi in zip(betas[:-1], betas[1:], vals[:-1], vals[1:], strict=True):
        if g_lo == 0.0 or g_lo * g_hi < 0.0:
            beta = float(brentq(g, lo, hi, xtol=1e-14)) if g_lo != 0.0 else float(lo)
            lx, nx = parts(beta)
            k = int(np.argmax(np.abs(nx[:2])))
            r2 = -lx[k] / nx[k]
            if r2 > 0.0:
                out.append((math.sqrt(r2), beta))
    return out


def frequency_response(coeffs: ModalCoefficients, detunings: np.ndarray,
                       max_amplitude: float = 1.0) -> list[BranchPoint]:
    """Steady single-mode amplitudes of the pumped ideal disk on a fixed base (eq. 4.14).

    For each pump detuning sigma1 the nonzero fixed points of the slow flow with S = 0 are
    found exactly (one-dimensional root search over the phase); stability is read from the
    eigenvalues of the full 4-D Jacobian, ignoring the neutral direction (rotation of the
    pattern, exact for the ideal disk).
    """
    out: list[BranchPoint] = []
    for sigma in np.asarray(detunings, dtype=float):
        flow = SlowFlow.from_system(ModalSystem.from_coefficients(replace(coeffs,
                                                                          detuning=float(sigma))))
        for amp, beta in _single_mode_fixed_points(flow):
            if amp > max_amplitude:
                continue
            x = np.array([amp * math.cos(beta), amp * math.sin(beta), 0.0, 0.0])
            eig = np.linalg.eigvals(flow.jacobian(x, 0.0)).real
            scale = max(1.0, float(np.max(np.abs(eig))))
            eig = np.delete(eig, int(np.argmin(np.abs(eig))))     # neutral rotation mode
            out.append(BranchPoint(float(sigma), amp, beta, bool(np.all(eig < -1e-9 * scale))))
    return out





def rotate_state(x: np.ndarray, theta: float) -> np.ndarray:
    """Turn the pattern of x = (a, m, b, n) by the modal angle ``theta`` (C, S rotated)."""
    a, m, b, n = (float(v) for v in x)
    c, s = math.cos(theta), math.sin(theta)
    return np.array([a * c - b * s, m * c - n * s, a * s + b * c, m * s + n * c])


def _rotation_generator(x: np.ndarray) -> np.ndarray:
    a, m, b, n = (float(v) for v in x)
    return np.array([-b, -n, a, m])


@dataclass(frozen=True)
class PhaseReduction:
    """d theta/dt = eta Omega + F(theta) on the pumped limit-cycle family (see below)."""

    angles: np.ndarray        # modal pattern angles theta over one period pi [rad]
    drift: np.ndarray         # F(theta) [rad/s]
    eta: float

    @property
    def lock_in_rate(self) -> float:
        """Smallest |Omega| [rad/s] at which the pattern no longer locks: max|F| / |eta|
        (for the F of one sign convention; exact for a sinusoidal F)."""
        return float(max(np.max(self.drift), -np.min(self.drift)) / abs(self.eta))

    def mean_rate(self, rate: float) -> float:
        """Mean modal precession rate [rad/s] at base rate ``rate``: pi / int dtheta/theta',
        0 when eta Omega + F(theta) vanishes somewhere (locked)."""
        speed = self.eta * rate + self.drift
        if np.any(speed <= 0.0) and np.any(speed >= 0.0):
            return 0.0
        # periodic trapezoid on the uniform grid over one period pi
        return float(math.pi / (np.mean(1.0 / speed) * math.pi))


def phase_reduction(ideal: SlowFlow, perturbed: SlowFlow, steady: np.ndarray,
                    samples: int = 64) -> PhaseReduction:
    """First-order phase reduction of a defect on the pumped standing-wave family.

    The ideal disk's pumped steady states form a circle x*(theta) = R(theta) x*(0) (rotation
    invariance, docs/model.md section 7) with the neutral direction v = dx*/dtheta.  With the
    left null vector w of the ideal Jacobian (w.J = 0, w.v = 1), a small perturbation
    delta f = perturbed - ideal moves the pattern at ``F(theta) = w . delta f(x*(theta))``;
    the Coriolis term contributes eta Omega in the same way.  Valid while |F| is small compared
    with the transverse relaxation rates of the limit cycle (hundreds of 1/s here).
    ``steady`` is any pumped standing-wave steady state of ``ideal`` at Omega = 0.
    """
    angles = np.linspace(0.0, math.pi, samples, endpoint=False)
    jac0 = ideal.jacobian(steady, 0.0)
    vals, left = np.linalg.eig(jac0.T)
    w0 = left[:, int(np.argmin(np.abs(vals)))].real
    v0 = _rotation_generator(steady)
    w0 = w0 / float(w0 @ v0)
    drift = []
    for theta in angles:
        x = rotate_state(steady, theta)
        w = rotate_state(w0, theta)           # the ideal flow is equivariant: w turns with x
        drift.append(float(w @ (perturbed.rhs(x, 0.0) - ideal.rhs(x, 0.0))))
    return PhaseReduction(angles, np.array(drift), ideal.eta)
