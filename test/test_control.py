"""Whole-angle control loops (issue 9 items 4 and 6; docs/model.md section 17).

Every expected value is predicted from the parameters (open-loop Adler amplitude F, Lynch's
damping drift omega delta / (4 Q), the closed-form quadrature-loop limit, the closed-loop
Jacobian's stability limit), never read back from the simulated state.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mrig_sim.dynamics import control as ctl
from mrig_sim.dynamics.balance import balance
from mrig_sim.dynamics.control_design import (
    critical_gain,
    loop_growth_rate,
    quadrature_gain_limit,
)
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import (
    orbital_elements,
    orbital_elements_array,
    whole_turn_mean_rate,
)
from mrig_sim.dynamics.precession import pumped_standing_wave
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import modal_coefficients, tongue_center_detuning


def run(values: dict, rate: float, duration: float, settle: float = 0.3):
    """Step 1 ms at a constant rate; returns (model, stepper, theta, drift = theta' - eta
    Omega, r, q) sampled after ``settle`` s."""
    model = GyroModel.from_parameters(ParameterSet({"initial.amplitude": 0.4, **values}))
    st = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    st.set_control(model.control)
    for _ in range(round(settle * 1e3)):
        st.step(1e-3, rate)
    th, drift, r, q = [], [], [], []
    for _ in range(round(duration * 1e3)):
        st.step(1e-3, rate)
        el = orbital_elements(st.state)
        th.append(el.wrapped_angle)
        drift.append(st.precession_rate(rate) - model.coefficients.eta * rate)
        r.append(el.major)
        q.append(el.quadrature)
    theta = np.unwrap(2.0 * np.array(th)) / 2.0
    return model, st, theta, np.array(drift), np.array(r), np.array(q)


def test_setpoint_and_quadrature_held():
    # density defect 1e-7 (open-loop F = 0.87 rad/s) at 5 rad/s: the amplitude loop holds
    # r = 0.4 (the open-loop cycle is 0.449) and the quadrature loop holds q near 0
    model, st, _, _, r, q = run({"control.mode": "whole_angle",
                                 "defects.density_amplitude": 1e-7,
                                 "defects.density_angle": 0.7}, 5.0, 0.5)
    assert st.status == "ok" and not model.control.saturated(st.loop_state)
    assert np.max(np.abs(r / 0.4 - 1.0)) < 1e-2          # the 1 %
    # stated level: |q| < 1e-4 of the gap (measured 9e-6: the integral loop's lag while the
    # pattern turns at 2.7 rad/s; open loop 5.5e-4)
    assert np.max(np.abs(q)) < 1e-4


@pytest.mark.parametrize("kind", ["density", "stiffness"])
def test_split_induced_drift_falls_tenfold(kind):
    # open loop the split turns the pattern at F sin 2(theta - theta*) with F from the phase
    # reduction (predicted); under whole_angle the quadrature loop removes it to first order:
    # what is left is the loop's tracking lag, ~ F 2 |eta Omega| / k_Q (0.016 rad/s here)
    values = {f"defects.{kind}_amplitude": 1e-7 if kind == "density" else 1e-6,
              f"defects.{kind}_angle": 0.7}
    open_model, _, _, open_drift, _, _ = run(values, 5.0, 1.2)
    f_open = open_model.precession_prediction.drift_amplitude
    assert np.max(np.abs(open_drift)) == pytest.approx(f_open, rel=0.02)   # Adler, measured
    _, st, theta, drift, _, _ = run({**values, "control.mode": "whole_angle"}, 5.0, 1.2)
    assert theta[-1] - theta[0] < -2.0                   # turned through whole periods of 2 theta
    assert np.max(np.abs(drift)) < 0.1 * f_open          # the 10x (measured 70x)


def test_damping_mismatch_drift_remains():
    # Lynch: F = omega delta / (4 Q) acts in phase with the velocity: no quadrature loop can
    # remove it; under whole_angle the measured drift amplitude stays Lynch's (the amplitude
    # loop does not change it: F does not depend on r)
    values = {"defects.damping_mismatch": 1e-2, "defects.damping_angle": 0.2,
              "control.mode": "whole_angle"}
    model, _, theta, drift, _, _ = run(values, 5.0, 1.2)
    lynch = model.coefficients.omega * 1e-2 / (4.0 * 68230.0)        # 1.043 rad/s
    assert theta[-1] - theta[0] < -2.0
    # RK4 and the slaved quadrature's own small effect: within 1 %
    assert np.max(np.abs(drift)) == pytest.approx(lynch, rel=1e-2)


def test_quadrature_loop_stability_limit_matches_closed_form():
    model = GyroModel.from_parameters(ParameterSet({"control.mode": "whole_angle"}))
    law = model.control
    closed = quadrature_gain_limit(law)           # |lambda_q| + omega_f = 417 + 1257 1/s
    assert closed == pytest.approx(abs(law.quadrature_rate) + 2 * math.pi * 200.0)
    assert critical_gain(model.ideal_flow, law, "quadrature") == pytest.approx(closed,
                                                                               rel=1e-4)
    assert loop_growth_rate(model.ideal_flow, law) < 0.0        # the defaults are stable


@pytest.mark.parametrize("factor, grows", [(0.9, False), (1.1, True)])
def test_quadrature_gain_just_inside_and_outside(factor, grows):
    # from the operating point with a quadrature kick, ideal disk, Omega = 0: the q
    # oscillation of the loop decays at 0.9 x the limit and grows at 1.1 x
    model = GyroModel.from_parameters(ParameterSet({"control.mode": "whole_angle"}))
    law = model.control.with_gains(quadrature_gain=factor * quadrature_gain_limit(
        model.control))
    x = law.operating_point.copy()
    x[3] += 1e-4 * x[0]             # a little n: quadrature
    st = SlowFlowStepper(model.flow, x, model.max_step)
    st.set_control(law, [law.setpoint, 0.0, law.operating_pump, 0.0])
    q = []
    for _ in range(400):
        st.step(1e-3, 0.0)
        q.append(orbital_elements(st.state).quadrature)
    q = np.abs(np.array(q))
    early, late = np.max(q[20:100]), np.max(q[300:])
    assert (late > early) == grows
    assert np.all(np.isfinite(st.state))


@pytest.mark.parametrize("factor, grows", [(0.9, False), (1.1, True)])
def test_amplitude_gain_just_inside_and_outside(factor, grows):
    model = GyroModel.from_parameters(ParameterSet({"control.mode": "whole_angle"}))
    limit = critical_gain(model.ideal_flow, model.control, "amplitude")   # 439 1/s
    law = model.control.with_gains(amplitude_gain=factor * limit)
    st = SlowFlowStepper(model.flow, 1.002 * law.operating_point, model.max_step)
    st.set_control(law, [law.setpoint, 0.0, law.operating_pump, 0.0])
    err = []
    for _ in range(600):
        st.step(1e-3, 0.0)
        err.append(orbital_elements(st.state).major - law.setpoint)
    err = np.abs(np.array(err))
    assert (np.max(err[450:]) > np.max(err[50:150])) == grows


def test_balanced_strong_density_defect_under_whole_angle():
    # issue 9: the balanced density-1e-4 disk at Omega = 1 rad/s (unbalanced F = 868 rad/s).
    # With the isotropic pump (the trims change only the static 2n harmonic) the balance
    # (mrig-sim balance, Newton on the open-loop F at its cycle amplitude) and the loops at
    # that amplitude: what is left is the quadrature loop's tracking lag, ~1/k_Q (measured
    # drift amplitude 0.008 rad/s at k_Q = 1000), so the mean rate is eta Omega within
    # (0.008/0.54)^2/2 ~ 1e-4 (asserted: the 1e-3)
    values = {"defects.density_amplitude": 1e-4, "defects.density_angle": 0.7,
              "excitation.isotropic_pump": True, "control.mode": "whole_angle",
              "control.quadrature_gain": 1000.0}
    probe = GyroModel.from_parameters(ParameterSet(values))
    res = balance(probe.basis, probe.config)
    assert res.drift_amplitude_after_rad_s < 1e-6 * res.drift_amplitude_before_rad_s
    values.update({"excitation.trim_voltages": list(res.trim_voltages),
                   "control.amplitude_setpoint": res.cycle_amplitude})
    model, st, theta, drift, r, q = run(values, 1.0, 12.0)
    eta = model.coefficients.eta
    t = np.arange(1, len(theta) + 1) * 1e-3
    mean, turns = whole_turn_mean_rate(t, theta)
    assert st.status == "ok" and turns >= 1
    assert np.max(np.abs(r / res.cycle_amplitude - 1.0)) < 1e-2
    assert mean / eta == pytest.approx(1.0, abs=1e-3)
    # the same balance with the common meander (the paper's pump): the trims' anisotropic
    # pump turns the pattern directly (not through q, so the quadrature loop cannot remove
    # it) by more than eta Omega: locked (docs/model.md 17.5)
    common = GyroModel.from_parameters(ParameterSet({
        "defects.density_amplitude": 1e-4, "defects.density_angle": 0.7,
        "control.mode": "whole_angle"}))
    res_c = balance(common.basis, common.config)
    _, _, theta_c, _, _, q_c = run({"defects.density_amplitude": 1e-4,
                                    "defects.density_angle": 0.7, "control.mode":
                                    "whole_angle", "excitation.trim_voltages":
                                    list(res_c.trim_voltages),
                                    "control.amplitude_setpoint": res_c.cycle_amplitude},
                                   1.0, 2.0)
    assert np.max(np.abs(q_c)) < 1e-5
    assert abs(theta_c[-1] - theta_c[0]) < 1e-2 * abs(eta) * 2.0


# -- averaged vs full -----------------------------------------------------------------------
def scaled_coefficients(basis, defects=Defects()):
    """test_dynamics_averaging's pumped scaled problem: Q = 2000, e scaled to e P1 = 4e-3."""
    base = modal_coefficients(basis, 2000.0, Excitation(10.0, 4.0), Defects())
    scale = 4e-3 / (base.electrostatic * base.voltage_squared[1])
    c = modal_coefficients(basis, 2000.0, Excitation(10.0, 4.0, 0.0, "fixed"), defects)
    c = replace(c, electrostatic=c.electrostatic * scale)
    return replace(c, detuning=tongue_center_detuning(c.mass, c.stiffness, c.static_softening))


