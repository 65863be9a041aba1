"""Electrostatic and dissipative terms of the modal equations (docs/model.md 3.3-3.4).

* :func:`electrostatic_forms` -- quadratic and quartic forms of the quartic co-energy with the
  gap harmonic (exact in g); :func:`exact_hessian_at_rest` -- the exact model's linear part.
* :func:`meander_voltage_harmonics` (the paper's first-harmonic expansion) and
  :func:`exact_meander_harmonics` (M^2 = M) of V^2; :func:`voltage_harmonics` picks by model.
* :func:`damping_matrix` -- damping with mismatch; :func:`isotropic_cubic`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def meander_voltage_harmonics(dc_voltage: float, ac_voltage: float) -> tuple[float, float, float]:
    """(P0, P1, P2) of V^2 = P0 + P1 sin(Lambda t) + P2 cos(2 Lambda t)  [V^2] (eq. 2.8).

    V = W + dW M(t) with the meander's first harmonic M = 1/2 + (2/pi) sin(Lambda t).
    """
    w, dw = dc_voltage, ac_voltage
    p0 = w * w + w * dw + dw * dw / 4.0 + 2.0 * dw * dw / math.pi ** 2
    p1 = 4.0 * w * dw / math.pi + 2.0 * dw * dw / math.pi
    p2 = -2.0 * dw * dw / math.pi ** 2
    return p0, p1, p2


#: phi points per unit mode number for the gap-weighted electrostatic integrals
GAP_PHI_POINTS_PER_N = 256


def electrostatic_forms(mode_number: int, gap_amplitude: float = 0.0,
                        gap_angle: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Quadratic (2x2) and quartic (5) forms of the quartic electrostatic co-energy per e V^2.

    With the gap ``d(phi) = d D(phi)``, ``D = 1 + g cos(2 n phi + phi_g)`` and the rim
    displacement ``d x``, ``x = C cos n phi + S sin n phi``, the co-energy per unit e V^2
    (docs/model.md section 3.3) is ``Phi(q) = (1/2 pi) int dphi / (D - x)``, expanded to
    fourth order in x: ``Phi = sum_k (1/2 pi) int x^k D^-(k+1) dphi``.  The odd powers vanish
    (their harmonics are odd multiples of n), so ``Phi = q^T E2 q / 2 + P_e(q)``.  Returns
    ``E2`` (identity for a uniform gap) and the coefficients of ``P_e`` on (C^4, C^3 S,
    C^2 S^2, C S^3, S^4) ((3/8, 0, 3/4, 0, 3/8) for a uniform gap, i.e. grad P_e =
    (3/2)|q|^2 q).  The phi integrals are trapezoidal sums on 256 n points: exact for the
    trigonometric part, and D^-k's harmonics of order j (2n) decay as (g/(1+sqrt(1-g^2)))^j,
    below 1e-9 at j = 64 for the largest g = 0.5.
    """
    n = int(mode_number)
    count = GAP_PHI_POINTS_PER_N * n
    phi = 2.0 * math.pi * np.arange(count) / count
    gap = 1.0 + gap_amplitude * np.cos(2 * n * phi + gap_angle)
    c, s = np.cos(n * phi), np.sin(n * phi)
    w2, w4 = gap ** -3, gap ** -5
    quad = 2.0 * np.array([[np.mean(c * c * w2), np.mean(c * s * w2)],
                           [np.mean(c * s * w2), np.mean(s * s * w2)]])
    quart = np.array([np.mean(c ** 4 * w4), 4.0 * np.mean(c ** 3 * s * w4),
                      6.0 * np.mean(c * c * s * s * w4), 4.0 * np.mean(c * s ** 3 * w4),
                      np.mean(s ** 4 * w4)])
    return quad, quart


def damping_matrix(quality_factor: float, mismatch: float = 0.0, axis_angle: float = 0.0,
                   mode_number: int = 3) -> np.ndarray:
    """Dimensionless modal damping matrix (2x2): (1/Q) [I + (delta/2) R(2 n phi_d)].

    ``R(b) = [[cos b, sin b], [sin b, -cos b]]`` has the eigenvector (cos n phi_d,
    sin n phi_d) -- the standing wave with its antinode at the physical angle ``phi_d`` --
    with eigenvalue +1: that axis has damping 1/Q (1 + delta/2), the one at phi_d + pi/(2n)
    1/Q (1 - delta/2).
    """
    b = 2.0 * mode_number * axis_angle
    rot = np.array([[math.cos(b), math.sin(b)], [math.sin(b), -math.cos(b)]])
    return (np.eye(2) + 0.5 * mismatch * rot) / quality_factor


