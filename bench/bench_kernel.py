"""Benchmark (issue 11 items 1, 5): the compiled slow-flow kernel against the pure-Python
reference, its cost against the physical limit of a core, and ensemble throughput.

    tools/netns_run.sh .venv/bin/python bench/bench_kernel.py [--seconds 20] [--runs 16]

Rows (one run, no pass/fail):

* one 1 ms node step (default disk: exact electrostatics, thermal noise) by the reference
  loop and by the kernel (``SlowFlowStepper.step``, both paths), and the ratio;
* a whole run in one call (:func:`mrig_sim.sensor.batch_kernel.integrate_run`): real-time
  factor, exact and quartic electrostatics;
* cost against the physical limit: flops per right-hand side (counted from the code, sqrt and
  division one flop each) x right-hand sides per second in a tight compiled loop, against the
  core's FP64 peak (scalar: 2 FMA ports x 2 flops x clock; AVX-512: x 8 lanes); the RK4 chain
  is sequential (each stage needs the previous one), so the scalar peak is the relevant one;
  and the run's own limit: the flops one simulated second needs at that peak;
* the whole-angle loops in a whole run (``integrate_run``, exact electrostatics, from the
  set-point amplitude 0.4): real-time factor and the cost ratio to the open loop (per run and
  per sub-step; minimum of 3 alternating repeats);
* ensemble (:func:`mrig_sim.sensor.batch_kernel.run_ensemble`): runs of ``--seconds`` at
  1 kHz output per wall second, on 1 and on all threads (numba prange).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numba
import numpy as np

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.terms import flow_rhs
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.batch_kernel import integrate_run, run_ensemble
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.profiles import parse_profile

PROFILE = "sine:1,0.05,0.1"
#: flops of the RK4 stage arithmetic per sub-step besides the 4 right-hand sides
RK4_FLOPS = 44


def rhs_flops(coef: np.ndarray) -> int:
    """Flops of one right-hand side for the packed vector (counted from terms.py and
    exact_electrostatics.py; sqrt and division one flop each)."""
    body = coef[1:]
    if coef[0] == 0.0:      # quartic: zero coefficients skipped
        lin = np.count_nonzero(body[:16])
        cor = np.count_nonzero(body[16:32])
        cub = np.count_nonzero(body[32:112])
        monos = np.count_nonzero(np.any(body[32:112].reshape(4, 20) != 0.0, axis=0))
        return 2 * lin + 2 * cor + 4 + 2 * cub + 2 * monos
    npsi = int(body[122])
    gap = body[120] != 0.0 or body[121] != 0.0
    per_psi = 40 + (22 if gap else 0)          # c, s; sqrt, 1/R^3; -E2 q; M^-1; the mean
    return 3 * 16 + 40 + 2 * 80 + npsi * per_psi + 4


@numba.njit(cache=True)
def _rhs_loop(coef, n):
    acc = 0.0
    for i in range(n):
        d = flow_rhs(0.4 + 1e-12 * i, 0.01, 0.02, -0.01, 0.1, coef)
        acc += d[0] + d[1] + d[2] + d[3]
    return acc


def node_step(use_kernel: bool, steps: int = 1000) -> float:
    core = GyroCore(ParameterSet({"seed": 1}))
    st = core._stepper                                       # noqa: SLF001
    if not use_kernel:
        st._want_kernel = False                              # noqa: SLF001
        st._select_path()                                    # noqa: SLF001
    for _ in range(200):
        core.advance(1e-3, 0.5)
    start = time.perf_counter()
    for _ in range(steps):
        core.advance(1e-3, 0.5)
    return (time.perf_counter() - start) / steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--runs", type=int, default=16, help="ensemble size")
    args = ap.parse_args(argv)
    d = args.seconds
    profile = parse_profile(PROFILE)
    rows = []
    ref, ker = node_step(False), node_step(True)
    rows.append(("1 ms node step, reference (Python loop)", f"{ref * 1e6:8.1f} us", ""))
    rows.append(("1 ms node step, kernel", f"{ker * 1e6:8.1f} us",
                 f"{ref / ker:.1f}x faster"))
    clock = 2.6e9
    try:
        with open("/proc/cpuinfo") as f:
            mhz = [float(line.split(":")[1]) for line in f if line.startswith("cpu MHz")]
        clock = mhz[0] * 1e6 if mhz else clock
    except OSError:
        pass
    scalar_peak = 2 * 2 * clock
    simd_peak = scalar_peak * 8
    for model in ("exact", "quartic"):
        params = ParameterSet({"electrostatics.model": model})
        gyro = GyroModel.from_parameters(params)
        integrate_run(params, profile, 0.01, 1000.0, model=gyro)
        start = time.perf_counter()
        run = integrate_run(params, profile, d, 1000.0, model=gyro)
        wall = time.perf_counter() - start
        coef = gyro.flow.packed()
        _rhs_loop(coef, 10)
        n = 200_000
        t0 = time.perf_counter()
        _rhs_loop(coef, n)
        per_rhs = (time.perf_counter() - t0) / n
        flops = rhs_flops(coef)
        subs_per_s = run.substeps / d
        need = subs_per_s * (4 * flops + RK4_FLOPS)          # flops per simulated second
        rows.append((f"{model}: whole run in one call", f"{d / wall:8.1f}x real time",
                     f"{subs_per_s:,.0f} sub-steps per simulated s"))
        rows.append((f"{model}: one RHS", f"{per_rhs * 1e9:8.0f} ns, {flops} flops",
                     f"{flops / per_rhs / 1e9:.2f} GFlop/s = {flops / per_rhs / scalar_peak:.1%}"
                     f" of the scalar peak {scalar_peak / 1e9:.1f}, "
                     f"{flops / per_rhs / simd_peak:.1%} of the AVX-512 peak "
                     f"{simd_peak / 1e9:.0f} GFlop/s"))
        rows.append((f"{model}: physical limit of the run",
                     f"{scalar_peak / need:8.0f}x real time at the scalar peak",
                     f"(achieved {d / wall:.0f}x: {d / wall / (scalar_peak / need):.1%}; "
                     f"{simd_peak / need:.0f}x at the AVX-512 peak)"))
    # the whole-angle loops in the kernel (issue 9: < 30 % added), both modes from the
    # set-point amplitude, alternating repeats, the minimum wall of each
    walls: dict[str, tuple[float, int]] = {}
    for mode in ("open_loop", "whole_angle") * 3:
        params = ParameterSet({"control.mode": mode, "initial.amplitude": 0.4})
        gyro = GyroModel.from_parameters(params)
        integrate_run(params, profile, 0.01, 1000.0, model=gyro)
        start = time.perf_counter()
        run = integrate_run(params, profile, d, 1000.0, model=gyro)
        wall = time.perf_counter() - start
        if mode not in walls or wall < walls[mode][0]:
            walls[mode] = (wall, run.substeps)
    (w0, s0), (w1, s1) = walls["open_loop"], walls["whole_angle"]
    rows.append(("exact: whole run in one call, whole_angle", f"{d / w1:8.1f}x real time",
                 f"open_loop {d / w0:.1f}x; cost ratio per run {w1 / w0:.3f}, per sub-step "
                 f"{(w1 / s1) / (w0 / s0):.3f} ({s1} / {s0} sub-steps)"))
    sets = [{"seed": s, "excitation.ac_voltage": 3.9 + 0.02 * s} for s in range(args.runs)]
    gyros = [GyroModel.from_parameters(ParameterSet(p)) for p in sets]
    run_ensemble(sets[:1], profile, 0.01, 1000.0, models=gyros[:1])
    for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
        numba.set_num_threads(threads)
        start = time.perf_counter()
        ens = run_ensemble(sets, profile, d, 1000.0, models=gyros)
        wall = time.perf_counter() - start
        rows.append((f"ensemble of {args.runs} x {d:g} s, {threads} thread(s)",
                     f"{args.runs / wall:8.2f} runs/s",
                     f"{args.runs * d / wall:.0f} simulated s per wall s; "
                     f"kernel call {ens.wall_s:.2f} s of {wall:.2f} s"))
    print(f"kernel, {d:g} s simulated at 1 kHz, profile {PROFILE} ({os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.2f}, clock {clock / 1e9:.2f} GHz)")
    width = max(len(r[0]) for r in rows)
    for name, value, note in rows:
        print(f"  {name:{width}s}  {value}   {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
