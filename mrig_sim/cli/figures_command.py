"""``mrig-sim figures``: the paper's Figs. 17, 18, 20-23 reproduced with our model.

Registered by :func:`mrig_sim.cli.main.build_parser` (``register``); the work is done by
:func:`mrig_sim.analysis.figures.registry.make_figures` (imported lazily: matplotlib is only loaded
when the command runs).
"""

from __future__ import annotations

import argparse
import sys

from mrig_sim.params import build_parameters



def cmd_figures(args: argparse.Namespace) -> int:
    from mrig_sim.analysis import figures  # noqa: PLC0415 - keeps the CLI start-up small

    only = figures.parse_only(args.only)
    params = build_parameters(args.config, args.assignments)
    figures.make_figures(params, args.out, only=only, quick=args.quick, jobs=args.jobs,
                         log=lambda msg: print(msg, file=sys.stdout, flush=True))
    return 0


def register(sub: argparse._SubParsersAction, add_parameter_options) -> None:
    p = sub.add_parser(
        "figures", help="reproduce the paper's Figs. 17, 18, 20-23 as PNGs",
        description="Write PNGs of the paper's Figs. 17 (transition curves), 18 "
                    "(amplitude-frequency response), 20 (slow-flow limit cycle), 21-23 "
                    "(precession rate vs Omega, dW, W, d_E, d_rho) computed with this model, "
                    "and figures.json with their key numbers. Continuation is a parameter "
                    "sweep of simulated limit cycles.")
    add_parameter_options(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--only", metavar="LIST",
                   help="comma-separated figure numbers, e.g. 17,18 (default: 17,18,20,21,22,23)")
    p.add_argument("--quick", action="store_true",
                   help="coarse grids and short runs (about a minute for all figures)")
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="worker processes for the sweeps (default: min(2, CPU count))")
    p.set_defaults(func=cmd_figures)


