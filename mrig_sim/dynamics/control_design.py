"""Operating point, plant gains and loop stability of the whole-angle loops (docs/model.md 17.3).

Everything here is predicted from the parameters (the ideal disk's slow flow plus the actuator
fields), never read from a simulated state.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from scipy.optimize import fsolve

from .control import ControlLaw, control_rhs
from .precession import PrecessionPrediction, pumped_standing_wave
from .slow_flow import SlowFlow

#: relative finite-difference step of the closed-loop Jacobian
JACOBIAN_STEP = 1e-7


def operating_point(ideal: SlowFlow, fields: tuple[SlowFlow, SlowFlow, SlowFlow],
                    setpoint: float, limits: tuple[float, float]):
    """(x*, u_A*, G_A0, G_Q0, lambda_q) of the ideal disk held at r = ``setpoint`` (pattern at
    theta = 0, Omega = 0), or None when no pump command in ``limits`` holds it.

    x* = R (cos beta, sin beta, 0, 0) with a' = m' = 0 under the pump scale 1 + u_A*;
    G_A0 = dr/du_A of the steady (a, m) plant, G_Q0 = dq/du_Q [1/V^2] of the quadrature plant
    dq/dt = lambda_q q + b_Q u_Q (lambda_q [1/s] the trace of the (b, n) block, whose other
    eigenvalue is the neutral rotation)."""
    pump, _, sine = fields
    cycle = pumped_standing_wave(ideal)
    beta0 = 0.0 if cycle is None else math.atan2(cycle[1], cycle[0])

    def state(beta: float) -> np.ndarray:
        return setpoint * np.array([math.cos(beta), math.sin(beta), 0.0, 0.0])

    def residual(v: np.ndarray) -> np.ndarray:
        x = state(float(v[0]))
        return (ideal.rhs(x, 0.0) + float(v[1]) * pump.rhs(x, 0.0))[:2] / ideal.omega

    best = None
    for beta in (beta0, beta0 + 0.5, beta0 - 0.5, beta0 + 1.5):
        sol, info, ier, _ = fsolve(residual, [beta, 0.0], full_output=True, xtol=1e-13)
        if ier == 1 and np.linalg.norm(residual(sol)) < 1e-12:
            if limits[0] <= sol[1] <= limits[1]:
                if best is None or abs(sol[1]) < abs(best[1]):
                    best = sol
    if best is None:
        return None
    beta, u_a = float(best[0]), float(best[1])
    x = state(beta)
    jac = ideal.jacobian(x, 0.0) + u_a * pump.jacobian(x, 0.0)
    gain_a = float(x[:2] / setpoint @ -np.linalg.solve(jac[:2, :2], pump.rhs(x, 0.0)[:2]))
    lam_q = float(jac[2, 2] + jac[3, 3])
    c_q = np.array([-math.sin(beta), math.cos(beta)])
    b_q = float(c_q @ sine.rhs(x, 0.0)[2:])
    if not (math.isfinite(gain_a) and gain_a != 0.0 and lam_q < 0.0 and b_q != 0.0):
        return None
    return x, u_a, gain_a, -b_q / lam_q, lam_q


def closed_loop_jacobian(flow: SlowFlow, law: ControlLaw, rate: float = 0.0) -> np.ndarray:
    """8x8 Jacobian [1/s] of (slow flow + loops) at the ideal operating point of ``law``."""
    y0 = np.concatenate([law.operating_point,
                         [law.setpoint, 0.0, law.operating_pump, 0.0]])
    packed = law.packed
    ident = (law.operating_pump, 0.0, 0.0)   # identification states: slow, held (17.8)

    def f(y: np.ndarray) -> np.ndarray:
        d = np.array(control_rhs(*[float(v) for v in y], *ident, packed)[:8])
        d[:4] += flow.rhs(y[:4], rate)
        return d

    jac = np.empty((8, 8))
    for k in range(8):
        h = JACOBIAN_STEP * max(abs(y0[k]), 1e-3 if k != 7 else 1.0)
        yp, ym = y0.copy(), y0.copy()
        yp[k] += h
        ym[k] -= h
        jac[:, k] = (f(yp) - f(ym)) / (2.0 * h)
    return jac


def loop_growth_rate(flow: SlowFlow, law: ControlLaw) -> float:
    """Largest real part [1/s] of the closed-loop eigenvalues apart from the neutral pattern
    rotation: < 0 stable, > 0 the loops oscillate with growing amplitude."""
    vals = np.linalg.eigvals(closed_loop_jacobian(flow, law))
    vals = np.delete(vals, int(np.argmin(np.abs(vals))))
    return float(np.max(vals.real))


def quadrature_gain_limit(law: ControlLaw) -> float:
    """Closed form k_Q < |lambda_q| + omega_f [1/s] of the quadrature loop (first-order plant,
    first-order demodulator filter, integral control: Routh-Hurwitz, docs/model.md 17.3)."""
    return abs(law.quadrature_rate) + law.filter_rate


def critical_gain(flow: SlowFlow, law: ControlLaw, loop: str, upper: float = 1e6) -> float:
    """Gain [1/s] of ``loop`` ('amplitude' or 'quadrature') at which the closed loop turns
    unstable (bisection on :func:`loop_growth_rate`, the other gain as in ``law``); inf when
    it stays stable up to ``upper``."""
    def grows(k: float) -> bool:
        trial = law.with_gains(**{f"{loop}_gain": k})
        return loop_growth_rate(flow, trial) > 0.0

    lo, hi = 0.0, 1.0
    while not grows(hi):
        lo, hi = hi, hi * 2.0
        if hi > upper:
            return math.inf
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if grows(mid) else (mid, hi)
    return 0.5 * (lo + hi)


def whole_angle_prediction(model) -> PrecessionPrediction:
    """First-order drift law under whole-angle control (docs/model.md 17.5, 17.9): the
    quadrature loop removes the static split's drift, the damping mismatch's (Lynch) and the
    gap harmonic's pumped anisotropy (:func:`gap_drift`) and, with a common meander amplitude,
    the trims' pumped anisotropy (:func:`pump_anisotropy_drift`, 17.10) stay, in vector sum:
    theta' = eta_eff Omega + F sin 2 (theta - theta*), Lynch's F = omega delta / (4 Q) at
    theta* = n phi_d; eta_eff = the readout's eta (1 + c) (section 7).  With the damping
    compensation Lynch's term is 0 (17.8: cancelled to first order once identified)."""
    c = model.coefficients
    f = c.omega * c.damping_mismatch * float(np.mean(c.damping)) / 4.0
    if model.control.compensation is not None:
        f = 0.0     # damping compensation (17.8) cancels it to first order once identified
    angle = (c.mode_number * c.damping_angle) % math.pi
    total = adler_sum((float(f), float(angle)), gap_drift(model), pump_anisotropy_drift(model))
    return PrecessionPrediction(model.readout_eta, total[0], total[1],
                                float(model.control.setpoint), math.nan,
                                model.scale_factor_correction)


