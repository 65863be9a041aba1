"""Electronic balancing as a device does it: identify the drift from the sensor's own output.

(docs/model.md section 7.4; the model's own answer is :mod:`mrig_sim.dynamics.balance`.)

The routine drives a replica of the sensor (:class:`~mrig_sim.sensor.core.GyroCore` with the
same parameters: the same physics, noise included) at rest and reads only what the readout
gives -- the pattern angle theta, major axis r and quadrature q of the demodulated (C, S)
orbit.  It never reads the model's coefficients or the analytic drift.

* **Probe** (:func:`measure_drift`): settle the pumped standing wave, then place the pattern at
  ``probes`` modal angles ``theta_k = k pi / probes`` (the forcer electrodes' job,
  :meth:`GyroCore.place_pattern`), wait ``settle`` seconds and fit the slope of theta(t) over
  ``window`` seconds: the drift theta' at the mean angle.  A least-squares fit of
  ``c0 + sum_{h<=3} (c_h cos 2h theta + s_h sin 2h theta)`` to the probes gives the drift's
  first harmonic ``y = (c_1, s_1)`` -- the Adler vector (F_c, F_s) of section 7.2 as measured;
  the same fit of the slope of q/r gives the quadrature growth's first harmonic.
* **Two stages.**  A large split (F ~ 900 rad/s for a density defect of 1e-4) locks the pattern
  within a millisecond, faster than the pumped cycle relaxes (~300 1/s), so the settled drift
  cannot be measured there.  The **coarse** stage nulls the quadrature growth right after
  placement (``settle`` 0, window 0.1 ms): (q/r)' = -(omega/2)(d_s cos 2 theta - d_c sin 2
  theta) for a deviatoric split (d_c, d_s), nearly linear in the trims, vanishing near balance;
  the **fine** stage the settled drift (30 ms, then 10 ms).
* **Trims.**  Each stage is Newton's method in the antisymmetric pair trims
  ``(u_c, u_s, -u_c, -u_s)`` (the 2n harmonic, section 7.3) with the Jacobian identified by
  trim perturbations (central differences of the measured y), kept while it contracts (Broyden
  update), re-identified otherwise; it stops when ``|y|`` is below ``tolerance`` [rad/s] or the
  iteration budget is spent (the result then says so: ``converged`` false).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from mrig_sim.dynamics.balance import pair_trims
from mrig_sim.params import ParameterError, ParameterSet

from .core import GyroCore

#: harmonics (in 2 theta) fitted to the probed drift: the first is the target, 2 and 3 are
#: the 4 theta / 6 theta terms (rim harmonics 4n, 6n and second order) that would alias into it
FIT_HARMONICS = 3
#: a replica whose major semi-axis is below this after the warm-up has no cycle to probe
MIN_AMPLITUDE = 0.05


@dataclass(frozen=True)
class Stage:
    """Timing of one measurement [s]: settle after placement, then the fitted window."""

    settle: float
    window: float
    interval: float = 2e-4         # readout sampling of theta [s]


@dataclass(frozen=True)
class IdentifySettings:
    """The routine's budget (every time is simulated time of the replica) [s, V, rad/s]."""

    probes: int = 12
    warmup: float = 0.1            # settle the pumped cycle from the initial state
    #: the replica's standing wave starts at this fraction of the gap (near the pumped cycle;
    #: a large split does not let the pump start it from a small amplitude); None: the
    #: ``initial.amplitude`` parameter
    start_amplitude: float | None = 0.45
    #: largest Newton step in the pair trims, as a fraction of excitation.dc_voltage
    max_step_fraction: float = 0.5
    coarse: Stage = Stage(0.0, 1e-4, 2e-5)
    fine: Stage = Stage(0.03, 0.01)
    coarse_iterations: int = 4
    fine_iterations: int = 6
    coarse_reduction: float = 0.02  # coarse stage stops at this fraction of its first |y|
    tolerance: float = 2e-3         # fine stage stops at |y| below this [rad/s]
    trim_step: float = 5e-3         # trim perturbation for the Jacobian [V] (or 1 % of |u|)

    def measurement_time(self, stage: Stage) -> float:
        """Simulated time of one measurement [s]."""
        return self.warmup + self.probes * (stage.settle + stage.window)

    def max_measurements(self, iterations: int) -> int:
        """Bound on the measurements of one stage: 1 + per iteration 4 (Jacobian) + 1."""
        return 1 + 5 * iterations

    def max_simulated_time(self) -> float:
        """Bound on the simulated time of :func:`identify_trims` [s] (20.1 s by default)."""
        return (self.max_measurements(self.coarse_iterations) * self.measurement_time(
            self.coarse) + self.max_measurements(self.fine_iterations)
            * self.measurement_time(self.fine))


