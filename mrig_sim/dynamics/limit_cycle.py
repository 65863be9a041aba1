"""The pumped limit cycle: measured mean precession rate and its phase reduction.

* :func:`measure_precession` -- mean modal precession rate [rad/s] of the simulated slow-flow
  limit cycle over whole half-turns of theta (the sweeps of Figs. 21-23, ``sweep`` metrics);
* :func:`phase_reduction_for` -- first-order phase reduction of the defects of a parameter set
  on the pumped ideal-disk limit cycle (:func:`mrig_sim.dynamics.analytic.phase_reduction`);
  :func:`drift_amplitude` its max|F| [rad/s];
* :func:`pair_split_hz` -- linear split of the working mode pair [Hz];
  :func:`adler_epsilon` -- Adler fit of measured rates [rad/s].
"""

from __future__ import annotations

import math

import numpy as np

from mrig_sim.dynamics import analytic
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import (
    PatternAngleUnwrapper,
    orbital_elements_array,
    rim_amplitude_array,
)
from mrig_sim.dynamics.stepper import SlowFlowStepper
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.reduction import ReducedBasis

#: lock-in test of :func:`measure_precession`: every LOCK_CHECK_S seconds, the pattern counts as
#: standing still when both its instantaneous rate and its mean rate since the previous check
#: are below LOCK_RATE_FRACTION |eta Omega|; two such checks in a row end the window early
LOCK_CHECK_S = 1.0
LOCK_RATE_FRACTION = 1e-4


def _wrapped_angle(x: np.ndarray) -> float:
    a, m, b, n = x
    return 0.5 * math.atan2(2.0 * (a * b + m * n), a * a + m * m - b * b - n * n)


