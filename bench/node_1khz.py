"""Benchmark: the mrig_gyro node at publish_rate 1000 Hz, seen from another process.

    tools/netns_run.sh .venv/bin/python bench/node_1khz.py [--rate 1000] [--seconds 10]

Starts the node (``python -m mrig_sim.node``) in a subprocess, subscribes to ``imu`` (reliable)
and ``/diagnostics`` from this process for ``--seconds``, and prints:

* CPU of the node process in % of one core (utime + stime from /proc/<pid>/stat over the window);
* Imu intervals (mean / std / max), from the header stamps (the node's timer) and from the
  receive times here (end to end);
* loss: received vs expected (rate x window), and on the node's stamp grid (the wall-clock
  tick stamps every step on a grid of 1/rate, mrig_sim/node/ticker.py): of the grid points
  between the first and the last stamp received in the window, how many were received, how
  many the node skipped (``ticks skipped`` in /diagnostics, before and after the window), and
  the rest, lost in DDS;
* the model alone (``GyroCore.advance`` + ``sample`` of the same parameters, in this process,
  process CPU time per step x rate), so that node CPU - model = the node's own cost;
* ratios against the targets (20 % of a core, zero loss, 1/rate interval). No pass/fail.

:func:`measure` returns the same numbers (``bench/bench_speed.py`` uses it).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mrig_sim.node.harness import (  # noqa: E402
    NodeProcess,
    Probe,
    cpu_seconds,
    require_netns,
    stamp_seconds,
    write_params_file,
)

CPU_TARGET = 20.0   # % of one core (issue 11: < 20 % with only the Imu subscribed)


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def model_cpu_pct(values: dict, rate: float, steps: int = 3000) -> float:
    """CPU [% of a core] of the model alone at ``rate`` steps/s: ``steps`` steps of GyroCore
    (the node's profile input, one output interval each) timed with process_time."""
    from mrig_sim.node.inputs import ProfileRateInput  # noqa: PLC0415
    from mrig_sim.params import ParameterSet  # noqa: PLC0415
    from mrig_sim.sensor.core import GyroCore  # noqa: PLC0415
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415

    params = ParameterSet({k: v for k, v in values.items() if not k.startswith("recording")})
    core = GyroCore(params)
    source = ProfileRateInput(parse_profile(str(params["rate_input.profile"]), duration=None),
                              0.0)
    dt = 1.0 / rate

    def run(n: int, t: float) -> float:
        for _ in range(n):
            for t0, t1, r0, r1 in source.segments(t, t + dt):
                core.advance(t1 - t0, r0, r1)
            core.sample()
            t += dt
        return t

    t = run(200, 0.0)                       # warm (caches, a compiled kernel's first call)
    c0 = time.process_time()
    run(steps, t)
    return 100.0 * (time.process_time() - c0) / steps * rate


def measure(rate: float = 1000.0, seconds: float = 10.0, warmup: float = 2.0,
            record: bool = False, executor: str = "events", state: bool = False,
            tick: str = "thread") -> dict:
    """Run the node and measure it (see the module docstring); returns the numbers."""
    require_netns()
    with tempfile.TemporaryDirectory(prefix="mrig_bench_") as tmp:
        values = {"publish_rate": rate, "rate_input.source": "profile",
                  "rate_input.profile": "sine:0.5,0.2", "recording.enabled": record,
                  "recording.path": str(Path(tmp) / "bag")}
        params = write_params_file(Path(tmp) / "params.yaml", values)
        topics = ["imu", "diagnostics"]
        if state:
            topics += ["orbit", "pattern", "rate", "amplitudes"]
        probe = Probe(topics=topics, depth=20000)
        proc = NodeProcess(params, cwd=tmp, env={"MRIG_GYRO_EXECUTOR": executor,
                                                 "MRIG_GYRO_TICK": tick})
        try:
            if not probe.wait_until(lambda: len(probe.messages["imu"]) > 0, 30.0):
                print(proc.output(), file=sys.stderr)
                raise RuntimeError("bench: the node did not publish")
            time.sleep(warmup)
            n0, d0 = len(probe.messages["imu"]), len(probe.messages["diagnostics"])
            c0, w0 = cpu_seconds(proc.pid), time.monotonic()
            time.sleep(seconds)
            c1, w1 = cpu_seconds(proc.pid), time.monotonic()
            n1 = len(probe.messages["imu"])
            d1 = len(probe.messages["diagnostics"])
            probe.wait_until(lambda: len(probe.messages["diagnostics"]) > d1, 2.5)
            time.sleep(0.2)
            imus = probe.messages["imu"][n0:n1]
            diags = [m for _, m in probe.messages["diagnostics"][max(0, d0 - 1):]]
            all_imu = [m for _, m in probe.messages["imu"]]
        finally:
            proc.stop()
            probe.close()

    window = w1 - w0
    cpu_pct = 100.0 * (c1 - c0) / window
    recv = np.array([t for t, _ in imus])
    stamps = np.array([stamp_seconds(m) for _, m in imus])
    expected = window * rate
    # node-reported count between two diagnostics inside the run
    reported = seen = None
    counts, skips = [], []
    dropped = 0
    for d in diags:
        kv = {k.key: k.value for k in d.status[0].values}
        if "imu published" in kv:
            counts.append((_stamp_ns(d), int(kv["imu published"])))
        if "ticks skipped (late > catch-up limit)" in kv:
            skips.append(int(kv["ticks skipped (late > catch-up limit)"]))
        dropped = int(kv.get("recording dropped", dropped))
    if len(counts) >= 2:
        (s_a, n_a), (s_b, n_b) = counts[0], counts[-1]
        reported = n_b - n_a
        seen = sum(1 for m in all_imu if s_a < _stamp_ns(m) <= s_b)
    # the stamp grid of the window (None: no grid, e.g. an older node)
    grid = None
    window_stamps = np.unique([_stamp_ns(m) for _, m in imus])
    period_ns = int(round(1e9 / rate))
    if len(window_stamps) >= 2 and np.all(np.diff(window_stamps) % period_ns == 0):
        points = int((window_stamps[-1] - window_stamps[0]) // period_ns) + 1
        skipped = skips[-1] - skips[0] if len(skips) >= 2 else None
        grid = {"points": points, "received": len(window_stamps), "skipped": skipped,
                "lost": None if skipped is None else max(0, points - len(window_stamps)
                                                         - skipped)}
    return {"rate": rate, "window": window, "cpu_pct": cpu_pct, "d_stamp": np.diff(stamps),
            "d_recv": np.diff(recv), "expected": expected, "received": len(imus),
            "reported": reported, "seen": seen, "topics": topics, "record": record,
            "executor": executor, "recording_dropped": dropped, "grid": grid,
            "model_pct": model_cpu_pct(values, rate)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1000.0, help="publish_rate [Hz]")
    ap.add_argument("--seconds", type=float, default=10.0, help="measurement window [s]")
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds before measuring")
    ap.add_argument("--record", action="store_true", help="also record a bag (recording.*)")
    ap.add_argument("--executor", choices=("events", "single"), default="events",
                    help="the node's executor (mrig_gyro_node --executor)")
    ap.add_argument("--tick", choices=("thread", "timer"), default="thread",
                    help="the node's wall-clock driver (MRIG_GYRO_TICK): the deadline thread "
                         "or the rclpy timer")
    ap.add_argument("--state", action="store_true",
                    help="also subscribe to the four resonator/* topics")
    args = ap.parse_args(argv)
    require_netns()
    try:
        r = measure(args.rate, args.seconds, args.warmup, args.record, args.executor,
                    args.state, args.tick)
    except RuntimeError as exc:
        print(exc, file=sys.stderr)
        return 1
    window, cpu_pct, topics = r["window"], r["cpu_pct"], r["topics"]
    d_stamp, d_recv, expected = r["d_stamp"], r["d_recv"], r["expected"]
    received, reported, seen = r["received"], r["reported"], r["seen"]
    period = 1.0 / args.rate
    print(f"mrig_gyro at publish_rate {args.rate:g} Hz, window {window:.2f} s, "
          f"{args.executor} executor, {args.tick} tick, subscribed: {', '.join(topics)}"
          f"{', recording' if args.record else ''} "
          f"({os.cpu_count()} CPUs; load {os.getloadavg()[0]:.2f})")
    print(f"  node CPU            {cpu_pct:6.1f} % of one core   "
          f"(ratio to {CPU_TARGET:g} % target: {cpu_pct / CPU_TARGET:.2f})")
    print(f"  model alone         {r['model_pct']:6.1f} % of one core   (GyroCore advance + "
          f"sample in this process; the node's own cost: {cpu_pct - r['model_pct']:.1f} %)")
    for label, d in (("stamp intervals", d_stamp), ("receive intervals", d_recv)):
        print(f"  {label:18s}  mean {d.mean() * 1e3:7.3f} ms  std {d.std() * 1e3:6.3f} ms  "
              f"max {d.max() * 1e3:7.3f} ms  (max / period {d.max() / period:.2f}; "
              f"> 3 periods: {int(np.sum(d > 3 * period))})")
    print(f"  received            {received} of {expected:.0f} expected "
          f"(ratio {received / expected:.4f})")
    grid = r["grid"]
    if grid is not None:
        skipped = "?" if grid["skipped"] is None else grid["skipped"]
        lost = "?" if grid["lost"] is None else grid["lost"]
        print(f"  stamp grid          {grid['points']} points in the window: {grid['received']} "
              f"received, <= {skipped} skipped by the node (late > catch-up limit), "
              f"lost in DDS {lost}")
    elif reported is not None:
        print(f"  vs node's count     {seen} received of {reported} published between two "
              f"diagnostics (ratio {seen / reported:.4f}, lost {reported - seen})")
    else:
        print("  vs node's count     (fewer than two diagnostics received)")
    if args.record:
        print(f"  recording dropped   {r['recording_dropped']} messages")
    return 0


if __name__ == "__main__":
    sys.exit(main())
