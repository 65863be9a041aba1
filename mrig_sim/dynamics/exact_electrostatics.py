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
def channel_gradient(order: int, sine: bool, c: float, s: float) -> tuple[float, float]:
    """grad Phi_m of a trim rim harmonic: Phi = Re(z^k) f_k (cos) or Im(z^k) f_k (sin),
    ``z = C + i S``, ``f_k = 1 / (R (1 + R)^k)``, ``R = sqrt(1 - |z|^2)`` (docs/model.md 3.8).

    ``grad Re z^k = k (Re z^(k-1), -Im z^(k-1))``, ``grad Im z^k = k (Im z^(k-1),
    Re z^(k-1))``, ``f_k' = f_k (1/R + k/(1 + R)) / (2 R)`` (d/d|z|^2).  NaN for |z| >= 1.
    """
    sig = c * c + s * s
    rr = math.sqrt(1.0 - sig) if sig < 1.0 else math.nan
    f = 1.0 / (rr * (1.0 + rr) ** order)
    df = f * (1.0 / rr + order / (1.0 + rr)) / (2.0 * rr)
    # z^(k-1) and z^k by repeated multiplication
    pr, pi = 1.0, 0.0
    for _ in range(order - 1):
        pr, pi = pr * c - pi * s, pr * s + pi * c
    zr, zi = pr * c - pi * s, pr * s + pi * c
    if sine:
        val, gc, gs = zi, order * pi, order * pr
    else:
        val, gc, gs = zr, order * pr, -order * pi
    return f * gc + 2.0 * df * val * c, f * gs + 2.0 * df * val * s


#: layout of the packed coefficient vector of :func:`exact_flow_rhs`
_LIN, _COR, _CUB = 0, 16, 32                  # 4x4, 4x4, 4x20 (row-major)
_MINV, _E2, _GAP = 112, 116, 120             # 2x2, 2x2, 2
_NPSI = 122                                  # number of psi points, then cos, sin, weight
_PSI = 123
#: the 20 cubic monomials x_i x_j x_k, i <= j <= k (same order as slow_flow.MONOMIALS)
_MONO = np.array([(i, j, k) for i in range(4) for j in range(i, 4) for k in range(j, 4)],
                 dtype=np.int64)


def pack_coefficients(lin: np.ndarray, cor: np.ndarray, cub: np.ndarray, minv: np.ndarray,
                      e2: np.ndarray, gap: np.ndarray, cos_psi: np.ndarray,
                      sin_psi: np.ndarray, weight: np.ndarray,
                      channels: tuple = ()) -> np.ndarray:
    """One contiguous float64 vector with every coefficient of :func:`exact_flow_rhs`.

    ``channels``: (order, sine, hessian (2x2), weight per psi point) of each trim rim
    harmonic, appended after the psi grid as [count, then per channel k, sine, H, weights].
    """
    parts = [np.ravel(lin), np.ravel(cor), np.ravel(cub), np.ravel(minv), np.ravel(e2),
             np.ravel(gap), [float(len(cos_psi))], cos_psi, sin_psi, weight,
             [float(len(channels))]]
    for order, sine, hess, w in channels:
        parts += [[float(order), 1.0 if sine else 0.0], np.ravel(hess), np.ravel(w)]
    return np.ascontiguousarray(np.concatenate(parts), dtype=np.float64)


