"""Thermomechanical noise of the working mode pair: fluctuation-dissipation force -> SDE.

Physics (docs/model.md section 11).  In the physical coordinates ``d q`` (``q = (C, S)`` the rim
displacements over the gap ``d``) the modal equations are ``m M q'' + m omega D q' + ... = F/d``
with the modal mass ``m`` [kg], the dimensionless mass matrix ``M`` and damping matrix ``D``
(``D = I/Q`` for the ideal disk; each mode with its own damping when the model has a damping
mismatch).  The fluctuation-dissipation theorem gives the force a white one-sided PSD
``4 k_B T m omega D`` [N^2/Hz] (``4 k_B T m omega / Q`` per mode).

* **Fast modal ODE** (``--model full``): in ``tau = omega t`` the dimensionless force ``f`` on the
  right-hand side of ``M q'' + ... = f`` has ``<f(tau) f(tau')^T> = 2 eps_T D delta(tau - tau')``
  with ``eps_T = k_B T / (m omega^2 d^2)`` (the equipartition value of ``<C^2>``).  Held constant
  over a step ``h`` [tau] it has the covariance ``2 eps_T D / h`` (:func:`fast_force_covariance`).
* **Averaged slow flow**: variation of constants gives ``da = -(1/(omega nu)) g_C sin psi dt``,
  ``dm = (1/(omega nu)) g_C cos psi dt`` (and b, n from ``g_S``) for an acceleration ``g`` (in gap
  units per s^2).  Averaging the white forcing over the fast phase (``<sin^2> = <cos^2> = 1/2``,
  ``<sin cos> = 0``) gives the additive SDE ``dx = f(x) dt + B dW`` with
  ``B B^T = kron(Sigma, I_2) / (2 omega^2 nu^2)`` and
  ``Sigma = (2 k_B T omega / (m d^2)) M^-1 D M^-1`` [1/s^3].  The noise is additive (B does not
  depend on x), so the Ito and Stratonovich forms coincide; the stepper adds
  ``B sqrt(h) z`` (z ~ N(0, I)) after each RK4 sub-step of length h (Euler-Maruyama for the
  diffusion, strong order 1 for additive noise): the statistics do not depend on the sub-step
  or the output rate.

The angle random walk this produces is :func:`thermal_angle_random_walk`: the long-time
diffusion of the neutral pattern-rotation direction of the pumped standing wave (linear-noise
phase reduction with the left null vector ``w`` of the Jacobian): ``D_theta = w^T B B^T w``
[rad^2/s] in the modal angle, ARW = sqrt(D_theta) / |eta| [rad/s^0.5].
"""

from __future__ import annotations

import math

import numpy as np

from .slow_flow import SlowFlow
from .system import ModalSystem

#: Boltzmann constant [J/K] (exact, SI 2019)
K_B = 1.380649e-23


def damping_matrix(system: ModalSystem) -> np.ndarray:
    """The dimensionless 2x2 damping matrix D of ``M q'' + D q' + ...`` (tau time).

    Accepts the model's damping as it stands: a scalar ``1/Q`` (isotropic), a pair (one value
    per mode) or a 2x2 matrix (damping mismatch at an axis).
    """
    d = np.asarray(system.damping, dtype=float)
    if d.ndim == 0:
        return float(d) * np.eye(2)
    if d.shape == (2,):
        return np.diag(d)
    return d.reshape(2, 2).copy()


def thermal_displacement_variance(system: ModalSystem, gap: float, temperature: float,
                                  modal_mass: float) -> float:
    """eps_T = k_B T / (m omega^2 d^2): equipartition <C^2> of one free mode (gap units^2)."""
    return K_B * temperature / (modal_mass * system.omega ** 2 * gap ** 2)


def fast_force_covariance(system: ModalSystem, gap: float, temperature: float,
                          modal_mass: float, step: float) -> np.ndarray:
    """Covariance (2x2) of the dimensionless modal force held constant over ``step`` [tau]."""
    eps = thermal_displacement_variance(system, gap, temperature, modal_mass)
    return 2.0 * eps * damping_matrix(system) / step


def slow_flow_diffusion(system: ModalSystem, gap: float, temperature: float,
                        modal_mass: float) -> np.ndarray:
    """B (4x4, lower triangular) of ``dx = f dt + B dW`` for x = (a, m, b, n) [1/s^0.5].

    ``B B^T = kron(Sigma, I_2) / (2 omega^2 nu^2)``, see the module docstring.
    """
    if temperature <= 0.0:
        return np.zeros((4, 4))
    minv = system.mass_inverse
    sigma = (2.0 * K_B * temperature * system.omega / (modal_mass * gap ** 2)
             * minv @ damping_matrix(system) @ minv.T)
    cov = np.kron(0.5 * (sigma + sigma.T), np.eye(2)) / (2.0 * system.omega ** 2
                                                          * system.nu ** 2)
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        # positive semi-definite in exact arithmetic; round-off (a subnormal temperature, a
        # damping matrix with a zero eigenvalue) can make Cholesky fail: use the symmetric
        # square root with the negative round-off clipped (B B^T = cov as well)
        w, v = np.linalg.eigh(cov)
        return v * np.sqrt(np.clip(w, 0.0, None))


