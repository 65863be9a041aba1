"""Benchmark of the offline bag pipeline: batch bag writing, analysis, plots, comparison.

    .venv/bin/python bench/bench_analysis.py [--duration 20] [--rate 200]

Prints wall times (this machine; two noisy cores here), bag sizes and the accuracy of the
analysis on the ideal disk (measured vs analytic precession rate).  No ROS graph is needed.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mrig_sim.analysis.analyze import analyze
from mrig_sim.analysis.bagdata import read_bag
from mrig_sim.analysis.compare import compare_bags
from mrig_sim.analysis.plots import write_plots
from mrig_sim.analysis.references import REFERENCES
from mrig_sim.params import ParameterSet
from mrig_sim.recording.batch import write_batch_bag
from mrig_sim.sensor.profiles import parse_profile

PROFILE = "steps:0@0,0.5@2,-0.5@5,1@8,-1@11,2@14,0@17"


def size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.iterdir())


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=200.0)
    args = ap.parse_args()
    profile = parse_profile(PROFILE, args.duration)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for label, params in (("ideal disk", ParameterSet()),
                              ("density defect 1e-9",
                               ParameterSet({"defects.density_amplitude": 1e-9}))):
            bag = root / label.replace(" ", "_")
            run, t_write = timed(write_batch_bag, bag, params, profile, args.duration,
                                 args.rate)
            data, t_read = timed(read_bag, bag)
            an, t_an = timed(analyze, data)
            _, t_plot = timed(write_plots, an, root / "plots")
            rerun = root / (bag.name + "_rerun")
            write_batch_bag(rerun, params, profile, args.duration, args.rate)
            rep, t_exact = timed(compare_bags, rerun, bag)
            rep_s, t_stat = timed(compare_bags, rerun, bag, "statistical")
            rel = max((abs(s["measured_precession_rate_rad_s"]
                           - s["analytic_precession_rate_rad_s"])
                       / abs(s["analytic_precession_rate_rad_s"]))
                      for s in an.report["segments"] if s["true_rate_rad_s"] != 0.0)
            rows.append((label, run, t_write, t_read, t_an, t_plot, t_exact, t_stat,
                         size(bag), rel, rep["passed"] and rep_s["passed"]))
        print(f"batch bag: {PROFILE}, {args.duration:g} s at {args.rate:g} Hz "
              f"({int(args.duration * args.rate) + 1} samples, 6 topics + diagnostics)")
        print(f"{'case':<22}{'write':>8}{'s/sim s':>9}{'read':>7}{'analyze':>9}{'plots':>7}"
              f"{'cmp exact':>10}{'cmp stat':>9}{'bag KiB':>9}{'|meas-ana|/ana':>16}")
        for (label, run, tw, tr, ta, tp, te, ts, nbytes, rel, ok) in rows:
            print(f"{label:<22}{tw:>7.2f}s{tw / args.duration:>9.3f}{tr:>6.2f}s{ta:>8.2f}s"
                  f"{tp:>6.2f}s{te:>9.2f}s{ts:>8.2f}s{nbytes / 1024:>9.0f}{rel:>16.2e}"
                  + ("" if ok else "  (rerun differs!)"))
        data_dir = Path(__file__).resolve().parent.parent / "test" / "data"
        for ref in REFERENCES:
            p = data_dir / ref.name
            if p.is_dir():
                print(f"reference bag test/data/{ref.name}: {size(p) / 1024:.1f} KiB")


if __name__ == "__main__":
    main()
