"""The node's stepping API: compiled field, accuracy against solve_ivp, determinism, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mrig_sim.dynamics.errors import NonFiniteInputError
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import orbital_elements
from mrig_sim.dynamics.stepper import SlowFlowStepper, compile_rhs
from mrig_sim.params import ParameterSet

DEFECTIVE = {"defects.density_amplitude": 3e-7, "defects.stiffness_amplitude": 2e-7,
             "defects.stiffness_angle": 1.0}


@pytest.mark.parametrize("updates", [{}, DEFECTIVE])
def test_compiled_field_equals_numpy_field(updates):
    flow = GyroModel.from_parameters(ParameterSet(updates)).flow
    rhs = compile_rhs(flow)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.normal(scale=0.3, size=4)
        rate = float(rng.normal(scale=20))
        ref = flow.rhs(x, rate)
        assert np.allclose(rhs(*x, rate), ref, rtol=1e-12, atol=1e-10 * np.max(np.abs(ref)))


@pytest.mark.parametrize("updates", [{}, DEFECTIVE])
def test_default_step_against_solve_ivp(updates):
    """Node default: 1 ms calls (publish 1 kHz) with max_step 2.5e-4 s, from the start-up
    transient into the precessing limit cycle (0.5 s at Omega = 10 rad/s).  Stated bound:
    |x - x_ref| < 1e-6 and |theta - theta_ref| < 2e-6 rad (measured ~3e-7 and ~7e-7)."""
    model = GyroModel.from_parameters(ParameterSet(updates))
    x0 = model.initial_state()
    ref = solve_ivp(lambda t, x: model.flow.rhs(x, 10.0), (0.0, 0.5), x0, method="DOP853",
                    rtol=1e-10, atol=1e-13)
    st = SlowFlowStepper(model.flow, x0, max_step=model.max_step)
    for _ in range(500):
        st.step(1e-3, 10.0)
    err = np.max(np.abs(st.state - ref.y[:, -1]))
    dtheta = orbital_elements(st.state).wrapped_angle - orbital_elements(ref.y[:, -1]).wrapped_angle
    assert err < 1e-6
    assert abs((dtheta + math.pi / 2) % math.pi - math.pi / 2) < 2e-6


def test_rate_ramp_within_a_step_is_integrated():
    model = GyroModel.from_parameters(ParameterSet())
    x0 = model.initial_state()
    ref = solve_ivp(lambda t, x: model.flow.rhs(x, 20.0 * t), (0.0, 0.2), x0, rtol=1e-11,
                    atol=1e-13, method="DOP853")
    st = SlowFlowStepper(model.flow, x0)
    for k in range(20):
        st.step(0.01, 20.0 * k * 0.01, 20.0 * (k + 1) * 0.01)
    assert np.max(np.abs(st.state - ref.y[:, -1])) < 1e-6


def test_deterministic_and_parameter_swap_between_steps():
    params = ParameterSet()
    model = GyroModel.from_parameters(params)
    runs = []
    for _ in range(2):
        st = SlowFlowStepper(model.flow, model.initial_state())
        for k in range(200):
            if k == 100:
                st.set_flow(model.retuned(params.updated({"excitation.dc_voltage": 11.0})).flow)
            st.step(1e-3, 5.0)
        runs.append(st.state)
    assert runs[0].tobytes() == runs[1].tobytes()


def test_bad_inputs_are_rejected_and_change_nothing():
    model = GyroModel.from_parameters(ParameterSet())
    st = SlowFlowStepper(model.flow, model.initial_state())
    before = st.state.copy()
    for args in ((math.nan, 1.0), (1e-3, math.inf), (1e-3, 1.0, math.nan)):
        with pytest.raises(NonFiniteInputError):
            st.step(*args)
    with pytest.raises(ValueError):
        st.step(-1e-3, 0.0)
    with pytest.raises(NonFiniteInputError):
        SlowFlowStepper(model.flow, np.array([math.nan, 0, 0, 0]))
    assert np.array_equal(st.state, before) and st.time == 0.0


def test_contact_freezes_with_finite_state_until_reset():
    model = GyroModel.from_parameters(ParameterSet({"excitation.ac_voltage": 30.0}))
    st = SlowFlowStepper(model.flow, model.initial_state())
    for _ in range(50):
        st.step(1e-3, 1.0)
    assert st.status == "contact"
    frozen = st.state.copy()
    assert np.all(np.isfinite(frozen)) and st.contact_amplitude() >= 1.0
    st.step(1e-3, 1.0)
    assert np.array_equal(st.state, frozen)
    st.reset(model.initial_state())
    assert st.status == "ok"