def measure_precession(model: GyroModel, rate: float, state: np.ndarray | None = None, *,
                       settle: float = 0.5, half_turns: int = 4, max_window: float = 40.0,
                       sample_dt: float = 1e-3) -> dict:
    """Mean modal precession rate of the limit cycle at base rate ``rate`` [rad/s].

    Integrates the slow flow (:class:`SlowFlowStepper`, the node's integrator) from ``state``
    (default: the model's initial standing wave) for ``settle`` seconds, then measures until the
    unwrapped modal angle theta has advanced by ``half_turns`` x pi or ``max_window`` seconds
    passed (or earlier once the pattern stands still, see :data:`LOCK_CHECK_S`).  ``rate`` is
    ``N pi / t_N`` with N the number of whole half-turns completed and t_N the (interpolated)
    time they took: an integer number of periods of the rate's non-uniformity, so its mean is
    exact.  With no whole half-turn the rate is the total
    angle over the window (``half_turns`` 0), unless the pattern is ``locked`` (instantaneous
    rate below 1e-3 |eta Omega| and less than pi/2 of motion): then it is the final
    instantaneous rate (about 0).

    Keys: rate, eta_rate, ratio (rate / eta_rate), eq47 (eq. 4.7 with the cycle mean of r q),
    half_turns, window_s, settle_s, locked, status (ok | decayed | contact), r_mean, rq_mean,
    q_abs_max, amplitude_max, final_state.
    """
    x0 = model.initial_state() if state is None else np.asarray(state, dtype=float)
    stepper = SlowFlowStepper(model.flow, x0, model.max_step)
    coeffs = model.coefficients
    eta_rate = coeffs.eta * rate
    out = {"omega_rad_s": float(rate), "eta_rate": float(eta_rate), "rate": math.nan,
           "ratio": math.nan, "eq47": math.nan, "half_turns": 0, "window_s": 0.0,
           "settle_s": float(settle), "locked": False, "status": "ok", "r_mean": math.nan,
           "rq_mean": math.nan, "q_abs_max": math.nan, "amplitude_max": math.nan,
           "final_state": None}
    for _ in range(max(1, round(settle / sample_dt))):
        if stepper.step(sample_dt, rate) != "ok":
            out["status"] = "contact"
            return out
    x = stepper.state
    if float(x @ x) < 1e-12:
        out["status"] = "decayed"
        return out
    n_max = max(2, round(max_window / sample_dt))
    xs = np.empty((n_max + 1, 4))
    xs[0] = x
    unwrap = PatternAngleUnwrapper(_wrapped_angle(x))
    theta0 = unwrap.value
    target = half_turns * math.pi
    check = max(1, round(LOCK_CHECK_S / sample_dt))
    still = 0
    last_check = theta0
    small = LOCK_RATE_FRACTION * max(abs(eta_rate), 1e-3)
    k = 0
    for k in range(1, n_max + 1):
        if stepper.step(sample_dt, rate) != "ok":
            out["status"] = "contact"
            return out
        x = stepper.state
        xs[k] = x
        theta = unwrap.update(_wrapped_angle(x))
        if abs(theta - theta0) >= target:
            break
        if k % check == 0:      # locked in: standing still at two consecutive checks
            moved = abs(theta - last_check)
            last_check = theta
            quiet = moved < small * LOCK_CHECK_S and abs(stepper.precession_rate(rate)) < small
            still = still + 1 if quiet else 0
            if still >= 2:
                break
    xs = xs[:k + 1]
    if float(xs[-1] @ xs[-1]) < 1e-12:
        out["status"] = "decayed"
        return out
    el = orbital_elements_array(xs)
    theta = el["theta"] - el["theta"][0]
    total = float(theta[-1])
    turns = int(abs(total) // math.pi)
    if turns >= 1:
        level = turns * math.pi
        j = int(np.argmax(np.abs(theta) >= level))
        a0, a1 = abs(theta[j - 1]), abs(theta[j])
        t_n = (j - 1 + (level - a0) / (a1 - a0)) * sample_dt
        mean_rate = math.copysign(level, total) / t_n
        sl = slice(0, j + 1)
    else:
        t_n = k * sample_dt
        mean_rate = total / t_n
        sl = slice(None)
    rq = el["r"][sl] * el["q"][sl]
    rq_mean = float(np.mean(rq))
    inst = stepper.precession_rate(rate)
    locked = (turns == 0 and abs(total) < 0.5 * math.pi
              and abs(inst) < 1e-3 * max(abs(eta_rate), 1e-3))
    if locked:      # the mean over the window would only measure the approach to the lock angle
        mean_rate = inst
    amp = rim_amplitude_array(xs)
    out.update(rate=float(mean_rate),
               ratio=float(mean_rate / eta_rate) if eta_rate != 0 else math.nan,
               eq47=float(analytic.free_precession_rate(coeffs, rate, 1.0, rq_mean)),
               half_turns=turns, window_s=float(t_n), locked=bool(locked),
               r_mean=float(np.mean(el["r"][sl])), rq_mean=rq_mean,
               q_abs_max=float(np.max(np.abs(el["q"][sl]))), amplitude_max=float(np.max(amp)),
               final_state=[float(v) for v in stepper.state], instantaneous_rate=float(inst))
    return out


def phase_reduction_for(params: ParameterSet, basis: ReducedBasis | None) -> analytic.PhaseReduction | None:
    """Phase reduction (:func:`mrig_sim.dynamics.analytic.phase_reduction`) of the defects of
    ``params`` on the pumped ideal-disk limit-cycle family at the same voltages and detuning
    mode; ``None`` when the ideal disk has no stable steady state inside the gap there."""
    ideal = GyroModel.from_parameters(params.updated({"defects.density_amplitude": 0.0,
                                                      "defects.stiffness_amplitude": 0.0}),
                                      basis=basis)
    perturbed = GyroModel.from_parameters(params, basis=ideal.basis)
    c = ideal.coefficients
    stable = [p for p in analytic.frequency_response(c, [c.detuning]) if p.stable]
    if not stable:
        return None
    p = max(stable, key=lambda b: b.amplitude)
    steady = p.amplitude * np.array([math.cos(p.phase), math.sin(p.phase), 0.0, 0.0])
    return analytic.phase_reduction(ideal.flow, perturbed.flow, steady)


def drift_amplitude(red: analytic.PhaseReduction | None) -> float:
    """max|F(theta)| [rad/s] of a phase reduction (nan for ``None``)."""
    return float(np.max(np.abs(red.drift))) if red is not None else math.nan


def pair_split_hz(params: ParameterSet, basis: ReducedBasis | None) -> float:
    """(omega2 - omega1) / 2pi [Hz] of the linearised working mode pair of ``params``."""
    f1, f2 = GyroModel.from_parameters(params, basis=basis).coefficients.linear_frequencies()
    return (f2 - f1) / (2.0 * math.pi)


def adler_epsilon(points: list[dict]) -> tuple[float, float, int]:
    """Fit eps of rate = sign sqrt((eta Omega)^2 - eps^2) over rotating points: mean, std, n."""
    eps2 = [p["eta_rate"] ** 2 - p["rate"] ** 2 for p in points
            if p["status"] == "ok" and p["half_turns"] >= 1]
    if not eps2:
        return math.nan, math.nan, 0
    eps = np.sqrt(np.maximum(eps2, 0.0))
    return float(np.mean(eps)), float(np.std(eps)), len(eps)
