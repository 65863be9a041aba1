#!/usr/bin/env python3
"""Planar EKF: the mrig_sim gyro's yaw rate fused with noisy wheel odometry, offline on a bag.

    python examples/planar_ekf.py BAG [BAG ...] [--json] [--seed N]
    python examples/planar_ekf.py --make-bags DIR      # the three cases of examples/README.md

Needs only numpy and rosbags (not mrig_sim: the bag is the interface). A bag from the node
(``recording.enabled``) or from ``mrig-sim simulate --out`` holds the gyro's ``imu``
(``sensor_msgs/Imu``; only ``angular_velocity.z`` and its variance are used) and the true
input rate. The robot drives a planar path whose yaw rate is that true rate, at the forward
speed ``SPEED``; wheel odometry is simulated from the path (seeded): per output interval a
forward speed and a yaw rate, each with a scale error and white noise (``Odometry``).

EKF state ``[x, y, yaw, v, w]`` (m, m, rad, m/s, rad/s); ``v, w`` are the mean velocities over
the current output interval, a random walk between intervals. Per interval (t_{k-1}, t_k]:
(1) the velocity random walk adds ``Q_V dt``, ``Q_W dt`` to their variances; (2) one update with
z = (odometry v, odometry w, gyro w), R = diag(odometry variances, gyro variance from the Imu
covariance, floored at ``GYRO_VAR_FLOOR``); (3) the pose is propagated over the interval with
the updated v, w (exact arc midpoint rule, its Jacobian for P). The gyro's rate output is the
change of its angle over the interval divided by the interval, so this order integrates the
gyro's angle exactly when the gyro dominates; robot_localization instead predicts first and
then updates (examples/README.md: one sample of lag at each rate change).

Truth: the heading the gyro was turned through. When the bag says it ran a ``constant`` or
``steps`` profile (simulate: ``rate_profile``; node: ``rate_input.source: profile``) it is
the exact integral (time from the first sample, as the node and ``mrig-sim analyze``; the
model splits its steps at the jumps). Otherwise it is the trapezoid rule on the recorded true
rate (``resonator/rate`` x at the samples): exactly what the model integrates for a smooth
built-in profile (``sine``, ``ramp``: linear between samples), and for a rate topic an
approximation (the node holds each message; error up to half a rate change times the
interval). The path's yaw rate per interval is the difference of that heading.
Reported per bag: the heading error (EKF minus
truth) at the end, its maximum and RMS, the same for the gyro alone (its rate integrated) and
for odometry alone, and the EKF's final position error.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

SPEED = 0.5                  # m/s, forward speed of the simulated path
ODOM_V_SIGMA = 0.02          # m/s, white noise of the odometry speed per interval
ODOM_W_SIGMA = 0.05          # rad/s, white noise of the odometry yaw rate per interval
ODOM_V_SCALE = 0.01          # relative scale error of the odometry speed (wheel radius)
ODOM_W_SCALE = 0.03          # relative scale error of the odometry yaw rate (track width)
Q_V = 1.0                    # (m/s)^2 / s, random walk of v between intervals
Q_W = 1.0                    # (rad/s)^2 / s, random walk of w between intervals
GYRO_VAR_FLOOR = 1e-12       # (rad/s)^2, least gyro variance used (the ideal disk reports ~0)


@dataclass
class GyroRun:
    """What the EKF needs from one bag; times in s from the first Imu sample."""

    t: np.ndarray            # Imu stamps
    gyro_rate: np.ndarray    # angular_velocity.z [rad/s], mean over (t_{k-1}, t_k]
    gyro_var: np.ndarray     # angular_velocity_covariance[8] [(rad/s)^2]
    true_rate: np.ndarray    # resonator/rate x at the Imu stamps [rad/s]
    profile: str | None      # built-in profile spec, if the bag ran one
    label: str


def read_run(path: Path) -> GyroRun:
    """Read the gyro's Imu and true rate (topics found by name suffix) from a rosbag2 bag."""
    imu, rate = {}, {}
    with AnyReader([path]) as reader:
        custom = dict(reader.readers[0].storage.metadata.custom or {})
        conns = [c for c in reader.connections
                 if (c.topic.endswith("/imu") and c.msgtype == "sensor_msgs/msg/Imu")
                 or c.topic.endswith("/resonator/rate")]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if conn.msgtype == "sensor_msgs/msg/Imu":
                imu[ns] = (msg.angular_velocity.z, msg.angular_velocity_covariance[8])
            else:
                rate[ns] = msg.vector.x
    stamps = np.array(sorted(set(imu) & set(rate)), dtype=np.int64)
    if stamps.size < 3:
        raise SystemExit(f"planar_ekf: {path}: fewer than 3 Imu samples with a true rate")
    params = json.loads(custom.get("parameters", "{}"))
    profile = custom.get("rate_profile") or (
        params.get("rate_input.profile") if params.get("rate_input.source") == "profile"
        else None)
    defects = {k: v for k, v in params.items() if k.startswith(("defects.", "noise.")) and v}
    label = ", ".join(f"{k}={v:g}" for k, v in sorted(defects.items())) or "no defects/noise"
    return GyroRun(t=(stamps - stamps[0]) * 1e-9,
                   gyro_rate=np.array([imu[s][0] for s in stamps]),
                   gyro_var=np.array([imu[s][1] for s in stamps]),
                   true_rate=np.array([rate[s] for s in stamps]), profile=profile, label=label)