def adler_sum(*terms: tuple[float, float]) -> tuple[float, float]:
    """(F [rad/s] >= 0, theta* [rad] in [0, pi)) of sum_j F_j sin 2 (theta - theta*_j): the
    first harmonics add as F e^{-2 i theta*} (docs/model.md 17.9)."""
    z = sum(f * cmath.exp(-2j * t) for f, t in terms)
    if z == 0:
        return 0.0, 0.0
    return float(abs(z)), float((-0.5 * cmath.phase(z)) % math.pi)


#: fast-phase points of the gap term's Fourier mean (the integrand's harmonics decay like
#: those of the exact force, section 3.3.1: 1e-12 at r = 0.5 with 48; 256 for margin)
GAP_PSI_POINTS = 256


def gap_shape(s2: np.ndarray, exact: bool) -> np.ndarray:
    """h(s^2) of the gap's co-energy Phi_g = -g Q2(q) h(|q|^2) (docs/model.md 3.3.1):
    (2R + 1) / (R^3 (1 + R)^2), R = sqrt(1 - s^2) (exact), or its quartic truncation
    3/4 + (5/4) s^2."""
    if not exact:
        return 0.75 + 1.25 * s2
    r = np.sqrt(1.0 - s2)
    return (2.0 * r + 1.0) / (r ** 3 * (1.0 + r) ** 2)


