"""Fig. 18: amplitude-frequency response (max|C| [gap fraction] versus pump frequency [MHz]),
stable branches solid, unstable dashed.
"""

from __future__ import annotations

import math
from pathlib import Path

from mrig_sim.analysis.figures.common import (
    FIG18_AC,
    FIG18_AC_LIST,
    FIG18_DC,
    FIG18_DC_LIST,
    PAPER_DETUNING,
    Context,
    footer,
    mhz,
    pyplot,
    save_figure,
)
from mrig_sim.dynamics import analytic
from mrig_sim.dynamics.tongue import (
    detuned_coefficients,
    pump_frequency_hz,
    tongue_center,
    tongue_edges,
)


def plan_18(ctx: Context) -> dict:
    s = ctx.settings
    tasks = {}
    for dc in FIG18_DC_LIST:
        tasks[("a", dc)] = ("frf", {"coeffs": ctx.coeffs, "dc": dc, "ac": FIG18_AC,
                                    "coarse": s.frf_coarse, "fine": s.frf_fine})
    for ac in FIG18_AC_LIST:
        tasks[("b", ac)] = ("frf", {"coeffs": ctx.coeffs, "dc": FIG18_DC, "ac": ac,
                                    "coarse": s.frf_coarse, "fine": s.frf_fine})
    return tasks


def _draw_branches(ax, coeffs, branches, color, label) -> dict:
    ax.plot([], [], "-", color=color, label=label)
    stable_pts = [p for br in branches for p in br if p.stable]
    for br in branches:
        if len(br) == 1:
            p = br[0]
            ax.plot(mhz(pump_frequency_hz(coeffs, p.detuning)), p.amplitude,
                    "o" if p.stable else "x", color=color, ms=3)
            continue
        start = 0
        for k in range(1, len(br) + 1):        # runs of equal stability, drawn as one line
            if k == len(br) or br[k].stable != br[start].stable:
                run = br[start:min(k + 1, len(br))]
                ax.plot(mhz(pump_frequency_hz(coeffs, [p.detuning for p in run])),
                        [p.amplitude for p in run], "-" if br[start].stable else "--",
                        color=color)
                start = k
    if not stable_pts:
        return {"peak_amplitude": math.nan, "stable_range_hz": None,
                "unstable_points": sum(len(b) for b in branches)}
    peak = max(stable_pts, key=lambda p: p.amplitude)
    sig = [p.detuning for p in stable_pts]
    return {"peak_amplitude": peak.amplitude,
            "peak_pump_hz": float(pump_frequency_hz(coeffs, peak.detuning)),
            "stable_range_hz": [float(pump_frequency_hz(coeffs, min(sig))),
                                float(pump_frequency_hz(coeffs, max(sig)))]}


def draw_18(ctx: Context, results: dict, path: Path) -> dict:
    plt = pyplot()
    c = ctx.coeffs
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    notes: dict = {"a": {}, "b": {}}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for panel, ax, keys in (("a", axes[0], FIG18_DC_LIST), ("b", axes[1], FIG18_AC_LIST)):
        for i, v in enumerate(keys):
            dc, ac = (v, FIG18_AC) if panel == "a" else (FIG18_DC, v)
            color = colors[i % len(colors)]
            label = f"W = {dc:g} V" if panel == "a" else f"dW = {ac:g} V"
            info = _draw_branches(ax, c, results[(panel, v)], color, label)
            lo, hi = tongue_edges(c, dc, ac)
            if math.isfinite(lo):
                ax.plot(mhz(pump_frequency_hz(c, [lo, hi])), [0.0, 0.0], "--", color=color,
                        lw=2.5)
                info["tongue_hz"] = [float(pump_frequency_hz(c, lo)),
                                     float(pump_frequency_hz(c, hi))]
            info.update(dc_voltage_V=dc, ac_voltage_V=ac,
                        center_pump_hz=float(pump_frequency_hz(c, tongue_center(c, dc, ac))))
            notes[panel][f"{v:g}"] = info
        ax.axvline(mhz(pump_frequency_hz(c, PAPER_DETUNING)), color="k", ls=":", lw=1)
        ax.set_xlabel("pump frequency Lambda/2pi [MHz]")
        ax.set_ylabel("steady amplitude max|C| [gap fraction]")
        ax.ticklabel_format(axis="x", useOffset=False)
        ax.set_ylim(-0.03, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_title(f"(a) dW = {FIG18_AC:g} V, several W", fontsize=10)
    axes[1].set_title(f"(b) W = {FIG18_DC:g} V, several dW", fontsize=10)
    # amplitude at the configured working point (tongue centre)
    dc, ac = ctx.params["excitation.dc_voltage"], ctx.params["excitation.ac_voltage"]
    center = tongue_center(c, dc, ac)
    at_center = analytic.frequency_response(detuned_coefficients(c, dc, ac, center), [center])
    notes["working_point"] = {
        "dc_voltage_V": dc, "ac_voltage_V": ac, "detuning": center,
        "pump_hz": float(pump_frequency_hz(c, center)),
        "amplitudes": [{"amplitude": p.amplitude, "stable": p.stable} for p in at_center]}
    notes["paper_axis_range_hz"] = [9.02e6, 9.06e6]
    fig.suptitle(f"Fig. 18 (our model): amplitude-frequency response of the pumped ideal disk "
                 f"on a fixed base, Q = {ctx.params['resonator.quality_factor']:g} "
                 f"(eqs. 4.13-4.14)\nsolid: stable, dashed: unstable (thick dashed at 0: rest "
                 f"unstable inside the tongue); dotted: the paper's sigma1 = -6.5e-4",
                 fontsize=10)
    footer(fig, "single-mode steady states (S = 0) from the averaged slow flow, stability from "
                 "its 4-D Jacobian; branches above the gap (amplitude > 1) are not drawn")
    fig.tight_layout(rect=(0, 0.03, 1, 0.92))
    save_figure(fig, path)
    return notes