@numba.njit(cache=True, fastmath=False)
def exact_flow_rhs(x0: float, x1: float, x2: float, x3: float, rate: float,
                   coef: np.ndarray) -> tuple[float, float, float, float]:
    """dx/dt [1/s] of the slow flow with the exact electrostatic force (see module doc).

    ``coef`` (:func:`pack_coefficients`): the polynomial part (omega L0, L1, omega N on the
    20 monomials), M^-1, the linear part E2 already in L0, (g cos phi_g, g sin phi_g), and
    the psi grid with ``weight[i] = omega e V^2(psi_i) / (N nu)``.
    """
    x = (x0, x1, x2, x3)
    out = [0.0, 0.0, 0.0, 0.0]
    for r in range(4):
        acc = 0.0
        for k in range(4):
            acc += (coef[_LIN + 4 * r + k] + rate * coef[_COR + 4 * r + k]) * x[k]
        out[r] = acc
    for j in range(20):
        p = x[_MONO[j, 0]] * x[_MONO[j, 1]] * x[_MONO[j, 2]]
        if p != 0.0:
            for r in range(4):
                out[r] += coef[_CUB + 20 * r + j] * p
    m00, m01, m10, m11 = coef[_MINV], coef[_MINV + 1], coef[_MINV + 2], coef[_MINV + 3]
    e00, e01, e10, e11 = coef[_E2], coef[_E2 + 1], coef[_E2 + 2], coef[_E2 + 3]
    gc, gs = coef[_GAP], coef[_GAP + 1]
    npsi = int(coef[_NPSI])
    a0 = a1 = a2 = a3 = 0.0
    for i in range(npsi):
        cp, sp, w = coef[_PSI + i], coef[_PSI + npsi + i], coef[_PSI + 2 * npsi + i]
        c = x0 * cp + x1 * sp
        s = x2 * cp + x3 * sp
        fc, fs = gap_gradient(c, s, gc, gs)
        fc -= e00 * c + e01 * s
        fs -= e10 * c + e11 * s
        gcc = w * (m00 * fc + m01 * fs)
        gss = w * (m10 * fc + m11 * fs)
        a0 -= gcc * sp
        a1 += gcc * cp
        a2 -= gss * sp
        a3 += gss * cp
    # trim rim harmonics (docs/model.md 3.8): e v_m(psi) [grad Phi_m - H_m q], H_m q in L0;
    # one sqrt and one power series of z per psi point for all channels
    base = _PSI + 3 * npsi
    nch = int(coef[base])
    if nch > 0:
        stride = 6 + npsi
        for i in range(npsi):
            cp, sp = coef[_PSI + i], coef[_PSI + npsi + i]
            c = x0 * cp + x1 * sp
            s = x2 * cp + x3 * sp
            sig = c * c + s * s
            rr = math.sqrt(1.0 - sig) if sig < 1.0 else math.nan
            one_r = 1.0 + rr
            fc = 0.0
            fs = 0.0
            for j in range(nch):
                pos = base + 1 + j * stride
                order = int(coef[pos])
                w = coef[pos + 6 + i]
                pr, pi = 1.0, 0.0                       # z^(k-1)
                for _ in range(order - 1):
                    pr, pi = pr * c - pi * s, pr * s + pi * c
                zr, zi = pr * c - pi * s, pr * s + pi * c
                f = 1.0 / (rr * one_r ** order)
                df = f * (1.0 / rr + order / one_r) / (2.0 * rr)
                if coef[pos + 1] != 0.0:
                    val, gc_, gs_ = zi, order * pi, order * pr
                else:
                    val, gc_, gs_ = zr, order * pr, -order * pi
                gxc = f * gc_ + 2.0 * df * val * c - (coef[pos + 2] * c + coef[pos + 3] * s)
                gxs = f * gs_ + 2.0 * df * val * s - (coef[pos + 4] * c + coef[pos + 5] * s)
                fc += w * gxc
                fs += w * gxs
            gcc = m00 * fc + m01 * fs
            gss = m10 * fc + m11 * fs
            a0 -= gcc * sp
            a1 += gcc * cp
            a2 -= gss * sp
            a3 += gss * cp
    return out[0] + a0, out[1] + a1, out[2] + a2, out[3] + a3


def psi_grid(points: int = PSI_POINTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """psi samples with their cos and sin over one period."""
    psi = 2.0 * math.pi * np.arange(points) / points
    return psi, np.cos(psi), np.sin(psi)