def test_averaged_loops_match_full_ode(table1_basis):
    # both loops working against a density defect 2e-3 on a rotating base (Omega/omega =
    # 3e-4), exact electrostatics in the plant, quartic co-energy in the actuators (both
    # models); loop rates scaled with the plant (k_A = 0.3, k_Q = 0.5, omega_f = 2 x
    # |lambda_q|).  First-order averaging: errors O(eps), eps = e P1 = 4e-3
    ideal = SlowFlow.from_system(ModalSystem.from_coefficients(scaled_coefficients(
        table1_basis)))
    system = ModalSystem.from_coefficients(scaled_coefficients(
        table1_basis, Defects(density_amplitude=2e-3, density_angle=0.5)))
    flow = SlowFlow.from_system(system)
    x0 = pumped_standing_wave(ideal)
    levels = ctl.group_levels(10.0, 4.0, (0.0, 0.0, 0.0, 0.0))
    probe = ctl.make_law(system, ideal, levels, 1.0, setpoint=0.85 * np.linalg.norm(x0),
                         amplitude_gain=1.0, quadrature_gain=1.0, filter_rate=1.0)
    lam = abs(probe.quadrature_rate)
    law = probe.with_gains(0.3 * lam, 0.5 * lam)
    law = replace(law, filter_rate=2.0 * lam)
    w, nu, rate_hat = system.omega, system.nu, 3e-4
    c0 = law.initial_loop_state(x0)
    taus = np.linspace(0.0, 1500.0, 11)

    def averaged(_, z):
        d = np.array(ctl.control_rhs(*z, law.packed))
        d[:4] += flow.rhs(z[:4], rate_hat * w)
        return d / w

    avg = solve_ivp(averaged, (0.0, taus[-1]), np.concatenate([x0, c0]), t_eval=taus,
                    rtol=1e-11, atol=1e-14, method="DOP853")
    y0 = np.concatenate([[x0[0], x0[2], nu * x0[1], nu * x0[3]], c0])
    full = solve_ivp(lambda t, y: ctl.full_controlled_rhs(system, law, t, y, rate_hat),
                     (0.0, taus[-1]), y0, t_eval=taus, rtol=1e-10, atol=1e-12,
                     method="DOP853")
    psi = nu * taus
    c, s = np.cos(psi), np.sin(psi)
    yc, ys, dyc, dys = full.y[:4]
    xf = np.stack([yc * c - dyc / nu * s, yc * s + dyc / nu * c,
                   ys * c - dys / nu * s, ys * s + dys / nu * c], axis=1)
    ea, ef = orbital_elements_array(avg.y[:4].T), orbital_elements_array(xf)
    eps, r0 = 4e-3, float(np.linalg.norm(x0))
    assert np.max(np.abs(ea["q"])) > 0.02 and np.max(np.abs(avg.y[7])) > 0.2   # loops busy
    assert np.max(np.abs(ea["r"] - ef["r"])) < 3 * eps * r0
    assert np.max(np.abs(ea["q"] - ef["q"])) < 3 * eps * r0
    assert np.max(np.abs(ea["theta"] - ef["theta"])) < 5e-3
    for k in (6, 7):            # the loop commands themselves
        assert np.max(np.abs(avg.y[k] - full.y[k])) < 3 * eps * np.max(np.abs(avg.y[k]))