def gap_drift(model) -> tuple[float, float]:
    """(F_g [rad/s] >= 0, theta_g [rad, modal, in [0, pi)]) of the gap harmonic's drift under
    the loops (docs/model.md 17.9), predicted from the parameters.

    On the controlled standing wave p = r_set cos(psi - beta) along theta (q = 0, the ideal
    operating point of the law) only the velocity-like part of the force across the pattern
    turns it; the gap's co-energy gives that force e V^2(psi) 2 g p h(p^2) sin(2 theta + phi_g),
    so theta' = F sin(2 theta + phi_g) with

        F = -(omega e g / nu) < V_eff^2(u + beta) sin 2u h(r_set^2 cos^2 u) >_u,

    V_eff^2 = V^2(psi) + u_A* (V^2(psi) - P0) (the pump loop scales the pumped part; its
    actuator field is quartic, 17.1).  First order in the defects (cross terms with the other
    defects and the trims dropped; measured residual 0.2 % on config/realistic.yaml)."""
    system, law = model.system, model.control
    gc, gs = system.gap
    g = math.hypot(gc, gs)
    if g == 0.0:
        return 0.0, 0.0
    a, m = float(law.operating_point[0]), float(law.operating_point[1])
    beta, r = math.atan2(m, a), float(law.setpoint)
    u = 2.0 * math.pi * np.arange(GAP_PSI_POINTS) / GAP_PSI_POINTS
    v2 = np.asarray(system.voltage_squared_at(u + beta))
    s2 = r * r * np.cos(u) ** 2
    pumped = v2 - system.voltage_squared[0]
    mean = float(np.mean(np.sin(2.0 * u) * (v2 * gap_shape(s2, system.exact)
                                             + law.operating_pump * pumped
                                             * gap_shape(s2, False))))
    amp = -system.omega * system.electrostatic * g * mean / system.nu
    angle = -0.5 * math.atan2(gs, gc)            # sin(2 theta + phi_g) = sin 2(theta - angle)
    if amp < 0.0:
        amp, angle = -amp, angle + 0.5 * math.pi
    return float(amp), float(angle % math.pi)


def channel_shape(s2: np.ndarray, exact: bool) -> np.ndarray:
    """f(s^2) of a 2n rim harmonic's co-energy Phi_2 = Re/Im(z^2) f(|z|^2) (docs/model.md 3.8):
    1 / (R (1 + R)^2), R = sqrt(1 - s^2) (exact), or its quartic truncation (1 + s^2) / 4."""
    if not exact:
        return 0.25 * (1.0 + s2)
    r = np.sqrt(1.0 - s2)
    return 1.0 / (r * (1.0 + r) ** 2)


def pump_anisotropy_drift(model) -> tuple[float, float]:
    """(F_p [rad/s] >= 0, theta_p [rad, modal, in [0, pi)]) of the trims' pumped 2n rim
    harmonic's drift under the loops (docs/model.md 17.10), predicted from the parameters.

    With one meander amplitude for all groups (``excitation.isotropic_pump: false``) the
    groups' pump coefficients 2 (W + t_g) dW + dW^2 differ, so the 2n rim harmonic
    v_c cos 2n phi + v_s sin 2n phi of V^2 has a pumped part (the order-2 channels).  Its
    co-energy e v Re/Im(z^2) f(|z|^2) gives, on the controlled standing wave p = r_set
    cos(psi - beta) along theta, the force across the pattern 2 e p f(p^2) (v_s cos 2 theta
    - v_c sin 2 theta), so theta' = F_p sin 2 (theta - theta_p) with

        F_p e^{2 i theta_p} = (omega e / nu) < sin 2u f(r^2 cos^2 u) (v_c + i v_s)(u + beta) >_u.

    The channels' static parts are odd in u and drop (a split: held by the loop); the pump
    loop's command u_A* moves every group's pump coefficient by the same amount (17.1), so it
    does not scale the channels and enters only through the operating point (beta, r_set).
    Zero with zero trims and with the isotropic pump under the exact meander."""
    system, law = model.system, model.control
    chans = [ch for ch in system.channels if ch.order == 2]
    if not chans:
        return 0.0, 0.0
    a, m = float(law.operating_point[0]), float(law.operating_point[1])
    beta, r = math.atan2(m, a), float(law.setpoint)
    u = 2.0 * math.pi * np.arange(GAP_PSI_POINTS) / GAP_PSI_POINTS
    weight = np.sin(2.0 * u) * channel_shape(r * r * np.cos(u) ** 2, system.exact)
    z = 0j
    for ch in chans:
        mean = float(np.mean(weight * system.channel_voltage_squared_at(ch, u + beta)))
        z += 1j * mean if ch.sine else mean
    z *= system.omega * system.electrostatic / system.nu
    if z == 0:
        return 0.0, 0.0
    return float(abs(z)), float((0.5 * cmath.phase(z)) % math.pi)


