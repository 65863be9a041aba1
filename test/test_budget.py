"""Issue 14 without ROS: the compute budget (prediction, per-step cap, overrun), the scaled
structure pre-check, the input-loss counters and the warning text of a dropped rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrig_sim.sensor.core import PHYSICS_NOISE_OFF
from mrig_sim.cli.main import main
from mrig_sim.dynamics.budget import (
    MAX_SUBSTEPS_PER_TICK,
    NODE_SUBSTEPS_PER_SECOND,
    predicted_step_cost,
)
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.node.inputs import InputLossMonitor, TopicRateInput
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.sensor.budget import check_node_budget, predicted_scaling, structure_precheck
from mrig_sim.sensor.core import GyroCore

BASE = ParameterSet(PHYSICS_NOISE_OFF)     # deterministic variances (noise: docs/model.md 11-12)
MODEL = GyroModel.from_parameters(BASE)

FREEZING = [
    ({"excitation.detuning_mode": "fixed", "excitation.detuning": 0.1},
     ["excitation.detuning=0.1", "excitation.detuning_mode='fixed'"]),
    ({"excitation.detuning_mode": "fixed", "excitation.detuning": 0.01},
     ["excitation.detuning=0.01"]),
    ({"integration.max_step": 1e-6}, ["integration.max_step=1e-06", ">= 2e-05 s"]),
    ({"integration.max_step": 1.5e-5}, ["integration.max_step=1.5e-05"]),
    ({"integration.max_step": 1e-7}, ["integration.max_step=1e-07"]),
    ({"resonator.quality_factor": 1e-300}, ["resonator.quality_factor=1e-300"]),
    ({"publish_rate": 1.0, "integration.max_step": 3e-5}, ["publish_rate=1.0", "per tick"]),
]


@pytest.mark.parametrize("updates", [{}, {"excitation.detuning_mode": "fixed",
                                          "excitation.detuning": 2e-3}])
def test_prediction_is_the_steppers_first_substep(updates):
    params = BASE.updated(updates)
    model = MODEL.retuned(params)
    cost = predicted_step_cost(model.flow, model.initial_state(), model.max_step, 0.0)
    stepper = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    assert cost.substep == stepper.substep_for(0.0)         # the same bound, bit for bit


@pytest.mark.parametrize("updates, words", FREEZING)
def test_freezing_values_are_rejected_with_the_names(updates, words):
    params = BASE.updated(updates)
    with pytest.raises(ParameterError) as err:
        check_node_budget(MODEL.retuned(params), params)
    for word in words:
        assert word in str(err.value), str(err.value)
    assert "compute budget" in str(err.value)


def test_default_and_paper_sets_keep_the_budget():
    for updates in ({}, {"excitation.detuning_mode": "fixed", "excitation.detuning": -6.5e-4},
                    {"publish_rate": 5000.0}, {"publish_rate": 1.0},
                    {"integration.max_step": 2.5e-5, "publish_rate": 10.0}):
        params = BASE.updated(updates)
        check_node_budget(MODEL.retuned(params), params)


def test_stepper_cap_integrates_the_first_part_and_advances_time():
    """max_substeps=N: exactly the first N planned sub-steps are integrated (bit-identical to
    an uncapped step over N h), time advances by the whole dt, status 'overrun'."""
    x0 = MODEL.initial_state()
    capped = SlowFlowStepper(MODEL.flow, x0, 1e-4)
    assert capped.step(0.01, 2.0, max_substeps=7) == "overrun"
    assert capped.time == pytest.approx(0.01) and capped.substeps == 7
    assert capped.overruns == 1 and capped.skipped_time == pytest.approx(0.01 - 7e-4)
    assert capped.status == "ok"
    ref = SlowFlowStepper(MODEL.flow, x0, 1e-4)
    ref.step(7e-4, 2.0)
    assert np.array_equal(capped.state, ref.state)
    assert capped.step(1e-3, 2.0, max_substeps=100) == "ok"   # within the cap: normal step
    zero = SlowFlowStepper(MODEL.flow, x0, 1e-4)
    assert zero.step(0.01, 1.0, max_substeps=0) == "overrun"
    assert np.array_equal(zero.state, x0) and zero.skipped_time == pytest.approx(0.01)


def test_unbounded_stiffness_overruns_instead_of_hanging():
    """Q = 1e-300 (sub-step 3e-308 s): without the cap one step would loop ~1e305 times."""
    params = BASE.updated({"resonator.quality_factor": 1e-300})
    model = MODEL.retuned(params)
    stepper = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    assert stepper.step(0.005, 0.0, max_substeps=MAX_SUBSTEPS_PER_TICK) == "overrun"
    assert stepper.substeps == MAX_SUBSTEPS_PER_TICK
    assert all(math.isfinite(v) for v in stepper.state)


def test_core_overrun_sample_is_flagged_and_uncertain():
    core = GyroCore(BASE)
    core.advance(0.005, 1.0)
    ok = core.sample()
    assert ok.status == "ok" and core.health(ok).level != "ERROR"
    core.advance(0.005, 1.0, max_substeps=3)
    bad = core.sample()
    assert bad.status == "overrun"
    assert bad.rate_variance >= float(BASE["imu.unmeasured_axis_variance"])
    # the skipped 0.005 - 3 x 2.5e-4 s at 1 rad/s are an angle the estimate lacks
    assert bad.angle_variance >= (0.005 - 7.5e-4) ** 2
    health = core.health(bad)
    assert health.level == "ERROR" and "overrun" in health.message
    core.advance(0.005, 1.0)
    again = core.sample()
    assert again.status == "ok" and again.angle_variance >= (0.005 - 7.5e-4) ** 2
    core.reset()
    for _ in range(20):         # past the demodulator's start-up (sample invalid until then)
        core.advance(0.005, 1.0)
        after = core.sample()
    assert after.valid and after.angle_variance < 1e-6


def test_scaled_structure_prediction_matches_the_solved_eigenproblem():
    """omega' and e' of a same-shape change (a, b scaled together, E, rho, d) predicted by
    scaling equal those of the re-solved eigenproblem (to the solver tolerance, 1e-6)."""
    new = BASE.updated({"geometry.outer_radius": 500e-6, "geometry.inner_radius": 250e-6,
                        "material.youngs_modulus": 150e9, "material.density": 2500.0,
                        "geometry.gap": 300e-9, "geometry.height": 30e-6})
    omega_ratio, e_ratio = predicted_scaling(BASE, new)
    solved = GyroModel.from_parameters(new).coefficients
    ref = MODEL.coefficients
    assert solved.omega / ref.omega == pytest.approx(omega_ratio, rel=1e-6)
    assert solved.electrostatic / ref.electrostatic == pytest.approx(e_ratio, rel=1e-6)
    assert structure_precheck(MODEL, BASE, new) == ""
    assert predicted_scaling(BASE, BASE.updated({"geometry.inner_radius": 200e-6})) is None


@pytest.mark.parametrize("name, word", [("material.youngs_modulus", "pull-in"),
                                        ("geometry.gap", "pull-in"),
                                        ("material.density", "compute budget")])
def test_structure_precheck_rejects_what_cannot_be_built(name, word):
    new = BASE.updated({name: 1e-300})
    why = structure_precheck(MODEL, BASE, new)
    assert name in why and word in why, why
    with pytest.raises(Exception):      # noqa: B017  (the exact build really fails)
        GyroModel.from_parameters(new)


def test_stamp_gaps_are_counted():
    mon = InputLossMonitor()
    period = 5_000_000
    sent = [k for k in range(200) if not (k > 20 and k % 7 == 0)]
    for k in sent:
        mon.observe(1_000_000_000 + k * period)
    assert mon.estimated_lost == 200 - len(sent) - (1 if 199 % 7 == 0 else 0)
    mon.observe(1_000_000_000 + 150 * period)     # back in time
    mon.observe(0)                                 # unstamped
    assert mon.out_of_order == 1 and mon.unstamped == 1
    mon.on_message_lost(4)
    mon.restart()                                  # a new subscription: its total adds
    mon.on_message_lost(3)
    assert mon.middleware_lost == 7


def test_drop_warning_prints_the_value_not_a_rounded_one():
    """Item 11a: 100.0001 against max_rate 100 printed '100 exceeds 100'."""
    why = TopicRateInput(0.5, 100.0).offer(0.0, 100.0001)
    assert "100.0001" in why and "100.0 rad/s" in why, why


def test_batch_warns_of_a_slow_run_and_refuses_an_endless_one(capsys):
    args = ["simulate", "--rate-profile", "constant:0", "--duration", "0.0005", "--quiet"]
    assert main(args + ["--set", "resonator.quality_factor=1"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "x;" in err and "resonator.quality_factor" in err, err
    assert main(args + ["--set", "resonator.quality_factor=1e-300"]) == 2
    err = capsys.readouterr().err
    assert "refused" in err and "resonator.quality_factor" in err, err
    assert main(args + ["--set", "excitation.detuning_mode=fixed",
                        "--set", "excitation.detuning=0.1"]) == 0
    err = capsys.readouterr().err
    assert "note" in err and "node would reject" in err, err
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "warning" not in err and "note" not in err
    assert NODE_SUBSTEPS_PER_SECOND * 16e-6 < 1.0   # real time even at the loaded cost


def test_stamp_gaps_with_jitter_and_heavy_loss():
    """A 1 kHz publisher with +-10 % stamp jitter (+-20 % on the intervals) and no loss:
    nothing counted; the same with 90 % of the messages lost at random: the count is within
    2 % of the truth."""
    rng = np.random.default_rng(14)
    period = 1_000_000
    stamps = [10**9 + k * period + int(rng.uniform(-0.1, 0.1) * period) for k in range(20000)]
    mon = InputLossMonitor()
    for st in stamps:
        mon.observe(st)
    assert mon.estimated_lost == 0 and mon.out_of_order == 0
    keep = sorted(set([0, len(stamps) - 1]) | set(np.flatnonzero(rng.random(20000) < 0.1)))
    mon = InputLossMonitor()
    for k in keep:
        mon.observe(stamps[k])
    truth = len(stamps) - len(keep)
    assert abs(mon.estimated_lost - truth) < 0.02 * truth, (mon.estimated_lost, truth)


def test_stamp_gaps_when_no_two_received_messages_are_consecutive():
    """A flood read slower than it is sent: every received message is 4..9 periods after the
    previous one (what the node saw from a 5 kHz flood; the shortest interval is then 4
    periods, and taking it as the period counted 3 % too few). The count is exact."""
    rng = np.random.default_rng(3)
    period = 200_000
    index = np.cumsum(rng.integers(4, 10, size=3000))
    index = np.concatenate([np.arange(40), 40 + index])     # a paced lead-in, then the flood
    mon = InputLossMonitor()
    for k in index:
        mon.observe(10**9 + int(k) * period)
    assert mon.estimated_lost == int(index[-1]) + 1 - len(index)
    # every interval an even multiple (2, 4, 6 periods): indistinguishable from a publisher
    # at half the rate, so the count is a lower bound
    mon = InputLossMonitor()
    for k in 2 * np.cumsum(rng.integers(1, 4, size=500)):
        mon.observe(10**9 + int(k) * period)
    assert 0 < mon.estimated_lost <= 2 * 1500
