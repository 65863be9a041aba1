"""``mrig-sim balance``: the group trims that cancel the split-induced drift (issue 9)."""

from __future__ import annotations

import argparse
import time

from mrig_sim.dynamics.balance import balance
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.resonator.reduction import coefficients_for

from .commands import _params, _print_json


def balance_summary(args: argparse.Namespace) -> dict:
    """Everything ``mrig-sim balance --json`` prints (BalanceResult plus the time taken)."""
    config = ResonatorConfig.from_parameters(_params(args))
    basis, _ = coefficients_for(config)
    t0 = time.perf_counter()
    out = balance(basis, config).as_dict()
    out["solve_time_s"] = time.perf_counter() - t0
    return out


def cmd_balance(args: argparse.Namespace) -> int:
    s = balance_summary(args)
    if args.json:
        _print_json(s)
        return 0
    trims = ", ".join(f"{t:+.6f}" for t in s["trim_voltages"])
    print(f"trims (groups 0..3)        [{trims}] V  (excitation.trim_voltages)")
    print(f"drift amplitude F          {s['drift_amplitude_before_rad_s']:.6g} -> "
          f"{s['drift_amplitude_after_rad_s']:.3g} rad/s (Adler amplitude on the pumped cycle, "
          f"r = {s['cycle_amplitude']:.4f})")
    print(f"small-amplitude split      {s['split_before_hz']:.6g} -> {s['split_after_hz']:.6g} Hz"
          f" (principal axis before {s['principal_axis_before_rad']:+.6f} rad)")
    print(f"residual drift harmonics   {s['residual_harmonics_after_rad_s']:.3g} rad/s "
          f"(4 theta, 6 theta terms of the 4n and 6n rim harmonics: not cancellable)")
    if s["damping_drift_amplitude_rad_s"]:
        print(f"damping-mismatch drift     {s['damping_drift_amplitude_rad_s']:.6g} rad/s "
              f"(not a split: not balanced)")
    if not s["can_null_split_and_drift"]:
        sn = ", ".join(f"{t:+.6f}" for t in s["split_null_trim_voltages"])
        print("four group voltages cannot null both the split and the drift; trade-off:")
        print(f"  null the drift:  split {s['split_after_hz']:.6g} Hz, F "
              f"{s['drift_amplitude_after_rad_s']:.3g} rad/s")
        print(f"  null the split:  [{sn}] V -> split {s['split_null_split_after_hz']:.3g} Hz, F "
              f"{s['split_null_drift_amplitude_rad_s']:.6g} rad/s")
    print(f"solved in {s['solve_time_s'] * 1e3:.0f} ms ({s['evaluations']} evaluations of F)")
    return 0