def isotropic_cubic(quartic: np.ndarray) -> float:
    """Cubic force coefficient of the rotation average of a quartic form on (C^4 .. S^4):
    C^4 and S^4 average to (3/8)(C^2+S^2)^2, C^2 S^2 to (1/8)(C^2+S^2)^2, so the average is
    beta |q|^4 with 4 beta = (3/2)(c40 + c04) + (1/2) c22."""
    q = quartic
    return float(1.5 * (q[0] + q[4]) + 0.5 * q[2])


def exact_meander_harmonics(dc_voltage: float, ac_voltage: float,
                            count: int = 4) -> tuple[tuple[float, float, float],
                                                     tuple[float, ...]]:
    """V^2 of the 0/1 meander without truncation: ((P0, P1, 0), (P3, P5, ...)) [V^2].

    V = W + dW M(t), M in {0, 1} (duty 1/2) has M^2 = M, so V^2 = W^2 + (2 W dW + dW^2) M(t)
    exactly, and M = 1/2 + (2/pi) sum_{k odd} sin(k Lambda t)/k.  Hence
    ``P0 = W^2 + W dW + dW^2/2``, ``P_k = (2/pi)(2 W dW + dW^2)/k`` for sin(k Lambda t),
    k = 1, 3, 5, ..., and no cos(2 Lambda t) term.  Returns the first ``count`` odd harmonics:
    P1 in the triple, P3, P5, P7 separately (harmonics above 7 Lambda are non-resonant for
    every term of the slow flow at first order and are dropped; docs/model.md section 3.3).
    """
    w, dw = dc_voltage, ac_voltage
    amp = 2.0 * w * dw + dw * dw
    p0 = w * w + 0.5 * amp
    p1 = 2.0 * amp / math.pi
    higher = tuple(p1 / k for k in range(3, 2 * count, 2))
    return (p0, p1, 0.0), higher


