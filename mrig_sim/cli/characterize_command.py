"""``mrig-sim characterize``: IEEE Std 1431-style report (Markdown + JSON + PNGs).

Registered by :func:`mrig_sim.cli.main.build_parser`; the work is in
:mod:`mrig_sim.analysis.characterize` (imported lazily).
"""

from __future__ import annotations

import argparse
import sys
import time

from mrig_sim.params import build_parameters


def cmd_characterize(args: argparse.Namespace) -> int:
    from tqdm import tqdm  # noqa: PLC0415

    from mrig_sim.analysis import characterize  # noqa: PLC0415

    params = build_parameters(args.config, args.assignments)
    start = time.perf_counter()
    quiet = args.quiet or not sys.stderr.isatty()
    with tqdm(total=len(characterize.STEPS), desc="characterize", unit="test",
              disable=quiet) as bar:
        characterize.characterize(params, args.out, progress=lambda name: bar.update(1))
    print(f"wrote {args.out}/report.md, report.json, allan.png, scale_factor.png "
          f"({time.perf_counter() - start:.0f} s)")
    return 0


def register(sub: argparse._SubParsersAction, add_parameter_options) -> None:
    p = sub.add_parser(
        "characterize", help="IEEE 1431-style characterisation report (Markdown, JSON, PNGs)",
        description="Static Allan deviation, scale factor (nonlinearity, asymmetry), bias vs "
                    "pattern angle (2 theta, 4 theta), lock-in threshold, turn-on "
                    "repeatability over seeds, step response and temperature sensitivity of "
                    "the configured device, each beside its closed form where one exists. "
                    "About a minute on the default device.")
    add_parameter_options(p)
    p.add_argument("--out", default="mrig_characterize", metavar="DIR",
                   help="output directory (created; files replaced)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_characterize)
