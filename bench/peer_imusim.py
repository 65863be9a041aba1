"""Peer benchmark: x-io's ``imusim`` (PyPI ``imusim``, a datasheet IMU model) on the profile of
``bench/bench_speed.py``. Runs in the benchmark's own venv (``make bench-peer`` makes
``bench/.venv-peer``); mrig_sim does not depend on it and nothing here imports mrig_sim.

    bench/.venv-peer/bin/python bench/peer_imusim.py --duration 60 --rate 1000

The profile: the body turns about +z at ``OFFSET + AMP sin(2 pi FREQ t)`` rad/s (mrig_sim's
``sine:AMP,FREQ,OFFSET``). imusim takes a pose CSV (time, x, y, z, roll, pitch, yaw in
degrees), so the yaw is the closed-form integral of that rate, sampled at ``--rate``. Timed:
``Simulator(csv, sample_rate)`` (resampling, kinematics, ideal gyroscope) plus
``set_gyroscope`` with the same white noise (angle random walk) as the mrig_sim run. Prints
one JSON line: wall seconds, samples, and the simulated-to-wall ratio.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate [Hz]")
    ap.add_argument("--amp", type=float, default=1.0, help="rate amplitude [rad/s]")
    ap.add_argument("--freq", type=float, default=0.05, help="rate frequency [Hz]")
    ap.add_argument("--offset", type=float, default=0.1, help="rate offset [rad/s]")
    ap.add_argument("--arw", type=float, default=2.9e-6, help="angle random walk [rad/s^0.5]")
    args = ap.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")     # imusim imports pyplot
    import imusim  # noqa: PLC0415

    n = int(round(args.duration * args.rate)) + 1
    t = np.arange(n) / args.rate
    w = 2.0 * math.pi * args.freq
    yaw = args.offset * t + args.amp / w * (1.0 - np.cos(w * t))          # [rad]
    yaw_deg = (np.degrees(yaw) + 180.0) % 360.0 - 180.0
    zeros = np.zeros(n)
    with tempfile.TemporaryDirectory(prefix="imusim_") as tmp:
        path = os.path.join(tmp, "pose.csv")
        np.savetxt(path, np.column_stack([t, zeros, zeros, zeros, zeros, zeros, yaw_deg]),
                   delimiter=",", header="t,x,y,z,roll,pitch,yaw", comments="")
        noise = math.degrees(args.arw)                   # deg/s/sqrt(Hz)
        start = time.perf_counter()
        sim = imusim.Simulator(path, sample_rate=args.rate)
        sim.set_gyroscope(noise_density=np.array([noise, noise, noise]))
        gyro = sim.gyroscope
        wall = time.perf_counter() - start
    ts = np.asarray(sim.time)
    mid = slice(len(ts) // 10, -len(ts) // 10)           # away from the filter's ends
    want = np.degrees(args.offset + args.amp * np.sin(w * ts))
    err = float(np.sqrt(np.mean((gyro[mid, 2] - want[mid]) ** 2)))
    print(json.dumps({"peer": "imusim", "version": getattr(imusim, "__version__", "1.1.2"),
                      "python": sys.version.split()[0], "samples": int(len(ts)),
                      "duration_s": args.duration, "wall_s": wall,
                      "real_time_factor": args.duration / wall, "gyro_z_rms_error_deg_s": err}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
