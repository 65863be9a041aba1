"""Offline analysis of a gyro bag against the analytic precession rate (``mrig-sim analyze``).

The run is split into **segments**: maximal runs of samples with the same true input rate
(``resonator/rate`` x) within one **parameter epoch** (a recorded ``ParameterEvent`` that
changes a model or rate-input parameter starts a new epoch at its stamp).  The rate recorded
with a sample is the rate of the interval that ends at it, so a segment starts at the sample
before its first one (the instant of the step when steps fall on the output grid, as in batch
bags) and ends at its last sample.  The very first sample (t = 0, no step integrated yet) joins
the segment after it; segments of fewer than :data:`MIN_SAMPLES` samples (transitions, ramps)
are not reported.  A run without any constant-rate segment (sine, ramp) is reported as one
segment with ``"constant": false``: its true, measured and analytic rates are then means over
the fit window (angle changes divided by the window's duration).

Per segment, over the **fit window** -- the segment without its first ``settle`` fraction
(default :data:`SETTLE_FRACTION` = 0.25, ``--settle``; it skips the transient after a step or a
parameter change: the amplitude settles in ~2Q/omega = 5 ms, defect-induced quadrature within
tens of ms, while segments are normally seconds long):

* ``measured_precession_rate_rad_s``: mean rate of the unwrapped modal pattern angle theta
  (``resonator/pattern`` x) over the largest whole number of half-turns of theta ending at the
  window's end (``half_turns``; one half-turn is one period of the defects' Adler drift, so the
  mean has no window bias), or the least-squares slope when the window holds less than one
  half-turn (locked, or slow);
* ``analytic_precession_rate_rad_s``: the prediction from the epoch's parameters alone
  (:class:`~mrig_sim.dynamics.model.GyroModel` built from custom_data ``parameters`` +
  recorded changes): Adler's mean rate ``sign(eta Omega) sqrt((eta Omega)^2 - F^2)`` of the
  phase reduction of all defects on the pumped limit cycle, 0 below the lock-in rate
  ``lock_in_rate_rad_s`` = F/|eta| (docs/model.md section 7); for a varying rate the
  time-weighted mean of it over the window (quasi-static).  Without a pumped limit cycle
  (pump off or below threshold: free oscillations, ``analytic_law`` = ``eq4.7``) the free
  law (4.7) on the recorded r, q takes its place -- r and q are then first integrals set by
  the initial state, not by the parameters;
  ``analytic_linear_rate_rad_s`` = eta_eff Omega (the ideal pumped disk's rate, eta_eff =
  eta (1 + ``scale_factor_correction``), the second-order scale factor of docs/model.md
  section 7, ~1.2e-5) and ``analytic_nonlinear_rate_rad_s`` = their difference (the
  defects' share);
* ``paper_precession_rate_rad_s``: eq. (4.7) ``eta Omega - (omega A8/4) r q`` averaged over the
  window on the recorded r, q (``resonator/orbit``): the free-oscillation law of the paper,
  kept for the comparison (it does not hold under the pump);
* ``drift_rad_s`` = measured / eta - Omega: the error of the rate output in input-rate terms
  (modal -> input: divide by eta; here and below eta is the readout's calibrated eta_eff,
  ``GyroModel.readout_eta``), ``drift_deg_h`` the same in deg/h;
  ``analytic_drift_rad_s`` = (analytic - eta Omega) / eta and ``unexplained_drift_rad_s`` =
  (measured - analytic) / eta (what the prediction does not explain);
* ``scale_factor`` = (measured / eta) / Omega (1 for a perfect gyro; null at Omega = 0);
* ``rate_output_mean_rad_s``: time-weighted mean of the Imu angular_velocity.z;
* ``angle_error_rad``: Imu yaw (unwrapped) minus the true angle at the segment end (since the
  start of the run), ``segment_angle_error_rad`` the part accumulated within the segment;
* mean energy E, quadrature q, major semi-axis r; worst ``/diagnostics`` level in the segment;
* ``control``: the segment's ``resonator/control`` over the fit window
  (:func:`~mrig_sim.analysis.control_summary.control_stats`: amplitude error and filtered
  quadrature under whole_angle, saturated fractions; null for a bag without the topic);
* ``trim_voltages`` and ``control_mode`` of the segment's epoch (also listed per epoch in
  ``summary.epoch_settings``: index, start, trims, control mode; ``control.mode`` defaults to
  ``open_loop`` when the bag does not record it).

The **true angle** is the integral of the true rate the model was driven with.  When the bag
says it ran a built-in profile (batch: custom_data ``rate_profile``; node:
``rate_input.source: profile``, not changed during the run) it is integrated exactly as the
model's step does (split at the profile's breakpoints, time from the first sample); a node
bag with topic input replays the recorded ``angular_rate`` messages (arrival times, hold,
timeout, drops) through the node's own input class (:mod:`.input_replay`: exact); otherwise
the recorded rate of each sample is held over the interval ending at it (exact for a
piecewise-constant input on the output grid; a change inside an interval costs at most
|delta rate| x interval).

``--tolerance NAME=VALUE`` (repeatable) gates the result (exit 1 when exceeded), NAME one of
:data:`TOLERANCE_NAMES` -- each the maximum over the segments of the absolute value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mrig_sim.params import CORE_NAMES, ParameterError, ParameterSet

from .bagdata import BagData, BagError
from .control_summary import control_lines, control_stats

#: default fraction of each segment skipped before the fit window
SETTLE_FRACTION = 0.25
#: shortest reported segment [samples]
MIN_SAMPLES = 4
RAD_S_TO_DEG_H = 180.0 / math.pi * 3600.0
#: |true rate| [rad/s] below which no scale factor is reported
RATE_FLOOR = 1e-9
#: |analytic rate| [rad/s] below which precession_rel_error is not evaluated (rest)
PRECESSION_FLOOR = 1e-9
#: parameters whose change starts a new epoch
EPOCH_PREFIXES = ("rate_input.", "publish_rate", "control.", "excitation.trim_voltages")
#: control mode of a bag that does not record ``control.mode`` (before issue 9 item 4)
DEFAULT_CONTROL_MODE = "open_loop"

#: ``--tolerance`` names -> (description, function of one segment -> value or None)
TOLERANCE_NAMES = {
    "drift_deg_h": "max |drift| [deg/h] (input-rate equivalent)",
    "drift_rad_s": "max |drift| [rad/s] (input-rate equivalent)",
    "angle_error_rad": "max |angle error| at a segment end [rad]",
    "segment_angle_error_rad": "max |angle error accumulated within a segment| [rad]",
    "unexplained_drift_deg_h": "max |measured - analytic| / |eta| [deg/h]",
    "precession_rel_error": "max |measured - analytic| / |analytic| (segments with "
                            "|analytic| > 1e-9 rad/s)",
    "scale_factor_error": "max |scale factor - 1| (segments with a nonzero rate)",
}


def _tol_value(name: str, seg: dict) -> float | None:
    if name == "precession_rel_error":
        a, m = seg["analytic_precession_rate_rad_s"], seg["measured_precession_rate_rad_s"]
        return None if abs(a) <= PRECESSION_FLOOR else abs(m - a) / abs(a)
    if name == "scale_factor_error":
        sf = seg["scale_factor"]
        return None if sf is None else abs(sf - 1.0)
    if name == "unexplained_drift_deg_h":
        return abs(seg["unexplained_drift_rad_s"]) * RAD_S_TO_DEG_H
    v = seg[name]
    return None if v is None else abs(v)


def parse_tolerances(items: Sequence[str]) -> dict[str, float]:
    """``["drift_deg_h=1", ...]`` -> {name: limit}; ValueError naming the valid names."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in TOLERANCE_NAMES:
            raise ValueError(f"--tolerance {item!r}: expected NAME=VALUE with NAME one of "
                             f"{', '.join(TOLERANCE_NAMES)}")
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"--tolerance {item!r}: {text!r} is not a number") from None
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"--tolerance {item!r}: the limit must be a finite number >= 0")
        out[name] = value
    return out