def profile_heading(spec: str, t: np.ndarray) -> np.ndarray | None:
    """Exact integral from 0 to t of a constant / steps profile SPEC (None: another kind)."""
    kind, _, body = spec.partition(":")
    if kind == "constant":
        return float(body) * t
    if kind == "steps":
        knots = sorted((float(tt), float(r)) for r, tt in (p.split("@") for p in body.split(",")))
        out = np.zeros_like(t)
        for i, (t0, r) in enumerate(knots):
            t1 = knots[i + 1][0] if i + 1 < len(knots) else np.inf
            out += r * np.clip(np.minimum(t, t1) - t0, 0.0, None)
        return out
    return None


def true_heading(run: GyroRun) -> tuple[np.ndarray, str]:
    """Heading of the path at the Imu stamps [rad] and how it was obtained."""
    if run.profile:
        exact = profile_heading(run.profile, run.t)
        if exact is not None:
            return exact - exact[0], f"profile {run.profile} (exact integral)"
    inc = 0.5 * (run.true_rate[1:] + run.true_rate[:-1]) * np.diff(run.t)
    return (np.concatenate([[0.0], np.cumsum(inc)]),
            "trapezoid of resonator/rate x (the model's own rule for smooth profiles)")


def simulate_odometry(run: GyroRun, heading: np.ndarray, seed: int):
    """Per interval: (true v, true w, odometry v, odometry w) arrays of length len(t) - 1."""
    rng = np.random.default_rng(seed)
    dt = np.diff(run.t)
    w_true = np.diff(heading) / dt
    v_true = np.full_like(dt, SPEED)
    v_odo = v_true * (1.0 + ODOM_V_SCALE) + rng.normal(0.0, ODOM_V_SIGMA, dt.size)
    w_odo = w_true * (1.0 + ODOM_W_SCALE) + rng.normal(0.0, ODOM_W_SIGMA, dt.size)
    return v_true, w_true, v_odo, w_odo