def pattern_rotation_direction(x: np.ndarray) -> np.ndarray:
    """d x / d theta for a turn of the pattern by the modal angle theta: (-b, -n, a, m)."""
    a, m, b, n = (float(v) for v in x)
    return np.array([-b, -n, a, m])


def angle_diffusion(flow: SlowFlow, steady: np.ndarray, diffusion: np.ndarray) -> float:
    """Long-time diffusion coefficient D_theta [rad^2/s] of the modal pattern angle.

    ``steady``: a pumped standing-wave fixed point on a fixed base (a member of the neutral
    family of the ideal disk).  ``w`` is the left null vector of the Jacobian, normalised to
    ``w . dx/dtheta = 1``: noise along the transverse directions relaxes, only its projection
    on ``w`` accumulates, so ``<dtheta^2> = w^T B B^T w dt``.
    """
    jac = flow.jacobian(np.asarray(steady, dtype=float), 0.0)
    vals, left = np.linalg.eig(jac.T)
    w = left[:, int(np.argmin(np.abs(vals)))].real
    w = w / float(w @ pattern_rotation_direction(steady))
    bw = diffusion.T @ w
    return float(bw @ bw)


def angle_diffusion_factor(flow: SlowFlow, state, diffusion: np.ndarray) -> float:
    """D_theta r^2 / (B B^T)_bb at ``state``: 1 for a pure in-phase projection (whole-angle
    control), 4.07 on the pumped Table 1 limit cycle (quadrature coupling).  From the
    Jacobian at ``state`` taken as a member of the neutral family; 1.0 when the Jacobian has
    no clearly neutral direction there (free decay, start-up)."""
    x = np.asarray(state, dtype=float)
    r2 = float(x @ x)
    cov = diffusion @ diffusion.T
    if r2 <= 0.0 or cov[2, 2] <= 0.0:
        return 1.0
    vals, left = np.linalg.eig(flow.jacobian(x, 0.0).T)
    order = np.argsort(np.abs(vals))
    if not abs(vals[order[0]]) < 1e-3 * abs(vals[order[1]]):
        return 1.0
    w = left[:, order[0]].real
    norm = float(w @ pattern_rotation_direction(x))
    if norm == 0.0:
        return 1.0
    w = w / norm
    factor = float(w @ cov @ w) * r2 / float(cov[2, 2])
    return factor if math.isfinite(factor) and factor >= 1.0 else 1.0


def free_angle_diffusion(diffusion: np.ndarray, amplitude: float) -> float:
    """D_theta [rad^2/s] when only the in-phase orthogonal component moves the angle.

    This is the whole-angle-control case (quadrature and amplitude held by loops faster than
    the noise's effect, so the quadrature-to-angle coupling vanishes): for the standing wave
    x = (r, 0, 0, 0), d theta = db / r, so D_theta = (B B^T)_bb / r^2.
    """
    cov = diffusion @ diffusion.T
    return float(cov[2, 2] / amplitude ** 2)


def thermal_angle_random_walk(flow: SlowFlow, steady: np.ndarray,
                              diffusion: np.ndarray) -> float:
    """ARW [rad/s^0.5] of the rotation-angle estimate theta/eta (open loop under the pump)."""
    return math.sqrt(angle_diffusion(flow, steady, diffusion)) / abs(flow.eta)


def pumped_steady_state(flow: SlowFlow) -> np.ndarray | None:
    """The stable pumped standing wave x* = R (cos b, sin b, 0, 0) on a fixed base, from the
    parameters (largest stable branch of :func:`~mrig_sim.dynamics.analytic.frequency_response`
    at the model's detuning); None below threshold."""
    from .analytic import frequency_response  # noqa: PLC0415 - analytic imports the flow

    coeffs = flow.system.coefficients
    points = [p for p in frequency_response(coeffs, np.array([coeffs.detuning])) if p.stable]
    if not points:
        return None
    best = max(points, key=lambda p: p.amplitude)
    return best.amplitude * np.array([math.cos(best.phase), math.sin(best.phase), 0.0, 0.0])


