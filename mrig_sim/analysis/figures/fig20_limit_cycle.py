"""Fig. 20: the slow-flow limit cycle (a, m, b, n [gap fraction] versus t [s]) at the
operating point, Omega = 10 rad/s.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from mrig_sim.analysis.figures.common import (
    PAPER_RATE,
    Context,
    defect_label,
    footer,
    point_label,
    pyplot,
    save_figure,
)
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import (
    orbital_elements_array,
)
from mrig_sim.dynamics.stepper import SlowFlowStepper


def plan_20(ctx: Context) -> dict:
    return {}


def draw_20(ctx: Context, results: dict, path: Path) -> dict:
    plt = pyplot()
    op = ctx.operating
    info = ctx.operating_info
    model = GyroModel.from_parameters(op, basis=ctx.basis)
    c = model.coefficients
    rate = PAPER_RATE
    dt = 1e-3
    eta_rate = c.eta * rate
    period = 2.0 * math.pi / abs(eta_rate)      # the state returns after theta advances 2 pi
    duration = 0.05 + 2.0 * period
    stepper = SlowFlowStepper(model.flow, model.initial_state(), model.max_step)
    n = round(duration / dt)
    xs = np.empty((n + 1, 4))
    xs[0] = stepper.state
    for i in range(n):
        stepper.step(dt, rate)
        xs[i + 1] = stepper.state
    t = np.arange(n + 1) * dt
    el = orbital_elements_array(xs)
    settle = t >= 0.05
    measured = float((el["theta"][-1] - el["theta"][settle][0]) / (t[-1] - t[settle][0]))
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True,
                             gridspec_kw={"height_ratios": [2, 1]})
    for k, name in enumerate("ambn"):
        axes[0].plot(t, xs[:, k], label=name)
    axes[0].set_ylabel("slow amplitudes [gap fraction]")
    axes[0].legend(ncol=4, fontsize=8, loc="upper right")
    axes[0].grid(alpha=0.3)
    axes[1].plot(t, el["r"], label="r (major semi-axis)")
    axes[1].plot(t, el["q"] * 100.0, label="q x 100 (quadrature)")
    ax2 = axes[1].twinx()
    ax2.plot(t, el["theta"], color="0.4", ls="--", label="theta")
    ax2.set_ylabel("modal angle theta [rad]")
    axes[1].set_ylabel("[gap fraction]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(fontsize=8, loc="center left")
    axes[1].grid(alpha=0.3)
    status = stepper.status
    where = ("the paper's point" if info["uses_paper_point"]
             else "our working point (pump at the tongue centre)")
    fig.suptitle(f"Fig. 20 (our model): slow-flow limit cycle at {where}, Omega = {rate:g} rad/s,"
                 f" {defect_label(op)}\n{point_label(op, c)}", fontsize=10)
    text = (f"measured modal rate {measured:.6f} rad/s, eta Omega = {eta_rate:.6f} rad/s; "
            f"state period 2pi/|rate| = {period:.3f} s (theta advances 2 pi)")
    if not info["uses_paper_point"]:
        text = "\n".join(textwrap.wrap("NOT the paper's point: " + info["reason"], 150)) \
            + "\n" + text
    fig.text(0.5, 0.905, text, ha="center", va="top", fontsize=8, color="darkred"
             if not info["uses_paper_point"] else "black")
    footer(fig, "averaged slow flow (4.18) in Cartesian slow amplitudes, integrated with the "
                 "node's RK4 stepper from the configured initial standing wave")
    fig.tight_layout(rect=(0, 0.03, 1, 0.83))
    save_figure(fig, path)
    return {"uses_paper_point": info["uses_paper_point"], "reason": info["reason"],
            "status": status, "omega_rad_s": rate, "measured_rate": measured,
            "eta_rate": eta_rate, "state_period_s": period, "duration_s": duration,
            "r_final": float(el["r"][-1]), "q_final": float(el["q"][-1]),
            "max_abs_C": float(np.max(np.hypot(xs[:, 0], xs[:, 1])))}
