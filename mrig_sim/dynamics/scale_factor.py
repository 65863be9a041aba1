"""Second-order scale factor of the pumped ideal disk (docs/model.md section 7, issue 8 item 8).

First-order averaging gives the ideal disk's precession rate as exactly eta Omega.  The full
modal ODE (every order) precesses at ``eta_eff Omega`` with, exactly to first order in Omega
and to all orders in the small parameters (derivation in docs/model.md section 7)::

    eta_eff = eta (1 - d Y),    Y = <w_v . Jr q*>,   d = 1/Q  (M = I, D = d I: ideal disk)

where ``q*(tau)`` is the pumped periodic orbit of the full ODE at Omega = 0, ``w = (w_q, w_v)``
the periodic adjoint (left Floquet) vector of its neutral rotation mode ``(Jr q*, Jr q*')``
normalised to ``w . (Jr q*, Jr q*') = 1``, ``Jr = [[0, -1], [1, 0]]`` and <.> the mean over one
period 2 pi / nu.  To leading order ``w_v`` follows from the averaged flow's left null vector
``w0`` (normalised on the rotation generator (-b, -n, a, m)) through the demodulation map, and

    eta_eff / eta - 1 = -(d / (2 nu)) w0 . (n, -b, -m, a)        (+ O(d eps))

which is :func:`scale_factor_correction`, ~1e-5 at Table 1 and free to evaluate (it uses the
pumped standing wave and w0 that the phase reduction computes anyway).
:func:`periodic_orbit_scale_factor` is the all-orders computation (Newton shooting of the full
ODE's periodic orbit, monodromy and adjoint), used to validate it (tests, bench).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .slow_flow import SlowFlow
from .system import ModalSystem

#: rotation generator on q = (C, S): Jr q = (-S, C) (i z for z = C + i S)
JR = np.array([[0.0, -1.0], [1.0, 0.0]])


def left_null_vector(flow: SlowFlow, steady: np.ndarray) -> np.ndarray:
    """Left null vector w0 of the ideal flow's Jacobian at the pumped standing wave ``steady``
    (Omega = 0), normalised so that w0 . (-b, -n, a, m) = 1 (the rotation generator)."""
    vals, left = np.linalg.eig(flow.jacobian(steady, 0.0).T)
    w0 = left[:, int(np.argmin(np.abs(vals)))].real
    a, m, b, n = (float(v) for v in steady)
    return w0 / float(w0 @ np.array([-b, -n, a, m]))


def ideal_damping(system: ModalSystem) -> float:
    """d = (M^-1 D)_00 [1]: the scalar damping of the ideal disk (M = I, D = d I)."""
    return float((system.mass_inverse @ system.damping_matrix)[0, 0])


def scale_factor_correction(flow: SlowFlow, steady: np.ndarray | None,
                            w0: np.ndarray | None = None) -> float:
    """eta_eff/eta - 1 [1] of the ideal pumped disk, leading order (module docstring).

    ``flow`` is the ideal disk's slow flow, ``steady`` its pumped standing wave (Omega = 0),
    ``w0`` its left null vector (computed if None).  0 without a pumped standing wave (free
    oscillations: the linear free disk precesses at exactly eta Omega, docs/model.md s. 7).
    """
    if steady is None:
        return 0.0
    if w0 is None:
        w0 = left_null_vector(flow, steady)
    a, m, b, n = (float(v) for v in steady)
    y_mean = float(w0 @ np.array([n, -b, -m, a])) / (2.0 * flow.nu)
    return -ideal_damping(flow.system) * y_mean


@dataclass(frozen=True)
class PeriodicOrbitScaleFactor:
    """All-orders scale factor of the full ODE's pumped periodic orbit.

    Attributes:
        correction: eta_eff/eta - 1 from eta_eff = eta (1 - d Y) (the identity).
        direct: eta_eff/eta - 1 from <w . f_Coriolis> directly (no identity; its error is the
            error of w, ~1e-11 / |Floquet exponents| : a check of the identity).
        orbit: (C, S, C', S') at tau = 0 of the periodic orbit.
        residual: |phi_T(y0) - y0| of the converged orbit.
        multipliers: Floquet multipliers (one is 1: the rotation).
    """

    correction: float
    direct: float
    orbit: np.ndarray
    residual: float
    multipliers: np.ndarray


def _jacobian(system: ModalSystem, tau: float, y: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """d(full_rhs)/dy (4x4) by central differences.  The linear part is exact under central
    differences; the nonlinear part is O(eps) with the truncation error ~h^2 eps, round-off
    ~1e-16/h: ~1e-12 absolute."""
    jac = np.empty((4, 4))
    for k in range(4):
        yp, ym = y.copy(), y.copy()
        yp[k] += h
        ym[k] -= h
        jac[:, k] = (np.array(system.full_rhs(tau, yp, 0.0))
                     - np.array(system.full_rhs(tau, ym, 0.0))) / (2.0 * h)
    return jac


def _one_period(system: ModalSystem, y0: np.ndarray, rtol: float) -> np.ndarray:
    """Integrate orbit, monodromy and the two forced variational equations over one period.

    State: y (4), Phi (16), u_Y (4) with forcing (0, Jr q*), u_C (4) with forcing (0, 2 Jr q*')
    (the Coriolis force per unit eta Omega/omega for M = I)."""
    period = 2.0 * math.pi / system.nu

    def rhs(tau: float, z: np.ndarray) -> np.ndarray:
        y = z[:4]
        jac = _jacobian(system, tau, y)
        phi = z[4:20].reshape(4, 4)
        u_y, u_c = z[20:24], z[24:28]
        force_y = np.concatenate([[0.0, 0.0], JR @ y[:2]])
        force_c = np.concatenate([[0.0, 0.0], 2.0 * (JR @ y[2:])])
        return np.concatenate([system.full_rhs(tau, y, 0.0), (jac @ phi).ravel(),
                               jac @ u_y + force_y, jac @ u_c + force_c])

    z0 = np.concatenate([y0, np.eye(4).ravel(), np.zeros(8)])
    sol = solve_ivp(rhs, (0.0, period), z0, method="DOP853", rtol=rtol, atol=rtol * 1e-2)
    return sol.y[:, -1]


def periodic_orbit_scale_factor(system: ModalSystem, steady: np.ndarray,
                                rtol: float = 1e-12, tol: float = 1e-11,
                                iterations: int = 12) -> PeriodicOrbitScaleFactor:
    """All-orders eta_eff/eta - 1 of the ideal ``system``'s pumped periodic orbit.

    Newton shooting (period 2 pi/nu, Omega = 0) seeded by the averaged standing wave
    ``steady`` = (a, m, b, n) at tau = 0 (C = a, S = b, C' = nu m, S' = nu n), with the phase
    condition (rotation generator) . dy = 0 that removes the neutral direction; then the left
    eigenvector w0 of the monodromy M for the multiplier 1 (w0 . G y0 = 1) and the period
    means <w . g> = w0 . u_g(T) / T of the forced variational solutions u_g (u_g(0) = 0).
    Costs ~1 s (Python right-hand side): a validation tool, not part of the prediction.
    """
    nu = system.nu
    a, m, b, n = (float(v) for v in steady)
    y0 = np.array([a, b, nu * m, nu * n])
    out = None
    residual = math.inf
    for _ in range(iterations):
        out = _one_period(system, y0, rtol)
        res = out[:4] - y0
        residual = float(np.linalg.norm(res))
        if residual <= tol * np.linalg.norm(y0):
            break
        mono = out[4:20].reshape(4, 4)
        gen = np.concatenate([JR @ y0[:2], JR @ y0[2:]])
        lhs = np.vstack([mono - np.eye(4), gen[None, :]])
        y0 = y0 - np.linalg.lstsq(lhs, np.concatenate([res, [0.0]]), rcond=None)[0]
    else:
        out = _one_period(system, y0, rtol)
        residual = float(np.linalg.norm(out[:4] - y0))
    assert out is not None
    mono = out[4:20].reshape(4, 4)
    gen = np.concatenate([JR @ y0[:2], JR @ y0[2:]])
    # left null vector of M - I: the left singular vector of its smallest singular value
    u, _, _ = np.linalg.svd(mono - np.eye(4))
    w0 = u[:, -1]
    w0 = w0 / float(w0 @ gen)
    period = 2.0 * math.pi / nu
    y_mean = float(w0 @ out[20:24]) / period
    direct = float(w0 @ out[24:28]) / period
    return PeriodicOrbitScaleFactor(correction=-ideal_damping(system) * y_mean,
                                    direct=direct - 1.0, orbit=y0, residual=residual,
                                    multipliers=np.linalg.eigvals(mono))
