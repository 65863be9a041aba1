"""The operating point of Figs. 20-23: the paper's point if our model oscillates there, else the
configured working point (pump at the tongue centre), with the reason.
"""

from __future__ import annotations

import math

from mrig_sim.analysis.figures.common import (
    PAPER_AC,
    PAPER_DC,
    PAPER_DETUNING,
    PAPER_RATE,
    Context,
    Settings,
)
from mrig_sim.dynamics import analytic
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.dynamics.tongue import pump_frequency_hz, tongue_edges


def _sustains(model: GyroModel, amplitude: float, settings: Settings) -> dict:
    """Does a standing wave started at ``amplitude`` survive 0.5 s (Omega = PAPER_RATE)?"""
    x0 = model.initial_state() * (amplitude / model.initial_amplitude)
    stepper = SlowFlowStepper(model.flow, x0, model.max_step)
    status = "ok"
    for _ in range(round(0.5 / settings.sample_dt)):
        status = stepper.step(settings.sample_dt, PAPER_RATE)
        if status != "ok":
            break
    x = stepper.state
    amp = float(math.sqrt(x @ x))
    if status == "ok" and amp < 1e-6:
        status = "decayed"
    return {"initial_amplitude": amplitude, "status": status, "amplitude_after_0.5s": amp}


def find_operating_point(ctx: Context) -> None:
    """The paper's point if our model oscillates there, else our working point (see Fig. 20)."""
    paper = ctx.params.updated({"excitation.dc_voltage": PAPER_DC,
                                "excitation.ac_voltage": PAPER_AC,
                                "excitation.detuning_mode": "fixed",
                                "excitation.detuning": PAPER_DETUNING})
    m = GyroModel.from_parameters(paper, basis=ctx.basis)
    c = m.coefficients
    branches = analytic.frequency_response(c, [PAPER_DETUNING], max_amplitude=10.0)
    trials = [_sustains(m, a, ctx.settings) for a in (m.initial_amplitude, 0.5, 0.9)]
    info = {
        "paper_point": {"dc_voltage_V": PAPER_DC, "ac_voltage_V": PAPER_AC,
                        "detuning": PAPER_DETUNING, "omega_rad_s": PAPER_RATE,
                        "pump_frequency_hz": float(pump_frequency_hz(c, PAPER_DETUNING))},
        "paper_rest_growth_rate_per_s": float(m.rest_growth_rate),
        "paper_transition_ac_voltage_V": float(analytic.transition_ac_voltage(
            c, PAPER_DC, PAPER_DETUNING)),
        "paper_frf_branches": [{"amplitude": b.amplitude, "stable": b.stable} for b in branches],
        "paper_trials": trials,
    }
    alive = [t for t in trials if t["status"] == "ok"]
    if alive:
        op = paper.updated({"initial.amplitude": alive[0]["initial_amplitude"]})
        info["uses_paper_point"] = True
        info["reason"] = "our model oscillates at the paper's point"
    else:
        op = ctx.params
        if GyroModel.from_parameters(op, basis=ctx.basis).rest_growth_rate <= 0.0:
            op = op.updated({"excitation.detuning_mode": "tongue_center"})
        info["uses_paper_point"] = False
        gap_branch = [b for b in branches if b.amplitude >= 1.0]
        beyond = ", ".join(f"{b.amplitude:.2f} ({'stable' if b.stable else 'unstable'})"
                           for b in gap_branch)
        info["reason"] = (
            f"paper point outside the derived tongue: rest growth rate "
            f"{m.rest_growth_rate:.0f} 1/s, transition dW "
            f"{info['paper_transition_ac_voltage_V']:.1f} V at sigma1 = {PAPER_DETUNING:.2g} "
            f"(our tongue at W = {PAPER_DC:g} V, dW = {PAPER_AC:g} V: sigma1 "
            f"{tongue_edges(c, PAPER_DC, PAPER_AC)[0]:.3g} .. "
            f"{tongue_edges(c, PAPER_DC, PAPER_AC)[1]:.3g}); started at amplitude 0.9 it decays"
            + (f" (its steady states there have amplitudes {beyond} of the gap)" if gap_branch
               else "") + "; shown instead: our working point")
    om = GyroModel.from_parameters(op, basis=ctx.basis)
    info["operating_point"] = {
        "dc_voltage_V": op["excitation.dc_voltage"], "ac_voltage_V": op["excitation.ac_voltage"],
        "detuning_mode": op["excitation.detuning_mode"], "detuning": om.coefficients.detuning,
        "pump_frequency_hz": float(pump_frequency_hz(om.coefficients, om.coefficients.detuning)),
        "rest_growth_rate_per_s": float(om.rest_growth_rate)}
    ctx.operating = op
    ctx.operating_info = info
