"""Fig. 21: modal precession rate [rad/s] versus the base rate Omega [rad/s], ideal and
defective disk, with the phase reduction and the lock-in bisection.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mrig_sim.analysis.figures.common import (
    CONTINUATION_NOTE,
    Context,
    MeasureOptions,
    defect_label,
    footer,
    point_label,
    point_notes,
    pyplot,
    rates,
    save_figure,
    window_text,
)
from mrig_sim.dynamics.limit_cycle import (
    adler_epsilon,
    drift_amplitude,
    pair_split_hz,
    phase_reduction_for,
)
from mrig_sim.dynamics.model import GyroModel


def plan_21(ctx: Context) -> dict:
    grid = ctx.settings.omega_grid
    pts = [({}, w) for w in grid]
    s = ctx.settings
    tasks = {"ideal": ctx.chain(ctx.ideal, pts), "defective": ctx.chain(ctx.defective, pts),
             "lockin": ("lockin", {"params": ctx.defective.as_dict(), "basis": ctx.basis,
                                   "settings": MeasureOptions(s), "omega_max": max(grid),
                                   "iterations": s.lockin_iterations})}
    return tasks


def draw_21(ctx: Context, results: dict, path: Path) -> dict:
    plt = pyplot()
    ideal, defect, lock = results["ideal"], results["defective"], results["lockin"]
    model = GyroModel.from_parameters(ctx.ideal, basis=ctx.basis)
    c = model.coefficients
    omega = np.array(ctx.settings.omega_grid)
    fine = np.linspace(0.0, omega.max(), 400)
    eps, eps_sd, eps_n = adler_epsilon(defect)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    ax = axes[0]
    ax.plot(fine, c.eta * fine, "k-", lw=1, label="eta Omega (free, q = 0)")
    ax.plot(omega, rates(ideal), "o", color="C0", ms=5, label="measured, ideal disk")
    ax.plot(omega, [p["eq47"] for p in ideal], "+", color="C0", ms=9,
            label="eq. 4.7 with cycle-mean r q, ideal")
    ax.plot(omega, rates(defect), "s", color="C3", ms=5,
            label=f"measured, {defect_label(ctx.defective)}")
    ax.plot(omega, [p["eq47"] for p in defect], "x", color="C3", ms=7,
            label="eq. 4.7 with cycle-mean r q, defective")
    red = phase_reduction_for(ctx.defective, ctx.basis)
    if red is not None:
        ax.plot(fine, [red.mean_rate(w) for w in fine], "--", color="C3", lw=1,
                label=f"phase reduction dtheta/dt = eta Omega + F(theta), max|F| = "
                      f"{drift_amplitude(red):.3f} rad/s")
    if math.isfinite(lock["upper_rad_s"]):
        ax.axvspan(0.0, lock["upper_rad_s"], color="C3", alpha=0.08)
    ax.set_xlabel("base rate Omega [rad/s]")
    ax.set_ylabel("modal precession rate d theta/dt [rad/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("(a) precession rate (shaded: defective disk locked in)", fontsize=10)
    ax = axes[1]
    ax.axhline(1.0, color="k", lw=1)
    ax.plot(omega, [p["ratio"] for p in ideal], "o-", color="C0", label="ideal disk")
    ax.plot(omega, [p["ratio"] for p in defect], "s-", color="C3",
            label=defect_label(ctx.defective))
    ax.set_xlabel("base rate Omega [rad/s]")
    ax.set_ylabel("measured rate / (eta Omega)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("(b) ratio to eta Omega", fontsize=10)
    fig.suptitle(f"Fig. 21 (our model): precession rate vs base rate, "
                 f"{point_label(ctx.operating, GyroModel.from_parameters(ctx.operating, basis=ctx.basis).coefficients)}"
                 f"\n{'paper point' if ctx.operating_info['uses_paper_point'] else 'working point (paper point does not oscillate in our model, see Fig. 20)'}"
                 f"; eta = {c.eta:.6f}", fontsize=10)
    footer(fig, CONTINUATION_NOTE + "; defective: " + window_text(defect)
            + f"; lock-in |Omega| in [{lock['lower_rad_s']:.3f}, {lock['upper_rad_s']:.3f}] "
            f"rad/s (bisection, {lock['window_s']:.0f} s windows; phase reduction "
            f"{red.lock_in_rate if red is not None else math.nan:.3f} rad/s; Adler fit "
            f"eps = {eps:.3f} rad/s)")
    fig.tight_layout(rect=(0, 0.04, 1, 0.92))
    save_figure(fig, path)
    ideal_ratios = [p["ratio"] for p in ideal if p["status"] == "ok"]
    return {
        "eta": c.eta, "omega_grid_rad_s": list(omega),
        "ideal": point_notes(ideal), "defective": point_notes(defect),
        "defect": defect_label(ctx.defective),
        "ideal_ratio_min": float(np.min(ideal_ratios)) if ideal_ratios else math.nan,
        "ideal_ratio_max": float(np.max(ideal_ratios)) if ideal_ratios else math.nan,
        "adler_epsilon_rad_s": eps, "adler_epsilon_std_rad_s": eps_sd, "adler_points": eps_n,
        "adler_lockin_omega_rad_s": eps / abs(c.eta) if math.isfinite(eps) else math.nan,
        "lockin_omega_rad_s": [lock["lower_rad_s"], lock["upper_rad_s"]],
        "lockin_window_s": lock["window_s"],
        "split_hz": pair_split_hz(ctx.defective, ctx.basis),
        "phase_reduction_drift_amplitude_rad_s": drift_amplitude(red),
        "phase_reduction_lockin_omega_rad_s": red.lock_in_rate if red is not None else None,
        "phase_reduction_rates": [red.mean_rate(w) if red is not None else math.nan
                                  for w in omega],
    }
