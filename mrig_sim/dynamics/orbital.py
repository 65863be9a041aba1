"""Orbital elements of the slow amplitudes (paper eqs. 4.4-4.7) and the pattern angle.

With the two circular components of ``z = C + i S``::

    A = ((a + n) + i (b - m)) / 2,    B = ((a - n) + i (b + m)) / 2

the orbit of (C, S) is an ellipse with major semi-axis ``r = |A| + |B|``, minor (quadrature)
semi-axis ``q = |A| - |B|``, energy ``E = (r^2 + q^2)/2 = (a^2 + b^2 + m^2 + n^2)/2``,
angular momentum ``K = r q = a n - b m`` and inclination (modal pattern angle)
``theta = (arg A + arg B)/2``, i.e. ``tan 2 theta = 2 (a b + m n) / (a^2 + m^2 - b^2 - n^2)``.
The physical standing-wave (antinode) angle on the disk is ``theta / n``.  ``theta`` is
defined modulo pi; :class:`PatternAngleUnwrapper` makes it continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OrbitalElements:
    """Elements of one slow state (all dimensionless; angles in rad)."""

    major: float        # r
    quadrature: float   # q
    energy: float       # E
    momentum: float     # K = r q
    wrapped_angle: float  # theta in (-pi/2, pi/2]


def orbital_elements(x: np.ndarray) -> OrbitalElements:
    """Elements of the state x = (a, m, b, n)."""
    a, m, b, n = (float(v) for v in x)
    abs_a = 0.5 * math.hypot(a + n, b - m)
    abs_b = 0.5 * math.hypot(a - n, b + m)
    angle = 0.5 * math.atan2(2.0 * (a * b + m * n), a * a + m * m - b * b - n * n)
    return OrbitalElements(major=abs_a + abs_b, quadrature=abs_a - abs_b,
                           energy=0.5 * (a * a + b * b + m * m + n * n),
                           momentum=a * n - b * m, wrapped_angle=angle)


def orbital_elements_array(x: np.ndarray) -> dict[str, np.ndarray]:
    """Vectorised elements of states x (..., 4): r, q, E, K and the *unwrapped* theta."""
    a, m, b, n = np.moveaxis(np.asarray(x, dtype=float), -1, 0)
    abs_a = 0.5 * np.hypot(a + n, b - m)
    abs_b = 0.5 * np.hypot(a - n, b + m)
    angle = 0.5 * np.unwrap(np.arctan2(2.0 * (a * b + m * n), a * a + m * m - b * b - n * n))
    return {"r": abs_a + abs_b, "q": abs_a - abs_b, "E": 0.5 * (a * a + b * b + m * m + n * n),
            "K": a * n - b * m, "theta": angle}


def contact_amplitudes(x: np.ndarray) -> tuple[float, float]:
    """Largest |C| and |S| over the fast phase: sqrt(a^2 + m^2), sqrt(b^2 + n^2).

    These depend on the orientation of the pattern; the rim maximum is :func:`rim_amplitude`.
    """
    a, m, b, n = (float(v) for v in x)
    return math.hypot(a, m), math.hypot(b, n)


def rim_amplitude(x: np.ndarray) -> float:
    """Largest rim displacement over the rim and the fast phase, in gaps: the major semi-axis r.

    The rim displacement is ``C cos n phi + S sin n phi``; its maximum over phi is ``|q|`` and
    the maximum of ``|q|`` over the fast phase is the major semi-axis ``r = |A| + |B|`` of the
    orbit, whatever the orientation of the pattern.  ``r >= 1`` is contact.
    """
    a, m, b, n = (float(v) for v in x)
    return 0.5 * (math.hypot(a + n, b - m) + math.hypot(a - n, b + m))


def rim_amplitude_array(x: np.ndarray) -> np.ndarray:
    """Vectorised :func:`rim_amplitude` of states x (..., 4)."""
    a, m, b, n = np.moveaxis(np.asarray(x, dtype=float), -1, 0)
    return 0.5 * (np.hypot(a + n, b - m) + np.hypot(a - n, b + m))


def state_for_standing_wave(amplitude: float, physical_angle: float, mode_number: int,
                            phase: float = 0.0) -> np.ndarray:
    """Slow state of a pure standing wave of major semi-axis ``amplitude`` (q = 0).

    The antinode lies at ``physical_angle`` on the disk (modal angle n x physical angle);
    ``phase`` is the temporal phase: C = amplitude cos(theta) cos(psi + phase), etc.
    """
    theta = mode_number * physical_angle
    ca, sa = math.cos(phase), -math.sin(phase)
    return amplitude * np.array([math.cos(theta) * ca, math.cos(theta) * sa,
                                 math.sin(theta) * ca, math.sin(theta) * sa])


class PatternAngleUnwrapper:
    """Turns the wrapped modal angle (period pi) into a continuous one, sample by sample."""

    def __init__(self, initial: float = 0.0) -> None:
        self.value = float(initial)

    def reset(self, wrapped: float) -> float:
        self.value = float(wrapped)
        return self.value

    def update(self, wrapped: float) -> float:
        """Continuous angle closest to the previous value (period pi)."""
        delta = (wrapped - self.value + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        self.value += delta
        return self.value


def whole_turn_mean_rate(t: np.ndarray, theta: np.ndarray) -> tuple[float, int]:
    """Mean d theta/dt [rad/s] over the largest whole number of half-turns ending at t[-1].

    ``theta`` is the unwrapped modal angle (period pi), so a half-turn is one period of any
    drift periodic in theta (Adler's equation): the mean over whole half-turns has no window
    bias.  The start of the window is the last time before t[-1] at which theta was k pi away
    from its final value (linear interpolation).  Returns (rate, k); with fewer than one
    half-turn in the data (locked or slow) the least-squares slope and k = 0.
    """
    t = np.asarray(t, dtype=float)
    theta = np.asarray(theta, dtype=float)
    total = float(theta[-1] - theta[0])
    turns = int(abs(total) // math.pi)
    if turns == 0 or len(t) < 3:
        if len(t) < 2:
            return math.nan, 0
        return float(np.polyfit(t - t[0], theta, 1)[0]), 0
    target = theta[-1] - math.copysign(turns * math.pi, total)
    diff = theta - target
    cross = np.nonzero(np.sign(diff[:-1]) * np.sign(diff[1:]) <= 0)[0]
    i = int(cross[-1])
    frac = diff[i] / (diff[i] - diff[i + 1]) if diff[i] != diff[i + 1] else 0.0
    t_start = t[i] + frac * (t[i + 1] - t[i])
    if not t[-1] > t_start:
        return float(np.polyfit(t - t[0], theta, 1)[0]), 0
    return float((theta[-1] - target) / (t[-1] - t_start)), turns
