"""The compute budget of the node (issue 14 item 2), measured in one run:

* the wall time of one RK4 sub-step (the unit of the budget);
* a parameter set just inside the node's budget, through GyroCore at 200 Hz: CPU share;
* one capped tick (MAX_SUBSTEPS_PER_TICK sub-steps): the longest the services can wait;
* the values of the issue that froze the node: predicted sub-steps per simulated second and
  what one simulated second would cost without the rule.

    .venv/bin/python bench/bench_budget.py
"""

from __future__ import annotations

import time

from mrig_sim.dynamics.budget import (
    MAX_SUBSTEPS_PER_TICK,
    NODE_SUBSTEPS_PER_SECOND,
    predicted_step_cost,
)
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.budget import budget_problem
from mrig_sim.sensor.core import GyroCore


def substep_cost() -> float:
    model = GyroModel.from_parameters(ParameterSet({}))
    stepper = SlowFlowStepper(model.flow, model.initial_state(), 1e-6)
    t0 = time.process_time()            # CPU time: the wall time depends on the machine's load
    stepper.step(0.05, 1.0)
    return (time.process_time() - t0) / stepper.substeps


def edge_set() -> ParameterSet:
    """The largest fixed detuning (1e-5 steps) the node admits."""
    best = None
    for k in range(1, 400):
        params = ParameterSet({"excitation.detuning_mode": "fixed",
                               "excitation.detuning": k * 1e-5})
        if budget_problem(GyroModel.from_parameters(params), params):
            break
        best = params
    return best


def main() -> None:
    cost = substep_cost()
    print(f"one RK4 sub-step: {cost * 1e6:.2f} us CPU; node budget {NODE_SUBSTEPS_PER_SECOND} /s "
          f"= {NODE_SUBSTEPS_PER_SECOND * cost * 100:.0f} % of one core")
    params = edge_set()
    model = GyroModel.from_parameters(params)
    pred = predicted_step_cost(model.flow, model.initial_state(), model.max_step, 100.0)
    core = GyroCore(params)
    t0, cpu0 = time.perf_counter(), time.process_time()
    for _ in range(200):
        core.advance(0.005, 1.0, max_substeps=MAX_SUBSTEPS_PER_TICK)
        core.sample()
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    print(f"edge of the budget (detuning {params['excitation.detuning']:g} fixed, predicted "
          f"{pred.substeps_per_second:.3g} sub-steps/s): 1 s simulated at 200 Hz took "
          f"{wall:.2f} s wall, {cpu:.2f} s CPU ({cpu * 100:.0f} % of a core), "
          f"{core.overruns} overruns")
    free = GyroCore(ParameterSet({"resonator.quality_factor": 1e-300}))
    t0, cpu0 = time.perf_counter(), time.process_time()
    free.advance(0.005, 0.0, max_substeps=MAX_SUBSTEPS_PER_TICK)
    print(f"one capped tick ({MAX_SUBSTEPS_PER_TICK} sub-steps, Q = 1e-300): "
          f"{time.perf_counter() - t0:.3f} s wall, {time.process_time() - cpu0:.3f} s CPU")
    for label, updates in (("detuning 0.1 fixed", {"excitation.detuning_mode": "fixed",
                                                   "excitation.detuning": 0.1}),
                           ("detuning 0.01 fixed", {"excitation.detuning_mode": "fixed",
                                                    "excitation.detuning": 0.01}),
                           ("max_step 1e-6", {"integration.max_step": 1e-6}),
                           ("max_step 1e-7", {"integration.max_step": 1e-7}),
                           ("Q 1e-300", {"resonator.quality_factor": 1e-300})):
        p = ParameterSet(updates)
        m = GyroModel.from_parameters(p)
        c = predicted_step_cost(m.flow, m.initial_state(), m.max_step, 100.0)
        print(f"{label:20s}: {c.substeps_per_second:9.3g} sub-steps/s -> "
              f"{c.substeps_per_second * cost:9.3g} s CPU per simulated s without the rule "
              f"(rejected: {bool(budget_problem(m, p))})")


if __name__ == "__main__":
    main()