def predicted_thermal_arw(flow: SlowFlow, gap: float, temperature: float,
                          modal_mass: float) -> dict[str, float]:
    """Thermomechanical ARW predicted from the parameters [rad/s^0.5].

    ``open_loop``: under the pump, with the quadrature coupling of the limit cycle
    (:func:`thermal_angle_random_walk`); ``whole_angle``: with amplitude and quadrature loops
    (:func:`free_angle_diffusion`); ``amplitude``: the operating major semi-axis R.
    NaN when the pump is below threshold (no operating amplitude).
    """
    steady = pumped_steady_state(flow)
    if steady is None:
        return {"open_loop": math.nan, "whole_angle": math.nan, "amplitude": math.nan}
    diff = slow_flow_diffusion(flow.system, gap, temperature, modal_mass)
    amp = float(np.linalg.norm(steady))
    return {"open_loop": thermal_angle_random_walk(flow, steady, diff),
            "whole_angle": math.sqrt(free_angle_diffusion(diff, amp)) / abs(flow.eta),
            "amplitude": amp}


#: RK4 steps per fast period for the noisy fast ODE (phase error ~ (2 pi / 32)^4 / 120 per step)
FAST_STEPS_PER_PERIOD = 32


def integrate_fast_with_noise(system: ModalSystem, y: np.ndarray, tau0: float, tau1: float,
                              rate0: float, rate1: float, force_chol: np.ndarray,
                              rng: np.random.Generator,
                              steps_per_period: int = FAST_STEPS_PER_PERIOD) -> np.ndarray:
    """The fast modal ODE with the thermal force, from tau0 to tau1 (fixed-step RK4).

    ``y = (C, S, C', S')``; the base rate goes linearly from ``rate0`` to ``rate1`` [rad/s].
    The dimensionless force is held constant over each step h, drawn with the covariance
    ``2 eps_T D / h`` (``force_chol`` = its Cholesky factor for h = 1: scaled by 1/sqrt(h)
    here), which is the white force of the fluctuation-dissipation theorem seen through a
    zero-order hold of width h << the fast period.  For validation (slow: ~128 evaluations of
    the scalar right-hand side per fast period).
    """
    span = tau1 - tau0
    count = max(1, math.ceil(span * steps_per_period / (2.0 * math.pi)))
    h = span / count
    minv = system.mass_inverse
    forces = (rng.standard_normal((count, 2)) @ (force_chol.T / math.sqrt(h))) @ minv.T
    w = system.omega
    yy = np.array(y, dtype=float)

    def f(tau: float, state: np.ndarray, acc: np.ndarray) -> np.ndarray:
        frac = (tau - tau0) / span
        out = np.array(system.full_rhs(tau, state, (rate0 + (rate1 - rate0) * frac) / w))
        out[2:] += acc
        return out

    for i in range(count):
        t = tau0 + i * h
        acc = forces[i]
        k0 = f(t, yy, acc)
        k1 = f(t + 0.5 * h, yy + 0.5 * h * k0, acc)
        k2 = f(t + 0.5 * h, yy + 0.5 * h * k1, acc)
        k3 = f(t + h, yy + h * k2, acc)
        yy = yy + (h / 6.0) * (k0 + 2.0 * (k1 + k2) + k3)
    return yy


def voltage_sensitivity(model, eps: float = 1e-3) -> SlowFlow:
    """dF/dW of the slow flow at a fixed pump frequency, as a SlowFlow (coriolis 0) [1/(s V)].

    The slow flow depends on W only through the V^2 harmonics P0, P1 (quadratic in W), so the
    central difference of two re-averaged flows at W +- eps is exact up to round-off
    (forward difference when W < eps).  The pump detuning is held (the drive PLL does not
    follow fast voltage noise); the group trims and the pump mode are kept (the noise is on
    the common W, every group at W + dW + trim_g).  The shifted excitations are derived values
    (:meth:`~mrig_sim.resonator.parameters.Excitation.derived`): W + eps may pass the top of
    the voltage range and the resolved tongue-centre detuning is not a user's ``fixed`` one.
    """
    from dataclasses import replace  # noqa: PLC0415

    from mrig_sim.resonator.reduction import modal_coefficients  # noqa: PLC0415

    cfg, coeffs = model.config, model.coefficients
    w = cfg.excitation.dc_voltage

    def flow_at(volts: float) -> SlowFlow:
        exc = cfg.excitation.derived(dc_voltage=volts, detuning=coeffs.detuning,
                                     detuning_mode="fixed")
        c = modal_coefficients(model.basis, cfg.quality_factor, exc, cfg.defects,
                               cfg.electrode_coverage, cfg.electrostatics_model)
        return SlowFlow.from_system(ModalSystem.from_coefficients(c))

    lo, hi = (w - eps, w + eps) if w >= eps else (w, w + eps)
    f_lo, f_hi = flow_at(lo), flow_at(hi)
    span = hi - lo
    exact = None
    if f_hi.exact is not None:      # the exact force is linear in its V^2(psi) weights
        exact = replace(f_hi.exact, weight=np.ascontiguousarray(
            (f_hi.exact.weight - f_lo.exact.weight) / span))
    return replace(f_hi, linear=(f_hi.linear - f_lo.linear) / span,
                   coriolis=np.zeros_like(f_hi.coriolis),
                   cubic=(f_hi.cubic - f_lo.cubic) / span, exact=exact)
