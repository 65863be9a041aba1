"""The gap harmonic's drift under whole-angle control (docs/model.md 17.9): the closed form
``control_design.gap_drift`` against the slow flow integrated under the loops (an independent
computation: the averaged exact-electrostatics flow plus the loop states, RK4), over gap
amplitudes, angles, set-points and both electrostatics models; a density split alone leaves
no drift under the loops; on the scaled problem the full fast ODE under the loops turns the
pattern as the averaged flow does."""

from __future__ import annotations

import math
import types
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_control import scaled_coefficients

from mrig_sim.dynamics import control as ctl

from mrig_sim.dynamics.analytic import rotate_state
from mrig_sim.dynamics.control_design import adler_sum, gap_drift
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import (PatternAngleUnwrapper, orbital_elements,
                                       orbital_elements_array)
from mrig_sim.dynamics.precession import pumped_standing_wave
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.params import build_parameters
from mrig_sim.resonator.parameters import Defects

REALISTIC = "config/realistic.yaml"
#: the preset's gap harmonic alone: no other defect, no trims
GAP_ALONE = ["defects.density_amplitude=0", "defects.stiffness_amplitude=0",
             "defects.damping_mismatch=0", "excitation.trim_voltages=[0.0, 0.0, 0.0, 0.0]"]
SETTLE, WINDOW, DT = 0.2, 1.0, 1e-3       # s: the loops settle in ~10 ms (k_Q = 1000 1/s)


def _model(extra) -> GyroModel:
    return GyroModel.from_parameters(build_parameters(REALISTIC, list(extra)))


