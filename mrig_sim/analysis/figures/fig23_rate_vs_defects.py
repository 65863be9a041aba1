"""Fig. 23: deviation of the precession rate from the ideal disk [rad/s] versus the defect
amplitudes d_E and d_rho [1], with the phase reduction.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from mrig_sim.analysis.figures.common import (
    CONTINUATION_NOTE,
    FIG23_RATES,
    Context,
    footer,
    point_label,
    point_notes,
    pyplot,
    rates,
    save_figure,
    window_text,
)
from mrig_sim.dynamics.limit_cycle import drift_amplitude, pair_split_hz, phase_reduction_for
from mrig_sim.dynamics.model import GyroModel


def _defect_grids(ctx: Context) -> dict[str, np.ndarray]:
    n = ctx.settings.defect_points
    return {"defects.stiffness_amplitude": np.linspace(0.0, 1.5e-5, n),
            "defects.density_amplitude": np.linspace(0.0, 1.5e-6, n)}


def plan_23(ctx: Context) -> dict:
    tasks = {}
    for name, grid in _defect_grids(ctx).items():
        for w in FIG23_RATES:
            tasks[(name, w)] = ctx.chain(ctx.ideal, [({name: float(d)}, w) for d in grid])
    return tasks


def draw_23(ctx: Context, results: dict, path: Path) -> dict:
    plt = pyplot()
    grids = _defect_grids(ctx)
    c = ctx.coeffs
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {}
    for ax, (name, grid), label in zip(axes, grids.items(), ("d_E", "d_rho"), strict=True):
        sub: dict = {}
        kappas = []
        for i, w in enumerate(FIG23_RATES):
            pts = results[(name, w)]
            ref = pts[0]["rate"] if grid[0] == 0.0 else c.eta * w
            dev = rates(pts) - ref
            color = f"C{i}"
            ax.plot(grid, dev, "o-", color=color, ms=4, label=f"Omega = {w:g} rad/s")
            kap = [math.sqrt(max(p["eta_rate"] ** 2 - p["rate"] ** 2, 0.0)) / d
                   for p, d in zip(pts, grid, strict=True)
                   if d > 0 and p["status"] == "ok" and p["half_turns"] >= 1]
            kappas += kap
            locked = [float(d) for p, d in zip(pts, grid, strict=True) if p["locked"]]
            sub[f"{w:g}"] = {"deviation_rad_s": list(dev), "ideal_rate": ref,
                             "points": point_notes(pts, name),
                             "first_locked_defect": min(locked) if locked else None}
        reds = [phase_reduction_for(ctx.ideal.updated({name: float(d)}), ctx.basis)
                for d in grid]
        drift = [drift_amplitude(r) for r in reds]
        top = reds[-1]
        fine = np.linspace(0.0, grid[-1], 301)
        for i, w in enumerate(FIG23_RATES):
            pred = [(r.mean_rate(w) if r is not None else math.nan) - c.eta * w for r in reds]
            sub[f"{w:g}"]["phase_reduction_deviation_rad_s"] = pred
            if top is not None and grid[-1] > 0:      # F is linear in the defect amplitude
                line = [replace(top, drift=top.drift * (d / grid[-1])).mean_rate(w) - c.eta * w
                        for d in fine]
                ax.plot(fine, line, "--", color=f"C{i}", lw=1)
        sub["phase_reduction_drift_amplitude_rad_s"] = drift
        nz = [(f, d) for f, d in zip(drift, grid, strict=True) if d > 0 and math.isfinite(f)]
        if nz:
            sub["phase_reduction_drift_per_unit_defect_rad_s"] = float(nz[-1][0] / nz[-1][1])
        if kappas:
            sub["adler_kappa_rad_s"] = float(np.median(kappas))
            sub["adler_kappa_spread"] = [float(np.min(kappas)), float(np.max(kappas))]
        ax.set_xlabel(f"defect amplitude {label} [1]")
        ax.set_ylabel("rate - ideal-disk rate [rad/s] (> 0: slower, eta < 0)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        per_unit = sub.get("phase_reduction_drift_per_unit_defect_rad_s", math.nan)
        ax.set_title(f"({'a' if label == 'd_E' else 'b'}) versus {label} (dashed: phase "
                     f"reduction, max|F| = {per_unit:.3g} rad/s x {label})", fontsize=9)
        sub["grid"] = list(grid)
        sub["split_hz_at_max"] = pair_split_hz(ctx.ideal.updated({name: float(grid[-1])}),
                                           ctx.basis)
        notes[label] = sub
    op = ctx.operating
    fig.suptitle(f"Fig. 23 (our model): deviation of the precession rate from the ideal disk vs "
                 f"defects, {point_label(op, GyroModel.from_parameters(op, basis=ctx.basis).coefficients)}"
                 f"\n(defect angles {op['defects.stiffness_angle']:g}, "
                 f"{op['defects.density_angle']:g} rad; -eta Omega: locked in)", fontsize=10)
    footer(fig, CONTINUATION_NOTE + "; " + window_text(
        [p for v in results.values() for p in v]))
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))
    save_figure(fig, path)
    return notes
