"""The metrics of one sweep run, measured with the existing batch API.

* ``split_hz`` -- analytic: ``(f2 - f1)`` [Hz] of the linearised defect-split mode pair
  (:meth:`ModalCoefficients.linear_frequencies`, as ``mrig-sim modes``).
* ``lock_in_rate_rad_s`` -- analytic: the base rate [rad/s] below which the pattern locks
  (under whole_angle: the closed loop's first-order law, :func:`lock_in_rate`),
  ``max|F(theta)| / |eta|`` of the first-order phase reduction of the defects (and trims) on
  the pumped ideal-disk limit cycle (:func:`lock_in_rate`); NaN when the ideal disk has no
  stable pumped state at these voltages.
* ``drift_deg_h`` and ``scale_factor_error_ppm`` -- simulated, rate-table style: the
  protocol's profile is run as given (+) and mirrored (-, every rate negated) with
  :func:`mrig_sim.sensor.run.simulate`; on the settled second half of the last constant-rate
  segment (rate R) the mean rate output is ``w+`` and ``w-`` (modal slope / eta).  Then
  drift (bias) = ``(w+ + w-)/2`` [deg/h] and scale-factor error =
  ``((w+ - w-) / (2 R) - 1) * 1e6`` [ppm].  With R = 0 only the + run is made: drift = ``w+``,
  scale-factor error NaN.  A window shorter than one pattern half-turn (pi / |eta R|)
  averages the angle-dependent drift F(theta) over the angles it sweeps only, so both depend
  on ``initial.pattern_angle`` relative to the defect axes (which a SPEC can vary).
* ``arw_deg_rt_h`` -- simulated: a static segment (rate 0, ``protocol.static_duration``)
  through :class:`mrig_sim.sensor.core.GyroCore` with all its seeded noise sources, rate
  output sampled every ``1/output_rate``; over the segment's second half (the first half lets
  the pattern settle) the overlapping Allan deviation of the project
  (:func:`mrig_sim.analysis.allan.allan_deviation`) fitted with its two white terms
  (:func:`short_record_arw`) gives the angle random walk N [rad/s^0.5], in deg/h^0.5.  The
  fit keeps the readout chain's white angle noise in its own term, so N is the white *rate*
  noise (thermomechanical plus ``noise.angle_random_walk``).  A short record scatters: ~30 %
  between seeds at the default noise from 2 s at 200 Hz (docs/model.md section 16).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from scipy.optimize import nnls

from mrig_sim.analysis.allan import allan_deviation
from mrig_sim.dynamics.analytic import phase_reduction
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.precession import (ideal_coefficients, pumped_standing_wave,
                                          refine_standing_wave)
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.resonator.reduction import ReducedBasis
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.profiles import RateProfile, parse_profile
from mrig_sim.sensor.run import simulate

from .spec import Protocol

#: (rad/s) -> (deg/h)
DEG_PER_H_PER_RAD_S = 180.0 / math.pi * 3600.0
#: (rad/s^0.5) -> (deg/h^0.5): sqrt(h) = 60 sqrt(s)
DEG_RT_H_PER_RAD_RT_S = 180.0 / math.pi * 60.0
#: status ranking: the worst of a run's segments is the run's status
STATUS_RANK = {"ok": 0, "decayed": 1, "contact": 2, "balance_failed": 3, "error": 4,
               "invalid": 5}


@dataclass
class Measurement:
    """Metrics of one run (NaN where not measured) with its status and a one-line message."""

    values: dict[str, float]
    status: str = "ok"
    message: str = ""

    def worsen(self, status: str, message: str) -> None:
        if STATUS_RANK.get(status, 4) > STATUS_RANK.get(self.status, 4):
            self.status, self.message = status, message


def mirrored(profile: RateProfile) -> RateProfile:
    """The same profile with every rate negated (the rate table turned the other way)."""
    return replace(profile, spec=f"-({profile.spec})", values=-profile.values,
                   amplitude=-profile.amplitude, offset=-profile.offset)


def _ideal_flow(model: GyroModel) -> SlowFlow:
    c = model.coefficients
    return SlowFlow.from_system(ModalSystem.from_coefficients(ideal_coefficients(model.basis, c)))


def lock_in_rate(params: Mapping[str, object], model: GyroModel) -> float:
    """Analytic lock-in rate ``max|F(theta)| / |eta|`` [rad/s]; NaN without a stable pumped
    state.  F is the first-order phase reduction (:func:`mrig_sim.dynamics.analytic.
    phase_reduction`, 64 angles) of everything that breaks the rotation symmetry -- density,
    stiffness, gap, damping mismatch and the anisotropic part of the trims -- on the pumped
    standing waves of the ideal disk at the same voltages, Q and pump frequency
    (:func:`~mrig_sim.dynamics.precession.ideal_coefficients`, as ``mrig-sim balance``).  So
    after balancing it keeps the 4 theta / 6 theta harmonics the trims leave (docs/model.md
    7.3); the second-order residue of two large cancelling perturbations is not in it.

    Trims of ~2 V move the mean V^2 enough for the phase root search to miss the pumped cycle
    (2 of 200 balanced as-fabricated disks); then the cycle of the untrimmed ideal disk is
    refined onto the trimmed one (Gauss-Newton, as ``mrig-sim balance`` does).

    Under ``control.mode: whole_angle`` it is the closed loop's first-order law instead
    (:attr:`GyroModel.precession_prediction`, docs/model.md 17.5): the quadrature loop removes
    the split's drift, the damping mismatch's ``omega delta / (4 Q)`` stays (Lynch); 0 for a
    disk without damping mismatch.  The second-order residue is only in the simulated
    metrics."""
    if model.control is not None:
        return float(model.precession_prediction.lock_in_rate)
    ideal = _ideal_flow(model)
    steady = pumped_standing_wave(ideal)
    if steady is None and any(params.get("excitation.trim_voltages") or ()):
        untrimmed = GyroModel.from_parameters(
            params.updated({"excitation.trim_voltages": (0.0, 0.0, 0.0, 0.0)}), basis=model.basis)
        guess = pumped_standing_wave(_ideal_flow(untrimmed))
        steady = None if guess is None else refine_standing_wave(ideal, guess)
    if steady is None:
        return math.nan
    red = phase_reduction(ideal, model.flow, steady)
    return float(np.max(np.abs(red.drift)) / abs(red.eta))


def _output_rate(params: Mapping[str, object], profile: RateProfile, protocol: Protocol,
                 basis: ReducedBasis, m: Measurement) -> tuple[float, float]:
    """(mean rate output [rad/s], segment rate R [rad/s]) of one simulate() run."""
    res = simulate(params, profile, protocol.duration, output_rate=protocol.output_rate,
                   basis=basis)
    if res.status != "ok":
        m.worsen(res.status, res.message)
    seg = res.summary["rate_segment"]
    if seg is None:
        m.worsen("error", f"rate profile {profile.spec!r} has no constant-rate segment to "
                          f"measure drift and scale factor on")
        return math.nan, math.nan
    eta = res.model.readout_eta
    return res.summary["measured_precession_rate_rad_s"] / eta, float(seg["true_rate_rad_s"])


def _drift_and_scale_factor(params: Mapping[str, object], protocol: Protocol,
                            basis: ReducedBasis, m: Measurement) -> tuple[float, float]:
    profile = parse_profile(protocol.rate_profile, protocol.duration)
    w_plus, rate = _output_rate(params, profile, protocol, basis, m)
    if not math.isfinite(rate):
        return math.nan, math.nan
    if rate == 0.0:
        return w_plus * DEG_PER_H_PER_RAD_S, math.nan
    w_minus, _ = _output_rate(params, mirrored(profile), protocol, basis, m)
    bias = 0.5 * (w_plus + w_minus)
    scale = (w_plus - w_minus) / (2.0 * rate)
    return bias * DEG_PER_H_PER_RAD_S, (scale - 1.0) * 1e6


def static_arw(params: Mapping[str, object], model: GyroModel, protocol: Protocol,
               m: Measurement) -> float:
    """ARW [deg/h^0.5] from the static segment (see the module docstring)."""
    core = GyroCore(params, model=model)
    dt = 1.0 / protocol.output_rate
    n = int(round(protocol.static_duration * protocol.output_rate))
    rates = np.empty(n)
    for k in range(n):
        status = core.advance(dt, 0.0)
        rates[k] = core.sample().reading.estimated_rate
        if status != "ok":
            m.worsen(status, f"static segment: {status} at t = {(k + 1) * dt:.6g} s")
            return math.nan
    tail = rates[n // 2:]
    if np.ptp(tail) == 0.0:
        return 0.0                       # no noise source at all: nothing to fit
    try:
        tau, adev = allan_deviation(tail, protocol.output_rate)
    except ValueError as exc:
        m.worsen("error", f"static segment: {exc}")
        return math.nan
    return short_record_arw(tau, adev) * DEG_RT_H_PER_RAD_RT_S


def short_record_arw(tau: np.ndarray, adev: np.ndarray) -> float:
    """N [rad/s^0.5] of ``sigma^2 = 3 Q^2/tau^2 + N^2/tau`` fitted to an Allan deviation.

    The two white terms of :func:`mrig_sim.analysis.allan.fit_terms` only (non-negative least
    squares on the relative deviations): a record of a few seconds cannot resolve the bias
    instability and rate random walk terms, and with them free the four-term fit put the
    white rate noise into them (N = 0 for 4 of 6 seeds at 1 s, 200 Hz)."""
    basis = np.column_stack([3.0 / tau ** 2, 1.0 / tau])
    coef, _ = nnls(basis / adev[:, None] ** 2, np.ones_like(tau))
    return float(math.sqrt(coef[1]))


def analytic_metrics(params: Mapping[str, object], model: GyroModel, metrics: tuple[str, ...],
                     m: Measurement) -> None:
    """``split_hz`` [Hz] and ``lock_in_rate_rad_s`` [rad/s] (when requested) into ``m``."""
    if "split_hz" in metrics:
        f1, f2 = model.coefficients.linear_frequencies()
        m.values["split_hz"] = abs(f2 - f1) / (2.0 * math.pi)
    if "lock_in_rate_rad_s" in metrics:
        m.values["lock_in_rate_rad_s"] = lock_in_rate(params, model)


def measure(params: Mapping[str, object], protocol: Protocol, metrics: tuple[str, ...],
            basis: ReducedBasis) -> Measurement:
    """Every requested numeric metric of one run (``params``: a validated ParameterSet)."""
    m = Measurement({})
    model = GyroModel.from_parameters(params, basis=basis)
    analytic_metrics(params, model, metrics, m)
    if "drift_deg_h" in metrics or "scale_factor_error_ppm" in metrics:
        drift, sf = _drift_and_scale_factor(params, protocol, model.basis, m)
        m.values["drift_deg_h"], m.values["scale_factor_error_ppm"] = drift, sf
    if "arw_deg_rt_h" in metrics:
        m.values["arw_deg_rt_h"] = static_arw(params, model, protocol, m)
    return m