# -- parameters, saturation ----------------------------------------------------------------
@pytest.mark.parametrize("name, value", [("control.mode", "closed"),
                                         ("control.amplitude_setpoint", 0.95),
                                         ("control.amplitude_setpoint", 0.0),
                                         ("control.quadrature_gain", -1.0),
                                         ("control.filter_bandwidth", math.nan)])
def test_bad_values_name_the_parameter(name, value):
    with pytest.raises(ParameterError, match=name.replace(".", r"\.")):
        ParameterSet({name: value})


def test_unreachable_setpoint_is_refused():
    # at dW = 2 V the pump (1.15 x threshold) cannot hold 0.85 of the gap with its command
    # limited by the voltage range
    with pytest.raises(ParameterError, match=r"control\.amplitude_setpoint"):
        GyroModel.from_parameters(ParameterSet({"control.mode": "whole_angle",
                                                "control.amplitude_setpoint": 0.85,
                                                "excitation.ac_voltage": 2.0}))


def test_saturation_flags_and_stays_finite():
    # from 0.05 of the gap (pump command at power-on: the predicted operating value u_A*) the
    # amplitude loop winds up during the build-up and asks for more pump than the voltage
    # range gives: the command sits at its limit (anti-windup), flagged, every group voltage
    # in [0, 200] V, the health WARN names the loop; later it unsaturates and settles
    from mrig_sim.sensor.core import GyroCore  # noqa: PLC0415

    params = ParameterSet({"control.mode": "whole_angle", "initial.amplitude": 0.05,
                           "noise.thermomechanical": False, "noise.readout": False})
    core = GyroCore(params)
    law = core.model.control
    assert core._stepper.loop_state[2] == law.operating_pump
    seen = 0
    for _ in range(600):
        core.advance(1e-3, 0.0)
        sample = core.sample()
        loop = core._stepper.loop_state
        assert np.all(np.isfinite(core.state)) and np.all(np.isfinite(loop))
        if core.control_saturated():
            seen += 1
            assert core.control_saturated() == ["amplitude"]
            # the integrator may pass the limit within one RK4 step; the command is clipped
            assert law.commands(loop)[0] == law.pump_limits[1]
            dc, ac = law.group_voltages(core.state, loop)
            assert all(0.0 <= v and v + a <= 200.0 + 1e-9 for v, a in zip(dc, ac))
            health = core.health(sample)
            assert health.level != "OK"
            assert any("amplitude loop saturated" in m for m in health.messages)
            assert core.control_state()["saturated"] == ["amplitude"]
    assert seen >= 3
    assert core.control_saturated() == []
    assert orbital_elements(core.state).major == pytest.approx(0.4, rel=1e-3)


