"""IEEE Std 1431-style characterisation of the virtual gyro (``mrig-sim characterize``).

Every test drives :class:`~mrig_sim.sensor.core.GyroCore` (the node's core, all noise
sources on as configured) and sets its result beside the model's analytic law
(``GyroModel.precession_prediction``: Adler's equation open loop, the first-order
whole-angle law under ``control.mode: whole_angle``; eta = the readout's eta_eff;
docs/model.md section 15):

* static record: bias (pattern placed at the predicted maximum-bias angle when the law is too
  slow to settle) beside the closed-form Adler trajectory; Allan deviation of the detrended
  rate: ARW, bias instability, RRW (``analysis.allan``) beside the prediction;
* scale factor over +-1..50 rad/s, each rate over whole predicted drift periods: SF,
  nonlinearity and asymmetry beside Adler's mean rate sqrt((eta Omega)^2 - F^2) / eta;
* bias vs pattern angle: the 2 theta and 4 theta harmonics of the modal drift (placed angles
  at rest for a slow law, a precessing run for a fast one) beside F, theta*;
* lock-in threshold: max |drift(theta)| / |eta| (slow law) or locked / free runs around F/|eta|;
* turn-on repeatability: bias over seeds vs ARW / sqrt(window);
* step response: delay from a rate step to the first output above 90 % (the rate-integrating
  readout has no lag of its own: one output interval);
* temperature sensitivity: SF at T_ref -+ 20 K (closed form: SF does not depend on E, eta is
  a ratio of mode-shape integrals).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dataclasses import replace

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.precession import PrecessionPrediction
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore

from . import allan

DEG_H = allan.DEG_H
SF_RATES = (-50.0, -20.0, -5.0, -1.0, 1.0, 5.0, 20.0, 50.0)
SETTLE = 0.3                     # s: start-up and build-up of the standing wave
DEFECT_SETTLE = 2.0              # s: with a defect, also the approach to the lock axis
#: a drift law this slow (F x SLOW_WINDOW < SLOW_TURN rad) barely moves the pattern over a
#: test window: bias vs angle and lock-in are measured at placed pattern angles (Omega = 0)
SLOW_WINDOW = 2.0                # s
SLOW_TURN = 0.05                 # rad
PLACED_ANGLES = 8                # placed modal angles over [0, pi) (2 theta and 4 theta fit)
STEPS = ("allan", "scale factor", "bias vs angle", "lock-in", "turn-on", "step", "temperature")


def _run(params: ParameterSet, rate: Callable[[float], float], duration: float,
         out_rate: float, place: tuple[float, float] | None = None) -> dict[str, np.ndarray]:
    """Record of a GyroCore run; ``place`` = (time [s], modal angle [rad]): turn the pattern
    there at that time (``GyroCore.place_pattern``, the forcer placement of a calibration)."""
    core = GyroCore(params.updated({"publish_rate": float(out_rate)}))
    n = int(round(duration * out_rate))
    dt = 1.0 / out_rate
    rows = np.empty((n, 5))
    placed = place is None
    for k in range(n):
        t0 = k * dt
        if not placed and t0 >= place[0] - 1e-12:
            core.place_pattern(place[1])
            placed = True
        core.advance(dt, rate(t0))
        s = core.sample()
        rows[k] = (core.time, s.reading.estimated_angle, s.reading.estimated_rate,
                   s.reading.modal_angle, s.true_rate)
    return {"t": rows[:, 0], "angle": rows[:, 1], "rate": rows[:, 2], "theta": rows[:, 3],
            "true_rate": rows[:, 4]}


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    return float(np.polyfit(t - t[0], y, 1)[0])


def prediction(params: ParameterSet) -> tuple[PrecessionPrediction | None, str]:
    """The model's analytic drift law and its name (None without a pumped standing wave).

    Open loop: Adler's equation from the phase reduction of every defect and the trims
    (docs/model.md 7.2); ``control.mode: whole_angle``: the first-order closed-loop law,
    Lynch's damping drift omega delta / (4 Q) plus the gap harmonic's pumped anisotropy in
    vector sum (17.5, 17.9).  ``eta`` is the readout's eta_eff = eta (1 + c) in both
    (section 7)."""
    model = GyroModel.from_parameters(params)
    pred = model.precession_prediction
    if not math.isfinite(pred.drift_amplitude):
        return None, "none (no pumped standing wave)"
    law = "whole_angle (Lynch + gap)" if model.control is not None else "adler"
    return replace(pred, eta=model.readout_eta), law


def _slow(pred: PrecessionPrediction | None) -> bool:
    return pred is None or pred.drift_amplitude * SLOW_WINDOW < SLOW_TURN


def _adler_angle(pred: PrecessionPrediction, theta0: float, t: np.ndarray) -> np.ndarray:
    """theta(t) of theta' = F sin 2 (theta - theta*) at Omega = 0 from theta0 (closed form
    tan(theta - theta*) = tan(theta0 - theta*) e^{2 F t}, valid on the branch of theta0)."""
    d0 = theta0 - pred.drift_angle
    return pred.drift_angle + np.arctan(math.tan(d0) * np.exp(2.0 * pred.drift_amplitude * t))


PLACE_SETTLE = 0.3               # s after a placement: the loops' re-initialisation transient


def static_allan(params: ParameterSet, pred: PrecessionPrediction | None, settle: float,
                 duration: float = 60.0) -> dict:
    """Static record: bias beside the drift law, ARW/B/K of the Allan deviation.

    A slow drift law is not settled in minutes: the pattern is placed at the predicted
    maximum-bias angle theta* + pi/4, where the bias is F/eta and its ramp vanishes to first
    order; the measured bias is the least-squares slope of the output angle, predicted as the
    same slope of the closed-form theta(t) / eta.  The least-squares quadratic of the rate (the
    deterministic drift) is removed before the Allan deviation (3 dof of 6000 samples)."""
    theta0, start, place = None, max(1.0, settle), None
    if pred is not None and _slow(pred) and pred.drift_amplitude > 0.0:
        theta0 = pred.drift_angle + math.pi / 4.0
        place, start = (settle, theta0), settle + PLACE_SETTLE
    run = _run(params, lambda t: 0.0, duration + start, 100.0, place)
    sel = run["t"] > start
    t, rate, angle = run["t"][sel], run["rate"][sel], run["angle"][sel]
    bias = _slope(t, angle)
    pred_bias = 0.0
    if theta0 is not None:
        pred_bias = _slope(t, _adler_angle(pred, theta0, t - settle) / pred.eta)
    ramp = _slope(t, rate)
    detrended = rate - np.polyval(np.polyfit(t - t[0], rate, 2), t - t[0])
    res = allan.analyse(t, detrended, params)
    out = res.summary()
    arw = out.get("predicted_arw_rad_rt_s", math.nan)
    return {"arw_deg_rt_h": out["arw_deg_rt_h"],
            "predicted_arw_deg_rt_h": out["predicted_arw_deg_rt_h"],
            "bias_instability_deg_h": out["bias_instability_deg_h"],
            "predicted_bias_instability_deg_h": float(params["noise.bias_instability"]) * DEG_H,
            "rrw_deg_h_rt_h": out["rrw_deg_h_rt_h"],
            "predicted_rrw_deg_h_rt_h": float(params["noise.rate_random_walk"]) * DEG_H * 60.0,
            "placed_modal_angle_rad": theta0, "record_s": float(t[-1] - t[0]),
            "bias_deg_h": bias * DEG_H, "predicted_bias_deg_h": pred_bias * DEG_H,
            # least-squares slope of an angle random walk N over T: variance 1.2 N^2 / T
            "bias_sigma_deg_h": float(arw * math.sqrt(1.2 / (t[-1] - t[0])) * DEG_H),
            "bias_ramp_deg_h_s": ramp * DEG_H,
            "predicted_bias_ramp_deg_h_s": (_slope(t, np.gradient(_adler_angle(
                pred, theta0, t - settle), t)) / pred.eta * DEG_H) if theta0 is not None else 0.0,
            "tau_s": out["tau_s"],
            "adev_rad_s": out["adev_rad_s"], "predicted_adev_rad_s": out["predicted_adev_rad_s"],
            "_result": res}


def _window(pred: PrecessionPrediction | None, omega: float) -> float:
    """Whole drift periods (theta advancing by pi, predicted) of at least 1 s; 1 s when the
    period is undefined (locked) or longer than 6 s."""
    period = math.pi / abs(omega * (pred.eta if pred is not None else 1.0))
    if pred is not None:
        period = pred.adler_period(omega)
    if not math.isfinite(period) or period > 6.0:
        return 1.0
    return math.ceil(1.0 / period) * period


def scale_factor(params: ParameterSet, pred: PrecessionPrediction | None,
                 settle: float) -> dict:
    """Mean output rate over whole drift periods at each rate; closed form: Adler's mean rate
    / eta_eff (= Omega for the ideal disk: the readout is calibrated on eta_eff)."""
    measured, expected, windows = [], [], []
    for omega in SF_RATES:
        window = _window(pred, omega)
        run = _run(params, lambda t, w=omega: w, settle + window + 0.05, 100.0)
        a0, a1 = np.interp([settle, settle + window], run["t"], run["angle"])
        measured.append(float(a1 - a0) / window)
        windows.append(window)
        expected.append(omega if pred is None else pred.mean_rate(omega) / pred.eta)
    rates, meas = np.array(SF_RATES), np.array(measured)
    sf, bias = np.polyfit(rates, meas, 1)
    resid = meas - (sf * rates + bias)
    pos, neg = rates > 0, rates < 0
    sf_pos = float(np.polyfit(rates[pos], meas[pos], 1)[0])
    sf_neg = float(np.polyfit(rates[neg], meas[neg], 1)[0])
    exp = np.array(expected)
    sf_c, bias_c = np.polyfit(rates, exp, 1)
    resid_c = exp - (sf_c * rates + bias_c)
    return {"rates_rad_s": list(SF_RATES), "measured_rad_s": meas.tolist(),
            "windows_s": windows, "closed_form_rad_s": expected, "scale_factor": float(sf),
            "closed_form_scale_factor": float(sf_c),
            "bias_deg_h": float(bias * DEG_H),
            "nonlinearity_ppm_fs": float(np.max(np.abs(resid)) / max(SF_RATES) * 1e6),
            "closed_form_nonlinearity_ppm_fs": float(np.max(np.abs(resid_c)) / max(SF_RATES)
                                                     * 1e6),
            "asymmetry_ppm": float((sf_pos - sf_neg) / sf * 1e6),
            "max_error_vs_closed_form_rad_s": float(np.max(np.abs(meas - exp)))}


def _harmonics(th: np.ndarray, drift: np.ndarray) -> np.ndarray:
    basis = np.column_stack([np.ones_like(th), np.cos(2 * th), np.sin(2 * th),
                             np.cos(4 * th), np.sin(4 * th)])
    coef, *_ = np.linalg.lstsq(basis, drift, rcond=None)
    return coef


def _angle_result(coef: np.ndarray, pred: PrecessionPrediction | None, eta: float,
                  **extra) -> dict:
    amp2 = float(math.hypot(coef[1], coef[2]) / abs(eta))
    amp4 = float(math.hypot(coef[3], coef[4]) / abs(eta))
    grid = np.linspace(0.0, math.pi, 721)
    curve = (coef[0] + coef[1] * np.cos(2 * grid) + coef[2] * np.sin(2 * grid)
             + coef[3] * np.cos(4 * grid) + coef[4] * np.sin(4 * grid))
    out = {**extra, "mean_deg_h": float(coef[0] / abs(eta) * DEG_H),
           "harmonic_2theta_deg_h": amp2 * DEG_H, "harmonic_4theta_deg_h": amp4 * DEG_H,
           # F sin 2 (theta - theta*) = -F sin 2 theta* cos 2 theta + F cos 2 theta* sin 2 theta
           "drift_angle_rad": float(0.5 * math.atan2(-coef[1], coef[2]) % math.pi),
           "max_drift_rad_s": float(np.max(np.abs(curve))),
           "closed_form_2theta_deg_h": None, "closed_form_drift_angle_rad": None}
    if pred is not None:
        out["closed_form_2theta_deg_h"] = float(pred.drift_amplitude / abs(eta) * DEG_H)
        out["closed_form_drift_angle_rad"] = float(pred.drift_angle)
    return out


def bias_vs_angle(params: ParameterSet, pred: PrecessionPrediction | None,
                  settle: float) -> dict:
    """Drift of the modal angle over theta, fitted with its 2 theta and 4 theta harmonics.

    Fast law (the pattern locks within a window): the drift along a run precessing at 3 x the
    lock-in rate (>= 5 rad/s).  Slow law: the pattern placed at PLACED_ANGLES angles at rest,
    the drift the slope of theta over SLOW_WINDOW (the noise moves it by ~N eta sqrt(1.2/T))."""
    eta = pred.eta if pred is not None else GyroModel.from_parameters(params).readout_eta
    if _slow(pred):
        angles = np.linspace(0.0, math.pi, PLACED_ANGLES, endpoint=False)
        drift = []
        for th0 in angles:
            run = _run(params, lambda t: 0.0, settle + PLACE_SETTLE + SLOW_WINDOW, 100.0,
                       (settle, float(th0)))
            sel = run["t"] > settle + PLACE_SETTLE
            drift.append(_slope(run["t"][sel], run["theta"][sel]))
        return _angle_result(_harmonics(angles, np.array(drift)), pred, eta,
                             method="placed angles at rest", rate_rad_s=0.0,
                             placed_angles_rad=angles.tolist(), drift_rad_s=drift)
    omega = max(3.0 * pred.lock_in_rate, 5.0)
    period = math.pi / abs(eta * omega)                 # one modal-angle period pi
    run = _run(params, lambda t: omega, SETTLE + 2.0 * period, 1000.0)
    sel = run["t"] > SETTLE
    t, th = run["t"][sel], run["theta"][sel]
    rate = np.gradient(th, t) - eta * omega             # drift of theta [rad/s]
    return _angle_result(_harmonics(th % math.pi, rate), pred, eta,
                         method="precessing", rate_rad_s=omega)


def lock_in(params: ParameterSet, pred: PrecessionPrediction | None, angle: dict) -> dict:
    """Lock-in threshold.  Slow law: max |drift(theta)| / |eta| of the bias-vs-angle fit (no
    fixed point of theta' = eta Omega + drift(theta) above it), beside F/|eta|; the locked
    and free runs would take ~1/F (minutes to hours).  Fast law: runs at 0.8..1.2 x F/|eta|."""
    closed = pred.lock_in_rate if pred is not None else 0.0
    out: dict = {"closed_form_rad_s": closed, "locked_at": [], "free_at": []}
    if _slow(pred):
        eta = pred.eta if pred is not None else GyroModel.from_parameters(params).readout_eta
        out["measured_rad_s"] = angle["max_drift_rad_s"] / abs(eta)
        out["method"] = "max abs drift(theta) / abs eta, placed angles"
        if closed < 1e-6:
            run = _run(params, lambda t: 0.01, SETTLE + 1.0, 100.0)
            sel = run["t"] > SETTLE
            out["free_at"] = [0.01]
            out["scale_factor_at_0.01_rad_s"] = _slope(run["t"][sel], run["angle"][sel]) / 0.01
        return out
    out["method"] = "locked / free runs"
    for f in (0.8, 0.95, 1.05, 1.2):
        omega = f * closed
        run = _run(params, lambda t, w=omega: w, SETTLE + 2.0, 100.0)
        sel = run["t"] > SETTLE + 1.0
        mean = _slope(run["t"][sel], run["angle"][sel])
        (out["locked_at"] if abs(mean) < 0.05 * omega else out["free_at"]).append(omega)
    return out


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


def step_response(params: ParameterSet, pred: PrecessionPrediction | None,
                  out_rate: float = 1000.0) -> dict:
    """Rate step at t = 0.5 s to a rate above any lock-in (3 x the threshold, >= 1 rad/s)."""
    lock = pred.lock_in_rate if pred is not None else 0.0
    level = max(1.0, 3.0 * lock)
    run = _run(params, lambda t: level if t >= 0.5 else 0.0, 0.6, out_rate)
    t, r = run["t"], run["rate"]
    above = (t > 0.5 + 1e-9) & (r > 0.9 * level)
    delay = float(t[int(np.argmax(above))] - 0.5) if np.any(above) else None
    return {"output_rate_hz": out_rate, "step_rad_s": level, "delay_to_90_percent_s": delay,
            "bandwidth_hz": 0.35 / delay if delay else None,
            "closed_form_delay_s": 1.0 / out_rate}


def temperature(params: ParameterSet, pred: PrecessionPrediction | None) -> dict:
    """SF at 10 rad/s over whole drift periods (as the scale-factor test) at T_ref -+ 20 K."""
    t_ref = float(params["environment.reference_temperature"])
    rows = []
    window = _window(pred, 10.0)
    for temp in (t_ref - 20.0, t_ref, t_ref + 20.0):
        p = params.updated({"environment.temperature": temp})
        run = _run(p, lambda t: 10.0, SETTLE + window + 0.05, 100.0)
        a0, a1 = np.interp([SETTLE, SETTLE + window], run["t"], run["angle"])
        rows.append({"temperature_k": temp, "window_s": window,
                     "scale_factor": float(a1 - a0) / window / 10.0,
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
    pred, law = prediction(params)
    # a fast drift law locks the pattern at rest: wait for the approach to its axis (~1/F0)
    settle = SETTLE if _slow(pred) else DEFECT_SETTLE
    report: dict = {"settle_s": settle, "law": law}
    tests = (("allan", lambda: static_allan(params, pred, settle)),
             ("scale factor", lambda: scale_factor(params, pred, settle)),
             ("bias vs angle", lambda: bias_vs_angle(params, pred, settle)),
             ("lock-in", lambda: lock_in(params, pred, report["bias vs angle"])),
             ("turn-on", lambda: turn_on(params, settle)),
             ("step", lambda: step_response(params, pred)),
             ("temperature", lambda: temperature(params, pred)))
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


def _f(value, fmt: str = ".4g") -> str:
    return "-" if value is None else format(value, fmt)


def markdown(report: dict) -> str:
    """The Markdown report: measured beside predicted on every row (all in report.json)."""
    a, sf, ba = report["allan"], report["scale factor"], report["bias vs angle"]
    li, to, st, te = report["lock-in"], report["turn-on"], report["step"], report["temperature"]
    lock_meas = (f"{li['measured_rad_s']:.4g} rad/s ({li['method']})" if "measured_rad_s" in li
                 else f"locked at {[round(v, 4) for v in li['locked_at']]}, free at "
                      f"{[round(v, 4) for v in li['free_at']]} rad/s")
    lines = [
        "# mrig_sim characterisation (IEEE Std 1431-style)", "",
        f"Predicted drift law: {report['law']}.", "",
        "| test | measured | predicted |", "|---|---|---|",
        f"| ARW | {a['arw_deg_rt_h']:.4g} deg/sqrt(h) | {a['predicted_arw_deg_rt_h']:.4g} |",
        f"| bias instability | {a['bias_instability_deg_h']:.4g} deg/h | "
        f"{a['predicted_bias_instability_deg_h']:.4g} |",
        f"| rate random walk | {a['rrw_deg_h_rt_h']:.4g} deg/h/sqrt(h) | "
        f"{a['predicted_rrw_deg_h_rt_h']:.4g} |",
        f"| static bias ({a['record_s']:.0f} s, modal angle "
        f"{_f(a['placed_modal_angle_rad'], '.4g')} rad) | {a['bias_deg_h']:.5g} deg/h "
        f"(+-{a['bias_sigma_deg_h']:.2g}) | {a['predicted_bias_deg_h']:.5g} |",
        f"| static bias ramp | {a['bias_ramp_deg_h_s']:.3g} deg/h/s | "
        f"{a['predicted_bias_ramp_deg_h_s']:.3g} |",
        f"| scale factor | {sf['scale_factor']:.9f} | {sf['closed_form_scale_factor']:.9f} |",
        f"| max error vs closed form | {sf['max_error_vs_closed_form_rad_s']:.3g} rad/s | 0 |",
        f"| nonlinearity | {sf['nonlinearity_ppm_fs']:.3g} ppm FS | "
        f"{sf['closed_form_nonlinearity_ppm_fs']:.3g} |",
        f"| asymmetry | {sf['asymmetry_ppm']:.3g} ppm | 0 |",
        f"| bias vs angle, 2 theta | {ba['harmonic_2theta_deg_h']:.4g} deg/h at "
        f"{ba['drift_angle_rad']:.4g} rad | {_f(ba['closed_form_2theta_deg_h'])} at "
        f"{_f(ba['closed_form_drift_angle_rad'])} rad |",
        f"| bias vs angle, 4 theta | {ba['harmonic_4theta_deg_h']:.4g} deg/h | 0 |",
        f"| lock-in threshold | {lock_meas} | {li['closed_form_rad_s']:.4g} rad/s |",
        f"| turn-on repeatability | {to['repeatability_deg_h']:.4g} deg/h (1 sigma, "
        f"{len(to['seeds'])} seeds) | {to['expected_deg_h']:.4g} |",
        f"| step to {st['step_rad_s']:.3g} rad/s: delay to 90 % | "
        f"{_ms(st['delay_to_90_percent_s'])} | {st['closed_form_delay_s'] * 1e3:.3g} ms |",
        f"| SF temperature coefficient | {te['scale_factor_tc_ppm_k']:.3g} ppm/K | 0 |",
        "", "![Allan deviation](allan.png)", "", "![scale factor](scale_factor.png)", ""]
    return "\n".join(lines)