# -- parameters and models ---------------------------------------------------------------------
class ModelCache:
    """GyroModel per distinct set of model parameters (a rebuild costs ~0.1 s)."""

    def __init__(self) -> None:
        self._models: dict[tuple, object] = {}
        self._basis = None

    def get(self, values: Mapping[str, object]):
        from mrig_sim.dynamics.model import GyroModel  # noqa: PLC0415

        core = {k: v for k, v in values.items() if k in CORE_NAMES}
        key = tuple(sorted((k, repr(v)) for k, v in core.items()))
        if key not in self._models:
            try:
                pset = ParameterSet(core)
            except ParameterError as exc:
                raise BagError(f"the bag's parameters are invalid for this mrig_sim: "
                               f"{exc}") from None
            model = GyroModel.from_parameters(pset, basis=self._basis)
            self._basis = model.basis
            self._models[key] = model
        return self._models[key]


@dataclass
class Epoch:
    start: float                    # [s] from the first sample (-inf for the first)
    values: dict[str, object]


def epochs(data: BagData) -> list[Epoch]:
    """Parameter epochs: the start set, then one per recorded change that matters."""
    current = dict(data.parameters)
    out = [Epoch(-math.inf, dict(current))]
    for ev in data.events:
        relevant = {k: v for k, v in ev.changed.items()
                    if k in CORE_NAMES or k.startswith(EPOCH_PREFIXES)}
        if not relevant or all(current.get(k) == v for k, v in relevant.items()):
            current.update(ev.changed)
            continue
        current.update(ev.changed)
        out.append(Epoch(ev.time, dict(current)))
    return out


