"""Electronic balancing: group trims that cancel the split-induced drift (docs/model.md 7.3).

The drift that a frequency split causes on the pumped limit cycle is the Adler amplitude
``F`` of the phase reduction (:func:`~mrig_sim.dynamics.precession.predict_precession`):
``theta' = eta Omega + F sin 2 (theta - theta_star)``.  Its complex form
``Fc + i Fs`` (``F(theta) = Fc cos 2 theta + Fs sin 2 theta``) is two real functions of the
trims.  The trims act through the 2n rim harmonic of V^2 (cos from groups 0/2, sin from
1/3), so the antisymmetric pairs ``trim = (u_c, u_s, -u_c, -u_s)`` span it while keeping the
mean V^2 and the 4n harmonic at second order in u.  Newton's method on the full coefficient
computation (coefficients -> slow flow -> pumped cycle -> left null vector -> F), with a
finite-difference Jacobian, solves ``Fc = Fs = 0`` to numerical precision.

Balancing works on the conservative defects (density, stiffness, gap): the damping mismatch
is not a split and is left out of the target (its Lynch drift is reported apart).  The same
Newton on the deviatoric part of the static stiffness nulls the small-amplitude split
instead; the two answers differ (the trims' force grows with the amplitude as
``1/(R (1 + R)^2)`` where a mass or stiffness defect acts linearly), which is the trade-off
the report shows.  Four group voltages span the 2n harmonic only once: they cannot null the
small-amplitude split and the drift at the operating amplitude together, nor the 6n (18th)
rim harmonic that the same pairs create (a 6 theta drift term, reported as the residual).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from mrig_sim.resonator.parameters import Defects, ResonatorConfig
from mrig_sim.resonator.reduction import ModalCoefficients, ReducedBasis, modal_coefficients

from .precession import PrecessionPrediction, predict_precession
from .slow_flow import SlowFlow
from .system import ModalSystem

#: Newton stops when |F| falls below this fraction of the unbalanced |F| (or stalls)
NEWTON_RTOL = 1e-12
NEWTON_MAX_ITER = 12
#: finite-difference step of the trim Jacobian [V]
TRIM_STEP = 1e-3


def pair_trims(u: np.ndarray) -> tuple[float, float, float, float]:
    """Group trims [V] of the antisymmetric pairs: (u_c, u_s, -u_c, -u_s)."""
    return (float(u[0]), float(u[1]), -float(u[0]), -float(u[1]))


def adler_vector(basis: ReducedBasis, coeffs: ModalCoefficients,
                 steady_guess: np.ndarray | None = None) -> tuple[np.ndarray,
                                                                  PrecessionPrediction]:
    """(Fc, Fs) [rad/s] of F(theta) = Fc cos 2 theta + Fs sin 2 theta, and the prediction."""
    flow = SlowFlow.from_system(ModalSystem.from_coefficients(coeffs))
    pred = predict_precession(basis, coeffs, flow, steady_guess)
    two = 2.0 * pred.drift_angle
    # F sin 2(theta - theta*) = F cos(2 theta*) sin 2 theta - F sin(2 theta*) cos 2 theta
    return np.array([-pred.drift_amplitude * math.sin(two),
                     pred.drift_amplitude * math.cos(two)]), pred


def deviatoric_split(coeffs: ModalCoefficients) -> np.ndarray:
    """(d_c, d_s): the anisotropic part of M^-1 (K - e P0 E2 - e sum P0_m H_m) (the static
    small-amplitude split; the eigenvalue difference is 2 |d|)."""
    a = np.linalg.solve(coeffs.mass, coeffs.static_stiffness_matrix)
    return np.array([0.5 * (a[0, 0] - a[1, 1]), 0.5 * (a[0, 1] + a[1, 0])])


def split_hz(coeffs: ModalCoefficients) -> float:
    """Small-amplitude frequency split at the operating point [Hz] (electrostatics in)."""
    f1, f2 = coeffs.linear_frequencies(include_electrostatic=True)
    return (f2 - f1) / (2.0 * math.pi)


def static_principal_axis(coeffs: ModalCoefficients) -> float:
    """Physical angle [rad, in [-pi/(2n), pi/(2n))] of the lower mode's antinode at the
    operating point (mass, stiffness and electrostatic stiffness); 0 when degenerate."""
    lam, vec = np.linalg.eig(np.linalg.solve(coeffs.mass, coeffs.static_stiffness_matrix))
    lam = lam.real
    if abs(lam[0] - lam[1]) <= 1e-14 * abs(lam[0] + lam[1]):
        return 0.0
    v = vec[:, int(np.argmin(lam))].real
    modal = (math.atan2(v[1], v[0]) + math.pi / 2) % math.pi - math.pi / 2
    return modal / coeffs.mode_number


def newton(residual: Callable[[np.ndarray], np.ndarray], scale: float,
           u0: np.ndarray | None = None,
           rtol: float = NEWTON_RTOL) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve residual(u) = 0 in 2 unknowns: Newton with a central-difference Jacobian (step
    TRIM_STEP), reused while it contracts by 10x per step (chord), rebuilt otherwise.

    Returns (u, residual(u), evaluations).  Stops at |r| <= rtol * scale (default
    NEWTON_RTOL) or when a step no longer reduces |r|.
    """
    u = np.zeros(2) if u0 is None else np.array(u0, dtype=float)
    r = residual(u)
    evals = 1
    jac = None
    fresh = False
    for _ in range(NEWTON_MAX_ITER):
        if np.linalg.norm(r) <= rtol * scale:
            break
        fresh = jac is None
        if jac is None:
            jac = np.empty((2, 2))
            for k in range(2):
                du = np.zeros(2)
                du[k] = TRIM_STEP
                jac[:, k] = (residual(u + du) - residual(u - du)) / (2.0 * TRIM_STEP)
            evals += 4
        step = np.linalg.solve(jac, -r)
        for _ in range(6):          # backtracking: a non-finite or larger residual halves
            u_new = u + step
            r_new = residual(u_new)
            evals += 1
            if np.all(np.isfinite(r_new)) and np.linalg.norm(r_new) < np.linalg.norm(r):
                break
            step = 0.5 * step
        if not (np.all(np.isfinite(r_new)) and np.linalg.norm(r_new) < np.linalg.norm(r)):
            if not fresh:
                jac = None          # stalled with an old Jacobian: rebuild it once
                continue
            break                   # stalled with a fresh one: the noise floor of F
        if np.linalg.norm(r_new) > 0.1 * np.linalg.norm(r):
            jac = None
        u, r = u_new, r_new
    return u, r, evals


