"""Benchmark of ``mrig-sim sweep``: runs per second against workers (1, 2) and chunk size, and
the scheduler overhead at the default chunk size.  Run it in the loopback-only namespace:

    tools/netns_run.sh .venv/bin/python bench/sweep_scaling.py [--quick]

Three workloads: ``stepped`` (the issue's protocol, constant 1 rad/s for 2 s simulated, and
the metrics split, lock-in, drift and scale factor: the run and its mirror image stepped in
the chunk's compiled call), ``full`` (the same plus a 1 s static ARW segment, which runs
through the Python GyroCore per run) and ``analytic`` (split and lock-in only: no time
stepping, where the per-task cost of the scheduler shows).  For each: the per-run cost in
this process without Dask (for ``stepped`` also on the per-run reference path, and the share
of the compiled call with its RK4 sub-step cost), then a LocalCluster (127.0.0.1, single-threaded worker processes) per worker count,
``run_sweep`` per chunk size, and

    overhead = 1 - (sum of the runner's own time over the chunks) / (workers x wall)

i.e. the share of worker time not spent inside runs (scheduling, transfers, the chunk
files, idle tails).  Dask's task stream splits it: ``gaps`` = worker idle time between two
consecutive tasks on the same worker (the scheduler's round trip: result to the client, next
task to the worker) and ``tail`` = workers idle at the start and the end because the chunks do
not divide evenly.  Prints numbers and ratios only; no pass/fail.

Balance-on per-run cost (``protocol.balance: true``, in-process): as-fabricated disks
(density and gap harmonics, log-normal 1e-5 .. 1e-4, random angles), the ``full`` metrics
without the ARW segment, with and without balancing; the balance alone (the sweep's
drift-only Newton, :func:`mrig_sim.sweep.balancing.balance_run`) and the whole
``mrig-sim balance`` answer (:func:`mrig_sim.dynamics.balance.balance`, which also solves the
split-null trims) on the same disks.  ``--balance-only`` prints just that part.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numba
from distributed import Client, LocalCluster, get_task_stream

from mrig_sim.sweep.engine import run_sweep
from mrig_sim.sweep.runner import run_chunk, run_chunk_per_run
from mrig_sim.sweep.spec import DEFAULT_CHUNK_SIZE, parse_spec

BASE = {
    "seed": 1,
    "parameters": {"noise.angle_random_walk": 2.9e-6},
    "vary": {"defects.density_amplitude": {"dist": "lognormal", "mean": -21.0, "sigma": 1.0},
             "defects.density_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307},
             "resonator.quality_factor": {"dist": "normal", "mean": 68230, "std": 3000}},
    "protocol": {"rate_profile": "constant:1", "duration": 2.0, "static_duration": 1.0,
                 "output_rate": 200},
}
WORKLOADS = {
    "stepped": {"metrics": ["split_hz", "lock_in_rate_rad_s", "drift_deg_h",
                            "scale_factor_error_ppm", "status"]},
    "full": {"metrics": ["split_hz", "lock_in_rate_rad_s", "drift_deg_h",
                         "scale_factor_error_ppm", "arw_deg_rt_h", "status"]},
    "analytic": {"metrics": ["split_hz", "lock_in_rate_rad_s", "status"]},
}
#: the issue's target with the compiled ensemble kernel
TARGET_RUNS_PER_S_PER_WORKER = 100.0


def split_idle(records: list[dict], workers: int) -> tuple[float, float]:
    """(gaps, tail) as fractions of workers x span, from Dask task-stream records."""
    per_worker: dict[str, list[tuple[float, float]]] = {}
    for rec in records:
        for ss in rec.get("startstops", ()):
            if ss.get("action") == "compute":
                per_worker.setdefault(rec["worker"], []).append((ss["start"], ss["stop"]))
    if not per_worker:
        return float("nan"), float("nan")
    start = min(a for iv in per_worker.values() for a, _ in iv)
    stop = max(b for iv in per_worker.values() for _, b in iv)
    span = workers * (stop - start)
    gaps = tail = 0.0
    for iv in per_worker.values():
        iv.sort()
        gaps += sum(max(0.0, b[0] - a[1]) for a, b in zip(iv[:-1], iv[1:], strict=True))
        tail += (iv[0][0] - start) + (stop - iv[-1][1])
    tail += (workers - len(per_worker)) * (stop - start)       # a worker that got no task
    return gaps / span, tail / span


#: as-fabricated disks of the README's balanced yield study (docs/sweep/yield_balance_*.yaml)
AS_FABRICATED = {
    "seed": 3, "parameters": {"noise.angle_random_walk": 2.9e-6},
    "vary": {f"defects.{kind}_{what}": dist for kind in ("density", "stiffness", "gap")
             for what, dist in (("amplitude", {"dist": "lognormal", "mean": -10.36,
                                               "sigma": 0.59}),
                                ("angle", {"dist": "uniform", "low": 0.0, "high": 6.283185307}))},
    "protocol": {"rate_profile": "constant:1", "duration": 2.0},
    "metrics": ["split_hz", "lock_in_rate_rad_s", "drift_deg_h", "scale_factor_error_ppm",
                "status"],
}


def balance_cost(runs: int) -> None:
    """Per-run cost [ms] with and without protocol.balance, and of the balance alone."""
    from mrig_sim.dynamics.balance import balance  # noqa: PLC0415
    from mrig_sim.params import ParameterSet  # noqa: PLC0415
    from mrig_sim.resonator.parameters import ResonatorConfig  # noqa: PLC0415
    from mrig_sim.sweep.balancing import balance_run  # noqa: PLC0415
    from mrig_sim.sweep.runner import _basis_for  # noqa: PLC0415
    from mrig_sim.sweep.sampling import sample_run  # noqa: PLC0415

    cost = {}
    for name, bal, mode in (("unbalanced", False, "open_loop"), ("balanced", True, "open_loop"),
                            ("balanced whole_angle", True, "whole_angle")):
        tree = {**AS_FABRICATED, "runs": runs,
                "protocol": {**AS_FABRICATED["protocol"], "balance": bal,
                             "control_mode": mode}}
        spec = parse_spec(tree)
        run_chunk(spec, 0, 1)                      # imports, numba, Ritz reduction cache
        t0 = time.perf_counter()
        run_chunk(spec, 0, runs)
        cost[name] = (time.perf_counter() - t0) / runs
        if mode == "open_loop":
            t0 = time.perf_counter()
            run_chunk_per_run(spec, 0, runs // 2)
            cost[f"{name} per-run path"] = (time.perf_counter() - t0) / (runs // 2)
    spec = parse_spec({**AS_FABRICATED, "runs": runs})
    params = [ParameterSet({**spec.base, **sample_run(spec.seed, i, spec.vary)[0]})
              for i in range(runs)]
    basis = _basis_for(params[0])
    t0 = time.perf_counter()
    for p in params:
        balance_run(p, basis, (0.0, 0.0, 0.0, 0.0))
    cost["balance alone"] = (time.perf_counter() - t0) / runs
    t0 = time.perf_counter()
    for p in params:
        balance(basis, ResonatorConfig.from_parameters(p))
    cost["mrig-sim balance"] = (time.perf_counter() - t0) / runs
    print(f"balance-on per-run cost, {runs} as-fabricated disks in-process (load average "
          f"{os.getloadavg()[0]:.1f}):")
    for name, c in cost.items():
        print(f"  {name:31s}: {c * 1e3:7.1f} ms per run")
    print(f"  balancing adds {(cost['balanced'] - cost['unbalanced']) * 1e3:.0f} ms = "
          f"{cost['balanced'] / cost['unbalanced']:.2f}x the unbalanced run; the balance is "
          f"{100 * cost['balance alone'] / cost['balanced']:.0f} % of a balanced run; the "
          f"sweep's drift-only Newton takes {cost['balance alone'] / cost['mrig-sim balance']:.2f}x "
          f"the time of mrig-sim balance's two Newtons")


def kernel_share(spec) -> None:
    """The compiled call's share of a ``stepped`` run: 8 runs, + and mirrored profile."""
    from mrig_sim.dynamics.model import GyroModel  # noqa: PLC0415
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415
    from mrig_sim.sweep.ensemble import step_chunk  # noqa: PLC0415
    from mrig_sim.sweep.metrics import mirrored  # noqa: PLC0415
    from mrig_sim.sweep.runner import prepare  # noqa: PLC0415

    preps = [prepare(spec, i) for i in range(8)]
    models = [GyroModel.from_parameters(p.params, basis=p.basis) for p in preps]
    profile = parse_profile(spec.protocol.rate_profile, spec.protocol.duration)
    t0 = time.perf_counter()
    substeps = 0
    for prof in (profile, mirrored(profile)):
        cs = step_chunk([p.params for p in preps], models, prof, spec.protocol.duration,
                        spec.protocol.output_rate)
        substeps += int(cs.substeps.sum())
    wall = time.perf_counter() - t0
    threads = numba.get_num_threads()
    print(f"  stepped : compiled calls {wall / 8 * 1e3:.1f} ms per run (+ and mirrored, "
          f"{substeps / 16:.0f} RK4 sub-steps per 2 s run, {wall * threads / substeps * 1e6:.2f} "
          f"us per sub-step x {threads} numba threads)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer runs (noisier)")
    ap.add_argument("--balance-only", action="store_true",
                    help="only the balance-on per-run cost (no cluster)")
    args = ap.parse_args()
    balance_cost(8 if args.quick else 24)
    if args.balance_only:
        return
    runs = {"stepped": 32 if args.quick else 96, "full": 16 if args.quick else 48,
            "analytic": 128 if args.quick else 384}
    chunks = (1, DEFAULT_CHUNK_SIZE, 32)
    print(f"sweep_scaling: chunk sizes {chunks} (default {DEFAULT_CHUNK_SIZE}), workers 1, 2; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    per_run = {}
    for name, extra in WORKLOADS.items():
        spec = parse_spec({**BASE, **extra, "runs": 8})
        run_chunk(spec, 0, 1)                      # imports, Ritz reduction cache
        t0 = time.perf_counter()
        run_chunk(spec, 0, 8)
        per_run[name] = (time.perf_counter() - t0) / 8
        print(f"  {name:8s}: {per_run[name] * 1e3:8.1f} ms per run in-process, no Dask "
              f"({1 / per_run[name]:.1f} runs/s/core)")
        if name == "stepped":
            t0 = time.perf_counter()
            run_chunk_per_run(spec, 0, 4)
            ref = (time.perf_counter() - t0) / 4
            print(f"  {name:8s}: {ref * 1e3:8.1f} ms per run on the per-run path (simulate per "
                  f"run): the chunk runner is {ref / per_run[name]:.1f}x faster")
            kernel_share(spec)
    gap = TARGET_RUNS_PER_S_PER_WORKER * per_run["stepped"]
    print(f"  target >= {TARGET_RUNS_PER_S_PER_WORKER:g} runs of 2 s per wall-second per worker "
          f"needs <= {1e3 / TARGET_RUNS_PER_S_PER_WORKER:g} ms per run: the chunk runner is "
          f"{gap:.1f}x slower ({TARGET_RUNS_PER_S_PER_WORKER * per_run['full']:.1f}x with ARW)")
    rows = []
    for workers in (1, 2):
        t0 = time.perf_counter()
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address=None) as lc, Client(lc) as client:
            startup = time.perf_counter() - t0
            print(f"LocalCluster with {workers} worker(s): up in {startup:.2f} s")
            for name, extra in WORKLOADS.items():
                spec = parse_spec({**BASE, **extra, "runs": runs[name]})
                for k in chunks:
                    with tempfile.TemporaryDirectory() as tmp, get_task_stream(client) as ts:
                        r = run_sweep(spec, Path(tmp) / "out", scheduler=lc.scheduler_address,
                                      chunk_size=k, quiet=True)
                    gaps, tail = split_idle(ts.data, workers)
                    rate = r.runs_run / r.wall_s
                    per_task = (r.workers * r.wall_s - r.compute_s) / r.chunks_run
                    rows.append((name, workers, k, rate, r.overhead_fraction, gaps, tail))
                    print(f"  {name:8s} chunk {k:3d}: {r.runs_run:4d} runs in {r.wall_s:6.2f} s "
                          f"= {rate:7.2f} runs/s ({rate / workers:6.2f} per worker), overhead "
                          f"{100 * r.overhead_fraction:5.1f} % (gaps {100 * gaps:4.1f} %, "
                          f"tail {100 * tail:4.1f} %), {per_task * 1e3:6.1f} ms of worker "
                          f"time per task outside runs")
    print("ratios:")
    for name in WORKLOADS:
        for k in chunks:
            one = next(r for r in rows if r[:3] == (name, 1, k))
            two = next(r for r in rows if r[:3] == (name, 2, k))
            print(f"  {name:8s} chunk {k:3d}: 2 workers / 1 worker = {two[3] / one[3]:.2f}x")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    default = [r for r in rows if r[2] == DEFAULT_CHUNK_SIZE]
    for name, workers, k, rate, overhead, gaps, tail in default:
        print(f"  default chunk {k}, {name}, {workers} worker(s): overhead {100 * overhead:.1f} % "
              f"of which scheduler gaps {100 * gaps:.1f} %, tail {100 * tail:.1f} % "
              f"(aim < 10 %)")


if __name__ == "__main__":
    main()