def epoch_settings(values: Mapping[str, object]) -> dict:
    """The electronics of one epoch: group trims [V] and the control mode."""
    trims = values.get("excitation.trim_voltages", (0.0, 0.0, 0.0, 0.0))
    return {"trim_voltages": [float(v) for v in trims],
            "control_mode": str(values.get("control.mode", DEFAULT_CONTROL_MODE))}


# -- true angle --------------------------------------------------------------------------------
def profile_of(data: BagData):
    """The built-in profile the bag ran (RateProfile), or None (topic input / changed)."""
    from mrig_sim.sensor.errors import ProfileError  # noqa: PLC0415
    from mrig_sim.sensor.profiles import parse_profile  # noqa: PLC0415

    spec = None
    duration = None
    if data.custom.get("rate_profile"):
        spec = data.custom["rate_profile"]
        try:
            duration = float(data.custom.get("duration", "nan"))
        except ValueError:
            duration = None
        duration = duration if duration is not None and math.isfinite(duration) else None
    elif data.parameters.get("rate_input.source") == "profile":
        spec = data.parameters.get("rate_input.profile")
    if not spec:
        return None
    if any(k.startswith("rate_input.") for ev in data.events for k in ev.changed):
        return None
    try:
        return parse_profile(str(spec), duration)
    except ProfileError:
        return None


def true_angle(data: BagData) -> tuple[np.ndarray, str]:
    """Integral of the true rate at each sample [rad] and the rule used (see module doc)."""
    t = data.t
    profile = profile_of(data)
    if profile is not None:
        from mrig_sim.node.inputs import ProfileRateInput  # noqa: PLC0415

        src = ProfileRateInput(profile, origin=0.0)
        inc = np.zeros(len(t))
        for k in range(1, len(t)):
            inc[k] = sum(0.5 * (r0 + r1) * (b - a) for a, b, r0, r1
                         in src.segments(float(t[k - 1]), float(t[k])))
        return np.cumsum(inc), f"profile {profile.spec}"
    from .input_replay import replayed_true_angle  # noqa: PLC0415

    replayed = replayed_true_angle(data)
    if replayed is not None:
        return replayed, "recorded angular_rate input replayed as the node integrates it"
    inc = np.zeros(len(t))
    inc[1:] = data.true_rate[1:] * np.diff(t)
    return np.cumsum(inc), "recorded rate held over each interval"


