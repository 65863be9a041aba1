"""``mrig-sim allan BAG_OR_CSV``: overlapping Allan deviation and the IEEE 952 noise terms.

Registered by :func:`mrig_sim.cli.main.build_parser`; the work is in
:mod:`mrig_sim.analysis.allan` (imported lazily).
"""

from __future__ import annotations

import argparse
import json
import math

from mrig_sim.params import ParameterSet, build_parameters


def cmd_allan(args: argparse.Namespace) -> int:
    from mrig_sim.analysis import allan  # noqa: PLC0415 - keeps the CLI start-up small

    if not (math.isfinite(args.skip) and args.skip >= 0.0):
        raise ValueError(f"--skip must be >= 0 seconds, got {args.skip!r}")
    t, rate, recorded = allan.read_rate_record(args.input)
    if recorded is not None and not (args.config or args.assignments):
        params = ParameterSet({k: v for k, v in recorded.items()
                               if k in ParameterSet()})
    else:
        params = build_parameters(args.config, args.assignments)
    result = allan.analyse(t, rate, params, skip=args.skip)
    summary = result.summary()
    if args.plot:
        summary["plot"] = str(allan.plot(result, args.plot, title=str(args.input)))
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=True))
    else:
        print(f"ARW {summary['arw_deg_rt_h']:.4g} deg/sqrt(h), bias instability "
              f"{summary['bias_instability_deg_h']:.4g} deg/h, rate random walk "
              f"{summary['rrw_deg_h_rt_h']:.4g} deg/h/sqrt(h)  ({len(result.tau)} tau from "
              f"{result.tau[0]:.3g} to {result.tau[-1]:.3g} s)")
        if args.plot:
            print(f"plot: {summary['plot']}")
    return 0


def register(sub: argparse._SubParsersAction, add_parameter_options) -> None:
    p = sub.add_parser(
        "allan", help="overlapping Allan deviation of the rate output, ARW / bias "
                      "instability / RRW",
        description="Overlapping Allan deviation (allantools.oadev) of the rate output of a "
                    "bag (/imu angular_velocity.z) or of a simulate --csv file "
                    "(estimated_rate_rad_s), the IEEE 952 terms fitted to it and the curve "
                    "predicted from the parameters (the bag's recorded ones, or --config/--set "
                    "for a CSV).")
    add_parameter_options(p)
    p.add_argument("input", metavar="BAG_OR_CSV", help="bag directory (or .mcap) or CSV file")
    p.add_argument("--json", action="store_true",
                   help="print JSON: tau_s, adev_rad_s, arw_deg_rt_h, bias_instability_deg_h, "
                        "rrw_deg_h_rt_h (+ SI values, predicted_adev_rad_s)")
    p.add_argument("--plot", metavar="FILE", help="write a log-log PNG with the prediction")
    p.add_argument("--skip", type=float, default=1.0, metavar="SECONDS",
                   help="leave out the first SECONDS (start-up; default 1)")
    p.set_defaults(func=cmd_allan)
