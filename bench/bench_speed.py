"""Benchmark (issue 11): simulate with and without a bag, x-io's imusim as a peer, the node at
1 kHz; one table of numbers and ratios measured in one run. No pass/fail.

    tools/netns_run.sh .venv/bin/python bench/bench_speed.py [--duration 60] [--node-seconds 8]

Profile: the body rate ``sine:1,0.05,0.1`` rad/s, 1 kHz output, angle random walk 2.9e-6
rad/s^0.5 (seed 1), the default disk. The issue's runs are 3600 s; ``--duration`` (default
60 s simulated) scales them: each row is a real-time factor (simulated s / wall s), which does
not depend on the duration once the start-up (model build, imports) is small against it.

Rows:

* ``simulate, no bag``: :func:`mrig_sim.sensor.run.simulate` (the path of ``--json`` /
  ``--csv``) plus writing its output columns as ``.npz``;
* ``simulate --out``: :func:`mrig_sim.recording.batch.write_batch_bag` (Imu 1 kHz,
  resonator/* at 100 Hz, angular_rate 1 kHz, diagnostics 1 Hz);
* ``kernel, whole run in one call``: :func:`mrig_sim.sensor.batch_kernel.integrate_run`, the
  slow states of the same run (bit-identical to the no-bag run's states) in one compiled
  call, without the readout chain;
* ``output path alone``: the same messages (numpy rows -> CDR payloads -> rosbags' writer) for
  precomputed values, without the model;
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
from mrig_sim.sensor.run import simulate  # noqa: E402

PROFILE = "sine:1,0.05,0.1"
PEER_PYTHON = ROOT / "bench" / ".venv-peer" / "bin" / "python"
PARAMS = {"noise.angle_random_walk": 2.9e-6, "seed": 1, "publish_rate": 1000.0,
          "resonator_topics_rate": 100.0}


def _no_bag(duration: float, tmp: Path) -> float:
    start = time.perf_counter()
    res = simulate(ParameterSet(PARAMS), parse_profile(PROFILE), duration, 1000.0)
    np.savez(tmp / "run.npz", **dict(zip(res.CSV_COLUMNS, res.csv_rows().T, strict=True)))
    return time.perf_counter() - start


def _kernel_run(duration: float) -> float:
    from mrig_sim.sensor.batch_kernel import integrate_run  # noqa: PLC0415

    start = time.perf_counter()
    integrate_run(ParameterSet(PARAMS), parse_profile(PROFILE), duration, 1000.0)
    return time.perf_counter() - start


def _bag(duration: float, tmp: Path) -> tuple[float, int, int]:
    start = time.perf_counter()
    run = write_batch_bag(tmp / "bag", ParameterSet(PARAMS), parse_profile(PROFILE), duration,
                          1000.0)
    return time.perf_counter() - start, run.messages, run.bytes


def _output_only(duration: float, tmp: Path) -> tuple[float, int]:
    """The batch bag's messages for precomputed rows (no model): rows -> CDR -> writer."""
    from mrig_sim.node.messages import TOPICS  # noqa: PLC0415
    from mrig_sim.node.recorder import StepBlock  # noqa: PLC0415
    from mrig_sim.recording import BagWriter  # noqa: PLC0415

    n = int(duration * 1000) + 1
    rng = np.random.default_rng(0)
    imu = [tuple(r) for r in rng.normal(size=(1000, 37))]
    vec = [tuple(r) for r in rng.normal(size=(1000, 3))]
    quat = [tuple(r) for r in rng.normal(size=(1000, 4))]
    types = {k: s.type_name for k, s in TOPICS.items()}
    types["angular_rate"] = "geometry_msgs/msg/Vector3Stamped"
    names = {k: "/" + s.name.lstrip("/") for k, s in TOPICS.items()}
    names["angular_rate"] = "/angular_rate"
    start = time.perf_counter()
    writer = BagWriter(tmp / "out")
    for key in names:
        writer.add_topic(names[key], types[key])
    layouts: dict = {}
    count = 0
    for second in range(0, n, 1000):
        block = StepBlock("imu_link")
        for k in range(second, min(n, second + 1000)):
            t = k * 1_000_000
            block.add("imu", t, imu[k % 1000])
            block.add("angular_rate", t, vec[k % 1000])
            if k % 10 == 0:
                for key in ("orbit", "pattern", "rate"):
                    block.add(key, t, vec[k % 1000])
                block.add("amplitudes", t, quat[k % 1000])
        for key, payloads, stamps in block.payloads(types, layouts):
            writer.write_many(names[key], payloads, stamps)
            count += len(payloads)
        writer.flush()
    writer.close()
    return time.perf_counter() - start, count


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
    with tempfile.TemporaryDirectory(prefix="mrig_speed_") as tmpdir:
        tmp = Path(tmpdir)
        _no_bag(1.0, tmp)                    # imports and caches, not timed
        t_plain = _no_bag(d, tmp)
        _kernel_run(1.0)                     # numba cache load, not timed
        t_kernel = _kernel_run(d)
        t_bag, n_msgs, n_bytes = _bag(d, tmp)
        t_out, n_out = _output_only(d, tmp)
    peer = _peer(d)
    f_plain, f_bag = d / t_plain, d / t_bag
    rows.append(("simulate, no bag (arrays + npz)", f"{f_plain:8.1f}x real time "
                 f"({t_plain:.2f} s)", f"target 1000x: ratio {f_plain / 1000:.3f}"))
    rows.append(("simulate --out (bag)", f"{f_bag:8.1f}x real time ({t_bag:.2f} s; "
                 f"{n_msgs} msgs, {n_bytes / 2**20:.1f} MiB)",
                 f"target 300x: ratio {f_bag / 300:.3f}"))
    rows.append(("  bag run / no-bag run (wall)", f"{t_bag / t_plain:8.2f}",
                 "(the bag run steps GyroCore per sample; the no-bag run reads out vectorised)"))
    rows.append(("kernel, whole run in one call (states only)", f"{d / t_kernel:8.1f}x real "
                 f"time ({t_kernel:.2f} s)", f"{100 * t_kernel / t_plain:.0f} % of the no-bag "
                 f"run's wall (the rest: GyroCore.sample per sample, Python)"))
    rows.append(("output path alone (rows -> CDR -> rosbags)",
                 f"{n_out / t_out / 1e3:8.1f} k msgs/s ({d / t_out:.0f}x real time)",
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