def test_simulate_json_and_full_model_carry_the_loops():
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415
    from mrig_sim.sensor.run import simulate  # noqa: PLC0415

    params = ParameterSet({"control.mode": "whole_angle", "initial.amplitude": 0.4,
                           "noise.thermomechanical": False})
    avg = simulate(params, parse_profile("constant:5"), 0.2, 1000.0).summary
    ctrl = avg["control"]
    assert ctrl["mode"] == "whole_angle" and ctrl["saturated"] == []
    assert abs(ctrl["amplitude_error"]) < 1e-3 and len(ctrl["group_dc_voltages_v"]) == 4
    assert avg["analytic_law"] == "whole_angle"
    # the fast ODE with the loops (a few fast periods: it runs at the real parameters)
    full = simulate(params, parse_profile("constant:5"), 2e-6, 1e6, model="full")
    assert full.status == "ok" and np.all(np.isfinite(full.state))
    assert full.summary["control"]["mode"] == "whole_angle"
    assert np.max(np.abs(full.major - 0.4)) < 1e-3


def test_whole_angle_arw_matches_allan_deviation():
    # issue 10 remainder: the thermomechanical ARW under the loops.  Predicted by the
    # closed-loop phase reduction; at the open-loop cycle amplitude it is section 11's derived
    # whole-angle value 4.55e-6 rad/s^0.5 (half the open-loop 8.96e-6).  Simulated: overlapping
    # ADEV sqrt(tau) of the angle output, tau = 0.1-1 s, 39 s at 200 Hz, readout noise off
    # (a few % standard error; 15 % as in test_noise_thermal)
    import allantools  # noqa: PLC0415

    from mrig_sim.dynamics.control_design import whole_angle_arw  # noqa: PLC0415
    from mrig_sim.sensor.core import GyroCore, thermal_diffusion  # noqa: PLC0415

    open_amp = 0.449328378299704         # the open-loop pumped cycle (section 6)
    params = ParameterSet({"control.mode": "whole_angle", "control.amplitude_setpoint":
                           open_amp, "initial.amplitude": open_amp, "noise.readout": False,
                           "publish_rate": 200.0, "seed": 1})
    core = GyroCore(params)
    pred = whole_angle_arw(core.model, thermal_diffusion(core.model, params))
    assert pred["closed_loop"] == pytest.approx(4.5535e-6, rel=1e-3)
    assert pred["closed_loop"] == pytest.approx(pred["ideal_loops"], rel=1e-9)
    angle = np.empty(8000)
    for k in range(len(angle)):
        core.advance(5e-3, 0.0)
        s = core.sample()
        angle[k] = s.reading.estimated_angle
    # the reported white rate variance is the closed-loop ARW^2 / dt (factor 1)
    assert s.rate_variance == pytest.approx(pred["closed_loop"] ** 2 / 5e-3, rel=0.02)
    taus = np.array([0.1, 0.2, 0.5, 1.0])
    tau, adev, _, _ = allantools.oadev(angle[200:], rate=200.0, data_type="phase", taus=taus)
    sim = float(np.exp(np.mean(np.log(adev * np.sqrt(tau)))))
    assert sim == pytest.approx(pred["closed_loop"], rel=0.15)     # measured 0.994


