"""``mrig-sim analyze``, ``compare``, ``regen-references``, ``demo`` and ``simulate --out``.

Registered by :func:`mrig_sim.cli.main.build_parser` (``register``).  Exit statuses: 0 success;
1 a ``--tolerance`` exceeded (analyze) or a regression (compare); 2 an expected error (one
line ``mrig-sim: error: ...``: missing or truncated bag, a bag without the gyro's topics or
from another tool, bad arguments).
"""

from __future__ import annotations

import argparse
import os
import signal
import time
from pathlib import Path

from mrig_sim.params import build_parameters, parse_assignment

from . import commands

#: the main job's rate profile: steps through zero and both signs over 20 s
DEMO_PROFILE = "steps:0@0,0.5@2,-0.5@5,1@8,-1@11,2@14,0@17"
DEMO_DURATION = 20.0
#: a slightly imperfect disk so that the analysis has drift to show (split ~2 mHz); the
#: thermomechanical and readout noise are off because compare's statistical rule has an
#: allowance only for the datasheet white rate noise (noise.angle_random_walk) so far
DEMO_SETTINGS = ("defects.density_amplitude=1e-9", "defects.density_angle=0.3",
                 "noise.angle_random_walk=2.9e-6", "noise.thermomechanical=false",
                 "noise.readout=false", "seed=1")


# -- simulate --out ----------------------------------------------------------------------------
def simulate_to_bag(args: argparse.Namespace) -> int:
    """``mrig-sim simulate ... --out BAGDIR``: the run as a bag (batch form of the node)."""
    from mrig_sim.recording import RecordingError  # noqa: PLC0415
    from mrig_sim.recording.batch import write_batch_bag  # noqa: PLC0415
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415

    if args.model != "averaged":
        raise ValueError("--out records the averaged slow flow (the node's model); drop "
                         "--model full")
    if args.csv:
        raise ValueError("--csv and --out are exclusive (analyse the bag with mrig-sim "
                         "analyze)")
    params = build_parameters(args.config, args.assignments)
    profile = parse_profile(args.rate_profile, args.duration)
    rate = float(params["publish_rate"]) if args.output_rate is None else args.output_rate
    changes = [parse_change(text) for text in getattr(args, "change", [])]
    progress = commands._progress_bar(args.duration, quiet=args.quiet)
    t0 = time.perf_counter()
    try:
        run = write_batch_bag(args.out, params, profile, args.duration, rate,
                              progress=progress, changes=changes)
    except RecordingError as exc:
        raise ValueError(str(exc)) from None
    finally:
        if progress is not None:
            progress.close()
    elapsed = time.perf_counter() - t0
    s = run.summary()
    s["wall_time_s"] = elapsed
    if args.json:
        commands._print_json(s)
    else:
        print(f"bag                    {s['bag']} ({s['bag_bytes'] / 1024:.1f} KiB, "
              f"{s['messages']} messages)")
        print(f"samples                {s['samples']} at {s['output_rate_hz']:g} Hz over "
              f"{s['duration_s']:g} s (wall {elapsed:.2f} s)")
        print(f"status                 {s['status']}")
        print(f"true angle             {s['true_angle_rad']:+.9f} rad")
        print(f"estimated angle        {s['estimated_angle_rad']:+.9f} rad")
        print(f"analyse it with        mrig-sim analyze {s['bag']}")
    return 0


def parse_change(text: str) -> tuple[float, dict]:
    """``'1.5:excitation.dc_voltage=12'`` -> (1.5, {'excitation.dc_voltage': 12.0})."""
    when, sep, assignment = text.partition(":")
    try:
        t = float(when)
    except ValueError:
        t = None
    if not sep or t is None:
        raise ValueError(f"--change {text!r}: expected T:NAME=VALUE, e.g. "
                         f"1.5:excitation.dc_voltage=12")
    name, value = parse_assignment(assignment)
    return t, {name: value}


