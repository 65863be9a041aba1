"""Fig. 17: transition curves of the principal parametric tongue (closed form 4.12), pump
frequency [MHz] versus W [V] for several dW and versus dW [V] for several W.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mrig_sim.analysis.figures.common import (
    FIG17_VOLTAGES,
    PAPER_DETUNING,
    Context,
    footer,
    mhz,
    pyplot,
    save_figure,
)
from mrig_sim.dynamics import analytic
from mrig_sim.dynamics.tongue import (
    closed_form_threshold_ac,
    pump_frequency_hz,
    tongue_center,
    tongue_edges,
    tongue_outline,
)


def plan_17(ctx: Context) -> dict:
    return {}



def draw_17(ctx: Context, results: dict, path: Path) -> dict:
    plt = pyplot()
    c = ctx.coeffs
    s = ctx.settings
    top_ac, top_dc = 40.0, 60.0
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {"curves_dc": {}, "curves_ac": {}}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, ac in enumerate(FIG17_VOLTAGES):
        volts, lo, hi, th = tongue_outline(c, None, ac, top_dc, s.tongue_points)
        if len(volts):
            x = mhz(pump_frequency_hz(c, np.concatenate([lo[::-1], hi])))
            axes[0].plot(x, np.concatenate([volts[::-1], volts]), color=colors[i],
                         label=f"dW = {ac:g} V")
        notes["curves_dc"][f"{ac:g}"] = {
            "threshold_dc_voltage_V": th,
            "tip_pump_hz": float(pump_frequency_hz(c, lo[0])) if len(volts) else None}
    sig_grid = None
    for i, dc in enumerate(FIG17_VOLTAGES):
        volts, lo, hi, th = tongue_outline(c, dc, None, top_ac, s.tongue_points)
        if not len(volts):
            notes["curves_ac"][f"{dc:g}"] = {"threshold_ac_voltage_V": th}
            continue
        x = mhz(pump_frequency_hz(c, np.concatenate([lo[::-1], hi])))
        axes[1].plot(x, np.concatenate([volts[::-1], volts]), color=colors[i],
                     label=f"W = {dc:g} V")
        # the same curve from analytic.transition_ac_voltage on a pump-frequency grid
        sig_grid = np.linspace(lo[-1], hi[0], max(8, s.tongue_points // 12))
        tr = np.array([analytic.transition_ac_voltage(c, dc, x_, ac_max=top_ac)
                       for x_ in sig_grid])
        axes[1].plot(mhz(pump_frequency_hz(c, sig_grid)), tr, ".", color=colors[i], ms=4)
        w20 = tongue_edges(c, dc, 20.0)
        notes["curves_ac"][f"{dc:g}"] = {
            "threshold_ac_voltage_V": th, "tip_detuning": float(lo[0]),
            "tip_pump_hz": float(pump_frequency_hz(c, lo[0])),
            "closed_form_ac_voltage_V": closed_form_threshold_ac(c, dc),
            "edges_hz_at_dW_20V": [float(pump_frequency_hz(c, w20[0])),
                                   float(pump_frequency_hz(c, w20[1]))]
            if math.isfinite(w20[0]) else None,
            "transition_grid_min_V": float(np.nanmin(tr)) if np.any(np.isfinite(tr))
            else None}
    paper_hz = mhz(pump_frequency_hz(c, PAPER_DETUNING))
    f_hz = c.omega / (2 * math.pi)
    for ax, top in ((axes[0], top_dc), (axes[1], top_ac)):
        ax.axvline(paper_hz, color="k", ls=":", lw=1)
        ax.text(paper_hz, 0.98 * top, " paper sigma1 = -6.5e-4", fontsize=7, va="top",
                rotation=90)
        ax.axvline(mhz(2.0 * f_hz), color="0.6", ls="--", lw=0.8)
        ax.set_xlabel("pump frequency Lambda/2pi [MHz]")
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.set_ylim(0, top)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_ylabel("DC voltage W [V]")
    axes[0].set_title("(a) tongues in (Lambda, W) for several dW", fontsize=10)
    axes[1].set_ylabel("AC voltage dW [V]")
    axes[1].set_title("(b) tongues in (Lambda, dW) for several W "
                      "(dots: transition_ac_voltage)", fontsize=10)
    dc, ac = ctx.params["excitation.dc_voltage"], ctx.params["excitation.ac_voltage"]
    e = c.electrostatic
    center = tongue_center(c, dc, ac)
    lo, hi = tongue_edges(c, dc, ac)
    wide_lo, wide_hi = tongue_edges(c, dc, 20.0)
    th = analytic.starting_ac_voltage(c, dc)
    notes.update({
        "mechanical_frequency_hz": f_hz, "twice_frequency_hz": 2.0 * f_hz,
        "electrostatic_per_V2": e, "damping_1_over_Q": c.damping,
        "at": {"dc_voltage_V": dc, "ac_voltage_V": ac},
        "tongue_center_detuning": center,
        "tongue_center_minus_eP0": -e * c.with_voltages(dc, ac).voltage_squared[0],
        "tongue_center_hz": float(pump_frequency_hz(c, center)),
        "tongue_edges_detuning": [lo, hi],
        "tongue_edges_hz": [float(pump_frequency_hz(c, lo)), float(pump_frequency_hz(c, hi))],
        "tongue_width_detuning": hi - lo,
        "tongue_width_hz": float(pump_frequency_hz(c, hi) - pump_frequency_hz(c, lo)),
        "tongue_width_hz_at_dW_20V": float(pump_frequency_hz(c, wide_hi)
                                           - pump_frequency_hz(c, wide_lo)),
        "tongue_edges_hz_at_dW_20V": [float(pump_frequency_hz(c, wide_lo)),
                                      float(pump_frequency_hz(c, wide_hi))],
        "threshold_ac_voltage_V": th,
        "closed_form_threshold_ac_voltage_V": closed_form_threshold_ac(c, dc),
        "paper_detuning_pump_hz": float(pump_frequency_hz(c, PAPER_DETUNING)),
        "paper_detuning_transition_ac_voltage_V": float(
            analytic.transition_ac_voltage(c, dc, PAPER_DETUNING)),
        "paper_axis_range_hz": [9.04e6, 9.06e6],
    })
    fig.suptitle(f"Fig. 17 (our model): transition curves of the principal parametric tongue, "
                 f"ideal disk, Q = {ctx.params['resonator.quality_factor']:g}, "
                 f"f = {f_hz / 1e6:.6f} MHz\n"
                 f"W = {dc:g} V, dW = {ac:g} V: centre {notes['tongue_center_hz'] / 1e6:.6f} MHz,"
                 f" width {notes['tongue_width_hz']:.0f} Hz; threshold dW {th:.3f} V at W = "
                 f"{dc:g} V (eq. 4.12)", fontsize=10)
    footer(fig, "inside a tongue the rest state is unstable and oscillations build up "
                 "(closed form 4.12, pump detuning fixed); dashed grey: 2f; dotted: the paper's "
                 "sigma1; the tongues lean to low frequency because the mean of V^2 (P0) grows "
                 "with W and dW")
    fig.tight_layout(rect=(0, 0.03, 1, 0.93))
    save_figure(fig, path)
    return notes
