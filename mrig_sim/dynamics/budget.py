"""The compute budget of the slow-flow integrator: predicted step cost and the per-tick cap.

The fixed-step RK4 of :class:`~mrig_sim.dynamics.stepper.SlowFlowStepper` uses sub-steps
``h = min(max_step, STABILITY_FRACTION / rho)`` with ``rho = 1.25 ||J||_2`` (the Jacobian of the
slow flow).  The cost of one simulated second is therefore ``1 / h`` sub-steps, each a fixed
amount of Python arithmetic (~5-6 us here, ``bench/bench_dynamics.py``).  Parameter sets the
schema accepts can make ``rho`` enormous (a fixed pump detuning of 0.1 puts ``sigma omega / 2 ~
1.4e6 1/s`` on the diagonal, ``Q = 1e-300`` puts ``omega / 2Q ~ 1e307 1/s`` there) or ``h``
tiny (``integration.max_step = 1e-7``), and one node tick then costs seconds.

Two rules keep the node responsive (README "Compute budget"):

* :func:`predicted_step_cost` predicts the sub-steps per simulated second from the parameters
  alone (the Jacobian at the configured initial standing wave and the largest accepted input
  rate, the same bound the stepper uses); the node rejects a set above
  :data:`NODE_SUBSTEPS_PER_SECOND` or above :data:`MAX_SUBSTEPS_PER_TICK` per publish period;
* :data:`MAX_SUBSTEPS_PER_TICK` is also a hard cap per node tick inside the stepper: what the
  prediction missed (the state grew stiffer than the initial one) is not integrated, the tick
  is reported as ``overrun`` and the time still advances (see ``SlowFlowStepper.step``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .stepper import STABILITY_FRACTION

#: factor on the Jacobian's 2-norm in the stiffness bound rho; the stepper's
RHO_MARGIN = 1.25
#: node rule: at most this many RK4 sub-steps per simulated second. One sub-step costs 5.5 us
#: on an idle core and up to ~16 us on this shared, loaded 2-core machine
#: (bench/bench_budget.py): 28-80 % of one core, so the node keeps real time with room to publish
NODE_SUBSTEPS_PER_SECOND = 50_000
#: hard cap of sub-steps in one node tick (0.1 s idle, ~0.3 s loaded; bench/bench_budget.py):
#: parameter services and SIGINT wait at most this long. At the default max_step a wall-clock
#: stall up to 5 s (20 000 sub-steps) is still integrated in full; a longer one overruns
MAX_SUBSTEPS_PER_TICK = 20_000
#: wall time of one sub-step [s] used to predict the batch run time (idle core, see above)
SUBSTEP_COST_S = 5.5e-6
#: the batch tool warns when a run is predicted to take longer than this x its simulated time
BATCH_SLOWDOWN_WARNING = 100.0
#: the batch tool refuses a run predicted to take longer than this [s] of wall time (~28 h)
BATCH_REFUSE_WALL_S = 1e5


@dataclass(frozen=True)
class StepCost:
    """Predicted integration cost of one parameter set.

    Attributes:
        rho: stiffness bound [1/s] (1.25 x the Jacobian's 2-norm; inf if not finite).
        substep: sub-step length [s] the stepper will use.
        limited_by: ``max_step`` (integration.max_step sets h) or ``stiffness`` (rho does).
    """

    rho: float
    substep: float
    limited_by: str

    @property
    def substeps_per_second(self) -> float:
        """RK4 sub-steps per simulated second (inf when the sub-step underflows)."""
        return 1.0 / self.substep if self.substep > 0.0 else math.inf

    def substeps_per_tick(self, publish_rate: float) -> float:
        """Sub-steps of one tick at ``publish_rate`` [Hz] (at least one)."""
        return max(1.0, math.ceil(self.substeps_per_second / float(publish_rate) - 1e-9))

    def wall_factor(self) -> float:
        """Predicted wall time per simulated second (SUBSTEP_COST_S per sub-step)."""
        return self.substeps_per_second * SUBSTEP_COST_S


def substep_length(rho: float, max_step: float) -> float:
    """``min(max_step, STABILITY_FRACTION / rho)`` [s]; 0 when rho is not finite."""
    if not math.isfinite(rho):
        return 0.0
    return min(max_step, STABILITY_FRACTION / rho) if rho > 0.0 else max_step


def predicted_step_cost(flow, state, max_step: float, max_rate: float,
                        extra_rho: float = 0.0) -> StepCost:
    """The cost of integrating ``flow`` from ``state`` with base rates up to ``max_rate``.

    ``rho`` = 1.25 ||J(state, max_rate)||_2, the stepper's own bound, so that the prediction
    and the run agree exactly at the start; a non-finite Jacobian (overflowing coefficients)
    gives ``rho = inf`` and a zero sub-step (never acceptable).
    """
    with np.errstate(all="ignore"):
        jac = np.asarray(flow.jacobian(np.asarray(state, dtype=float), float(max_rate)))
        if not np.all(np.isfinite(jac)):
            rho = math.inf
        else:
            rho = RHO_MARGIN * float(np.linalg.norm(jac, 2))
    rho = max(rho, float(extra_rho))        # the whole-angle loops' own bound (control.py)
    h = substep_length(rho, float(max_step))
    limited = "max_step" if (h == float(max_step) and math.isfinite(rho)) else "stiffness"
    return StepCost(rho=rho, substep=h, limited_by=limited)


def node_budget_problem(cost: StepCost, publish_rate: float) -> str:
    """Why ``cost`` cannot keep real time in the node ('' when it can)."""
    per_s = cost.substeps_per_second
    if per_s > NODE_SUBSTEPS_PER_SECOND:
        return (f"needs {per_s:.3g} RK4 sub-steps per simulated second (sub-step "
                f"{cost.substep:.3g} s, set by "
                + ("integration.max_step" if cost.limited_by == "max_step" else
                   f"the slow flow's stiffness {cost.rho:.3g} 1/s")
                + f"); the node keeps real time only up to {NODE_SUBSTEPS_PER_SECOND:.0e} /s")
    per_tick = cost.substeps_per_tick(publish_rate)
    if per_tick > MAX_SUBSTEPS_PER_TICK:
        return (f"needs {per_tick:.3g} RK4 sub-steps per tick at publish_rate "
                f"{publish_rate:g} Hz; one tick may take at most {MAX_SUBSTEPS_PER_TICK} "
                f"(raise publish_rate)")
    return ""