def whole_angle_arw(model, diffusion: np.ndarray) -> dict[str, float]:
    """Thermomechanical ARW [rad/s^0.5] under the loops, predicted (docs/model.md 17.7).

    ``closed_loop``: linear-noise phase reduction of the closed loop (slow flow + loop states)
    at the operating point: ``w`` the left null vector of the 8x8 Jacobian normalised on the
    pattern rotation, D_theta = w_x^T B B^T w_x (the noise enters the slow state only), ARW =
    sqrt(D_theta)/|eta|; ``ideal_loops``: the limit of loops faster than the noise's effect,
    sigma_b / (r_set |eta|) (section 11's whole-angle value at the set-point amplitude)."""
    law = model.control
    jac = closed_loop_jacobian(model.ideal_flow, law)
    vals, left = np.linalg.eig(jac.T)
    w = left[:, int(np.argmin(np.abs(vals)))].real
    a, m, b, n = law.operating_point
    w = w / float(w[:4] @ np.array([-b, -n, a, m]))
    bw = diffusion.T @ w[:4]
    cov = diffusion @ diffusion.T
    eta = abs(model.coefficients.eta)
    return {"closed_loop": math.sqrt(float(bw @ bw)) / eta,
            "ideal_loops": math.sqrt(float(cov[2, 2])) / (law.setpoint * eta),
            "amplitude": law.setpoint}


def compensation_design(ideal: SlowFlow, law: ControlLaw, comp: tuple[SlowFlow, SlowFlow],
                        step: float = 1e-4) -> tuple[float, float, float, float]:
    """(G_d, k_F, G_comp, q_ff) of the damping compensation (docs/model.md 17.8), from the
    parameters: G_d = d u_A* / d epsilon, the pump command's change when the damping along the
    pattern grows by the fraction epsilon (central difference of the operating point);
    k_F = omega/(2Q)/G_d [1/s], the drift per unit of the identified 2-theta amplitude of u_A;
    G_comp = d theta'/d u_D [1/s], the closed loop's pattern rotation per unit compensation
    command (phase reduction with the left null vector of the 8x8 closed-loop Jacobian);
    q_ff [V^2 per unit u_D]: the quadrature command that cancels the compensation's own
    quadrature drive (so the quadrature loop need not track it while the pattern turns)."""
    from dataclasses import replace  # noqa: PLC0415

    from .control import ControlLaw as _Law  # noqa: PLC0415, F401

    system = ideal.system
    pumps = []
    for eps in (step, -step):
        flow = SlowFlow.from_system(replace(system,
                                            damping_matrix=system.damping_matrix * (1 + eps)))
        found = operating_point(flow, law.fields, law.setpoint, (-10.0, 10.0))
        if found is None:
            raise ValueError("damping compensation: no operating point for the damping step")
        pumps.append(found[1])
    g_d = (pumps[0] - pumps[1]) / (2.0 * step)
    k_f = system.omega * float(np.trace(system.damping_matrix)) / 4.0 / g_d
    jac = closed_loop_jacobian(ideal, law)
    vals, left = np.linalg.eig(jac.T)
    w = left[:, int(np.argmin(np.abs(vals)))].real
    a, m, b, n = law.operating_point
    w = w / float(w[:4] @ np.array([-b, -n, a, m]))
    x = law.operating_point
    g_comp = float(w[:4] @ comp[1].rhs(x, 0.0))   # theta = 0: the sin channel
    beta = math.atan2(x[1], x[0])
    c_q = np.array([-math.sin(beta), math.cos(beta)])   # quadrature drive (17.3)
    q_ff = -float(c_q @ comp[1].rhs(x, 0.0)[2:]) / float(c_q @ law.fields[2].rhs(x, 0.0)[2:])
    return float(g_d), float(k_f), g_comp, q_ff