def closed_loop_track(model: GyroModel, theta0: float, rate: float = 0.0,
                      duration: float = WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """(t, unwrapped modal angle) of the slow flow under the loops after SETTLE, started at the
    ideal operating point turned to ``theta0``, true rate ``rate`` [rad/s]."""
    law = model.control
    stepper = SlowFlowStepper(model.flow, rotate_state(np.array(law.operating_point), theta0),
                              max_step=model.max_step)
    stepper.set_control(law, np.array([law.setpoint, 0.0, law.operating_pump, 0.0]))
    unwrap = None
    t, ts, ths = 0.0, [], []
    while t < SETTLE + duration - 1e-12:
        stepper.step(DT, rate)
        t += DT
        th = orbital_elements(stepper.state).wrapped_angle
        if unwrap is None:
            unwrap = PatternAngleUnwrapper(th)
        unwrapped = unwrap.update(th)
        if t > SETTLE:
            ts.append(t)
            ths.append(unwrapped)
    return np.array(ts), np.array(ths)


def _drift(model: GyroModel, theta0: float) -> float:
    """Modal drift [rad/s] at rest of the slow flow under the loops (slope of the unwrapped
    angle after SETTLE, :func:`closed_loop_track`)."""
    ts, ths = closed_loop_track(model, theta0)
    return float(np.polyfit(ts, ths, 1)[0])


def _measured_law(model: GyroModel, samples: int = 8) -> tuple[float, float, float]:
    """(F, theta*, largest other harmonic) of the simulated drift at ``samples`` angles."""
    ang = np.linspace(0.0, math.pi, samples, endpoint=False)
    drift = np.array([_drift(model, float(a)) for a in ang])
    basis = np.column_stack([np.ones_like(ang), np.cos(2 * ang), np.sin(2 * ang),
                             np.cos(4 * ang), np.sin(4 * ang)])
    c = np.linalg.lstsq(basis, drift, rcond=None)[0]
    return (math.hypot(c[1], c[2]), 0.5 * math.atan2(-c[1], c[2]) % math.pi,
            max(abs(c[0]), math.hypot(c[3], c[4])))


@pytest.mark.parametrize("extra", [
    GAP_ALONE,                                                        # preset: g = 1e-5 at 0.4
    GAP_ALONE + ["defects.gap_amplitude=3e-5", "defects.gap_angle=-1.3"],
    GAP_ALONE + ["defects.gap_amplitude=3e-5", "defects.gap_angle=2.2",
                 "control.amplitude_setpoint=0.4"],                   # u_A* = -0.171
    GAP_ALONE + ["electrostatics.model=quartic",                      # truncated meander,
                 "control.amplitude_setpoint=0.45"],                  # h = 3/4 + 5/4 s^2
])
def test_gap_drift_matches_the_slow_flow_under_the_loops(extra):
    model = _model(extra)
    f_pred, th_pred = gap_drift(model)
    f, th, other = _measured_law(model)
    # first order in g: the residual is O(g^2) (measured 5e-6, 4.5e-5, 5e-4 relative at
    # g = 1e-5, 3e-5, 1e-4); 5e-4 covers g <= 3e-5
    assert f == pytest.approx(f_pred, rel=5e-4)
    assert abs((th - th_pred + math.pi / 2) % math.pi - math.pi / 2) < 1e-3
    # the 4 theta harmonic is O(g^2) too: 2.1e-3, 6.3e-3 of F at g = 1e-5, 3e-5
    assert other < 1e-2 * f


def test_gap_drift_in_the_small_amplitude_limit_is_lynchs_with_three_g():
    """r_set -> 0: h -> 3/4 and the energy balance of the pumped cycle make the gap's pumped
    anisotropy an anisotropic negative damping of mismatch 3 g (17.9):
    F_g -> 3 omega g / (4 Q) at theta_g = -phi_g / 2 (modal)."""
    model = _model(GAP_ALONE + ["control.amplitude_setpoint=0.02"])
    c = model.coefficients
    f, th = gap_drift(model)
    # the correction is O(r^2) (1.7 % at the preset's 0.445): 1.2e-5 at r = 0.02
    assert f == pytest.approx(3.0 * c.omega * 1e-5 * float(np.mean(c.damping)) / 4.0,
                              rel=1e-4)
    assert th == pytest.approx(-0.2 % math.pi, abs=1e-12)


def test_density_split_alone_leaves_no_drift_under_the_loops():
    """delta_rho = 8e-5 (a 135 Hz split, no trims): M^-1 times the isotropic force of the
    cycle is position-like on the resonant harmonic, so the loops leave no drift (17.9);
    the law predicts 0, the simulated drift stays below 1e-6 rad/s (measured 6e-8, second
    order in the split) against the preset gap's 3.2e-3."""
    model = _model(["defects.gap_amplitude=0", "defects.stiffness_amplitude=0",
                    "defects.damping_mismatch=0",
                    "excitation.trim_voltages=[0.0, 0.0, 0.0, 0.0]"])
    assert model.precession_prediction.drift_amplitude == 0.0
    drift = [_drift(model, float(a)) for a in np.linspace(0.0, math.pi, 4, endpoint=False)]
    assert max(abs(d) for d in drift) < 1e-6


def test_realistic_preset_slow_flow_follows_lynch_plus_gap():
    """The whole preset (density, stiffness, trims, gap, damping) deterministically: the
    law's vector sum within 0.5 % (measured 0.17 %: cross terms of the gap with the
    balanced split, second order) and 3 mrad (measured 1.2 mrad)."""
    model = _model([])
    pred = model.precession_prediction
    f, th, _ = _measured_law(model)
    assert f == pytest.approx(pred.drift_amplitude, rel=5e-3)
    assert abs(th - pred.drift_angle) < 3e-3
    c = model.coefficients
    lynch = (c.omega * 1e-5 * float(np.mean(c.damping)) / 4.0, 3 * 0.9 % math.pi)
    assert (pred.drift_amplitude, pred.drift_angle) == pytest.approx(
        adler_sum(lynch, gap_drift(model)), rel=1e-12)
    assert pred.eta == model.readout_eta


T_FIT = (300.0, 2000.0)


@pytest.mark.slow
def test_full_ode_under_the_loops_turns_the_pattern_as_the_averaged_flow(table1_basis):
    """Scaled problem of test_control (Q = 2000, e P1 = eps = 4e-3, loops at 0.3 / 0.5 x
    |lambda_q|), gap g = 5e-3 at 0.4: the fast modal ODE with the actuator forces (DOP853)
    and the averaged flow, both under the loops from the same state (the averaged flow
    settled for 15000 tau from the pattern at theta_g + pi/4), stroboscopic at psi = k pi,
    drift rate fitted over tau = 300..2000 (in units of F_g mean sin 2(theta - theta_g)).
    Full against averaged within 2.5 eps (first-order averaging, plus the O(eps r) offset of
    the osculating start that the loops then remove; measured 3.3e-3).  Not against the
    closed form here: on this problem the gap's static split is 0.3 |lambda_q| and the loops
    only 260 x faster than F_g, so the quadrature loop's tracking lag of the turning split
    (17.5: ~ 0.88 split 2 theta' / k_Q) is of the order of F_g itself (1.4e-4 F_g on the
    real disk); the closed form is validated at the real parameters above."""
    ideal = SlowFlow.from_system(ModalSystem.from_coefficients(scaled_coefficients(
        table1_basis)))
    system = ModalSystem.from_coefficients(scaled_coefficients(
        table1_basis, Defects(gap_amplitude=5e-3, gap_angle=0.4)))
    flow = SlowFlow.from_system(system)
    x_open = pumped_standing_wave(ideal)
    probe = ctl.make_law(system, ideal, ctl.group_levels(10.0, 4.0, (0.0, 0.0, 0.0, 0.0)),
                         1.0, setpoint=0.85 * np.linalg.norm(x_open), amplitude_gain=1.0,
                         quadrature_gain=1.0, filter_rate=1.0)
    lam = abs(probe.quadrature_rate)
    law = replace(probe.with_gains(0.3 * lam, 0.5 * lam), filter_rate=2.0 * lam)
    w, nu = system.omega, system.nu
    f_g, th_g = gap_drift(types.SimpleNamespace(system=system, control=law))
    x0 = rotate_state(np.array(law.operating_point), th_g + math.pi / 4.0)

    ident = (law.operating_pump, 0.0, 0.0)    # the damping identification at power-on (17.8)

    def qdot(u_q: float) -> float:           # d q / dt at x0 with the loops at (r, 0, u_A*, u_Q)
        f = np.array(ctl.control_rhs(*x0, law.setpoint, 0.0, law.operating_pump, u_q,
                                     *ident, law.packed))[:4] + flow.rhs(x0, 0.0)
        h = 1e-6 / np.linalg.norm(f)
        return (orbital_elements(x0 + h * f).quadrature
                - orbital_elements(x0 - h * f).quadrature) / (2.0 * h)

    def averaged(_, z):
        d = np.array(ctl.control_rhs(*z, law.packed))
        d[:4] += flow.rhs(z[:4], 0.0)
        return d / w

    # settle the loops on the averaged flow (amplitude loop: ~1/(0.3 |lambda_q|) = 7000 tau;
    # the pattern moves by ~0.03 rad meanwhile), then start both from there
    q0 = qdot(0.0)
    c0 = np.array([law.setpoint, 0.0, law.operating_pump, -q0 / (qdot(1.0) - q0), *ident])
    pre = solve_ivp(averaged, (0.0, 1.5e4), np.concatenate([x0, c0]), rtol=1e-11,
                    atol=1e-14, method="DOP853").y[:, -1]
    x0, c0 = pre[:4], pre[4:]
    taus = np.arange(math.ceil(T_FIT[0] * nu / math.pi), int(T_FIT[1] * nu / math.pi)) \
        * math.pi / nu

    avg = solve_ivp(averaged, (0.0, taus[-1]), np.concatenate([x0, c0]), t_eval=taus,
                    rtol=1e-11, atol=1e-14, method="DOP853")
    y0 = np.concatenate([[x0[0], x0[2], nu * x0[1], nu * x0[3]], c0])
    full = solve_ivp(lambda t, y: ctl.full_controlled_rhs(system, law, t, y, 0.0),
                     (0.0, taus[-1]), y0, t_eval=taus, rtol=1e-10, atol=1e-12,
                     method="DOP853")
    yc, ys, dyc, dys = full.y[:4]              # at psi = k pi: cos psi = +-1, sin psi = 0
    sign = np.cos(nu * taus)
    xf = np.stack([yc * sign, dyc / nu * sign, ys * sign, dys / nu * sign], axis=1)

    def drift(x: np.ndarray) -> float:       # fitted rate / (F_g mean sin 2(theta - th_g))
        th = np.unwrap(2.0 * orbital_elements_array(x)["theta"]) / 2.0
        return float(np.polyfit(taus, th, 1)[0] * w / (f_g * np.mean(np.sin(2 * (th - th_g)))))

    d_avg, d_full = drift(avg.y[:4].T), drift(xf)
    assert abs(d_avg) > 0.5                   # the gap turns the pattern in both
    assert d_full == pytest.approx(d_avg, abs=2.5 * 4e-3)
