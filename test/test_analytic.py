"""Principal parametric resonance: transition curves, starting voltage, frequency response."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mrig_sim.dynamics.analytic import (
    frequency_response,
    starting_ac_voltage,
    tongue_margin,
    transition_ac_voltage,
)
from mrig_sim.dynamics.orbital import orbital_elements, state_for_standing_wave
from mrig_sim.dynamics.slow_flow import SlowFlow, rest_growth_rate
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.resonator.parameters import Defects, Excitation
from mrig_sim.resonator.reduction import modal_coefficients


def coeffs_at(basis, dc, ac, detuning=None):
    mode = "tongue_center" if detuning is None else "fixed"
    return modal_coefficients(basis, 68230.0, Excitation(dc, ac, detuning or 0.0, mode),
                              Defects())


def test_closed_form_tongue_agrees_with_slow_flow_eigenvalues(table1_basis):
    """sign of the closed-form margin (eq. 4.12) == sign of the largest real part of the
    averaged linear operator, which is computed independently by quadrature."""
    base = coeffs_at(table1_basis, 10.0, 4.0)
    centre = base.detuning
    for sigma in centre + np.linspace(-8e-5, 8e-5, 17):
        c = replace(base, detuning=float(sigma))
        growth = rest_growth_rate(ModalSystem.from_coefficients(c))
        margin = tongue_margin(c)
        # growth = omega (sqrt(p^2 - delta^2) - 1/(2Q)) when p > |delta|
        assert (growth > 0) == (margin > 0)
        nu = 1.0 + 0.5 * sigma
        p0, p1, _ = c.voltage_squared
        p = c.electrostatic * p1 / (4 * nu)
        delta = ((1 - nu * nu) - c.electrostatic * p0) / (2 * nu)
        if p > abs(delta):
            expected = c.omega * (math.sqrt(p * p - delta * delta) - 0.5 * c.damping)
            # rel 1e-7: near the tongue edges sqrt(p^2 - delta^2) amplifies round-off of delta
            assert growth == pytest.approx(expected, rel=1e-7)


def test_starting_voltage_is_the_closed_form_threshold(table1_basis):
    base = coeffs_at(table1_basis, 10.0, 4.0)
    dw = starting_ac_voltage(base, 10.0)
    p0, p1, _ = base.with_voltages(10.0, dw).voltage_squared     # the model's meander
    sigma = 2 * math.sqrt(1 - base.electrostatic * p0) - 2
    assert base.electrostatic * p1 == pytest.approx(2 * (1 + sigma / 2) * base.damping, rel=1e-9)
    assert 1.0 < dw < 3.0      # 'a volt or two' at W = 10 V
    # just above / below the threshold at the tongue centre
    for ac, sign in ((0.98 * dw, -1), (1.02 * dw, 1)):
        c = coeffs_at(table1_basis, 10.0, ac)
        assert np.sign(rest_growth_rate(ModalSystem.from_coefficients(c))) == sign
    # the transition curve's minimum over detuning is the starting voltage
    curve = [transition_ac_voltage(coeffs_at(table1_basis, 10.0, 0.0), 10.0, s)
             for s in sigma + np.linspace(-2e-6, 2e-6, 5)]
    assert np.nanmin(curve) == pytest.approx(dw, rel=2e-3)


def test_paper_operating_point_is_outside_the_derived_tongue(table1_basis):
    c = coeffs_at(table1_basis, 10.0, 4.0, detuning=-6.5e-4)
    assert tongue_margin(c) < 0
    assert rest_growth_rate(ModalSystem.from_coefficients(c)) < 0
    assert transition_ac_voltage(c, 10.0, -6.5e-4) > 10.0


def test_frequency_response_stable_branch_is_where_the_slow_flow_settles(table1_basis):
    base = coeffs_at(table1_basis, 10.0, 4.0)
    branch = [p for p in frequency_response(base, [base.detuning]) if p.stable]
    assert len(branch) == 1
    flow = SlowFlow.from_system(ModalSystem.from_coefficients(base))
    st = SlowFlowStepper(flow, state_for_standing_wave(0.05, 0.2, 3), max_step=1e-4)
    for _ in range(300):
        st.step(1e-3, 0.0)
    el = orbital_elements(st.state)
    # a standing wave: max |C| over the fast phase == r; settled to 1e-9 after 0.3 s
    assert el.major == pytest.approx(branch[0].amplitude, rel=1e-7)
    assert abs(el.quadrature) < 1e-9


def test_frequency_response_branch_structure(table1_basis):
    """Softening (A8 < 0) bends the response to lower pump frequency: inside the tongue one
    stable branch; below it (left) a stable large branch coexists with an unstable one and the
    stable rest state; right of the tongue no oscillation."""
    base = coeffs_at(table1_basis, 10.0, 4.0)
    assert base.cubic_total < 0
    centre = base.detuning
    half = math.sqrt((base.electrostatic * base.voltage_squared[1] / 2) ** 2
                     - base.damping ** 2)
    left = frequency_response(base, [centre - 1.5 * half])
    assert sorted(p.stable for p in left) == [False, True]
    stable, unstable = (max(left, key=lambda p: p.stable), min(left, key=lambda p: p.stable))
    assert stable.amplitude > unstable.amplitude
    assert frequency_response(base, [centre + 1.5 * half]) == []
    # simulate both sides of the unstable branch at the left detuning: separatrix
    flow = SlowFlow.from_system(ModalSystem.from_coefficients(
        replace(base, detuning=centre - 1.5 * half)))
    outcomes = []
    starts = [0.9 * unstable.amplitude * np.array([math.cos(unstable.phase),
                                                   math.sin(unstable.phase), 0, 0]),
              0.95 * stable.amplitude * np.array([math.cos(stable.phase),
                                                  math.sin(stable.phase), 0, 0])]
    for x0 in starts:
        st = SlowFlowStepper(flow, x0, max_step=1e-4)
        for _ in range(400):
            st.step(1e-3, 0.0)
        outcomes.append(orbital_elements(st.state).major)
    assert outcomes[0] < 1e-3 * unstable.amplitude          # below the saddle: decays
    assert outcomes[1] == pytest.approx(stable.amplitude, rel=1e-5)   # near the node: stays
