"""Analytic precession rate of the pumped gyro from the parameters alone (docs/model.md s. 7).

* :func:`pumped_precession_rate` -- the instantaneous drift law of the ideal disk under the
  pump (quartic electrostatics): eq. (4.7) plus the pump's own coupling of quadrature into
  precession,
  ``theta' = eta Omega - (omega r q / (4 nu)) [A8 + (k2/2) cos 2 phi
  - 2 e P1 (1 + 3E/2) sin(phi) / (r^2 - q^2)]``, ``phi = arg B - arg A``.
* :func:`predict_precession` -- first-order phase reduction of every defect (density,
  stiffness, gap, damping mismatch) on the ideal disk's pumped standing-wave family: Adler's
  equation ``theta' = eta Omega + F sin 2 (theta - theta_star)``, the mean rate
  ``sign(eta Omega) sqrt((eta Omega)^2 - F^2)`` above lock-in and 0 below it, lock-in at
  ``|Omega| = F / |eta|``.  "Analytic": no simulated state is read, only the slow flow's
  coefficients (a few ms per parameter set).  ``eta`` is the pumped disk's effective
  ``eta_eff = eta (1 + c)``, c the second-order scale-factor correction
  (:func:`gyroscopic_scale_correction`, ~1.2e-5 at Table 1).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from mrig_sim.resonator.reduction import ModalCoefficients, ReducedBasis

from .analytic import _single_mode_fixed_points, circular_components, rotate_state
from .scale_factor import left_null_vector, scale_factor_correction
from .slow_flow import SlowFlow
from .system import ModalSystem

#: pattern angles (one period pi) on which the defect drift is sampled; the drift is a
#: trigonometric polynomial in 2 theta of low degree, so 8 points give its first harmonic
#: exactly up to aliasing of the 4th harmonic (second order in the defects)
DRIFT_SAMPLES = 8


def pumped_precession_rate(coeffs: ModalCoefficients, rate: float, x: np.ndarray) -> float:
    """Instantaneous d theta/dt [rad/s] of the ideal pumped disk at slow state ``x``.

    Closed form of the averaged equations in the circular components A, B (docs/model.md
    section 7.1); equals :func:`~mrig_sim.dynamics.analytic.instantaneous_precession_rate`
    for the ideal disk with quartic electrostatics.  ``rate`` is the base rate [rad/s].
    """
    big_a, big_b = circular_components(x)
    abs_a, abs_b = abs(big_a), abs(big_b)
    major, quad = abs_a + abs_b, abs_a - abs_b
    energy = abs_a * abs_a + abs_b * abs_b
    phase = math.atan2((big_b * big_a.conjugate()).imag, (big_b * big_a.conjugate()).real)
    nu = 1.0 + 0.5 * coeffs.detuning
    e = coeffs.electrostatic
    _, p1, p2 = coeffs.voltage_squared
    kappa2 = -1.5 * e * p2
    bracket = coeffs.cubic_total + 0.5 * kappa2 * math.cos(2.0 * phase)
    if major * major - quad * quad > 0.0:
        bracket -= 2.0 * e * p1 * (1.0 + 1.5 * energy) * math.sin(phase) / (
            major * major - quad * quad)
    return coeffs.eta * rate - coeffs.omega * major * quad * bracket / (4.0 * nu)


@dataclass(frozen=True)
class PrecessionPrediction:
    """Adler's equation theta' = eta Omega + F sin 2 (theta - theta_star) (modal angle).

    Attributes:
        eta: effective gyroscopic coefficient eta_eff = eta (1 + scale_factor_correction)
            of the pumped standing wave (second order, docs/model.md section 7).
        drift_amplitude: F [rad/s] >= 0 (all defects combined); nan without a pumped cycle.
        drift_angle: theta_star [rad, modal, in [0, pi)].
        cycle_amplitude: r of the ideal pumped standing wave (nan: none inside the gap).
        residual: largest |F(theta) - F sin 2(theta - theta_star)| on the samples [rad/s]
            (higher harmonics: second order in the defects).
        scale_factor_correction: eta_eff/eta - 1 (0 without a pumped cycle;
            :func:`~mrig_sim.dynamics.scale_factor.scale_factor_correction`).
    """

    eta: float
    drift_amplitude: float
    drift_angle: float
    cycle_amplitude: float
    residual: float
    scale_factor_correction: float = 0.0

    @property
    def lock_in_rate(self) -> float:
        """|Omega| [rad/s] below which the pattern locks: F / |eta|."""
        return self.drift_amplitude / abs(self.eta)

    def mean_rate(self, rate: float) -> float:
        """Mean modal precession rate [rad/s] at base rate ``rate`` [rad/s]."""
        drive = self.eta * rate
        f = self.drift_amplitude
        if not math.isfinite(f):
            return math.nan
        if abs(drive) <= f:
            return 0.0
        return math.copysign(math.sqrt(drive * drive - f * f), drive)

    def adler_period(self, rate: float) -> float:
        """Time [s] for theta to advance by pi (one period of the drift); inf when locked."""
        mean = self.mean_rate(rate)
        return math.pi / abs(mean) if mean != 0.0 and math.isfinite(mean) else math.inf

    def rate_at(self, theta: float, rate: float) -> float:
        """Instantaneous theta' [rad/s] of the reduced equation at modal angle ``theta``."""
        return self.eta * rate + self.drift_amplitude * math.sin(
            2.0 * (theta - self.drift_angle))


