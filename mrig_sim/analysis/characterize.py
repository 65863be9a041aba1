"""IEEE Std 1431-style characterisation of the virtual gyro (``mrig-sim characterize``).

Every test drives :class:`~mrig_sim.sensor.core.GyroCore` (the node's core, all noise
sources on as configured) and sets its result beside the closed form where one exists
(docs/model.md section 15):

* static Allan deviation: ARW, bias instability, RRW (``analysis.allan``) vs the prediction;
* scale factor over +-1..50 rad/s: SF, nonlinearity and asymmetry [ppm]; closed form: 1 for
  the ideal disk, Adler's mean rate sqrt((eta Omega)^2 - F0^2) / (eta Omega) with a defect;
* bias vs pattern angle: drift of the modal angle binned over theta, its 2 theta and 4 theta
  harmonics (modal angle) vs the phase reduction F(theta);
* lock-in threshold: locked / not locked around the phase-reduction value F0 / |eta|;
* turn-on repeatability: bias over seeds vs ARW / sqrt(window);
* step response: delay from a rate step to the first output above 90 % (the rate-integrating
  readout has no lag of its own: one output interval);
* temperature sensitivity: SF and bias at T_ref -+ 20 K (closed form: SF does not depend on
  E, eta is a ratio of mode-shape integrals).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mrig_sim.dynamics.analytic import phase_reduction
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.noise import pumped_steady_state
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore

from . import allan

DEG_H = allan.DEG_H
SF_RATES = (-50.0, -20.0, -5.0, -1.0, 1.0, 5.0, 20.0, 50.0)
SETTLE = 0.3                     # s: start-up and build-up of the standing wave
DEFECT_SETTLE = 2.0              # s: with a defect, also the approach to the lock axis
STEPS = ("allan", "scale factor", "bias vs angle", "lock-in", "turn-on", "step", "temperature")


def _run(params: ParameterSet, rate: Callable[[float], float], duration: float,
         out_rate: float) -> dict[str, np.ndarray]:
    core = GyroCore(params.updated({"publish_rate": float(out_rate)}))
    n = int(round(duration * out_rate))
    dt = 1.0 / out_rate
    rows = np.empty((n, 5))
    for k in range(n):
        t0 = k * dt
        core.advance(dt, rate(t0))
        s = core.sample()
        rows[k] = (core.time, s.reading.estimated_angle, s.reading.estimated_rate,
                   s.reading.modal_angle, s.true_rate)
    return {"t": rows[:, 0], "angle": rows[:, 1], "rate": rows[:, 2], "theta": rows[:, 3],
            "true_rate": rows[:, 4]}


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    return float(np.polyfit(t - t[0], y, 1)[0])


def _reduction(params: ParameterSet):
    """Phase reduction of the configured disk against its ideal counterpart (or None)."""
    model = GyroModel.from_parameters(params)
    ideal = GyroModel.from_parameters(params.updated({
        "defects.density_amplitude": 0.0, "defects.stiffness_amplitude": 0.0}))
    steady = pumped_steady_state(ideal.flow)
    if steady is None:
        return None
    return phase_reduction(ideal.flow, model.flow, steady)


def static_allan(params: ParameterSet, settle: float, duration: float = 60.0) -> dict:
    run = _run(params, lambda t: 0.0, duration + settle, 100.0)
    res = allan.analyse(run["t"], run["rate"], params, skip=max(1.0, settle))
    out = res.summary()
    return {"arw_deg_rt_h": out["arw_deg_rt_h"],
            "predicted_arw_deg_rt_h": out["predicted_arw_deg_rt_h"],
            "bias_instability_deg_h": out["bias_instability_deg_h"],
            "rrw_deg_h_rt_h": out["rrw_deg_h_rt_h"], "tau_s": out["tau_s"],
            "adev_rad_s": out["adev_rad_s"], "predicted_adev_rad_s": out["predicted_adev_rad_s"],
            "_result": res}


def scale_factor(params: ParameterSet, reduction, settle: float) -> dict:
    measured, expected = [], []
    for omega in SF_RATES:
        run = _run(params, lambda t, w=omega: w, settle + 1.0, 100.0)
        sel = run["t"] > settle
        measured.append(_slope(run["t"][sel], run["angle"][sel]))
        if reduction is None:
            expected.append(omega)
        else:
            expected.append(reduction.mean_rate(omega) / reduction.eta)
    rates, meas = np.array(SF_RATES), np.array(measured)
    sf, bias = np.polyfit(rates, meas, 1)
    resid = meas - (sf * rates + bias)
    pos, neg = rates > 0, rates < 0
    sf_pos = float(np.polyfit(rates[pos], meas[pos], 1)[0])
    sf_neg = float(np.polyfit(rates[neg], meas[neg], 1)[0])
    return {"rates_rad_s": list(SF_RATES), "measured_rad_s": meas.tolist(),
            "closed_form_rad_s": expected, "scale_factor": float(sf),
            "bias_deg_h": float(bias * DEG_H),
            "nonlinearity_ppm_fs": float(np.max(np.abs(resid)) / max(SF_RATES) * 1e6),
            "asymmetry_ppm": float((sf_pos - sf_neg) / sf * 1e6),
            "max_error_vs_closed_form_rad_s": float(np.max(np.abs(meas - np.array(expected))))}


def bias_vs_angle(params: ParameterSet, reduction) -> dict:
    """Drift of the modal angle over theta at a rate that precesses the pattern."""
    eta = GyroModel.from_parameters(params).coefficients.eta
    lock = reduction.lock_in_rate if reduction is not None else 0.0
    omega = max(3.0 * lock, 5.0)
    period = math.pi / abs(eta * omega)                 # one modal-angle period pi
    run = _run(params, lambda t: omega, SETTLE + 2.0 * period, 1000.0)
    sel = run["t"] > SETTLE
    t, th = run["t"][sel], run["theta"][sel]
    rate = np.gradient(th, t) - eta * omega             # drift of theta [rad/s]
    mid = th % math.pi
    basis = np.column_stack([np.ones_like(mid), np.cos(2 * mid), np.sin(2 * mid),
                             np.cos(4 * mid), np.sin(4 * mid)])
    coef, *_ = np.linalg.lstsq(basis, rate, rcond=None)
    amp2 = float(math.hypot(coef[1], coef[2]) / abs(eta))
    amp4 = float(math.hypot(coef[3], coef[4]) / abs(eta))
    out = {"rate_rad_s": omega, "mean_deg_h": float(coef[0] / abs(eta) * DEG_H),
           "harmonic_2theta_deg_h": amp2 * DEG_H, "harmonic_4theta_deg_h": amp4 * DEG_H,
           "closed_form_2theta_deg_h": None}
    if reduction is not None:
        ang, f = reduction.angles, reduction.drift
        f2 = 2.0 * math.hypot(np.mean(f * np.cos(2 * ang)), np.mean(f * np.sin(2 * ang)))
        out["closed_form_2theta_deg_h"] = float(f2 / abs(eta) * DEG_H)
    return out


def lock_in(params: ParameterSet, reduction) -> dict:
    closed = reduction.lock_in_rate if reduction is not None else 0.0
    if closed < 1e-6:
        run = _run(params, lambda t: 0.01, SETTLE + 1.0, 100.0)
        sel = run["t"] > SETTLE
        sf = _slope(run["t"][sel], run["angle"][sel]) / 0.01
        return {"closed_form_rad_s": 0.0, "locked_at": [], "free_at": [0.01],
                "scale_factor_at_0.01_rad_s": sf}
    locked, free = [], []
    for f in (0.8, 0.95, 1.05, 1.2):
        omega = f * closed
        run = _run(params, lambda t, w=omega: w, SETTLE + 2.0, 100.0)
        sel = run["t"] > SETTLE + 1.0
        mean = _slope(run["t"][sel], run["angle"][sel])
        (locked if abs(mean) < 0.05 * omega else free).append(omega)
    return {"closed_form_rad_s": closed, "locked_at": locked, "free_at": free}


def turn_on(params: ParameterSet, settle: float, seeds=(1, 2, 3, 4, 5),
            window: float = 2.5) -> dict:
    biases = []
    start = max(0.5, settle)
    for seed in seeds:
        run = _run(params.updated({"seed": seed}), lambda t: 0.0, start + window, 100.0)
        sel = run["t"] > start
        biases.append(_slope(run["t"][sel], run["angle"][sel]))
    arw = allan.predicted_adev(params, np.array([window]))[1]
    # least-squares slope of an angle random walk N over T: variance 1.2 N^2 / T
    return {"seeds": list(seeds), "bias_deg_h": (np.array(biases) * DEG_H).tolist(),
            "repeatability_deg_h": float(np.std(biases, ddof=1) * DEG_H),
            "expected_deg_h": float(arw * math.sqrt(1.2 / window) * DEG_H)}


def step_response(params: ParameterSet, reduction, out_rate: float = 1000.0) -> dict:
    """Rate step at t = 0.5 s to a rate above any lock-in (3 x the threshold, >= 1 rad/s)."""
    lock = reduction.lock_in_rate if reduction is not None else 0.0
    level = max(1.0, 3.0 * lock)
    run = _run(params, lambda t: level if t >= 0.5 else 0.0, 0.6, out_rate)
    t, r = run["t"], run["rate"]
    above = (t > 0.5 + 1e-9) & (r > 0.9 * level)
    delay = float(t[int(np.argmax(above))] - 0.5) if np.any(above) else None
    return {"output_rate_hz": out_rate, "step_rad_s": level, "delay_to_90_percent_s": delay,
            "bandwidth_hz": 0.35 / delay if delay else None,
            "closed_form_delay_s": 1.0 / out_rate}


def temperature(params: ParameterSet) -> dict:
    t_ref = float(params["environment.reference_temperature"])
    rows = []
    for temp in (t_ref - 20.0, t_ref, t_ref + 20.0):
        p = params.updated({"environment.temperature": temp})
        run = _run(p, lambda t: 10.0, SETTLE + 1.0, 100.0)
        sel = run["t"] > SETTLE
        rows.append({"temperature_k": temp,
                     "scale_factor": _slope(run["t"][sel], run["angle"][sel]) / 10.0,
                     "frequency_hz": GyroModel.from_parameters(p).coefficients.omega
                     / (2.0 * math.pi)})
    sf = [r["scale_factor"] for r in rows]
    return {"points": rows, "scale_factor_tc_ppm_k": (sf[2] - sf[0]) / 40.0 / sf[1] * 1e6,
            "closed_form_scale_factor_tc_ppm_k": 0.0}


def characterize(params: ParameterSet, out: str | Path,
                 progress: Callable[[str], None] | None = None) -> dict:
    """Run every test, write report.md, report.json and PNGs into ``out``; return the JSON."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    reduction = _reduction(params) if (float(params["defects.density_amplitude"]) > 0 or float(
        params["defects.stiffness_amplitude"]) > 0) else None
    # a defect locks the pattern at rest: wait for the approach to its axis (~1/F0)
    settle = SETTLE if reduction is None else DEFECT_SETTLE
    report: dict = {"settle_s": settle}
    tests = (("allan", lambda: static_allan(params, settle)),
             ("scale factor", lambda: scale_factor(params, reduction, settle)),
             ("bias vs angle", lambda: bias_vs_angle(params, reduction)),
             ("lock-in", lambda: lock_in(params, reduction)),
             ("turn-on", lambda: turn_on(params, settle)),
             ("step", lambda: step_response(params, reduction)),
             ("temperature", lambda: temperature(params)))
    for name, fn in tests:
        report[name] = fn()
        if progress is not None:
            progress(name)
    res = report["allan"].pop("_result")
    allan.plot(res, out / "allan.png", title="static Allan deviation")
    _plot_scale_factor(report["scale factor"], out / "scale_factor.png")
    (out / "report.json").write_text(json.dumps(report, indent=2))
    (out / "report.md").write_text(markdown(report))
    return report


