"""Exact electrostatic force of the averaged slow flow (``electrostatics.model: exact``).

The co-energy per unit e V^2 of the rim over the electrodes (docs/model.md section 3.3) is
``Phi(q) = (1/2 pi) int dphi / (D(phi) - x(phi))`` with ``x = C cos n phi + S sin n phi`` and
the gap ``D = 1 + g cos(2 n phi + phi_g)``.  Over the full circle, with ``s = |q|``,
``R = sqrt(1 - s^2)``::

    Phi0 = 1/R,                         grad Phi0 = q / R^3                  (g = 0, exact)
    Phi_g = -g Q2(q) h(s^2),            Q2 = (C^2 - S^2) cos phi_g - 2 C S sin phi_g,
    h = (2 R + 1) / (R^3 (1 + R)^2)     (first order in g; h(0) = 3/4, h'(0) = 5/4)

so the force is ``e V^2(psi) grad Phi`` exactly in x (first order in g).  The slow flow needs
its mean over the fast phase psi: the part beyond the linear one (``grad Phi - E2 q``,
``E2`` = Hessian at 0, kept in the linear matrix L0) is averaged here by the trapezoidal rule
on :data:`PSI_POINTS` points, in a numba-compiled kernel that also evaluates the polynomial
part of the flow (linear, Coriolis, geometric cubic).  The integrand is analytic in psi; its
harmonics decay like ``exp(-k arcosh((1 - E)/(2|A||B|))/2)``: 48 points give 1e-12 at
r = 0.5 and ~1e-7 at r = 0.9 (docs/model.md section 3.3).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: fast-phase points of the trapezoidal mean of the exact electrostatic force
PSI_POINTS = 48


@numba.njit(cache=True, fastmath=False)
def gap_gradient(c: float, s: float, gc: float, gs: float) -> tuple[float, float]:
    """grad Phi / 1 of the exact co-energy (ideal + first order in the gap), (C, S) parts.

    ``gc, gs`` = g cos(phi_g), g sin(phi_g).  NaN when s >= 1 (no bounded co-energy).
    """
    sig = c * c + s * s
    rr = math.sqrt(1.0 - sig) if sig < 1.0 else math.nan
    inv3 = 1.0 / (rr * rr * rr)
    fc = c * inv3
    fs = s * inv3
    if gc != 0.0 or gs != 0.0:
        one_r = 1.0 + rr
        h = (2.0 * rr + 1.0) / (rr * rr * rr * one_r * one_r)
        dh = (8.0 * rr * rr + 9.0 * rr + 3.0) / (2.0 * rr ** 5 * one_r ** 3)
        q2 = (c * c - s * s) * gc - 2.0 * c * s * gs
        # Phi_g = -Q2 h(sig): grad = -(h grad Q2 + 2 Q2 h' q)
        fc -= h * 2.0 * (c * gc - s * gs) + 2.0 * q2 * dh * c
        fs -= h * 2.0 * (-s * gc - c * gs) + 2.0 * q2 * dh * s
    return fc, fs


@numba.njit(cache=True, fastmath=False)
def exact_flow_rhs(x0: float, x1: float, x2: float, x3: float, rate: float,
                   lin: np.ndarray, cor: np.ndarray, cub: np.ndarray, mono: np.ndarray,
                   cos_psi: np.ndarray, sin_psi: np.ndarray, weight: np.ndarray,
                   minv: np.ndarray, e2: np.ndarray, gap: np.ndarray
                   ) -> tuple[float, float, float, float]:
    """dx/dt [1/s] of the slow flow with the exact electrostatic force (see module doc).

    ``lin``/``cor``/``cub``: the polynomial part (omega L0, L1, omega N on ``mono``);
    ``weight[i] = omega e V^2(psi_i) / (N nu)``; ``minv`` M^-1; ``e2`` the linear part already
    in ``lin``; ``gap`` = (g cos phi_g, g sin phi_g).
    """
    x = (x0, x1, x2, x3)
    out = [0.0, 0.0, 0.0, 0.0]
    for r in range(4):
        acc = 0.0
        for k in range(4):
            acc += (lin[r, k] + rate * cor[r, k]) * x[k]
        out[r] = acc
    for j in range(mono.shape[0]):
        p = x[mono[j, 0]] * x[mono[j, 1]] * x[mono[j, 2]]
        for r in range(4):
            out[r] += cub[r, j] * p
    gc, gs = gap[0], gap[1]
    for i in range(cos_psi.shape[0]):
        cp, sp = cos_psi[i], sin_psi[i]
        c = x0 * cp + x1 * sp
        s = x2 * cp + x3 * sp
        fc, fs = gap_gradient(c, s, gc, gs)
        fc -= e2[0, 0] * c + e2[0, 1] * s
        fs -= e2[1, 0] * c + e2[1, 1] * s
        w = weight[i]
        gcc = w * (minv[0, 0] * fc + minv[0, 1] * fs)
        gss = w * (minv[1, 0] * fc + minv[1, 1] * fs)
        out[0] -= gcc * sp
        out[1] += gcc * cp
        out[2] -= gss * sp
        out[3] += gss * cp
    return out[0], out[1], out[2], out[3]


def psi_grid(points: int = PSI_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """psi samples with their cos and sin over one period."""
    psi = 2.0 * math.pi * np.arange(points) / points
    return psi, np.cos(psi), np.sin(psi)