def ideal_coefficients(basis: ReducedBasis, coeffs: ModalCoefficients) -> ModalCoefficients:
    """The same voltages, Q, coverage and pump frequency on the defect-free disk (the trims
    keep only their rotation-invariant part, the mean V^2 over the groups)."""
    return replace(coeffs, mass=np.array(basis.mass.ideal), stiffness=np.array(
        basis.stiffness.ideal), quartic=np.array(basis.quartic.ideal), damping_mismatch=0.0,
        gap_amplitude=0.0, electrode_channels=())


def pumped_standing_wave(flow: SlowFlow) -> np.ndarray | None:
    """Stable pumped standing wave x* (Omega = 0) of an ideal flow inside the gap, or None.

    Single-mode fixed points x = R (cos b, sin b, 0, 0) (root search over the phase), stable
    in the 4-D Jacobian apart from the neutral rotation; the largest such R < 1.
    """
    best = None
    for amp, beta in _single_mode_fixed_points(flow, samples=241):
        if not amp < 1.0:
            continue
        x = np.array([amp * math.cos(beta), amp * math.sin(beta), 0.0, 0.0])
        eig = np.linalg.eigvals(flow.jacobian(x, 0.0)).real
        scale = max(1.0, float(np.max(np.abs(eig))))
        eig = np.delete(eig, int(np.argmin(np.abs(eig))))
        if np.all(eig < -1e-9 * scale) and (best is None or amp > best[0]):
            best = (amp, x)
    return None if best is None else best[1]


def refine_standing_wave(flow: SlowFlow, guess: np.ndarray) -> np.ndarray | None:
    """A fixed point of ``flow`` (Omega = 0) near ``guess`` by Gauss-Newton (least squares:
    the fixed points form a rotation family, the Jacobian is singular along it); None unless
    it converges to |f| <= 1e-9 |J x| and is stable apart from the neutral rotation."""
    x = np.array(guess, dtype=float)
    for _ in range(30):
        f = flow.rhs(x, 0.0)
        jac = flow.jacobian(x, 0.0)
        if np.linalg.norm(f) <= 1e-9 * max(np.linalg.norm(jac @ x), 1e-300):
            eig = np.linalg.eigvals(jac).real
            scale = max(1.0, float(np.max(np.abs(eig))))
            eig = np.delete(eig, int(np.argmin(np.abs(eig))))
            return x if np.all(eig < -1e-9 * scale) else None
        x = x - np.linalg.lstsq(jac, f, rcond=1e-12)[0]
        if not np.all(np.isfinite(x)):
            return None
    return None


def predict_precession(basis: ReducedBasis, coeffs: ModalCoefficients,
                       flow: SlowFlow | None = None,
                       steady_guess: np.ndarray | None = None) -> PrecessionPrediction:
    """First-order phase reduction of all defects on the pumped limit cycle (see module doc).

    With the ideal flow f0, its pumped standing waves x*(theta) = R(theta) x*(0) and the left
    null vector w(theta) of its Jacobian (w . dx*/dtheta = 1), the defects move the pattern at
    ``F(theta) = w(theta) . [f(x*(theta)) - f0(x*(theta))]``; its first harmonic in 2 theta is
    ``F sin 2 (theta - theta_star)``.  ``flow`` is the slow flow of ``coeffs`` (built if None).
    ``steady_guess``: a nearby standing wave, refined by :func:`refine_standing_wave` when the
    root search over the phase misses the cycle (used by the balancing Newton iteration).
    """
    ideal, steady, w0 = ideal_limit_cycle(basis, coeffs)
    actual = flow if flow is not None else SlowFlow.from_system(
        ModalSystem.from_coefficients(coeffs))
    if steady is None and steady_guess is not None:
        steady = refine_standing_wave(ideal, steady_guess)
        w0 = None if steady is None else left_null_vector(ideal, steady)
    if steady is None or w0 is None:
        return PrecessionPrediction(coeffs.eta, math.nan, math.nan, math.nan, math.nan)
    return reduce_on_cycle(coeffs, ideal, actual, steady, w0)


