"""Fig. 22: modal precession rate [rad/s] versus the AC voltage dW [V] and the DC voltage
W [V] at Omega = 10 rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mrig_sim.analysis.figures.common import (
    CONTINUATION_NOTE,
    PAPER_RATE,
    Context,
    defect_label,
    footer,
    point_notes,
    pyplot,
    rates,
    save_figure,
    window_text,
)
from mrig_sim.dynamics import analytic
from mrig_sim.dynamics.limit_cycle import drift_amplitude, phase_reduction_for
from mrig_sim.dynamics.tongue import centre_steady_amplitude, threshold_dc_voltage


def _gap_limit(inside: Callable[[float], bool], good: float, bad: float) -> float:
    """Bisection between a voltage whose steady state lies inside the gap and one beyond it."""
    if inside(bad):
        return bad
    for _ in range(14):
        mid = 0.5 * (good + bad)
        if inside(mid):
            good = mid
        else:
            bad = mid
    return good


def _sweep_grids(ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """dW grid at the working W and W grid at the working dW for Fig. 22.

    From just above the threshold (or, with the pump at the tongue centre, from where the
    stable steady amplitude comes back inside the gap) to where it reaches 0.9 of the gap.
    """
    if ctx.sweep_grids is not None:
        return ctx.sweep_grids
    op = ctx.operating
    dc, ac = op["excitation.dc_voltage"], op["excitation.ac_voltage"]
    s = ctx.settings
    c = ctx.coeffs
    ac_lo = max(1.1 * analytic.starting_ac_voltage(c, dc), 0.1)
    ac_hi = max(10.0, 2.5 * ac)
    dc_lo = max(1.1 * threshold_dc_voltage(c, ac), 0.5)
    dc_hi = max(20.0, 2.0 * dc)
    if op["excitation.detuning_mode"] == "tongue_center":
        def ok(v: float) -> bool:
            return centre_steady_amplitude(c, *v) <= 0.9      # nan compares False

        if ok((dc, ac)):
            ac_hi = _gap_limit(lambda v: ok((dc, v)), ac, ac_hi)
            dc_lo = _gap_limit(lambda v: ok((v, ac)), dc, dc_lo)
    ctx.sweep_grids = (np.linspace(ac_lo, ac_hi, s.ac_points),
                       np.linspace(dc_lo, dc_hi, s.dc_points))
    return ctx.sweep_grids


def plan_22(ctx: Context) -> dict:
    ac_grid, dc_grid = _sweep_grids(ctx)
    tasks = {}
    for name, p in (("ideal", ctx.ideal), ("defective", ctx.defective)):
        tasks[("ac", name)] = ctx.chain(p, [({"excitation.ac_voltage": float(v)}, PAPER_RATE)
                                            for v in ac_grid])
        tasks[("dc", name)] = ctx.chain(p, [({"excitation.dc_voltage": float(v)}, PAPER_RATE)
                                            for v in dc_grid])
    return tasks


def draw_22(ctx: Context, results: dict, path: Path) -> dict:
    plt = pyplot()
    ac_grid, dc_grid = _sweep_grids(ctx)
    c = ctx.coeffs
    eta_rate = c.eta * PAPER_RATE
    op = ctx.operating
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {"eta_rate": eta_rate, "omega_rad_s": PAPER_RATE}
    for ax, key, grid, xlabel, fixed in (
            (axes[0], "ac", ac_grid, "AC voltage dW [V]",
             f"W = {op['excitation.dc_voltage']:g} V"),
            (axes[1], "dc", dc_grid, "DC voltage W [V]",
             f"dW = {op['excitation.ac_voltage']:g} V")):
        ax.axhline(eta_rate, color="k", lw=1, label="eta Omega (free, q = 0)")
        for name, color, marker in (("ideal", "C0", "o"), ("defective", "C3", "s")):
            pts = results[(key, name)]
            label = "ideal disk" if name == "ideal" else defect_label(ctx.defective)
            ax.plot(grid, rates(pts), marker + ("-" if name == "ideal" else ""), color=color,
                    ms=4 if name == "ideal" else 6, label=f"measured, {label}")
            name_key = "excitation.ac_voltage" if key == "ac" else "excitation.dc_voltage"
            if name == "ideal":
                ax.plot(grid, [p["eq47"] for p in pts], "+", color=color, ms=8,
                        label=f"eq. 4.7 with cycle-mean r q, {label}")
            else:
                reds = [phase_reduction_for(ctx.defective.updated({name_key: float(v)}),
                                            ctx.basis) for v in grid]
                pred = [r.mean_rate(PAPER_RATE) if r is not None else math.nan for r in reds]
                ax.plot(grid, pred, "--", color="k", lw=1,
                        label=f"phase reduction eta Omega + F(theta), mean, {label}")
                notes[f"{key}_defective_phase_reduction_rate"] = pred
                notes[f"{key}_defective_drift_amplitude_rad_s"] = [drift_amplitude(r)
                                                                   for r in reds]
            bad = [g for g, p in zip(grid, pts, strict=True) if p["status"] != "ok"]
            for g in bad:
                ax.axvline(g, color=color, alpha=0.3, lw=4)
            notes[f"{key}_{name}"] = point_notes(pts, name_key)
            if name == "defective":
                notes[f"{key}_defective_adler_epsilon"] = [
                    math.sqrt(max(p["eta_rate"] ** 2 - p["rate"] ** 2, 0.0))
                    if p["status"] == "ok" and p["half_turns"] >= 1 else math.nan for p in pts]
        ax.set_xlabel(xlabel)
        ax.set_ylabel("modal precession rate d theta/dt [rad/s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
        ax.set_title(f"({'a' if key == 'ac' else 'b'}) versus {xlabel.split(' [')[0]}, {fixed}"
                     " (grey bands: no oscillation / contact)", fontsize=9)
    mode = ("pump at the tongue centre" if op["excitation.detuning_mode"] == "tongue_center"
            else f"sigma1 = {op['excitation.detuning']:.3g}")
    fig.suptitle(f"Fig. 22 (our model): precession rate vs excitation voltages, Omega = "
                 f"{PAPER_RATE:g} rad/s, {mode}, Q = {op['resonator.quality_factor']:g}"
                 f"\n{'paper point' if ctx.operating_info['uses_paper_point'] else 'working point (the paper sigma1 = -6.5e-4 lies outside our tongue)'}",
                 fontsize=10)
    footer(fig, CONTINUATION_NOTE + "; defective: "
            + window_text(results[("ac", "defective")] + results[("dc", "defective")]))
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))
    save_figure(fig, path)
    for key in ("ac", "dc"):
        r = [p["ratio"] for p in results[(key, "ideal")] if p["status"] == "ok"]
        rd = [p["ratio"] for p in results[(key, "defective")] if p["status"] == "ok"]
        notes[f"{key}_ideal_ratio_range"] = [min(r), max(r)] if r else None
        notes[f"{key}_defective_ratio_range"] = [min(rd), max(rd)] if rd else None
    notes["ac_grid_V"] = list(ac_grid)
    notes["dc_grid_V"] = list(dc_grid)
    return notes
