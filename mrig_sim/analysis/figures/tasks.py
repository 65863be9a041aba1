"""The figures' worker tasks (continuation chains, lock-in bisection, FRF branches), run in a
process pool; each returns its result and its wall time [s].
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor

from mrig_sim.dynamics.frequency_response import frf_branches
from mrig_sim.dynamics.limit_cycle import measure_precession
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet


def run_chain(payload: dict) -> list[dict]:
    """One continuation sweep: points run in order, each from the previous final state."""
    params = ParameterSet(payload["params"])
    basis = payload.get("basis")
    opts = payload["settings"]
    state = None
    results = []
    for updates, rate in payload["points"]:
        model = GyroModel.from_parameters(params.updated(updates), basis=basis)
        basis = model.basis
        res = measure_precession(model, rate, state, **opts(first=state is None))
        res["updates"] = dict(updates)
        results.append(res)
        state = res["final_state"] if res["status"] == "ok" else None
    return results


def run_lockin(payload: dict) -> dict:
    """Bisection of the lock-in threshold |Omega| of the defective disk (rate 0 below it)."""
    model = GyroModel.from_parameters(ParameterSet(payload["params"]), basis=payload["basis"])
    opts = dict(payload["settings"](first=True))
    opts["half_turns"] = 1

    def rotating(omega: float) -> bool:
        return measure_precession(model, omega, **opts)["half_turns"] >= 1

    lo, hi = 0.0, float(payload["omega_max"])
    if not rotating(hi):
        return {"lower_rad_s": hi, "upper_rad_s": math.inf, "window_s": opts["max_window"]}
    for _ in range(payload["iterations"]):
        mid = 0.5 * (lo + hi)
        if rotating(mid):
            hi = mid
        else:
            lo = mid
    return {"lower_rad_s": lo, "upper_rad_s": hi, "window_s": opts["max_window"]}


def run_task(task: tuple[str, dict]) -> tuple[object, float]:
    """Run one task; returns (result, CPU-side wall time [s])."""
    t0 = time.perf_counter()
    kind, payload = task
    if kind == "chain":
        result = run_chain(payload)
    elif kind == "lockin":
        result = run_lockin(payload)
    elif kind == "frf":
        result = frf_branches(payload["coeffs"], payload["dc"], payload["ac"],
                              payload["coarse"], payload["fine"])
    else:
        raise ValueError(f"unknown task kind {kind!r}")
    return result, time.perf_counter() - t0



#: rough relative cost of a task kind, to start the long ones first
TASK_COST = {"lockin": 3.0, "chain": 1.0, "frf": 0.5}


def run_all(tasks: dict, jobs: int) -> tuple[dict, dict]:
    """Run every task (in ``jobs`` worker processes); returns (results, seconds per task)."""
    if not tasks:
        return {}, {}
    keys = sorted(tasks, key=lambda k: -TASK_COST[tasks[k][0]] * max(
        1, len(tasks[k][1].get("points", ()))))
    if jobs <= 1 or len(keys) == 1:
        done = {k: run_task(tasks[k]) for k in keys}
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(keys))) as pool:
            futures = {k: pool.submit(run_task, tasks[k]) for k in keys}
            done = {k: f.result() for k, f in futures.items()}
    return {k: v[0] for k, v in done.items()}, {k: v[1] for k, v in done.items()}
