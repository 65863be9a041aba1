"""Benchmark (issue 11): simulate with and without a bag, x-io's imusim as a peer, the node at
1 kHz; one table of numbers and ratios measured in one run. No pass/fail.

    tools/netns_run.sh .venv/bin/python bench/bench_speed.py [--duration 60] [--node-seconds 8]

Profile: the body rate ``sine:1,0.05,0.1`` rad/s, 1 kHz output, angle random walk 2.9e-6
rad/s^0.5 (seed 1), the default disk. The issue's runs are 3600 s; ``--duration`` (default
60 s simulated) scales them: each row is a real-time factor (simulated s / wall s), which does
not depend on the duration once the start-up (model build, imports) is small against it.

Rows (each names its path):

* ``simulate --json / --csv``: :func:`mrig_sim.sensor.run.simulate` (open loop: the compiled
  whole run in blocks, :class:`mrig_sim.sensor.batch_readout.BatchSamples`) plus writing its
  output columns as ``.npz``; with the split of its wall time (kernel, readout, segments and
  sums, the rest: model build, summary, npz);
* ``simulate --out``: :func:`mrig_sim.recording.batch.write_batch_bag` (Imu 1 kHz,
  resonator/* at 100 Hz, angular_rate 1 kHz, diagnostics 1 Hz) with its split (the whole run
  as above; rows -> CDR -> MCAP);
* ``per-sample path``: the same ``simulate`` stepping GyroCore per sample (the node's path,
  ``MRIG_SIM_BATCH=per-sample``; the numbers are bit-identical), over a tenth of the duration;
* ``kernel, whole run in one call``: :func:`mrig_sim.sensor.batch_kernel.integrate_run`, the
  slow states only; and its cost against the core's FP64 peak (flops per right-hand side x
  right-hand sides per second, :func:`bench_kernel.rhs_flops`): the scalar kernel's ceiling;
* ``output path alone``: the same messages (numpy rows -> CDR blocks -> rosbags' MCAP
  storage) for precomputed values, without the model;
* ``imusim`` (peer): ``bench/peer_imusim.py`` in ``bench/.venv-peer`` (``make bench-peer``);
* node at 1 kHz (``bench/node_1khz.py``): only the Imu subscribed, then also recording.

Targets from the issue are printed beside each row as ratios (measured / target).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from mrig_sim.params import ParameterSet  # noqa: E402
from mrig_sim.recording.batch import write_batch_bag  # noqa: E402
from mrig_sim.sensor.profiles import parse_profile  # noqa: E402
from mrig_sim.sensor.run import BATCH_ENV, simulate  # noqa: E402

PROFILE = "sine:1,0.05,0.1"
PEER_PYTHON = ROOT / "bench" / ".venv-peer" / "bin" / "python"
PARAMS = {"noise.angle_random_walk": 2.9e-6, "seed": 1, "publish_rate": 1000.0,
          "resonator_topics_rate": 100.0}


def _no_bag(duration: float, tmp: Path) -> float:
    start = time.perf_counter()
    res = simulate(ParameterSet(PARAMS), parse_profile(PROFILE), duration, 1000.0)
    np.savez(tmp / "run.npz", **dict(zip(res.CSV_COLUMNS, res.csv_rows().T, strict=True)))
    return time.perf_counter() - start


def _csv(duration: float, tmp: Path) -> float:
    """``simulate --csv``'s text output of the same run (np.savetxt, %.17g), timed alone."""
    res = simulate(ParameterSet(PARAMS), parse_profile(PROFILE), duration, 1000.0)
    start = time.perf_counter()
    np.savetxt(tmp / "run.csv", res.csv_rows(), delimiter=",", fmt="%.17g")
    return time.perf_counter() - start


def _per_sample(duration: float) -> float:
    os.environ[BATCH_ENV] = "per-sample"
    try:
        start = time.perf_counter()
        simulate(ParameterSet(PARAMS), parse_profile(PROFILE), duration, 1000.0)
        return time.perf_counter() - start
    finally:
        del os.environ[BATCH_ENV]


def _kernel_run(duration: float):
    from mrig_sim.sensor.batch_kernel import integrate_run  # noqa: PLC0415

    start = time.perf_counter()
    run = integrate_run(ParameterSet(PARAMS), parse_profile(PROFILE), duration, 1000.0)
    return time.perf_counter() - start, run


def _bag(duration: float, tmp: Path, name: str = "bag") -> tuple[float, int, int]:
    start = time.perf_counter()
    run = write_batch_bag(tmp / name, ParameterSet(PARAMS), parse_profile(PROFILE), duration,
                          1000.0)
    return time.perf_counter() - start, run.messages, run.bytes


