"""The compiled kernel (mrig_sim.dynamics.kernel) against the pure-Python reference stepper:
bit-identical states, counters and random streams (the same normals drawn from the same seeded
generators), with the noise on and off, defects, trims, exact and quartic electrostatics; the
whole-run call and the ensemble against the per-step path."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mrig_sim.dynamics import kernel as K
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
CASES = {
    "exact-noise": {},
    "exact-off": NOISE_OFF,
    "quartic-noise": {"electrostatics.model": "quartic"},
    "quartic-off": {"electrostatics.model": "quartic", **NOISE_OFF},
    "exact-defects-trims-voltage": {**DEFECTS, **TRIMS, **VOLTAGE},
    "quartic-defects-trims-voltage": {"electrostatics.model": "quartic", **DEFECTS, **TRIMS,
                                      **VOLTAGE},
}


def _run_core(params: dict, use_kernel: bool, steps: int = 300) -> tuple[np.ndarray, tuple]:
    core = GyroCore(ParameterSet({"seed": 7, **params}))
    st = core._stepper                               # noqa: SLF001 - the path switch under test
    if not use_kernel:
        st._want_kernel = False                      # noqa: SLF001
        st._select_path()                            # noqa: SLF001
    assert st.path.startswith("kernel" if use_kernel else "reference")
    states = []
    for k in range(steps):       # a ramp, a held rate, a jump: every branch of the rate rule
        r0 = 0.5 * np.sin(0.01 * k) + (2.0 if k > 200 else 0.0)
        status = core.advance(1e-3, r0, r0 + 1e-3 * (k % 3))
        states.append(core.state)
        assert status == "ok"
    return np.array(states), (st.time, st.substeps, st.overruns, st.skipped_time,
                              core._thermal_rng.bit_generator.state["state"]["state"],  # noqa: SLF001
                              core._voltage_rng.bit_generator.state["state"]["state"])  # noqa: SLF001


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_kernel_bit_identical_to_reference(case):
    ref, ref_counters = _run_core(CASES[case], use_kernel=False)
    ker, ker_counters = _run_core(CASES[case], use_kernel=True)
    assert np.array_equal(ref, ker), np.max(np.abs(ref - ker))      # bits, not a tolerance
    assert ref_counters == ker_counters          # same sub-steps, same normals consumed


@pytest.mark.parametrize("model", ["quartic", "exact"])
def test_kernel_overrun_and_contact_match_reference(model):
    gyro = GyroModel.from_parameters(ParameterSet({"electrostatics.model": model,
                                                   "excitation.ac_voltage": 12.0}))
    x0 = gyro.initial_state()
    near = 0.995 * x0 / rim_amplitude(x0)        # a strong pump drives it into the gap
    out = {}
    for use in (False, True):
        st = SlowFlowStepper(gyro.flow, x0, gyro.max_step, use_kernel=use)
        codes = [st.step(0.01, 0.2, 0.3, max_substeps=7) for _ in range(5)]   # the cap
        big = SlowFlowStepper(gyro.flow, near, gyro.max_step, use_kernel=use)
        contact = [big.step(0.002, 0.0) for _ in range(50)]
        out[use] = (codes, st.state.tolist(), st.overruns, st.skipped_time, st.time,
                    contact, big.state.tolist(), big.time, big.substeps)
    assert out[False] == out[True]
    assert out[True][0][:2] == ["overrun"] * 2 and out[True][5][-1] == "contact"


def test_fallback_to_reference_says_so(monkeypatch):
    # no term is missing from the kernel today (the loops are in it): list one to check the
    # mechanism that keeps a future term on the reference until it is added
    from mrig_sim.dynamics import stepper as stepper_module

    monkeypatch.setattr(stepper_module, "KERNEL_MISSING_TERMS", ("control",))
    gyro = GyroModel.from_parameters(ParameterSet({"electrostatics.model": "quartic"}))

    class WithControl:                      # a flow with a term the kernel does not have
        def __init__(self, flow):
            self.__dict__.update(flow.__dict__)
            self._flow = flow
            self.control = object()

        def __getattr__(self, name):
            return getattr(self._flow, name)

    with pytest.warns(RuntimeWarning, match="control"):
        st = SlowFlowStepper(WithControl(gyro.flow), gyro.initial_state(), gyro.max_step)
    assert st.path.startswith("reference (") and "control" in st.path
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert SlowFlowStepper(gyro.flow, gyro.initial_state()).path == "kernel"


def _segments(n_out: int, per: int = 2):
    """n_out output intervals of 1 ms, each in ``per`` segments (a ramp then a hold)."""
    dt = np.full(n_out * per, 1e-3 / per)
    r0 = np.array([0.3 * np.sin(0.002 * k) for k in range(n_out * per)])
    r1 = r0 + np.where(np.arange(n_out * per) % per == 0, 1e-3, 0.0)
    out = np.where(np.arange(n_out * per) % per == per - 1, np.arange(n_out * per) // per, -1)
    return dt, r0, r1, out.astype(np.int64)


@pytest.mark.parametrize("params", [{}, {"electrostatics.model": "quartic", **DEFECTS}],
                         ids=["exact", "quartic-defects"])
def test_whole_run_call_matches_per_step(params):
    core = GyroCore(ParameterSet({"seed": 3, **params}))
    gyro, diff = core.model, core._diffusion                      # noqa: SLF001
    dt, r0, r1, out = _segments(400)
    st = SlowFlowStepper(gyro.flow, gyro.initial_state(), gyro.max_step)
    st.set_diffusion(diff, np.random.default_rng([3, 1]))
    ref = []
    for k in range(len(dt)):
        st.step(dt[k], r0[k], r1[k])
        if out[k] >= 0:
            ref.append(st.state)
    x = gyro.initial_state().copy()
    counters = np.zeros(5)
    states = np.empty((400, 4))
    codes = K.integrate_segments(x, np.zeros(4), counters, gyro.flow.packed(), np.zeros(0),
                                 gyro.max_step, dt, r0, r1, out, states, -1,
                                 np.ascontiguousarray(diff.T), np.random.default_rng([3, 1]),
                                 0.0, 0)
    assert np.array_equal(states, np.array(ref)) and not codes.any()
    assert counters[1] == st.substeps


def test_ensemble_runs_are_independent_and_seeded():
    gyros = [GyroModel.from_parameters(ParameterSet({"electrostatics.model": "quartic",
                                                     "excitation.ac_voltage": v}))
             for v in (4.0, 4.4)]
    diffs = [GyroCore(ParameterSet({"electrostatics.model": "quartic",
                                    "excitation.ac_voltage": v}))._diffusion   # noqa: SLF001
             for v in (4.0, 4.4)]
    dt, r0, r1, out = _segments(300)
    runs = [(gyros[0], diffs[0], 1), (gyros[1], diffs[1], 2), (gyros[0], diffs[0], 1),
            (gyros[0], np.zeros((4, 4)), 5)]
    ens = K.ensemble([(g.flow, g.initial_state(), g.max_step, d, None, 0.0, s)
                      for g, d, s in runs], dt, r0, r1, out, 300)
    assert ens.states.shape == (4, 300, 4)
    assert np.array_equal(ens.states[0], ens.states[2])          # same parameters and seed
    assert not np.array_equal(ens.states[0], ens.states[1])
    # a run alone gives the same bits as inside the ensemble (no cross-talk between runs)
    alone = K.ensemble([(gyros[1].flow, gyros[1].initial_state(), gyros[1].max_step,
                         diffs[1], None, 0.0, 2)], dt, r0, r1, out, 300)
    assert np.array_equal(alone.states[0], ens.states[1])
    # the noise-free run equals the deterministic stepper exactly
    st = SlowFlowStepper(gyros[0].flow, gyros[0].initial_state(), gyros[0].max_step)
    ref = []
    for k in range(len(dt)):
        st.step(dt[k], r0[k], r1[k])
        if out[k] >= 0:
            ref.append(st.state)
    assert np.array_equal(ens.states[3], np.array(ref))
    assert list(ens.status) == ["ok"] * 4


@pytest.mark.parametrize("extra", [{}, {"electrostatics.model": "quartic", **DEFECTS, **VOLTAGE},
                                   {"excitation.voltage_noise_density": 1e-4, **TRIMS}],
                         ids=["default-noise", "quartic-defects-voltage", "exact-trims-voltage"])
def test_batch_run_in_one_call_is_simulate_bit_for_bit(extra):
    from mrig_sim.sensor.batch_kernel import integrate_run
    from mrig_sim.sensor.profiles import parse_profile
    from mrig_sim.sensor.run import simulate

    params = ParameterSet({"seed": 11, **extra})
    profile = parse_profile("steps:0@0,1@0.05,-0.5@0.12")      # breakpoints inside intervals
    sim = simulate(params, profile, 0.2, 300.0)
    fast = integrate_run(params, profile, 0.2, 300.0)
    assert np.array_equal(sim.time, fast.time)
    assert np.array_equal(sim.state, fast.state)
    assert fast.status == "ok" and fast.substeps > 0


def test_run_ensemble_example():
    """The Monte Carlo use: 6 parameter sets (AC voltage, seed) in one call."""
    from mrig_sim.sensor.batch_kernel import integrate_run, run_ensemble
    from mrig_sim.sensor.profiles import parse_profile

    profile = parse_profile("constant:0.5")
    sets = [{"excitation.ac_voltage": v, "seed": s, **NOISE_OFF} for v in (3.8, 4.0, 4.2)
            for s in (1, 2)]
    ens = run_ensemble(sets, profile, 0.1, 200.0)
    assert ens.states.shape == (6, 21, 4) and ens.status == ("ok",) * 6
    # noise off: each run equals its single-run batch (the seed does not matter then)
    for i, p in enumerate(sets):
        assert np.array_equal(ens.states[i], integrate_run(p, profile, 0.1, 200.0).state)
    assert np.array_equal(ens.states[0], ens.states[1])
    amp = np.linalg.norm(ens.states[:, -1], axis=1)
    assert amp[4] > amp[0]           # a stronger pump, a larger orbit (monotone in V_ac)