def propagate(s: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose over one interval at constant v, w (midpoint heading); new state and Jacobian."""
    x, y, th, v, w = s
    mid = th + 0.5 * w * dt
    c, sn = math.cos(mid), math.sin(mid)
    new = np.array([x + v * dt * c, y + v * dt * sn, th + w * dt, v, w])
    jac = np.eye(5)
    jac[0, 2], jac[0, 3], jac[0, 4] = -v * dt * sn, dt * c, -0.5 * v * dt * dt * sn
    jac[1, 2], jac[1, 3], jac[1, 4] = v * dt * c, dt * sn, 0.5 * v * dt * dt * c
    jac[2, 4] = dt
    return new, jac


def run_ekf(run: GyroRun, v_odo, w_odo, use_gyro: bool = True, use_odom_w: bool = True):
    """The EKF of the module docstring; returns the state after each interval (N-1, 5)."""
    s, p = np.zeros(5), np.diag([0.0, 0.0, 0.0, 1.0, 1.0])
    out = np.empty((run.t.size - 1, 5))
    for k, dt in enumerate(np.diff(run.t)):
        p[3, 3] += Q_V * dt
        p[4, 4] += Q_W * dt
        rows, z, r = [3], [v_odo[k]], [ODOM_V_SIGMA ** 2]
        if use_odom_w:
            rows.append(4), z.append(w_odo[k]), r.append(ODOM_W_SIGMA ** 2)
        if use_gyro:
            rows.append(4), z.append(run.gyro_rate[k + 1])
            r.append(max(float(run.gyro_var[k + 1]), GYRO_VAR_FLOOR))
        h = np.zeros((len(rows), 5))
        h[np.arange(len(rows)), rows] = 1.0
        innovation = np.array(z) - h @ s
        gain = p @ h.T @ np.linalg.inv(h @ p @ h.T + np.diag(r))
        s = s + gain @ innovation
        p = (np.eye(5) - gain @ h) @ p
        s, jac = propagate(s, float(dt))
        p = jac @ p @ jac.T
        out[k] = s
    return out


def _stats(err: np.ndarray) -> dict:
    return {"final": float(err[-1]), "max_abs": float(np.max(np.abs(err))),
            "rms": float(np.sqrt(np.mean(err ** 2)))}


def evaluate(path: Path, seed: int = 0) -> dict:
    """Everything reported for one bag (see the module docstring)."""
    run = read_run(path)
    heading, truth_source = true_heading(run)
    v_true, w_true, v_odo, w_odo = simulate_odometry(run, heading, seed)
    fused = run_ekf(run, v_odo, w_odo)
    odom_only = run_ekf(run, v_odo, w_odo, use_gyro=False)
    gyro_heading = np.cumsum(run.gyro_rate[1:] * np.diff(run.t))
    true_pose = np.zeros((run.t.size - 1, 3))
    s = np.zeros(5)
    for k, dt in enumerate(np.diff(run.t)):
        s[3], s[4] = v_true[k], w_true[k]
        s, _ = propagate(s, float(dt))
        true_pose[k] = s[:3]
    return {
        "bag": str(path), "case": run.label, "truth": truth_source, "samples": int(run.t.size),
        "duration_s": float(run.t[-1]),
        "true_heading_final_rad": float(heading[-1]),
        "ekf_heading_error_rad": _stats(fused[:, 2] - heading[1:]),
        "gyro_only_heading_error_rad": _stats(gyro_heading - heading[1:]),
        "odometry_only_heading_error_rad": _stats(odom_only[:, 2] - heading[1:]),
        "ekf_position_error_final_m": float(np.hypot(*(fused[-1, :2] - true_pose[-1, :2]))),
    }


#: the three cases of examples/README.md: (bag name, mrig-sim --set assignments)
CASES = {
    "ideal_disk": ["defects.density_amplitude=0", "defects.stiffness_amplitude=0",
                   "noise.angle_random_walk=0"],
    "paper_defaults": [],
    "imperfect_disk": ["defects.density_amplitude=1e-9", "defects.density_angle=0.3",
                       "noise.angle_random_walk=2.9e-6", "seed=1"],
}
DEMO_PROFILE = "sine:0.5,0.1"
DEMO_DURATION = 20.0


def make_bags(out: Path, duration: float = DEMO_DURATION, rate: float = 50.0) -> list[Path]:
    """Write one ``mrig-sim simulate --out`` bag per case (needs mrig-sim on PATH)."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, sets in CASES.items():
        bag = out / name
        if not bag.exists():
            cmd = ["mrig-sim", "simulate", "--rate-profile", DEMO_PROFILE, "--duration",
                   str(duration), "--output-rate", str(rate), "--out", str(bag), "--quiet"]
            for s in sets:
                cmd += ["--set", s]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        paths.append(bag)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("bags", nargs="*", type=Path, help="rosbag2 bag directories")
    parser.add_argument("--make-bags", type=Path, metavar="DIR",
                        help="first write the three example bags into DIR (mrig-sim simulate)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the odometry noise")
    parser.add_argument("--json", action="store_true", help="print JSON (a list, one per bag)")
    args = parser.parse_args(argv)
    bags = list(args.bags) + (make_bags(args.make_bags) if args.make_bags else [])
    if not bags:
        parser.error("give a bag or --make-bags DIR")
    results = [evaluate(b, args.seed) for b in bags]
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(f"{'bag':<18} {'case':<58} {'EKF heading err [rad]':>24} {'gyro only':>10} "
          f"{'odom only':>10} {'pos err':>8}")
    print(f"{'':<18} {'':<58} {'final':>11} {'max':>12} {'max':>10} {'max':>10} {'[m]':>8}")
    for r in results:
        e = r["ekf_heading_error_rad"]
        print(f"{Path(r['bag']).name:<18} {r['case'][:58]:<58} {e['final']:>+11.3e} "
              f"{e['max_abs']:>12.3e} {r['gyro_only_heading_error_rad']['max_abs']:>10.2e} "
              f"{r['odometry_only_heading_error_rad']['max_abs']:>10.2e} "
              f"{r['ekf_position_error_final_m']:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
