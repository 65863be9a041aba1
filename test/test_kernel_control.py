"""The whole-angle loops in the compiled kernel (kernel.run_controlled_substeps, the 8-state
field terms.controlled_flow_rhs) against the pure-Python reference
(SlowFlowStepper._step_controlled): bit-identical slow states, loop states, counters and
random streams with the noise on and off, defects, trims, exact and quartic electrostatics,
saturated loops, the per-tick cap and contact.  No tolerance: both paths do the same float
operations in the same order (fastmath off), so any difference is a bug."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mrig_sim.dynamics.control import LOOP_STATES
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import rim_amplitude
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore

DEFECTS = {"defects.density_amplitude": 2e-3, "defects.density_angle": 0.4,
           "defects.stiffness_amplitude": 1e-3, "defects.gap_amplitude": 0.02,
           "defects.gap_angle": -0.7, "defects.damping_mismatch": 0.05,
           "defects.damping_angle": 0.3}
TRIMS = {"excitation.trim_voltages": [0.0, 1.2, 0.0, -0.3]}
NOISE_OFF = {"noise.thermomechanical": False, "noise.readout": False}
VOLTAGE = {"excitation.voltage_noise_density": 1e-4}
WA = {"control.mode": "whole_angle", "initial.amplitude": 0.4}
COMP = {"control.damping_compensation": True, "control.identification_rate": 50.0,
        "defects.damping_mismatch": 1e-2, "defects.damping_angle": 0.3}
CASES = {
    "exact-noise": {},
    "exact-off": NOISE_OFF,
    "quartic-noise": {"electrostatics.model": "quartic"},
    "quartic-off": {"electrostatics.model": "quartic", **NOISE_OFF},
    "exact-defects-trims-voltage": {**DEFECTS, **TRIMS, **VOLTAGE},
    "quartic-defects-trims-voltage": {"electrostatics.model": "quartic", **DEFECTS, **TRIMS,
                                      **VOLTAGE},
    # from 0.05 of the gap the amplitude loop winds up and sits at its pump limit
    # (anti-windup branch of control_rhs) before it settles: the saturated law on both paths
    "exact-saturating": {"initial.amplitude": 0.05, **NOISE_OFF},
    "exact-saturating-noise": {"initial.amplitude": 0.05, **DEFECTS},
    # the quartic model from 0.05 of the gap overshoots into the gap after ~15 ms (the same on
    # the reference path; seen, not investigated here): contact under the loops, same bits
    "quartic-windup-contact": {"electrostatics.model": "quartic", "initial.amplitude": 0.05},
    "amplitude-loop-only": {"control.quadrature_gain": 0.0, **DEFECTS},
    # damping compensation (docs/model.md 17.8): the identification states z_0, z_c, z_s and
    # the pumped 2n coupling; gamma raised so that they move well within the 0.4 s run
    "exact-compensation": {**COMP, **NOISE_OFF},
    "exact-compensation-noise-defects": {**COMP, **DEFECTS, **VOLTAGE},
    "quartic-compensation-noise": {"electrostatics.model": "quartic", **COMP},
}


def _run_core(params: dict, use_kernel: bool, steps: int) -> tuple[np.ndarray, np.ndarray,
                                                                     tuple, tuple, int]:
    core = GyroCore(ParameterSet({"seed": 7, **WA, **params}))
    st = core._stepper                               # noqa: SLF001 - the path switch under test
    if not use_kernel:
        st._want_kernel = False                      # noqa: SLF001
        st._select_path()                            # noqa: SLF001
    assert st.path == "kernel" if use_kernel else st.path.startswith("reference")
    assert st.control is not None
    law = st.control
    states, loops, statuses, saturated = [], [], [], 0
    for k in range(steps):       # a ramp, a held rate, a jump: every branch of the rate rule
        r0 = 0.5 * np.sin(0.01 * k) + (2.0 if k > 200 else 0.0)
        status = core.advance(1e-3, r0, r0 + 1e-3 * (k % 3))
        states.append(core.state)
        loops.append(st.loop_state)
        saturated += bool(law.saturated(st.loop_state))
        statuses.append(status)
    return np.array(states), np.array(loops), tuple(statuses), (
        st.time, st.substeps, st.overruns, st.skipped_time,
        core._thermal_rng.bit_generator.state["state"]["state"],  # noqa: SLF001
        core._voltage_rng.bit_generator.state["state"]["state"]), saturated  # noqa: SLF001


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_controlled_kernel_bit_identical_to_reference(case):
    steps = 400
    ref, ref_loop, ref_status, ref_counters, ref_sat = _run_core(CASES[case], False, steps)
    ker, ker_loop, ker_status, ker_counters, ker_sat = _run_core(CASES[case], True, steps)
    assert ref_status == ker_status
    assert set(ker_status) == ({"ok", "contact"} if "contact" in case else {"ok"})
    assert np.array_equal(ref, ker), np.max(np.abs(ref - ker))      # bits, not a tolerance
    assert np.array_equal(ref_loop, ker_loop), np.max(np.abs(ref_loop - ker_loop))
    assert ref_counters == ker_counters          # same sub-steps, same normals consumed
    assert ref_sat == ker_sat
    if "saturating" in case:                     # the saturated branch was really exercised
        assert ker_sat >= 3
    # the loops act: u_A moved off its power-on value
    assert ker_loop[-1, 2] != ker_loop[0, 2]
    law = GyroModel.from_parameters(ParameterSet({**WA, **CASES[case]})).control
    assert ker_loop.shape[1] == LOOP_STATES
    if "compensation" in case:      # the identification left its power-on (u_A*, 0, 0)
        assert np.all(ker_loop[-1, 5:] != 0.0)      # and the compensation acts
        assert abs(law.compensation_command(ker[-1], ker_loop[-1])) > 0.0
    else:                           # off: the identification states stand still
        assert np.all(ker_loop[:, 4:] == ker_loop[0, 4:])
        assert law.compensation_command(ker[-1], ker_loop[-1]) == 0.0


@pytest.mark.parametrize("model, extra", [("quartic", {}), ("exact", {}), ("exact", COMP)],
                         ids=["quartic", "exact", "exact-compensation"])
def test_controlled_overrun_and_contact_match_reference(model, extra):
    gyro = GyroModel.from_parameters(ParameterSet({"electrostatics.model": model, **WA,
                                                   **extra}))
    x0 = gyro.initial_state()
    out = {}
    for use in (False, True):
        st = SlowFlowStepper(gyro.flow, x0, gyro.max_step, use_kernel=use)
        st.set_control(gyro.control)
        codes = [st.step(0.01, 0.2, 0.3, max_substeps=7) for _ in range(5)]   # the cap
        # contact: the rim pushed to the gap with the pump command at its upper limit
        near = 0.999 * x0 / rim_amplitude(x0)
        big = SlowFlowStepper(gyro.flow, near, gyro.max_step, use_kernel=use)
        big.set_control(gyro.control, np.array([0.2, 0.0, gyro.control.pump_limits[1], 0.0]))
        contact = [big.step(0.002, 0.0) for _ in range(200)]
        out[use] = (codes, st.state.tolist(), st.loop_state.tolist(), st.overruns,
                    st.skipped_time, st.time, contact, big.state.tolist(),
                    big.loop_state.tolist(), big.time, big.substeps, big.status)
    assert out[False] == out[True]
    assert out[True][0][:2] == ["overrun"] * 2 and out[True][6][-1] == "contact"


def test_whole_angle_runs_the_kernel_without_warning():
    gyro = GyroModel.from_parameters(ParameterSet(WA))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        st = SlowFlowStepper(gyro.flow, gyro.initial_state(), gyro.max_step)
        st.set_control(gyro.control)
    assert st.path == "kernel"
    st.set_control(None)
    assert st.path == "kernel"



@pytest.mark.parametrize("extra", [{}, {"electrostatics.model": "quartic", **DEFECTS, **VOLTAGE},
                                   {"initial.amplitude": 0.05, **TRIMS}, COMP],
                         ids=["default-noise", "quartic-defects-voltage", "exact-trims-windup",
                              "exact-compensation"])
def test_controlled_batch_run_in_one_call_is_simulate_bit_for_bit(extra):
    from mrig_sim.sensor.batch_kernel import integrate_run
    from mrig_sim.sensor.profiles import parse_profile
    from mrig_sim.sensor.run import simulate

    params = ParameterSet({"seed": 11, **WA, **extra})
    profile = parse_profile("steps:0@0,1@0.05,-0.5@0.12")      # breakpoints inside intervals
    sim = simulate(params, profile, 0.2, 300.0)
    fast = integrate_run(params, profile, 0.2, 300.0)
    assert np.array_equal(sim.time, fast.time)
    assert np.array_equal(sim.state, fast.state)
    assert fast.status == "ok" and fast.substeps > 0
    # the loops really ran: the open-loop run of the same parameters differs
    off = {k: v for k, v in extra.items() if not k.startswith("control.")}
    open_loop = integrate_run({"seed": 11, **WA, **off, "control.mode": "open_loop"}, profile,
                              0.2, 300.0)
    assert not np.array_equal(open_loop.state, fast.state)


def test_ensemble_refuses_whole_angle():
    from mrig_sim.params import ParameterError
    from mrig_sim.sensor.batch_kernel import run_ensemble
    from mrig_sim.sensor.profiles import parse_profile

    with pytest.raises(ParameterError, match=r"control\.mode"):
        run_ensemble([WA], parse_profile("constant:0.5"), 0.01, 200.0)
