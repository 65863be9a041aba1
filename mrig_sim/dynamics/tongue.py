"""The principal parametric tongue of the pumped ideal disk, from the closed form (4.12).

Edges, centre and thresholds of the region where the rest state is unstable (docs/model.md
s. 6 and 10), as functions of the DC voltage W [V], the AC voltage dW [V] and the pump
detuning sigma1 [1] (pump frequency Lambda/2pi = (2 + sigma1) f [Hz]).  Built on
:func:`mrig_sim.dynamics.analytic.tongue_margin` and
:func:`~mrig_sim.dynamics.analytic.starting_ac_voltage`; no simulation.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import brentq

from mrig_sim.dynamics import analytic
from mrig_sim.resonator.reduction import ModalCoefficients


def pump_frequency_hz(coeffs: ModalCoefficients, detuning: float | np.ndarray) -> np.ndarray:
    """Lambda / 2 pi = (2 + sigma1) f [Hz]."""
    return (2.0 + np.asarray(detuning, dtype=float)) * coeffs.omega / (2.0 * math.pi)


def detuned_coefficients(coeffs: ModalCoefficients, dc: float, ac: float,
                         detuning: float) -> ModalCoefficients:
    """The coefficients at DC voltage ``dc`` [V], AC voltage ``ac`` [V] and detuning sigma1 [1]."""
    return replace(coeffs.with_voltages(dc, ac), detuning=detuning)


def tongue_margin_at(coeffs: ModalCoefficients, dc: float, ac: float, detuning: float) -> float:
    """Eq. (4.12) margin of the rest state (> 0: unstable, inside the tongue)."""
    return analytic.tongue_margin(detuned_coefficients(coeffs, dc, ac, detuning))


def tongue_center(coeffs: ModalCoefficients, dc: float, ac: float) -> float:
    """sigma1 at the tongue centre (delta = 0): 2 sqrt(1 - e P0) - 2."""
    p0 = coeffs.with_voltages(dc, ac).voltage_squared[0]
    return 2.0 * math.sqrt(1.0 - coeffs.electrostatic * p0) - 2.0


def tongue_edges(coeffs: ModalCoefficients, dc: float, ac: float) -> tuple[float, float]:
    """(sigma_low, sigma_high) where the rest state changes stability (nan if below threshold)."""
    center = tongue_center(coeffs, dc, ac)

    def margin(s: float) -> float:
        return tongue_margin_at(coeffs, dc, ac, s)

    if margin(center) <= 0.0:
        return math.nan, math.nan
    span = 2.0 * coeffs.electrostatic * coeffs.with_voltages(dc, ac).voltage_squared[1] + 1e-9
    lo, hi = center - span, center + span
    while margin(lo) > 0.0:
        lo -= span
    while margin(hi) > 0.0:
        hi += span
    return (float(brentq(margin, lo, center, xtol=1e-15)),
            float(brentq(margin, center, hi, xtol=1e-15)))


def transition_dc_voltage(coeffs: ModalCoefficients, ac: float, detuning: float,
                          dc_max: float = 60.0, samples: int = 241) -> float:
    """Smallest W [V] that destabilises rest at pump detuning ``detuning`` and AC voltage ``ac``.

    Same closed form (4.12) as :func:`~mrig_sim.dynamics.analytic.transition_ac_voltage`, with W
    as the unknown; ``nan`` when no W up to ``dc_max`` does.
    """
    grid = np.linspace(0.0, dc_max, samples)
    values = [tongue_margin_at(coeffs, w, ac, detuning) for w in grid]
    for lo, hi, m_lo, m_hi in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True):
        if m_lo <= 0.0 < m_hi:
            return float(brentq(lambda w: tongue_margin_at(coeffs, w, ac, detuning), lo, hi,
                                xtol=1e-10))
    return math.nan


def closed_form_threshold_ac(coeffs: ModalCoefficients, dc: float) -> float:
    """dW with e P1 = 2/Q (nu = 1): P1 = 4 W dW/pi + 2 dW^2/pi, solved for dW >= 0."""
    target = 2.0 * coeffs.damping / coeffs.electrostatic      # P1 = 2 / (Q e)
    # (2/pi) dW^2 + (4 W/pi) dW - target = 0
    a, b = 2.0 / math.pi, 4.0 * dc / math.pi
    return (-b + math.sqrt(b * b + 4.0 * a * target)) / (2.0 * a)


def tongue_outline(coeffs: ModalCoefficients, dc: float | None, ac: float | None,
                   top: float, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Both edges of the tongue versus the free voltage (the one given as ``None``).

    Returns (voltages, sigma_low, sigma_high, threshold): the free voltage runs from the
    threshold (tip of the tongue, where both edges meet at its centre) to ``top``, densest near
    the tip.  Edges from the closed form (4.12) (:func:`tongue_edges`).
    """
    if ac is None:
        threshold = analytic.starting_ac_voltage(coeffs, dc)
    else:
        threshold = threshold_dc_voltage(coeffs, ac)
    if not math.isfinite(threshold) or threshold >= top:
        return np.array([]), np.array([]), np.array([]), threshold
    volts = threshold + (top - threshold) * np.linspace(0.0, 1.0, points) ** 2
    volts[0] = threshold * (1.0 + 1e-9) + 1e-12
    lo, hi = [], []
    for v in volts:
        edge = tongue_edges(coeffs, dc if dc is not None else v, ac if ac is not None else v)
        lo.append(edge[0])
        hi.append(edge[1])
    return volts, np.array(lo), np.array(hi), threshold


def threshold_dc_voltage(coeffs: ModalCoefficients, ac: float) -> float:
    """Smallest W [V] for which the tongue-centre pump at ``ac`` sustains oscillations."""
    def f(w: float) -> float:
        return analytic.starting_ac_voltage(coeffs, w) - ac

    if f(0.0) <= 0.0:
        return 0.0
    hi = 1.0
    while f(hi) > 0.0:
        hi *= 2.0
        if hi > 200.0:
            return math.nan
    return float(brentq(f, 0.0, hi, xtol=1e-9))


def centre_steady_amplitude(coeffs: ModalCoefficients, dc: float, ac: float) -> float:
    """Stable steady amplitude with the pump at the tongue centre (nan: none inside the gap)."""
    sigma = tongue_center(coeffs, dc, ac)
    steady = analytic.frequency_response(detuned_coefficients(coeffs, dc, ac, sigma), [sigma])
    amps = [p.amplitude for p in steady if p.stable]
    return max(amps) if amps else math.nan