# -- analyze -----------------------------------------------------------------------------------
def _overrides(args) -> dict:
    values = {}
    if getattr(args, "config", None):
        from mrig_sim.params import load_yaml  # noqa: PLC0415

        values.update(load_yaml(args.config))
    for text in getattr(args, "assignments", []) or []:
        name, value = parse_assignment(text)
        values[name] = value
    return values


def run_analysis(bag, plots=None, tolerances=(), settle=None, overrides=None):
    """(analysis, plot paths) of one bag; raises BagError / ValueError."""
    from mrig_sim.analysis.analyze import SETTLE_FRACTION, analyze, parse_tolerances  # noqa
    from mrig_sim.analysis.bagdata import read_bag  # noqa: PLC0415

    limits = parse_tolerances(tolerances)
    data = read_bag(bag, overrides)
    analysis = analyze(data, SETTLE_FRACTION if settle is None else settle, limits)
    paths = []
    if plots:
        from mrig_sim.analysis.plots import write_plots  # noqa: PLC0415

        paths = write_plots(analysis, plots)
        analysis.report["summary"]["plots"] = [str(p) for p in paths]
    return analysis, paths


def cmd_analyze(args: argparse.Namespace) -> int:
    from mrig_sim.analysis.analyze import format_table  # noqa: PLC0415

    analysis, paths = run_analysis(args.bag, args.plots, args.tolerance, args.settle,
                                   _overrides(args))
    if args.json:
        commands._print_json(analysis.report)
    else:
        print(format_table(analysis.report))
        for p in paths:
            print(f"plot: {p}")
    return 0 if analysis.report["summary"]["passed"] else 1


# -- compare -----------------------------------------------------------------------------------
def cmd_compare(args: argparse.Namespace) -> int:
    from mrig_sim.analysis.compare import Tolerances, compare_bags, format_report  # noqa

    tol = Tolerances.parse(args.rtol, args.atol)
    rep = compare_bags(args.bag, args.reference, args.mode, tol, args.ignore_parameters,
                       args.settle)
    if args.json:
        commands._print_json(rep)
    else:
        print(format_report(rep))
    return 0 if rep["passed"] else 1


# -- regen-references --------------------------------------------------------------------------
def cmd_regen_references(args: argparse.Namespace) -> int:
    from mrig_sim.analysis.references import regenerate  # noqa: PLC0415

    from .main import main  # noqa: PLC0415 - the runner of the reference commands

    names = args.only.split(",") if args.only else None
    for path in regenerate(args.out, main, names):
        size = sum(p.stat().st_size for p in path.iterdir())
        print(f"wrote {path} ({size / 1024:.1f} KiB)")
    print(f"wrote {Path(args.out) / 'README.md'}; review with 'git diff --stat {args.out}' "
          f"and commit")
    return 0


# -- demo --------------------------------------------------------------------------------------
def _unique(path: Path) -> Path:
    from mrig_sim.recording import unique_bag_path  # noqa: PLC0415

    return unique_bag_path(path)


def _demo_batch(out: Path, settings, quiet: bool) -> Path:
    from mrig_sim.recording.batch import write_batch_bag  # noqa: PLC0415
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415

    params = build_parameters(None, settings)
    bag = _unique(out / "batch_bag")
    progress = commands._progress_bar(DEMO_DURATION, quiet=quiet)
    try:
        write_batch_bag(bag, params, parse_profile(DEMO_PROFILE, DEMO_DURATION),
                        DEMO_DURATION, float(params["publish_rate"]), progress=progress)
    finally:
        if progress is not None:
            progress.close()
    return bag


def _require_netns() -> None:
    if os.environ.get("MRIG_SIM_NETNS") != "1":
        raise ValueError("mrig-sim demo --node starts a ROS node: run it inside a "
                         "loopback-only network namespace (tools/netns_run.sh, or 'make demo')")