@dataclass(frozen=True)
class DriftMeasurement:
    """One probe sweep at given trims: the drift's harmonics as the readout shows them."""

    trims: tuple[float, float, float, float]
    first_harmonic: tuple[float, float]   # (F_c, F_s) [rad/s]
    quadrature_harmonic: tuple[float, float]   # first harmonic of (q/r)' [1/s]
    harmonics: tuple[float, ...]          # c0, c1, s1, c2, s2, c3, s3 [rad/s]
    max_abs_drift: float                  # largest probed |theta'| [rad/s]
    amplitude: float                      # mean major semi-axis r of the probes

    @property
    def drift_amplitude(self) -> float:
        """|y| = sqrt(F_c^2 + F_s^2) [rad/s]."""
        return math.hypot(*self.first_harmonic)


@dataclass
class IdentifyResult:
    """What :func:`identify_trims` found (angles modal, rates rad/s, trims V, times s)."""

    trim_voltages: tuple[float, float, float, float]
    residual_drift_amplitude_rad_s: float
    residual_max_drift_rad_s: float
    residual_harmonics_rad_s: tuple[float, ...]
    converged: bool
    measurements: int
    simulated_time_s: float
    wall_time_s: float
    history: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        out = dict(self.__dict__)
        out["trim_voltages"] = list(self.trim_voltages)
        out["residual_harmonics_rad_s"] = list(self.residual_harmonics_rad_s)
        return out