def _output_only(duration: float, tmp: Path) -> tuple[float, int]:
    """The batch bag's per-sample messages for precomputed rows (no model): rows -> CDR
    blocks -> the writer, one block per topic and simulated second, as write_batch_bag."""
    from mrig_sim.node.messages import TOPICS  # noqa: PLC0415
    from mrig_sim.recording import BagWriter, StampedLayout  # noqa: PLC0415

    n = int(duration * 1000) + 1
    rng = np.random.default_rng(0)
    rows = {"imu": rng.normal(size=(1000, 37)), "angular_rate": rng.normal(size=(1000, 3)),
            "orbit": rng.normal(size=(100, 3)), "pattern": rng.normal(size=(100, 3)),
            "rate": rng.normal(size=(100, 3)), "amplitudes": rng.normal(size=(100, 4))}
    types = {k: s.type_name for k, s in TOPICS.items()}
    types["angular_rate"] = "geometry_msgs/msg/Vector3Stamped"
    names = {k: "/" + s.name.lstrip("/") for k, s in TOPICS.items()}
    names["angular_rate"] = "/angular_rate"
    start = time.perf_counter()
    writer = BagWriter(tmp / "out")
    for key in rows:
        writer.add_topic(names[key], types[key])
    layouts = {k: StampedLayout.of(types[k], "imu_link") for k in rows}
    count = 0
    for second in range(0, n, 1000):
        k = np.arange(second, min(n, second + 1000), dtype=np.int64)
        stamps = k * 1_000_000
        for key, values in rows.items():
            sel = stamps if len(values) == 1000 else stamps[k % 10 == 0]
            writer.write_block(names[key], layouts[key].build_block(sel, values[:len(sel)]),
                               sel)
            count += len(sel)
        writer.flush()
    writer.close()
    return time.perf_counter() - start, count


def _peak() -> tuple[float, float]:
    """(scalar, AVX-512) FP64 peak of one core [flop/s] (bench_kernel's rule)."""
    clock = 2.6e9
    try:
        with open("/proc/cpuinfo") as f:
            mhz = [float(line.split(":")[1]) for line in f if line.startswith("cpu MHz")]
        clock = mhz[0] * 1e6 if mhz else clock
    except OSError:
        pass
    return 2 * 2 * clock, 2 * 2 * clock * 8


