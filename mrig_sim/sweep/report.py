"""Sweep outputs beside results.parquet: summary.json, the stdout table and the figures.

* ``summary.json`` -- ``yield`` (passed / runs) with its 95 % Wilson interval, the counts
  per status, and per numeric metric the count of finite values, the mean and the quantiles
  :data:`QUANTILES` (NaN -> null).
* ``histograms.png`` -- one histogram per numeric metric (log10 axis when the values are
  positive and span more than two decades), limits as vertical lines.
* ``yield_vs_tolerance.png`` -- first panel: yield against each limit's upper bound (every
  other limit held); then one panel per normal or lognormal parameter: the yield of the runs
  whose sampled value is within a tolerance ``t`` (``|x - mean|`` for normal, ``x`` itself for
  lognormal amplitudes) against t, i.e. the yield a tighter fabrication tolerance would give.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pyarrow as pa

from .spec import NUMERIC_METRICS, SweepSpec

QUANTILES = (0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99)
SUMMARY = "summary.json"
#: z of a two-sided 95 % interval
Z95 = 1.959963984540054


def wilson_interval(passed: int, total: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if total == 0:
        return math.nan, math.nan
    p = passed / total
    den = 1.0 + z * z / total
    centre = (p + z * z / (2 * total)) / den
    half = z * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / den
    lo = 0.0 if passed == 0 else max(0.0, centre - half)
    hi = 1.0 if passed == total else min(1.0, centre + half)
    return lo, hi


def _finite(values: np.ndarray) -> np.ndarray:
    return values[np.isfinite(values)]


def _json_number(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def summarize(spec: SweepSpec, table: pa.Table) -> dict:
    """The content of summary.json."""
    n = table.num_rows
    passed = int(np.count_nonzero(table.column("pass").to_numpy(zero_copy_only=False)))
    status = table.column("status").to_pylist()
    counts = {s: status.count(s) for s in sorted(set(status))}
    lo, hi = wilson_interval(passed, n)
    metrics = {}
    for name in (m for m in spec.metrics if m in NUMERIC_METRICS):
        v = _finite(table.column(name).to_numpy(zero_copy_only=False).astype(float))
        q = np.quantile(v, QUANTILES) if v.size else [math.nan] * len(QUANTILES)
        metrics[name] = {"finite": int(v.size),
                         "mean": _json_number(float(np.mean(v))) if v.size else None,
                         "quantiles": {f"{p:g}": _json_number(float(x))
                                       for p, x in zip(QUANTILES, q, strict=True)}}
    return {"runs": n, "passed": passed, "yield": passed / n if n else None,
            "yield_ci95": [_json_number(lo), _json_number(hi)], "status_counts": counts,
            "limits": {m: [_json_number(a), _json_number(b)] for m, a, b in spec.limits},
            "metrics": metrics, "spec_digest": spec.digest()}


def write_summary(out: Path, summary: dict) -> Path:
    path = out / SUMMARY
    tmp = path.with_name(f".{SUMMARY}.tmp")
    tmp.write_text(json.dumps(summary, indent=2, sort_keys=True, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return path


def _fmt(x: float | None) -> str:
    return "nan" if x is None else f"{x:.4g}"


def summary_table(spec: SweepSpec, summary: dict) -> str:
    """The table printed on stdout (yield, then one row per metric)."""
    n, k = summary["runs"], summary["passed"]
    lo, hi = summary["yield_ci95"]
    limits = {m: (a, b) for m, a, b in spec.limits}
    lines = [f"yield  {summary['yield']:.4f}  ({k} / {n} pass; 95 % CI {_fmt(lo)}-{_fmt(hi)})",
             "status " + ", ".join(f"{s} {c}" for s, c in summary["status_counts"].items()),
             f"{'metric':<24} {'limit':<22} {'p1':>10} {'p50':>10} {'p99':>10} {'finite':>7}"]
    for name, m in summary["metrics"].items():
        a, b = limits.get(name, (math.nan, math.nan))
        lim = (f"[{'-inf' if math.isnan(a) else f'{a:g}'}, "
               f"{'inf' if math.isnan(b) else f'{b:g}'}]") if name in limits else "-"
        q = m["quantiles"]
        lines.append(f"{name:<24} {lim:<22} {_fmt(q['0.01']):>10} {_fmt(q['0.5']):>10} "
                     f"{_fmt(q['0.99']):>10} {m['finite']:>7}")
    return "\n".join(lines)


def _pyplot():
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def _log_axis(v: np.ndarray) -> bool:
    return v.size > 1 and bool(np.all(v > 0)) and float(v.max() / v.min()) > 100.0


def plot_histograms(spec: SweepSpec, table: pa.Table, path: Path) -> Path:
    plt = _pyplot()
    names = [m for m in spec.metrics if m in NUMERIC_METRICS]
    limits = {m: (a, b) for m, a, b in spec.limits}
    cols = min(3, max(1, len(names)))
    rows = max(1, math.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, 3.4 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        v = _finite(table.column(name).to_numpy(zero_copy_only=False).astype(float))
        if v.size == 0:
            ax.text(0.5, 0.5, "no finite values", ha="center", transform=ax.transAxes)
        elif _log_axis(v):
            ax.hist(np.log10(v), bins=40, color="C0")
            ax.set_xlabel(f"log10 {name}")
            for b in limits.get(name, ()):
                if math.isfinite(b) and b > 0:
                    ax.axvline(math.log10(b), color="C3", ls="--")
        else:
            ax.hist(v, bins=40, color="C0")
            ax.set_xlabel(name)
            for b in limits.get(name, ()):
                if math.isfinite(b):
                    ax.axvline(b, color="C3", ls="--")
        ax.set_ylabel("runs")
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle(f"{table.num_rows} runs; dashed: limits")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _passes_except(spec: SweepSpec, table: pa.Table, skip: str) -> np.ndarray:
    ok = np.array([s == "ok" for s in table.column("status").to_pylist()], dtype=bool)
    for name, lo, hi in spec.limits:
        if name == skip:
            continue
        v = table.column(name).to_numpy(zero_copy_only=False).astype(float)
        good = np.isfinite(v)
        if not math.isnan(lo):
            good &= v >= lo
        if not math.isnan(hi):
            good &= v <= hi
        ok &= good
    return ok


def plot_yield(spec: SweepSpec, table: pa.Table, path: Path) -> Path:
    plt = _pyplot()
    n = table.num_rows
    tolerance = [(name, dist) for name, dist in spec.vary if dist.kind in ("normal", "lognormal")]
    panels = 1 + len(tolerance)
    cols = min(3, panels)
    rows = math.ceil(panels / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.6 * rows), squeeze=False)
    left = axes.flat[0]
    for i, (name, lo, hi) in enumerate(spec.limits):
        v = table.column(name).to_numpy(zero_copy_only=False).astype(float)
        base = _passes_except(spec, table, name) & np.isfinite(v)
        if not math.isnan(lo):
            base &= v >= lo
        vals = np.sort(v[base])
        if vals.size == 0:
            continue
        left.step(vals, np.arange(1, vals.size + 1) / n, where="post", color=f"C{i}", label=name)
        if math.isfinite(hi):
            left.axvline(hi, color=f"C{i}", ls="--", lw=0.8)
        if _log_axis(vals):
            left.set_xscale("log")
    left.set_xlabel("upper limit of the metric (dashed: the SPEC's)")
    left.set_ylabel("yield")
    left.set_title("yield against a limit", fontsize=10)
    passed = table.column("pass").to_numpy(zero_copy_only=False).astype(bool)
    first = max(10, n // 20)        # fewer runs within t than this: too noisy to draw
    for ax, (name, dist) in zip(list(axes.flat)[1:], tolerance, strict=False):
        x = table.column(name).to_numpy(zero_copy_only=False).astype(float)
        dev = np.abs(x - dist.args[0]) if dist.kind == "normal" else np.abs(x)
        order = np.argsort(dev)
        tol, good = dev[order], passed[order]
        curve = np.cumsum(good) / np.arange(1, n + 1)
        ax.plot(tol[first - 1:], curve[first - 1:], color="C2")
        if _log_axis(tol[tol > 0]):
            ax.set_xscale("log")
        ax.set_xlabel(f"tolerance t: {'|x - mean|' if dist.kind == 'normal' else 'x'} <= t")
        ax.set_ylabel("yield of the runs within t")
        ax.set_title(name, fontsize=10)
    for ax in list(axes.flat)[:panels]:
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[panels:]:
        ax.axis("off")
    fig.suptitle(f"{n} runs, yield {np.mean(passed):.3f}", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_outputs(out: Path, spec: SweepSpec, table: pa.Table) -> dict:
    """summary.json, histograms.png and yield_vs_tolerance.png in ``out``; returns the summary."""
    summary = summarize(spec, table)
    write_summary(out, summary)
    plot_histograms(spec, table, out / "histograms.png")
    plot_yield(spec, table, out / "yield_vs_tolerance.png")
    return summary
