"""``mrig-sim sweep SPEC.yaml --out DIR``: Monte Carlo tolerance and yield study on Dask."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .spec import DEFAULT_CHUNK_SIZE, METRICS, load_spec

DESCRIPTION = (
    "Sample RUNS parameter sets from the SPEC's distributions (numpy SeedSequence spawning per "
    "run), run each (analytic split and lock-in; simulated drift, scale factor and ARW) on a "
    "Dask cluster, one task per chunk of runs, and write DIR/results.parquet (one row per run: "
    "run, seed, sampled parameters, metrics, status, pass), DIR/summary.json (yield, quantiles "
    "per metric), DIR/histograms.png and DIR/yield_vs_tolerance.png; print a summary table.")
EPILOG = (
    "SPEC keys: runs, seed, parameters {NAME: VALUE}, vary {NAME: {dist: normal|uniform|"
    "lognormal|choice, ...}}, protocol {rate_profile, duration, static_duration, output_rate, "
    "balance: true|false, trim_error_v: VOLTS (uniform per-group error of the balanced trims), "
    "control_mode: open_loop|whole_angle (sets the control.mode parameter when the schema has "
    "it)}, metrics [" + ", ".join(METRICS) + "], limits "
    "{METRIC: [LOW, HIGH]}. Parameter names as in 'mrig-sim params'. See the README section "
    "'Monte Carlo tolerance and yield studies'.")


def register(sub: argparse._SubParsersAction, add_parameter_options=None) -> None:
    """Add the ``sweep`` subcommand to the ``mrig-sim`` parser."""
    p = sub.add_parser("sweep", help="Monte Carlo tolerance / yield study on Dask",
                       description=DESCRIPTION, epilog=EPILOG)
    p.add_argument("spec", metavar="SPEC.yaml", help="the sweep specification (YAML)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory (created; must be new or empty unless --resume)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="use an existing Dask cluster, e.g. tcp://127.0.0.1:8786 (default: a "
                        "LocalCluster on 127.0.0.1, one single-threaded worker process per core)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the LocalCluster (default: the usable cores)")
    p.add_argument("--chunk-size", type=int, metavar="K", default=None,
                   help=f"runs per Dask task (default {DEFAULT_CHUNK_SIZE})")
    p.add_argument("--resume", action="store_true",
                   help="finish a sweep in DIR: chunks whose files exist are skipped")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    from .engine import RESULTS, run_sweep  # noqa: PLC0415 (pyarrow, dask: slow imports)
    from .report import SUMMARY, summary_table, write_outputs  # noqa: PLC0415

    spec = load_spec(args.spec)
    out = Path(args.out)
    run = run_sweep(spec, out, scheduler=args.scheduler, workers=args.workers,
                    chunk_size=args.chunk_size, resume=args.resume, quiet=args.quiet)
    summary = write_outputs(out, spec, run.table)
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=True))
        return 0
    head = f"sweep: {spec.runs} runs in {run.chunks_total} chunks of {run.chunk_size}; "
    if run.chunks_run == 0:
        print(head + "every chunk was done already (results re-assembled)")
    else:
        print(head + f"this call ran {run.runs_run} runs ({run.chunks_run} chunks) on "
                     f"{run.workers} workers in {run.wall_s:.1f} s "
                     f"({run.runs_run / run.wall_s:.2f} runs/s)")
    print(summary_table(spec, summary))
    print(f"wrote {out / RESULTS}, {out / SUMMARY}, {out / 'histograms.png'}, "
          f"{out / 'yield_vs_tolerance.png'}")
    return 0