def fit_drift(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Least-squares c0, c1, s1, ... of rates = c0 + sum_h c_h cos 2h th + s_h sin 2h th."""
    cols = [np.ones_like(angles)]
    for h in range(1, FIT_HARMONICS + 1):
        cols += [np.cos(2 * h * angles), np.sin(2 * h * angles)]
    coef, *_ = np.linalg.lstsq(np.array(cols).T, rates, rcond=None)
    return coef


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    tc = t - t.mean()
    return float(np.dot(tc, y - y.mean()) / np.dot(tc, tc))


def measure_drift(params: ParameterSet, trims: tuple[float, float, float, float],
                  stage: Stage, settings: IdentifySettings) -> DriftMeasurement:
    """Probe the replica with ``trims`` (see the module docstring); only readout values used."""
    updates: dict[str, object] = {"excitation.trim_voltages": list(trims)}
    if settings.start_amplitude is not None:
        updates["initial.amplitude"] = settings.start_amplitude
    core = GyroCore(params.updated(updates))
    dt = stage.interval
    core.advance(settings.warmup, 0.0)
    if core.sample().reading.major < MIN_AMPLITUDE:
        raise ValueError(f"identify: the standing wave decays at trims {list(trims)} V (no "
                         f"pumped cycle to probe: excitation.ac_voltage below the threshold, "
                         f"or a split too large for the pump?)")
    settle_steps = int(round(stage.settle / dt))
    window_steps = max(3, int(round(stage.window / dt)) + 1)
    angles, rates, amps, qrates = [], [], [], []
    for k in range(settings.probes):
        core.place_pattern(math.pi * k / settings.probes)
        if settle_steps:
            core.advance(settle_steps * dt, 0.0)
        t, th, qr = (np.empty(window_steps) for _ in range(3))
        for i in range(window_steps):
            core.advance(dt, 0.0)
            reading = core.sample().reading
            t[i], th[i] = core.time, reading.modal_angle
            qr[i] = reading.quadrature / reading.major
            amps.append(reading.major)
        angles.append(float(np.mean(th)))
        rates.append(_slope(t, th))
        qrates.append(_slope(t, qr))
    angles_a, rates_a = np.array(angles), np.array(rates)
    coef = fit_drift(angles_a, rates_a)
    if not np.all(np.isfinite(coef)):
        raise ValueError("identify: the probed drift is not finite (no pumped standing wave?)")
    qcoef = fit_drift(angles_a, np.array(qrates))
    return DriftMeasurement(trims=tuple(trims), first_harmonic=(float(coef[1]), float(coef[2])),
                            quadrature_harmonic=(float(qcoef[1]), float(qcoef[2])),
                            harmonics=tuple(float(c) for c in coef),
                            max_abs_drift=float(np.max(np.abs(rates_a))),
                            amplitude=float(np.mean(amps)))


def _newton(measure: Callable[[np.ndarray], DriftMeasurement],
            target: Callable[[DriftMeasurement], np.ndarray], u: np.ndarray,
            iterations: int, done: Callable[[float], bool], step: float, max_step: float,
            log: list[dict], stage: str) -> tuple[np.ndarray, DriftMeasurement]:
    """Newton in the pair trims on ``target(measurement)`` (2 values) with an identified
    (perturbation) Jacobian; Broyden updates while |y| falls by 3x per step, re-identified
    otherwise.  Returns the point of the smallest |y|."""
    def norm(mm: DriftMeasurement) -> float:
        return float(np.linalg.norm(target(mm)))

    m = measure(u)
    y = target(m)
    log.append({"stage": stage, "trims": list(m.trims), "target": norm(m),
                "drift_amplitude_rad_s": m.drift_amplitude})
    best = (u, m)
    jac = None
    for _ in range(iterations):
        if done(norm(m)):
            break
        if jac is None:
            h = max(step, 0.01 * float(np.linalg.norm(u)))
            jac = np.empty((2, 2))
            for k in range(2):
                du = np.zeros(2)
                du[k] = h
                jac[:, k] = (target(measure(u + du)) - target(measure(u - du))) / (2.0 * h)
        try:
            du = np.linalg.solve(jac, -y)
        except np.linalg.LinAlgError:
            break
        if float(np.linalg.norm(du)) > max_step:
            du = du * (max_step / float(np.linalg.norm(du)))
        m_new = None
        for _ in range(6):          # a step outside the voltage range is halved
            try:
                m_new = measure(u + du)
                break
            except ParameterError:
                du = 0.5 * du
        if m_new is None:
            break
        u_new = u + du
        y_new = target(m_new)
        log.append({"stage": stage, "trims": list(m_new.trims), "target": norm(m_new),
                    "drift_amplitude_rad_s": m_new.drift_amplitude})
        if norm(m_new) < norm(best[1]):
            best = (u_new, m_new)
        if norm(m_new) < norm(m) / 3.0:
            jac = jac + np.outer(y_new - y - jac @ du, du) / float(du @ du)   # Broyden
        else:
            jac = None
        if norm(m_new) > 3.0 * norm(m):
            u_new, m_new, y_new = best[0], best[1], target(best[1])
        u, m, y = u_new, m_new, y_new
    return best


def identify_trims(params: Mapping[str, object] | ParameterSet,
                   settings: IdentifySettings | None = None,
                   start_trims: tuple[float, ...] | None = None,
                   progress: Callable[[str], None] | None = None) -> IdentifyResult:
    """Identify and null the split-induced drift of ``params``'s device from its readout.

    ``start_trims``: the pair part (groups 0 and 1 minus 2 and 3, halved) is the first guess
    (default zero).  Bounded: :meth:`IdentifySettings.max_simulated_time` of simulated time.
    """
    settings = settings or IdentifySettings()
    pset = params if isinstance(params, ParameterSet) else ParameterSet(params)
    wall0 = time.perf_counter()
    counts = {"coarse": 0, "fine": 0}
    log: list[dict] = []

    def measurer(stage_name: str, stage: Stage):
        def measure(u: np.ndarray) -> DriftMeasurement:
            counts[stage_name] += 1
            if progress is not None:
                progress(f"{stage_name} measurement {counts[stage_name]}")
            return measure_drift(pset, pair_trims(u), stage, settings)
        return measure

    t0 = np.zeros(2) if start_trims is None else np.array(
        [0.5 * (start_trims[0] - start_trims[2]), 0.5 * (start_trims[1] - start_trims[3])])
    first: list[float] = []
    max_step = settings.max_step_fraction * float(pset["excitation.dc_voltage"])

    def coarse_done(amp: float) -> bool:
        if not first:
            first.append(amp)
        return amp <= settings.coarse_reduction * first[0]

    u, _ = _newton(measurer("coarse", settings.coarse),
                   lambda mm: np.array(mm.quadrature_harmonic), t0, settings.coarse_iterations,
                   coarse_done, settings.trim_step, max_step, log, "coarse")
    u, m = _newton(measurer("fine", settings.fine), lambda mm: np.array(mm.first_harmonic),
                   u, settings.fine_iterations,
                   lambda amp: amp <= settings.tolerance, settings.trim_step, max_step, log,
                   "fine")
    sim = (counts["coarse"] * settings.measurement_time(settings.coarse)
           + counts["fine"] * settings.measurement_time(settings.fine))
    return IdentifyResult(
        trim_voltages=pair_trims(u), residual_drift_amplitude_rad_s=m.drift_amplitude,
        residual_max_drift_rad_s=m.max_abs_drift, residual_harmonics_rad_s=m.harmonics,
        converged=m.drift_amplitude <= settings.tolerance,
        measurements=counts["coarse"] + counts["fine"], simulated_time_s=sim,
        wall_time_s=time.perf_counter() - wall0, history=log)


__all__ = ["DriftMeasurement", "IdentifyResult", "IdentifySettings", "Stage", "fit_drift",
           "identify_trims", "measure_drift"]