def voltage_harmonics(model: str, dc_voltage: float,
                      ac_voltage: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """((P0, P1, P2), higher harmonics) of V^2 for ``electrostatics.model`` [V^2]."""
    if model == "exact":
        return exact_meander_harmonics(dc_voltage, ac_voltage)
    return meander_voltage_harmonics(dc_voltage, ac_voltage), ()


def exact_hessian_at_rest(gap_amplitude: float, gap_angle: float) -> np.ndarray:
    """E2 of the exact model: Hessian at q = 0 of the exact co-energy, first order in g:
    ``Phi = |q|^2/2 - (3/4) g [(C^2 - S^2) cos phi_g - 2 C S sin phi_g] + O(|q|^4)``."""
    gc, gs = gap_amplitude * math.cos(gap_angle), gap_amplitude * math.sin(gap_angle)
    return np.eye(2) - 1.5 * np.array([[gc, -gs], [-gs, -gc]])


# --- electrode groups and trims (docs/model.md section 3.8) ----------------------------------

#: electrodes on the rim (paper Fig. 3): electrode j at 15 deg * j belongs to group j mod 4
ELECTRODE_COUNT = 24
GROUP_COUNT = 4
#: largest fast-phase harmonic k = m / n of an electrode-pattern harmonic m that is modelled
MAX_CHANNEL_ORDER = 8


@dataclass(frozen=True)
class ElectrodeChannel:
    """One rim harmonic of V^2(phi, t)/c created by unequal group voltages.

    ``v(phi, t) = V^2(phi, t) / c`` contains ``v_m(t) cos(m phi)`` (``sine`` False) or
    ``v_m(t) sin(m phi)`` (``sine`` True) with ``m = order * n``; its co-energy per unit e is
    ``Phi_m = Re(z^k) / (R (1 + R)^k)`` (cos) or ``Im(z^k) / (R (1 + R)^k)`` (sin),
    ``z = C + i S``, ``k = order``, ``R = sqrt(1 - |z|^2)``.  ``voltage_squared`` (P0, P1, P2)
    and ``higher`` (P3, P5, ...) [V^2] are v_m's meander harmonics, the same time basis as
    the mean V^2.
    """

    order: int
    sine: bool
    voltage_squared: tuple[float, float, float]
    higher: tuple[float, ...] = ()

    @property
    def hessian(self) -> np.ndarray:
        """Hessian of Phi_m at q = 0 (2x2): nonzero for k = 2 only (Phi_2 ~ Q2 / 4)."""
        if self.order != 2:
            return np.zeros((2, 2))
        if self.sine:
            return np.array([[0.0, 0.5], [0.5, 0.0]])
        return np.array([[0.5, 0.0], [0.0, -0.5]])

    @property
    def quartic(self) -> np.ndarray:
        """Fourth-order part of Phi_m on (C^4, C^3 S, C^2 S^2, C S^3, S^4) (quartic model):
        k = 2: |z|^2 Re/Im(z^2)/4; k = 4: Re/Im(z^4)/16; other orders: none."""
        if self.order == 2:
            return np.array([0.0, 0.5, 0.0, 0.5, 0.0]) if self.sine else np.array(
                [0.25, 0.0, 0.0, 0.0, -0.25])
        if self.order == 4:
            return np.array([0.0, 0.25, 0.0, -0.25, 0.0]) if self.sine else np.array(
                [1.0, 0.0, -6.0, 0.0, 1.0]) / 16.0
        return np.zeros(5)


def electrode_group_weights(mode_number: int, coverage: float) -> list[tuple[int, bool,
                                                                              np.ndarray]]:
    """(k, sine, w_g) of every rim harmonic of the group indicator functions over c.

    Group g holds the 6 electrodes at (g + 4 i) 15 deg, each of angular width c 2 pi/24
    centred there; its indicator is ``c/4 + sum_l (2/(pi l)) sin(l pi c/4) cos(6 l phi
    - l g pi/2)``.  So ``v = V^2(phi)/c`` has the mean ``sum_g V_g^2 / 4`` and, at
    ``m = 6 l``, ``cos(m phi) sum_g w_g V_g^2`` with ``w_g = A_l cos(l g pi/2)`` and
    ``sin(m phi) sum_g A_l sin(l g pi/2) V_g^2``, ``A_l = 2 sin(l pi c/4)/(pi l c)``.
    Kept: m a multiple of n with an even k = m/n <= 8 (odd k average out of the slow flow
    exactly; see docs/model.md 3.8) and l not a multiple of 4 (those harmonics, 24 j, have
    equal weights on every group: the uniform-voltage pattern harmonics, not modelled).
    """
    n = int(mode_number)
    out = []
    for ell in range(1, MAX_CHANNEL_ORDER * n // 6 + 1):
        m = 6 * ell
        if ell % 4 == 0 or m % n or (m // n) % 2 or m // n > MAX_CHANNEL_ORDER:
            continue
        amp = 2.0 * math.sin(ell * math.pi * coverage / 4.0) / (math.pi * ell * coverage)
        g = np.arange(GROUP_COUNT)
        for sine, w in ((False, np.cos(ell * g * math.pi / 2.0)),
                        (True, np.sin(ell * g * math.pi / 2.0))):
            w = np.where(np.abs(w) < 1e-12, 0.0, w) * amp
            if np.any(w != 0.0):
                out.append((m // n, sine, w))
    return out


def group_voltage_harmonics(model: str, dc_voltage: float, ac_voltage: float,
                            trims: tuple[float, ...], mode_number: int, coverage: float,
                            isotropic_pump: bool = False
                            ) -> tuple[tuple[float, float, float], tuple[float, ...],
                                       tuple[ElectrodeChannel, ...]]:
    """Mean V^2 harmonics over the groups and the channels the trims create.

    Group g is driven by V_g = W + trim_g + dW M(t).  Returns ((P0, P1, P2), higher) of
    ``sum_g V_g^2 / 4`` (identical to :func:`voltage_harmonics` for equal trims) and the
    :class:`ElectrodeChannel` list (empty for equal trims).
    """
    trims = tuple(float(t) for t in trims)
    if all(t == trims[0] for t in trims):
        volt2, higher = voltage_harmonics(model, dc_voltage + trims[0], ac_voltage)
        return volt2, higher, ()
    amplitudes = [ac_voltage] * len(trims)
    if isotropic_pump:      # dW_g with 2 V_g dW_g + dW_g^2 = mean over the groups (17.4)
        levels = [dc_voltage + t for t in trims]
        c_bar = float(np.mean([2.0 * v * ac_voltage + ac_voltage ** 2 for v in levels]))
        amplitudes = [math.sqrt(v * v + c_bar) - v for v in levels]
    per_group = [voltage_harmonics(model, dc_voltage + t, dw) for t, dw in zip(trims,
                                                                              amplitudes)]
    base = np.array([pg[0] for pg in per_group])                  # (4, 3)
    high = np.array([pg[1] for pg in per_group]).reshape(GROUP_COUNT, -1)
    volt2 = tuple(float(v) for v in base.mean(axis=0))
    higher = tuple(float(v) for v in high.mean(axis=0))
    channels = []
    for order, sine, w in electrode_group_weights(mode_number, coverage):
        p = w @ base
        if np.max(np.abs(p)) <= 1e-14 * max(float(np.max(np.abs(base))), 1e-300):
            continue
        channels.append(ElectrodeChannel(order, sine, tuple(float(v) for v in p),
                                         tuple(float(v) for v in w @ high)))
    return volt2, higher, tuple(channels)