def _demo_node(out: Path, settings, duration: float) -> Path:
    """Run the node for ``duration`` s (profile input, recording), stop it with SIGINT."""
    _require_netns()
    from mrig_sim.node.harness import NodeProcess, write_params_file  # noqa: PLC0415

    bag = _unique(out / "node_bag")
    # time.max_jump 1 s: on a loaded machine a timer stall is integrated in full instead of
    # clamped (the default 0.1 s would drop the rest and the angle would lag the truth)
    values = {"rate_input.source": "profile", "rate_input.profile": DEMO_PROFILE,
              "recording.enabled": True, "recording.path": str(bag), "time.max_jump": 1.0}
    values.update(parse_assignment(text) for text in settings)
    params_file = write_params_file(out / "node_params.yaml", values)
    print(f"demo: starting the node: python -m mrig_sim.node --ros-args --params-file "
          f"{params_file}", flush=True)
    with NodeProcess(params_file) as proc:
        if not proc.wait_for_output("mrig_gyro up", timeout=30.0):
            raise ValueError(f"the node did not start:\n{proc.output()[-2000:]}")
        print(f"demo: node up, recording {bag}; running {duration:g} s ...", flush=True)
        deadline = time.monotonic() + duration + 0.3
        while time.monotonic() < deadline:
            if not proc.alive():
                raise ValueError(f"the node exited early:\n{proc.output()[-2000:]}")
            time.sleep(0.1)
        rc = proc.stop(signal.SIGINT, timeout=15.0)
        if rc != 0:
            raise ValueError(f"the node exited with {rc} after SIGINT:\n"
                             f"{proc.output()[-2000:]}")
    if not (bag / "metadata.yaml").exists():
        raise ValueError(f"the node did not finalise {bag}")
    print("demo: node stopped (SIGINT), bag finalised", flush=True)
    return bag


