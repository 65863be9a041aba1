"""``mrig-sim balance``: the group trims that cancel the split-induced drift (issue 9)."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from mrig_sim.dynamics.balance import balance
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.resonator.reduction import coefficients_for

from .commands import _params, _print_json


def identify_summary(params, model_trims, quiet: bool = True) -> dict:
    """``--identify``: the device-style identification (mrig_sim.sensor.calibration) and its
    relative difference from the model's trims, |t_id - t_model| / |t_model|."""
    from tqdm import tqdm  # noqa: PLC0415

    from mrig_sim.sensor.calibration import identify_trims  # noqa: PLC0415

    with tqdm(desc="identify", unit="measurement", disable=quiet) as bar:
        res = identify_trims(params, start_trims=tuple(params["excitation.trim_voltages"]),
                             progress=lambda _text: bar.update(1))
    out = res.as_dict()
    ident, model = np.array(res.trim_voltages), np.array(model_trims, dtype=float)
    scale = float(np.linalg.norm(model))
    out["model_trim_voltages"] = list(model_trims)
    out["relative_difference"] = (float(np.linalg.norm(ident - model)) / scale if scale > 0
                                  else float(np.linalg.norm(ident - model)))
    return out


def balance_summary(args: argparse.Namespace) -> dict:
    """Everything ``mrig-sim balance --json`` prints (BalanceResult plus the time taken)."""
    params = _params(args)
    config = ResonatorConfig.from_parameters(params)
    basis, _ = coefficients_for(config)
    t0 = time.perf_counter()
    out = balance(basis, config).as_dict()
    out["solve_time_s"] = time.perf_counter() - t0
    if getattr(args, "identify", False):
        quiet = getattr(args, "quiet", False) or not sys.stderr.isatty()
        out["identify"] = identify_summary(params, out["trim_voltages"], quiet)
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
    ident = s.get("identify")
    if ident:
        trims = ", ".join(f"{t:+.6f}" for t in ident["trim_voltages"])
        print(f"identified (readout only)  [{trims}] V: {ident['relative_difference']:.2e} "
              f"relative to the model's trims")
        print(f"  residual drift           first harmonic "
              f"{ident['residual_drift_amplitude_rad_s']:.3g} rad/s, largest probed |theta'| "
              f"{ident['residual_max_drift_rad_s']:.3g} rad/s"
              + ("" if ident["converged"] else " (NOT converged within the budget)"))
        print(f"  {ident['measurements']} probe sweeps, {ident['simulated_time_s']:.2f} s "
              f"simulated, {ident['wall_time_s']:.2f} s wall")
    return 0