@dataclass(frozen=True)
class BalanceResult:
    """Trims and what they do (see the module docstring); rates in rad/s, splits in Hz."""

    trim_voltages: tuple[float, float, float, float]
    split_before_hz: float
    split_after_hz: float
    drift_amplitude_before_rad_s: float
    drift_amplitude_after_rad_s: float
    principal_axis_before_rad: float
    residual_harmonics_after_rad_s: float
    damping_drift_amplitude_rad_s: float
    evaluations: int
    split_null_trim_voltages: tuple[float, float, float, float]
    split_null_split_after_hz: float
    split_null_drift_amplitude_rad_s: float
    cycle_amplitude: float

    def as_dict(self) -> dict:
        out = dict(self.__dict__)
        out["trim_voltages"] = list(self.trim_voltages)
        out["split_null_trim_voltages"] = list(self.split_null_trim_voltages)
        out["can_null_split_and_drift"] = bool(
            abs(self.split_after_hz) <= 1e-6 * max(abs(self.split_before_hz), 1e-300))
        return out


def balance(basis: ReducedBasis, config: ResonatorConfig) -> BalanceResult:
    """Trims that null the conservative defects' Adler amplitude on the pumped limit cycle.

    ``config``'s own trims are ignored (the answer is absolute).  Each evaluation builds the
    coefficients exactly as a run with those trims does (:func:`modal_coefficients`, so the
    pump frequency follows the tongue centre in ``tongue_center`` mode).
    """
    quiet = replace(config.defects, damping_mismatch=0.0)

    def at(u: np.ndarray, defects=quiet) -> ModalCoefficients:
        ex = replace(config.excitation, trim_voltages=pair_trims(u))
        return modal_coefficients(basis, config.quality_factor, ex, defects,
                                  config.electrode_coverage, config.electrostatics_model)

    base = at(np.zeros(2))

    before_vec, before = adler_vector(basis, base)
    guess = getattr(before, "_steady", None)

    def drift(u: np.ndarray) -> np.ndarray:
        return adler_vector(basis, at(u), guess)[0]

    scale = float(np.linalg.norm(before_vec))
    if not math.isfinite(scale):
        raise ValueError("balance: no stable pumped standing wave inside the gap at these "
                         "voltages (excitation.ac_voltage below the threshold?): the drift "
                         "amplitude F is undefined")
    u, _, evals = newton(drift, scale)
    after_vec, after = adler_vector(basis, at(u), guess)
    dev0 = float(np.linalg.norm(deviatoric_split(base)))
    u_split, _, _ = newton(lambda v: deviatoric_split(at(v)), max(dev0, 1e-300))
    split_vec, _ = adler_vector(basis, at(u_split), guess)
    damping = 0.0
    if config.defects.damping_mismatch:
        only = Defects(damping_mismatch=config.defects.damping_mismatch,
                       damping_angle=config.defects.damping_angle)
        damping = predict_precession(basis, at(np.zeros(2), only)).drift_amplitude
    return BalanceResult(
        trim_voltages=pair_trims(u), split_before_hz=split_hz(base),
        split_after_hz=split_hz(at(u)),
        drift_amplitude_before_rad_s=scale,
        drift_amplitude_after_rad_s=float(np.linalg.norm(after_vec)),
        principal_axis_before_rad=static_principal_axis(base),
        residual_harmonics_after_rad_s=float(after.residual),
        damping_drift_amplitude_rad_s=float(damping), evaluations=evals, split_null_trim_voltages=pair_trims(u_split),
        split_null_split_after_hz=split_hz(at(u_split)),
        split_null_drift_amplitude_rad_s=float(np.linalg.norm(split_vec)),
        cycle_amplitude=float(after.cycle_amplitude))