@pytest.mark.parametrize("model_name", ["exact", "quartic"])
def test_isotropic_pump_leaves_only_static_trim_harmonics(table1_basis, model_name):
    # dW_g = sqrt(V_g^2 + c_bar) - V_g: every group's pump coefficient is c_bar, so the rim
    # harmonics of the trims have no pumped part, and the groups' mean P0, P1 are those of the
    # common meander exactly (both are linear in c_g); docs/model.md 17.4
    trims = (1.3, -0.4, -2.1, 0.7)
    common = modal_coefficients(table1_basis, 68230.0, Excitation(10.0, 4.0,
                                trim_voltages=trims), Defects(), 1.0, model_name)
    iso = modal_coefficients(table1_basis, 68230.0, Excitation(10.0, 4.0, trim_voltages=trims,
                             isotropic_pump=True), Defects(), 1.0, model_name)
    assert any(abs(ch.voltage_squared[1]) > 1.0 for ch in common.electrode_channels)
    for ch in iso.electrode_channels:          # no pump (sin Lambda t) part in any harmonic
        assert abs(ch.voltage_squared[1]) < 1e-12 * 100.0
    assert iso.voltage_squared[1] == pytest.approx(common.voltage_squared[1], rel=1e-12)
    if model_name == "exact":
        for ch in iso.electrode_channels:      # nor any meander harmonic (exact meander)
            assert abs(ch.voltage_squared[2]) < 1e-12 and all(abs(v) < 1e-10 for v in ch.higher)
        assert iso.voltage_squared[0] == pytest.approx(common.voltage_squared[0], rel=1e-12)
        # the static 2n harmonic: P0_g = V_g^2 + c_bar/2, so v_c = A_1 (V_0^2 - V_2^2)
        # (with the common meander the c_g/2 differences add to it)
        levels = [10.0 + t for t in trims]
        cos2 = next(ch for ch in iso.electrode_channels if ch.order == 2 and not ch.sine)
        assert cos2.voltage_squared[0] == pytest.approx(
            ctl.electrode_harmonic_weight(1.0) * (levels[0] ** 2 - levels[2] ** 2), rel=1e-9)


def test_loop_rates_enter_the_node_compute_budget():
    # a 10 kHz demodulator filter puts a closed-loop pole near 2 pi 10 kHz: the sub-step
    # rule follows it (6.4e-6 s), 1.6e5 sub-steps per second: refused by the node's budget,
    # naming the parameter (the stepper uses the same bound, so the prediction holds)
    from mrig_sim.sensor.budget import check_node_budget  # noqa: PLC0415

    params = ParameterSet({"control.mode": "whole_angle", "control.filter_bandwidth": 1e4})
    model = GyroModel.from_parameters(params)
    with pytest.raises(ParameterError, match=r"control\.filter_bandwidth"):
        check_node_budget(model, params)
    check_node_budget(GyroModel.from_parameters(ParameterSet({"control.mode": "whole_angle"})),
                      ParameterSet({"control.mode": "whole_angle"}))      # defaults: fine