def cmd_demo(args: argparse.Namespace) -> int:
    from mrig_sim.analysis.analyze import format_table  # noqa: PLC0415
    from mrig_sim.analysis.compare import compare_bags, format_report  # noqa: PLC0415

    if args.node:
        _require_netns()
    if not (args.duration > 0 and args.duration <= 3600):
        raise ValueError(f"--duration must be in (0, 3600] s, got {args.duration!r}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = list(DEMO_SETTINGS if not args.ideal else ()) + list(args.assignments)
    print(f"demo: rate profile {DEMO_PROFILE} ({DEMO_DURATION:g} s), parameters "
          f"{' '.join(settings) or 'defaults'}", flush=True)
    t0 = time.perf_counter()
    batch = _demo_batch(out, settings, args.quiet)
    print(f"demo: batch bag {batch} written in {time.perf_counter() - t0:.1f} s", flush=True)
    main_bag = batch
    if args.node:
        main_bag = _demo_node(out, settings, args.duration)
    analysis, paths = run_analysis(main_bag, out / "plots")
    print()
    print(format_table(analysis.report))
    print()
    for p in paths:
        print(f"plot: {p}")
    if args.node:
        print()
        print(format_report(compare_bags(main_bag, batch)))
    return 0


# -- registration ------------------------------------------------------------------------------
def register(sub: argparse._SubParsersAction, add_parameter_options) -> None:
    from mrig_sim.analysis.analyze import SETTLE_FRACTION, TOLERANCE_NAMES  # noqa: PLC0415

    p = sub.add_parser(
        "analyze", help="analyse a recorded bag against the analytic precession rate",
        description="Split a bag (node or simulate --out) into constant-rate segments and "
                    "parameter epochs; per segment print the true rate, the measured modal "
                    "precession rate, the analytic rate of eq. (4.7) on the recorded r, q "
                    "(eta*Omega and the nonlinear term), the drift (rad/s and deg/h, input-"
                    "rate equivalent), the scale factor and the angle error. --config/--set "
                    "supply or override the recorded parameters (a bag recorded by another "
                    "recorder, e.g. ros2 bag record, has none). Exit 1 when a --tolerance is "
                    "exceeded, 2 on an unreadable bag.",
        epilog="tolerance names: " + "; ".join(f"{k}: {v}" for k, v in TOLERANCE_NAMES.items()))
    p.add_argument("bag", metavar="BAGDIR", help="rosbag2 bag directory (or its .mcap)")
    p.add_argument("--json", action="store_true",
                   help="print JSON {segments: [...], summary: {...}}")
    p.add_argument("--plots", metavar="DIR", help="write PNG plots into DIR")
    p.add_argument("--tolerance", metavar="NAME=VALUE", action="append", default=[],
                   help="fail (exit 1) when exceeded, e.g. drift_deg_h=1, angle_error_rad=1e-3")
    p.add_argument("--settle", type=float, default=None, metavar="FRACTION",
                   help=f"fraction of each segment skipped before the fit (default "
                        f"{SETTLE_FRACTION})")
    add_parameter_options(p)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser(
        "compare", help="compare a bag with a reference bag (regression test)",
        description="Compare BAG with REFERENCE topic by topic and field by field (sample-"
                    "exact for two simulate bags; statistical, per constant-rate segment, when "
                    "a bag comes from the node). Reports the first and the worst differences; "
                    "exit 0 = no regression, 1 = regression, 2 = error.")
    p.add_argument("bag", metavar="BAG")
    p.add_argument("reference", metavar="REFERENCE")
    p.add_argument("--json", action="store_true", help="print the full report as JSON")
    p.add_argument("--rtol", action="append", default=[], metavar="[PATTERN=]VALUE",
                   help="relative tolerance for all fields, or for fields matching PATTERN "
                        "(fnmatch on TOPIC:FIELD or FIELD / statistic name); repeatable")
    p.add_argument("--atol", action="append", default=[], metavar="[PATTERN=]VALUE",
                   help="absolute tolerance, same syntax as --rtol")
    p.add_argument("--mode", choices=("auto", "exact", "statistical"), default="auto",
                   help="auto (default): exact for two simulate bags, else statistical")
    p.add_argument("--ignore-parameters", action="store_true",
                   help="do not count differing recorded parameters as a regression")
    p.add_argument("--settle", type=float, default=None, metavar="FRACTION",
                   help="settle fraction of the statistical comparison")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser(
        "regen-references", help="rewrite the regression suite's reference bags",
        description="Re-run every reference command (mrig_sim/analysis/references.py) and "
                    "replace the bags in --out (default test/data) plus its README.md. Use "
                    "after an intentional model change, then review and commit.")
    p.add_argument("--out", default="test/data", metavar="DIR")
    p.add_argument("--only", metavar="NAMES", help="comma-separated reference names")
    p.set_defaults(func=cmd_regen_references)

    p = sub.add_parser(
        "demo", help="the main job: steps profile -> bag -> analysis table and plots",
        description=f"Run the gyro under {DEMO_PROFILE} for {DEMO_DURATION:g} s (batch form; "
                    f"with --node also the ROS node, which needs a loopback-only network "
                    f"namespace), write the bag, print the analysis table and the plot files.")
    p.add_argument("--out", default="mrig_demo", metavar="DIR",
                   help="output directory for the bags and plots (default ./mrig_demo)")
    p.add_argument("--node", action="store_true",
                   help="also run the node for --duration seconds, analyse its bag and compare "
                        "it statistically with the batch bag")
    p.add_argument("--duration", type=float, default=DEMO_DURATION, metavar="SECONDS",
                   help=f"node run time (default {DEMO_DURATION:g})")
    p.add_argument("--ideal", action="store_true",
                   help="ideal disk without noise (default: density defect 1e-9, ARW)")
    p.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                   dest="assignments", help="extra parameter (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_demo)