def reduce_on_cycle(coeffs: ModalCoefficients, ideal: SlowFlow, actual: SlowFlow,
                    steady: np.ndarray, w0: np.ndarray) -> PrecessionPrediction:
    """The phase reduction of :func:`predict_precession` on a given pumped standing wave
    ``steady`` of the ideal flow and its left null vector ``w0`` (callers that track the cycle
    themselves, e.g. the sweep's balancing Newton, skip the root search)."""
    correction = scale_factor_correction(ideal, steady, w0)
    angles = np.pi * np.arange(DRIFT_SAMPLES) / DRIFT_SAMPLES
    drift = np.array([float(rotate_state(w0, th) @ (actual.rhs(rotate_state(steady, th), 0.0)
                                                   - ideal.rhs(rotate_state(steady, th), 0.0)))
                      for th in angles])
    # F(theta) ~ c cos 2 theta + s sin 2 theta = F sin 2 (theta - theta_star)
    c = 2.0 * float(np.mean(drift * np.cos(2.0 * angles)))
    s = 2.0 * float(np.mean(drift * np.sin(2.0 * angles)))
    amp = math.hypot(c, s)
    theta_star = (0.5 * math.atan2(-c, s)) % math.pi
    fitted = c * np.cos(2.0 * angles) + s * np.sin(2.0 * angles)
    out = PrecessionPrediction(coeffs.eta * (1.0 + correction), amp, theta_star, float(
        orbital_major(steady)), float(np.max(np.abs(drift - fitted))), correction)
    object.__setattr__(out, "_steady", steady)      # for the next guess (not a field)
    return out


def _ideal_key(coeffs: ModalCoefficients) -> tuple:
    """Hashable identity of an ideal disk's coefficients (everything its slow flow uses)."""
    return (coeffs.omega, coeffs.mode_number, coeffs.damping, coeffs.eta, coeffs.electrostatic,
            tuple(coeffs.voltage_squared), coeffs.detuning, coeffs.electrostatics_model,
            tuple(coeffs.meander_harmonics), np.asarray(coeffs.mass).tobytes(),
            np.asarray(coeffs.stiffness).tobytes(), np.asarray(coeffs.quartic).tobytes())


_LIMIT_CYCLES: OrderedDict[tuple, tuple] = OrderedDict()
_LIMIT_CYCLE_CACHE_SIZE = 32


def ideal_limit_cycle(basis: ReducedBasis, coeffs: ModalCoefficients
                      ) -> tuple[SlowFlow, np.ndarray | None, np.ndarray | None]:
    """(ideal slow flow, its stable pumped standing wave x* or None, left null vector w0 or
    None) of the defect-free disk with the voltages, Q and pump frequency of ``coeffs``.

    Cached per parameter set (the last 32; the search costs 5-25 ms): the phase reduction and
    the scale-factor correction of one model share it.  Copies are returned.
    """
    ideal_coeffs = ideal_coefficients(basis, coeffs)
    key = _ideal_key(ideal_coeffs)
    hit = _LIMIT_CYCLES.get(key)
    if hit is None:
        ideal = SlowFlow.from_system(ModalSystem.from_coefficients(ideal_coeffs))
        steady = pumped_standing_wave(ideal)
        w0 = None if steady is None else left_null_vector(ideal, steady)
        hit = (ideal, steady, w0)
        _LIMIT_CYCLES[key] = hit
        while len(_LIMIT_CYCLES) > _LIMIT_CYCLE_CACHE_SIZE:
            _LIMIT_CYCLES.popitem(last=False)
    else:
        _LIMIT_CYCLES.move_to_end(key)
    ideal, steady, w0 = hit
    return ideal, (None if steady is None else steady.copy()), (
        None if w0 is None else w0.copy())


def clear_limit_cycle_cache() -> None:
    """Forget the cached limit cycles of :func:`ideal_limit_cycle` (benchmarks)."""
    _LIMIT_CYCLES.clear()


def gyroscopic_scale_correction(basis: ReducedBasis, coeffs: ModalCoefficients) -> float:
    """eta_eff/eta - 1 [1] of the pumped disk of ``coeffs`` (second order, docs/model.md
    section 7): from the ideal disk's pumped standing wave; 0 without one."""
    ideal, steady, w0 = ideal_limit_cycle(basis, coeffs)
    return scale_factor_correction(ideal, steady, w0)


def orbital_major(x: np.ndarray) -> float:
    big_a, big_b = circular_components(x)
    return abs(big_a) + abs(big_b)