def _plot_scale_factor(sf: dict, path: Path) -> None:
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    rates = np.array(sf["rates_rad_s"])
    err = np.array(sf["measured_rad_s"]) - np.array(sf["closed_form_rad_s"])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(rates, err * DEG_H, "o-")
    ax.set_xlabel("true rate [rad/s]")
    ax.set_ylabel("output - closed form [deg/h]")
    ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _ms(value: float | None) -> str:
    return "never" if value is None else f"{value * 1e3:.3g} ms"


def markdown(report: dict) -> str:
    """The Markdown report (every number also in report.json)."""
    a, sf, ba = report["allan"], report["scale factor"], report["bias vs angle"]
    li, to, st, te = report["lock-in"], report["turn-on"], report["step"], report["temperature"]
    lines = [
        "# mrig_sim characterisation (IEEE Std 1431-style)", "",
        "| test | result | closed form |", "|---|---|---|",
        f"| ARW | {a['arw_deg_rt_h']:.4g} deg/sqrt(h) | {a['predicted_arw_deg_rt_h']:.4g} "
        f"(ideal disk, open loop) |",
        f"| bias instability | {a['bias_instability_deg_h']:.4g} deg/h | - |",
        f"| rate random walk | {a['rrw_deg_h_rt_h']:.4g} deg/h/sqrt(h) | - |",
        f"| scale factor | {sf['scale_factor']:.9f} | 1 (ideal) / Adler (defect) |",
        f"| max error vs closed form | {sf['max_error_vs_closed_form_rad_s']:.3g} rad/s | 0 |",
        f"| nonlinearity | {sf['nonlinearity_ppm_fs']:.3g} ppm FS | - |",
        f"| asymmetry | {sf['asymmetry_ppm']:.3g} ppm | 0 |",
        f"| bias vs angle, 2 theta | {ba['harmonic_2theta_deg_h']:.4g} deg/h | "
        f"{ba['closed_form_2theta_deg_h'] if ba['closed_form_2theta_deg_h'] is not None else 0} |",
        f"| bias vs angle, 4 theta | {ba['harmonic_4theta_deg_h']:.4g} deg/h | - |",
        f"| lock-in threshold | locked at {li['locked_at']}, free at {li['free_at']} rad/s | "
        f"{li['closed_form_rad_s']:.4g} rad/s |",
        f"| turn-on repeatability | {to['repeatability_deg_h']:.4g} deg/h (1 sigma, "
        f"{len(to['seeds'])} seeds) | {to['expected_deg_h']:.4g} |",
        f"| step to {st['step_rad_s']:.3g} rad/s: delay to 90 % | "
        f"{_ms(st['delay_to_90_percent_s'])} | {st['closed_form_delay_s'] * 1e3:.3g} ms |",
        f"| SF temperature coefficient | {te['scale_factor_tc_ppm_k']:.3g} ppm/K | 0 |",
        "", "![Allan deviation](allan.png)", "", "![scale factor](scale_factor.png)", ""]
    return "\n".join(lines)