def _peer(duration: float) -> dict | str:
    if not PEER_PYTHON.exists():
        return "not installed (make bench-peer)"
    proc = subprocess.run([str(PEER_PYTHON), str(ROOT / "bench" / "peer_imusim.py"),
                           "--duration", str(duration), "--amp", "1", "--freq", "0.05",
                           "--offset", "0.1", "--arw", "2.9e-6"],
                          capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        return "failed: " + proc.stderr.strip().splitlines()[-1]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    ap.add_argument("--node-seconds", type=float, default=8.0, help="node window [s]")
    ap.add_argument("--no-node", action="store_true", help="skip the node rows")
    args = ap.parse_args(argv)
    d = args.duration
    rows: list[tuple[str, str, str]] = []
    import mrig_sim.sensor.batch_readout as br  # noqa: PLC0415

    runs: list = []
    init = br.BatchSamples.__init__

    def recording_init(self, *a, **k):       # keep each run's wall split (BatchSamples.wall)
        init(self, *a, **k)
        runs.append(self)

    br.BatchSamples.__init__ = recording_init
    with tempfile.TemporaryDirectory(prefix="mrig_speed_") as tmpdir:
        tmp = Path(tmpdir)
        _no_bag(1.0, tmp)                    # imports and caches, not timed
        _bag(1.0, tmp, "warm")
        runs.clear()
        t_plain = _no_bag(d, tmp)
        split_plain = dict(runs[-1].wall)
        t_bag, n_msgs, n_bytes = _bag(d, tmp)
        split_bag = dict(runs[-1].wall)
        t_csv = _csv(d / 4, tmp)
        d_ps = max(1.0, d / 10)
        t_ps = _per_sample(d_ps)
        _kernel_run(1.0)                     # numba cache load, not timed
        t_kernel, krun = _kernel_run(d)
        t_out, n_out = _output_only(d, tmp)
    br.BatchSamples.__init__ = init
    peer = _peer(d)
    f_plain, f_bag = d / t_plain, d / t_bag

    def split(parts: dict, total: float) -> str:
        return (f"kernel {100 * parts['kernel'] / total:.0f} % (worker thread, overlapped "
                f"with the rest), readout {100 * parts['readout'] / total:.0f} %, segments "
                f"and sums {100 * parts['segments'] / total:.0f} % of the wall")

    rows.append(("simulate --json/--csv (compiled whole run; arrays + npz)",
                 f"{f_plain:8.1f}x real time ({t_plain:.2f} s)",
                 f"target 1000x: ratio {f_plain / 1000:.3f}"))
    rows.append(("  its wall time", split(split_plain, t_plain), ""))
    rows.append(("  + --csv text (np.savetxt %.17g of the same columns, alone)",
                 f"{d / 4 / t_csv:8.1f}x real time", f"no bag with CSV: "
                 f"{1 / (1 / f_plain + t_csv / (d / 4)):.1f}x real time"))
    rows.append(("simulate --out (bag: Imu 1 kHz, resonator/* 100 Hz, angular_rate, diag.)",
                 f"{f_bag:8.1f}x real time ({t_bag:.2f} s; {n_msgs} msgs, "
                 f"{n_bytes / 2**20:.1f} MiB)", f"target 300x: ratio {f_bag / 300:.3f}"))
    rows.append(("  its wall time", split(split_bag, t_bag), ""))
    rows.append((f"simulate, per-sample path (GyroCore per sample, the node's; {d_ps:g} s)",
                 f"{d_ps / t_ps:8.1f}x real time ({t_ps:.2f} s)",
                 f"the compiled whole run is {f_plain / (d_ps / t_ps):.1f}x faster"))
    rows.append(("kernel, whole run in one call (integrate_run, states only)",
                 f"{d / t_kernel:8.1f}x real time ({t_kernel:.2f} s)",
                 f"{100 * t_kernel / t_plain:.0f} % of the no-bag run's wall"))
    from bench_kernel import RK4_FLOPS, rhs_flops  # noqa: PLC0415
    from mrig_sim.dynamics.model import GyroModel  # noqa: PLC0415

    coef = GyroModel.from_parameters(ParameterSet(PARAMS)).flow.packed()
    flops = rhs_flops(coef)
    subs = krun.substeps / d                          # RK4 sub-steps per simulated second
    need = subs * (4 * flops + RK4_FLOPS)             # flops per simulated second
    achieved = need * d / t_kernel
    scalar_peak, simd_peak = _peak()
    rows.append(("  kernel against the core's FP64 peak",
                 f"{flops} flops/RHS x {4 * subs * d / t_kernel / 1e6:.2f} M RHS/s = "
                 f"{achieved / 1e9:.2f} GFlop/s",
                 f"{achieved / scalar_peak:.1%} of the scalar peak "
                 f"{scalar_peak / 1e9:.1f} GFlop/s ({scalar_peak / need:.0f}x real time "
                 f"there), {achieved / simd_peak:.1%} of AVX-512 {simd_peak / 1e9:.0f}"))
    rows.append(("output path alone (rows -> CDR blocks -> rosbags' MCAP storage)",
                 f"{n_out / t_out / 1e3:8.1f} k msgs/s, {t_out / n_out * 1e6:.2f} us/msg "
                 f"({d / t_out:.0f}x real time)",
                 f"{100 * t_out / t_bag:.0f} % of the bag run's wall"))
    if isinstance(peer, dict):
        f_peer = peer["real_time_factor"]
        rows.append((f"imusim {peer['version']} (peer, own venv)", f"{f_peer:8.1f}x real time "
                     f"({peer['wall_s']:.2f} s)", "target: ours >= 10x imusim"))
        rows.append(("  no bag / imusim", f"{f_plain / f_peer:8.2f}", f"ratio to 10: "
                     f"{f_plain / f_peer / 10:.3f}"))
        rows.append(("  bag / imusim", f"{f_bag / f_peer:8.2f}", f"ratio to 10: "
                     f"{f_bag / f_peer / 10:.3f}"))
        rows.append(("  kernel whole run / imusim", f"{d / t_kernel / f_peer:8.2f}",
                     f"ratio to 10: {d / t_kernel / f_peer / 10:.3f}"))
        rows.append(("  per-sample path / imusim", f"{d_ps / t_ps / f_peer:8.2f}", ""))
    else:
        rows.append(("imusim (peer)", peer, ""))
    if not args.no_node:
        from node_1khz import measure  # noqa: PLC0415

        for record, target in ((False, 20.0), (True, 30.0)):
            r = measure(1000.0, args.node_seconds, record=record)
            loss = (f"lost {r['reported'] - r['seen']} of {r['reported']}"
                    if r["reported"] is not None else "loss unknown")
            label = "node 1 kHz, Imu only" + (" + recording" if record else "")
            extra = f", bag dropped {r['recording_dropped']}" if record else ""
            ticks = f"{r['received'] / r['expected']:.3f} of 1 kHz"
            rows.append((label, f"{r['cpu_pct']:8.1f} % of a core ({ticks}, {loss}{extra})",
                         f"target < {target:g} %: ratio {r['cpu_pct'] / target:.2f}"))
    print(f"speed, {d:g} s simulated at 1 kHz, profile {PROFILE} ({os.cpu_count()} CPUs, "
          f"load {os.getloadavg()[0]:.2f})")
    width = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"  {name:{width}s}  {value}   {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