# -- segments ----------------------------------------------------------------------------------
@dataclass
class Segment:
    index: int
    first: int                      # first sample index with this rate
    last: int                       # last sample index
    start: float                    # t_start [s]
    end: float                      # t_end [s]
    rate: float
    epoch: int
    constant: bool = True

    @property
    def anchor(self) -> int:
        """Sample at t_start (the one before the first, or the first at the run start)."""
        return self.first - 1 if self.first > 0 else 0


def find_segments(data: BagData, min_samples: int = MIN_SAMPLES) -> list[Segment]:
    """Constant-rate segments within parameter epochs (see the module docstring)."""
    t, x = data.t, data.true_rate
    eps = epochs(data)
    starts = np.array([e.start for e in eps])
    epoch_of = np.searchsorted(starts, t, side="left") - 1   # t <= te stays in the old one
    epoch_of = np.clip(epoch_of, 0, len(eps) - 1)
    n = len(t)
    bounds = [0]
    for i in range(1, n):
        if x[i] != x[i - 1] or epoch_of[i] != epoch_of[i - 1]:
            bounds.append(i)
    bounds.append(n)
    runs = [(a, b - 1) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
    if len(runs) > 1 and runs[0] == (0, 0):          # sample 0: no step before it
        runs = [(0, runs[1][1])] + runs[2:]
    segs = []
    for a, b in runs:
        if b - a + 1 < min_samples:
            continue
        start = float(t[a - 1]) if a > 0 else float(t[0])
        segs.append(Segment(len(segs), a, b, start, float(t[b]), float(x[b]),
                            int(epoch_of[b])))
    if not segs:
        dt = np.diff(t)
        mean = float(np.sum(x[1:] * dt) / np.sum(dt)) if len(dt) and np.sum(dt) > 0 else 0.0
        segs.append(Segment(0, 0, n - 1, float(t[0]), float(t[-1]), mean,
                            int(epoch_of[-1]), constant=False))
    return segs


def fit_window(data: BagData, seg: Segment, settle: float) -> np.ndarray:
    """Sample indices of the fit window of ``seg`` (at least 3 when the segment has them)."""
    idx = np.arange(seg.first, seg.last + 1)
    t_lo = seg.start + settle * (seg.end - seg.start)
    sel = idx[data.t[idx] >= t_lo - 1e-12]
    if len(sel) < 3:
        sel = idx[-min(3, len(idx)):]
    return sel


def slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y(t) (centred for conditioning)."""
    if len(t) < 2:
        return math.nan
    tc = t - t.mean()
    den = float(np.dot(tc, tc))
    return float(np.dot(tc, y - y.mean()) / den) if den > 0 else math.nan


def _level_rank(level: str) -> int:
    return {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 1}.get(level, 1)


def segment_stats(data: BagData, seg: Segment, win: np.ndarray, model, true_ang: np.ndarray,
                  epoch_values: Mapping[str, object]) -> dict:
    """Everything reported for one segment (see the module docstring)."""
    from mrig_sim.dynamics.analytic import free_precession_rate  # noqa: PLC0415
    from mrig_sim.dynamics.orbital import whole_turn_mean_rate  # noqa: PLC0415

    coeffs = model.coefficients
    prediction = model.precession_prediction
    eta = float(model.readout_eta)          # the readout's (calibrated) eta_eff
    t = data.t[win]
    rates = data.true_rate[win]
    paper_each = free_precession_rate(coeffs, rates, data.major[win], data.quadrature[win])
    half_turns = 0
    if seg.constant:
        omega_true = seg.rate
        measured, half_turns = whole_turn_mean_rate(t, data.modal_angle[win])
        paper = float(np.mean(paper_each))
        analytic = prediction.mean_rate(omega_true)
        if not math.isfinite(analytic):        # no pumped limit cycle: free oscillations
            analytic = paper
    else:                   # varying rate: means over the window (angle change / duration)
        span = float(t[-1] - t[0])
        omega_true = float(true_ang[win[-1]] - true_ang[win[0]]) / span
        measured = float(data.modal_angle[win[-1]] - data.modal_angle[win[0]]) / span
        w = np.diff(t)
        paper = float(np.sum(0.5 * (paper_each[1:] + paper_each[:-1]) * w) / span)
        each = np.array([prediction.mean_rate(float(r)) for r in rates])
        if not np.all(np.isfinite(each)):      # no pumped limit cycle: free oscillations
            each = paper_each
        analytic = float(np.sum(0.5 * (each[1:] + each[:-1]) * w) / span)
    linear = prediction.eta * omega_true      # eta_eff Omega: the ideal pumped disk's rate
    nonlinear = analytic - linear
    drift = measured / eta - omega_true
    iv = win[win > 0]                       # intervals (t[i-1], t[i]] ending in the window
    dt = data.t[iv] - data.t[iv - 1]
    out_mean = (float(np.sum(data.rate_out[iv] * dt) / np.sum(dt)) if np.sum(dt) > 0
                else float(np.mean(data.rate_out[win])))
    err = data.yaw - true_ang
    a, b = seg.anchor, seg.last
    levels = [lvl for ts, lvl, _ in data.diagnostics if seg.start < ts <= seg.end + 1e-9]
    worst = max(levels, key=_level_rank) if levels else None
    return {
        "index": seg.index,
        "t_start": seg.start,
        "t_end": seg.end,
        "samples": int(seg.last - seg.first + 1),
        "fit_t_start": float(t[0]),
        "fit_samples": int(len(win)),
        "constant": seg.constant,
        "epoch": seg.epoch,
        "true_rate_rad_s": omega_true,
        "measured_precession_rate_rad_s": measured,
        "analytic_precession_rate_rad_s": analytic,
        "analytic_linear_rate_rad_s": linear,
        "scale_factor_correction": prediction.scale_factor_correction,
        "analytic_nonlinear_rate_rad_s": nonlinear,
        "paper_precession_rate_rad_s": paper,
        "lock_in_rate_rad_s": prediction.lock_in_rate,
        "analytic_law": "adler" if math.isfinite(prediction.drift_amplitude) else "eq4.7",
        "half_turns": half_turns,
        "drift_rad_s": drift,
        "drift_deg_h": drift * RAD_S_TO_DEG_H,
        "analytic_drift_rad_s": nonlinear / eta,
        "unexplained_drift_rad_s": (measured - analytic) / eta,
        "scale_factor": ((measured / eta) / omega_true if abs(omega_true) > RATE_FLOOR
                         else None),
        "rate_output_mean_rad_s": out_mean,
        "model_drift_mean_rad_s": float(np.mean(data.model_drift[win])),
        "angle_error_rad": float(err[b]),
        "segment_angle_error_rad": float(err[b] - err[a]),
        "true_angle_end_rad": float(true_ang[b]),
        "estimated_angle_end_rad": float(data.yaw[b]),
        "energy_mean": float(np.mean(data.energy[win])),
        "quadrature_mean": float(np.mean(data.quadrature[win])),
        "major_mean": float(np.mean(data.major[win])),
        "diagnostic_level": worst,
        "control": control_stats(data, float(t[0]), float(t[-1])),
        **epoch_settings(epoch_values),
        "parameters": {k: epoch_values[k] for k in sorted(epoch_values) if k in CORE_NAMES},
    }


@dataclass
class Analysis:
    """Result of :func:`analyze`: ``report`` is the JSON document; the rest feeds the plots."""

    report: dict
    data: BagData
    segments: list[Segment]
    windows: list[np.ndarray]
    true_angle: np.ndarray
    models: list


def analyze(data: BagData, settle: float = SETTLE_FRACTION,
            tolerances: Mapping[str, float] | None = None,
            t_max: float | None = None, cache: ModelCache | None = None) -> Analysis:
    """Analyse ``data`` (see the module docstring); ``t_max`` [s] ignores later samples
    (compare uses it to clip two runs to their common span)."""
    if not (0.0 <= settle < 1.0):
        raise ValueError(f"--settle must be in [0, 1), got {settle!r}")
    if t_max is not None:
        keep = int(np.searchsorted(data.t, t_max + 1e-9, side="right"))
        data = _clipped(data, keep)
    if not data.parameters:
        raise BagError(f"bag {str(data.path)!r} has no mrig_sim parameters (custom_data "
                       f"'parameters' or a ParameterEvent): recorded with another tool? Pass "
                       f"them with --config/--set")
    cache = cache or ModelCache()
    eps = epochs(data)
    models = [cache.get(e.values) for e in eps]
    true_ang, rule = true_angle(data)
    segs = find_segments(data)
    windows = [fit_window(data, s, settle) for s in segs]
    seg_rows = [segment_stats(data, s, w, models[s.epoch], true_ang, eps[s.epoch].values)
                for s, w in zip(segs, windows, strict=True)]
    coeffs = models[0].coefficients
    levels = [lvl for _, lvl, _ in data.diagnostics]
    err = data.yaw - true_ang
    dts = np.diff(data.t)
    summary = {
        "bag": str(data.path),
        "source": data.source,
        "samples": data.samples,
        "start_stamp_ns": int(data.t0_ns),
        "duration_s": data.duration,
        "output_rate_hz": float(1.0 / np.median(dts)) if len(dts) else None,
        "max_interval_s": data.max_interval,
        "settle_fraction": settle,
        "segments": len(seg_rows),
        "epochs": len(eps),
        "epoch_settings": [{"index": i, "t_start": max(0.0, e.start), **epoch_settings(e.values)}
                           for i, e in enumerate(eps)],
        "eta": float(coeffs.eta),
        "omega_rad_s": float(coeffs.omega),
        "cubic_total_A8": float(coeffs.cubic_total),
        "true_angle_rule": rule,
        "final_true_angle_rad": float(true_ang[-1]),
        "final_estimated_angle_rad": float(data.yaw[-1]),
        "final_angle_error_rad": float(err[-1]),
        "max_abs_drift_deg_h": _max_abs(r["drift_deg_h"] for r in seg_rows),
        "max_abs_angle_error_rad": float(np.max(np.abs(err))),
        "max_precession_rel_error": _max_abs(_tol_value("precession_rel_error", r)
                                             for r in seg_rows),
        "worst_diagnostic_level": max(levels, key=_level_rank) if levels else None,
        "clamped_intervals": [{"t_s": float(data.t[k]),
                               "interval_s": float(data.t[k] - data.t[k - 1]),
                               "lost_s": float(data.t[k] - data.t[k - 1] - data.max_jump)}
                              for k in data.clamped()],
        "parameters": {k: data.parameters[k] for k in sorted(data.parameters)},
    }
    checks = check_tolerances(seg_rows, tolerances or {})
    summary["tolerances"] = checks
    summary["passed"] = all(c["ok"] for c in checks)
    report = {"segments": seg_rows, "summary": summary}
    return Analysis(report, data, segs, windows, true_ang, models)


def _max_abs(values) -> float | None:
    vals = [abs(v) for v in values if v is not None and not (isinstance(v, float)
                                                              and math.isnan(v))]
    return max(vals) if vals else None


def check_tolerances(rows: Sequence[dict], limits: Mapping[str, float]) -> list[dict]:
    """One entry per limit: the worst value, the segment it is in, ok."""
    out = []
    for name, limit in limits.items():
        worst, where = None, None
        bad_nan = False
        for r in rows:
            v = _tol_value(name, r)
            if v is None:
                continue
            if math.isnan(v):
                bad_nan = True
                where = r["index"] if where is None else where
                continue
            if worst is None or v > worst:
                worst, where = v, r["index"]
        ok = not bad_nan and (worst is None or worst <= limit)
        out.append({"name": name, "limit": limit, "value": worst, "segment": where, "ok": ok})
    return out


def _clipped(data: BagData, keep: int) -> BagData:
    import dataclasses  # noqa: PLC0415

    keep = max(2, keep)
    arrays = {f.name: getattr(data, f.name)[:keep] for f in dataclasses.fields(data)
              if isinstance(getattr(data, f.name), np.ndarray)}
    t_last = float(data.t[keep - 1])
    return dataclasses.replace(
        data, **arrays,
        events=[e for e in data.events if e.time <= t_last],
        diagnostics=[d for d in data.diagnostics if d[0] <= t_last])


# -- text output -------------------------------------------------------------------------------
def _fmt(v, spec: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def format_table(report: dict) -> str:
    """The human-readable analysis table."""
    s = report["summary"]
    lines = [
        f"bag {s['bag']} ({s['source']}): {s['samples']} samples over {s['duration_s']:.3f} s "
        f"at {_fmt(s['output_rate_hz'], '.1f')} Hz; eta = {s['eta']:.6f}, "
        f"A8 = {s['cubic_total_A8']:.4e}",
        f"fit window: each segment without its first {s['settle_fraction']:.0%}; modal rates "
        f"in rad/s, drift = measured/eta - true (input-rate equivalent)",
        "",
        f"{'seg':>3} {'t [s]':>15} {'true':>8} {'measured':>13} {'analytic':>13} "
        f"{'eta*Omega':>13} {'nonlin':>10} {'drift':>11} {'drift':>10} {'scale':>12} "
        f"{'angle err':>10}",
        f"{'':>3} {'':>15} {'[rad/s]':>8} {'[rad/s]':>13} {'(Adler)':>13} {'':>13} "
        f"{'[rad/s]':>10} {'[rad/s]':>11} {'[deg/h]':>10} {'factor':>12} {'[rad]':>10}",
    ]
    for r in report["segments"]:
        span = f"{r['t_start']:.2f}-{r['t_end']:.2f}"
        lines.append(
            f"{r['index']:>3} {span:>15} {r['true_rate_rad_s']:>8.3f} "
            f"{r['measured_precession_rate_rad_s']:>13.8f} "
            f"{r['analytic_precession_rate_rad_s']:>13.8f} "
            f"{r['analytic_linear_rate_rad_s']:>13.8f} "
            f"{r['analytic_nonlinear_rate_rad_s']:>10.2e} {r['drift_rad_s']:>11.3e} "
            f"{r['drift_deg_h']:>10.3f} {_fmt(r['scale_factor'], '12.9f'):>12} "
            f"{r['angle_error_rad']:>10.2e}")
    lines.append("")
    for e in s.get("epoch_settings", []):
        trims = ", ".join(f"{t:+.4f}" for t in e["trim_voltages"])
        lines.append(f"epoch {e['index']} from t = {e['t_start']:.3f} s: trims [{trims}] V, "
                     f"control {e['control_mode']}")
    lines.extend(control_lines(report["segments"]))
    lines.append(f"final angle: true {s['final_true_angle_rad']:+.6f} rad, estimated "
                 f"{s['final_estimated_angle_rad']:+.6f} rad, error "
                 f"{s['final_angle_error_rad']:+.3e} rad; max |drift| "
                 f"{_fmt(s['max_abs_drift_deg_h'], '.4g')} deg/h; diagnostics worst "
                 f"{s['worst_diagnostic_level'] or '-'}")
    for c in s["clamped_intervals"]:
        lines.append(f"WARNING: the node's clock jumped {c['interval_s'] * 1e3:.0f} ms at "
                     f"t = {c['t_s']:.3f} s (> time.max_jump): {c['lost_s'] * 1e3:.0f} ms were "
                     f"not integrated (machine overloaded?); the angle error includes them")
    for c in s["tolerances"]:
        verdict = "ok" if c["ok"] else "EXCEEDED"
        lines.append(f"tolerance {c['name']} <= {c['limit']:g}: worst "
                     f"{_fmt(c['value'], '.4g')} (segment {c['segment']}) {verdict}")
    return "\n".join(lines)
