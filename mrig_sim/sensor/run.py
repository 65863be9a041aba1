"""Batch run of the virtual gyro without a ROS graph (``mrig-sim simulate``).

``model="averaged"``: the node's :class:`~mrig_sim.sensor.core.GyroCore` driven exactly as
the batch bag drives it (same stamps, profile segments, seeded noise, readout chain and
data-valid flag), so ``--csv``/``--json`` and the bag carry the same output.
``model="full"``: the fast modal ODE (:func:`scipy.integrate.solve_ivp`; with thermomechanical
noise a fixed-step RK4 with the FDT force; slow: ~1e5 fast periods per second of simulated time
at 4.5 MHz) with the noise-free vectorised readout, for validation.  Output samples are taken every
``1/output_rate`` seconds; step boundaries also fall on every jump of the profile.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.integrate import solve_ivp

from mrig_sim.dynamics.analytic import free_precession_rate, instantaneous_precession_rate
from mrig_sim.dynamics.budget import (
    BATCH_REFUSE_WALL_S,
    BATCH_SLOWDOWN_WARNING,
    NODE_SUBSTEPS_PER_SECOND,
    predicted_step_cost,
)
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.noise import fast_force_covariance, integrate_fast_with_noise
from mrig_sim.params import ParameterSet
from mrig_sim.params.schema import SPECS_BY_NAME
from mrig_sim.dynamics.orbital import rim_amplitude, whole_turn_mean_rate
from mrig_sim.resonator.reduction import ReducedBasis

from .core import THERMAL_STREAM
from .profiles import RateProfile
from .readout import DECAYED_AMPLITUDE, readout_arrays

#: fraction of the last constant-rate segment skipped before fitting the precession rate
SETTLE_FRACTION = 0.5


def batch_cost_warning(params: Mapping[str, object], duration: float,
                       profile: RateProfile | None = None) -> str:
    """The batch form of the node's compute budget: '' or a warning when the averaged run is
    predicted to take more than BATCH_SLOWDOWN_WARNING x its simulated time (a note when it
    is faster but the node would reject the parameters).

    Raises ValueError (exit 2) when the run would take more than BATCH_REFUSE_WALL_S
    (e.g. ``resonator.quality_factor = 1e-300``: ~1e302 s). The prediction is the node's
    (:func:`~mrig_sim.dynamics.budget.predicted_step_cost` at the initial standing wave and
    the profile's largest |rate|) times the measured cost of one sub-step.
    """
    gyro = GyroModel.from_parameters(params)
    max_rate = 0.0
    if profile is not None:
        grid = np.linspace(0.0, duration, 2001)
        max_rate = float(np.max(np.abs([profile.rate(float(t)) for t in grid])))
    cost = predicted_step_cost(gyro.flow, gyro.initial_state(), gyro.max_step, max_rate)
    factor = cost.wall_factor()
    cause = ("integration.max_step" if cost.limited_by == "max_step" else
             f"the slow flow's stiffness {cost.rho:.3g} 1/s (excitation.detuning, "
             f"resonator.quality_factor, voltages)")
    if not math.isfinite(factor) or factor * duration > BATCH_REFUSE_WALL_S:
        raise ValueError(f"this run would take ~{factor * duration:.3g} s of wall time "
                         f"({cost.substeps_per_second:.3g} RK4 sub-steps per simulated second, "
                         f"set by {cause}): refused (limit {BATCH_REFUSE_WALL_S:g} s)")
    if factor <= BATCH_SLOWDOWN_WARNING:
        if cost.substeps_per_second > NODE_SUBSTEPS_PER_SECOND:
            return (f"note: {cost.substeps_per_second:.3g} RK4 sub-steps per simulated second "
                    f"(set by {cause}; predicted {factor:.3g} x real time): the node would "
                    f"reject these parameters (compute budget "
                    f"{NODE_SUBSTEPS_PER_SECOND:.0e} /s)")
        return ""
    return (f"warning: this run is predicted to take ~{factor * duration:.3g} s of wall time "
            f"for {duration:g} s simulated ({factor:.3g} x; {cost.substeps_per_second:.3g} "
            f"RK4 sub-steps per simulated second, set by {cause}); the node would reject "
            f"these parameters (compute budget)")


@dataclass
class RunResult:
    """Samples of a batch run (arrays of one row per output sample) and its summary."""

    model: GyroModel
    profile: RateProfile
    time: np.ndarray
    true_rate: np.ndarray
    true_angle: np.ndarray
    state: np.ndarray                 # (N, 4): a, m, b, n
    modal_angle: np.ndarray
    major: np.ndarray
    quadrature: np.ndarray
    energy: np.ndarray
    estimated_angle: np.ndarray
    estimated_rate: np.ndarray
    contact_amplitude: np.ndarray
    status: str
    message: str
    summary: dict = field(default_factory=dict)
    rate_variance: np.ndarray | None = None     # reported z-rate variance [(rad/s)^2]
    angle_variance: np.ndarray | None = None    # reported yaw variance [rad^2]
    valid: np.ndarray | None = None             # data-valid flag per sample

    CSV_COLUMNS = ("t_s", "true_rate_rad_s", "a", "m", "b", "n", "theta_rad", "r", "q",
                   "estimated_angle_rad", "estimated_rate_rad_s", "rate_variance_rad2_s2",
                   "data_valid")

    def csv_rows(self) -> np.ndarray:
        n = len(self.time)
        var = self.rate_variance if self.rate_variance is not None else np.full(n, np.nan)
        valid = self.valid if self.valid is not None else np.ones(n, dtype=bool)
        return np.column_stack([self.time, self.true_rate, self.state, self.modal_angle,
                                self.major, self.quadrature, self.estimated_angle,
                                self.estimated_rate, var, valid.astype(float)])


def _last_constant_window(profile: RateProfile, duration: float,
                          t_stop: float) -> tuple[float, float, float] | None:
    segments = [s for s in profile.constant_segments(duration) if s[0] < t_stop]
    if not segments:
        return None
    lo, hi, rate = segments[-1]
    hi = min(hi, t_stop)
    return lo + SETTLE_FRACTION * (hi - lo), hi, rate


def simulate(params: Mapping[str, object], profile: RateProfile, duration: float,
             output_rate: float = 1000.0, model: str = "averaged",
             progress: Callable[[float], None] | None = None,
             basis: ReducedBasis | None = None) -> RunResult:
    """Run the gyro for ``duration`` s under ``profile``; samples at ``output_rate`` Hz.

    Stops early with status ``contact`` when the rim reaches the electrodes.  ``progress``
    (if given) is called with the simulated time after every output sample.  The readout
    (pattern angle, estimates, elements) is computed for all samples at the end, vectorised;
    ``model="full"``: the noise-free readout of :func:`~mrig_sim.sensor.readout.readout_arrays`.
    ``basis`` (optional) is a Ritz reduction to reuse when the structure matches.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"--duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(output_rate) and output_rate > 0):
        raise ValueError(f"--output-rate must be a positive frequency in Hz, got {output_rate!r}")
    if model not in ("averaged", "full"):
        raise ValueError(f"--model must be 'averaged' or 'full', got {model!r}")
    if model == "averaged":
        return _simulate_core(params, profile, duration, output_rate, progress, basis)
    gyro = GyroModel.from_parameters(params, basis=basis)
    n_out = int(math.floor(duration * output_rate + 1e-9))
    times = np.arange(n_out + 1) / output_rate
    x0 = gyro.initial_state()
    advance = _full_advancer(gyro, x0, params)
    piecewise_constant = profile.kind in ("steps", "constant")
    states, angles, rates = [tuple(x0)], [0.0], [profile.rate(0.0)]
    status = "ok"
    for k in range(1, n_out + 1):
        t0, t1 = float(times[k - 1]), float(times[k])
        edges = [t0] + profile.breakpoints(t0, t1) + [t1]
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            r_lo = profile.rate(lo)                         # right limit at a step
            r_hi = r_lo if piecewise_constant else profile.rate(hi)
            status = advance(lo, hi, r_lo, r_hi)
            if status != "ok":
                break
        states.append(advance.state())
        angles.append(profile.angle(t1))
        rates.append(profile.rate(t1))
        if progress is not None:
            progress(t1)
        if status != "ok":
            break
    res = _result(gyro, profile, duration, times[:len(states)], np.array(states),
                  np.array(angles), np.array(rates), status)
    res.summary["control"] = {"mode": "whole_angle" if gyro.control is not None
                              else "open_loop"}
    return res


#: MRIG_SIM_BATCH=per-sample steps GyroCore per sample in simulate and the batch bag (the
#: node's path; the compiled whole-run path gives the same numbers, test_batch_readout.py)
BATCH_ENV = "MRIG_SIM_BATCH"


def per_sample_forced() -> bool:
    """True when the environment asks for the per-sample path (see :data:`BATCH_ENV`)."""
    import os  # noqa: PLC0415

    return os.environ.get(BATCH_ENV, "") == "per-sample"


def _simulate_core(params: Mapping[str, object], profile: RateProfile, duration: float,
                   output_rate: float, progress: Callable[[float], None] | None,
                   basis: ReducedBasis | None = None) -> RunResult:
    """The averaged model as :class:`~mrig_sim.sensor.core.GyroCore` gives it, sample for
    sample as :func:`mrig_sim.recording.batch.write_batch_bag` drives it (same stamps, same
    segments, same seeded noise): ``--csv``/``--json`` give the bag's output.  Open loop
    (:func:`~mrig_sim.sensor.batch_readout.supported`): the whole run compiled, block by block
    (:class:`~mrig_sim.sensor.batch_readout.BatchSamples`, the same numbers); else per sample."""
    from .batch_readout import supported  # noqa: PLC0415

    pset = params if isinstance(params, ParameterSet) else ParameterSet(params)
    lo, hi = SPECS_BY_NAME["publish_rate"].minimum, SPECS_BY_NAME["publish_rate"].maximum
    if not lo <= output_rate <= hi:
        raise ValueError(f"--output-rate: {output_rate:g} Hz is out of range for the averaged "
                         f"model; expected [{lo:g}, {hi:g}] Hz (the node's publish_rate range)")
    pset = pset.updated({"publish_rate": float(output_rate), "rate_input.source": "profile",
                         "rate_input.profile": profile.spec})
    gyro = GyroModel.from_parameters(pset, basis=basis)
    if per_sample_forced() or supported(gyro, pset) is not None:
        return _simulate_per_sample(pset, gyro, profile, duration, output_rate, progress)
    return _simulate_blocks(pset, gyro, profile, duration, output_rate, progress)


def _simulate_blocks(pset: ParameterSet, gyro: GyroModel, profile: RateProfile,
                     duration: float, output_rate: float,
                     progress: Callable[[float], None] | None) -> RunResult:
    """:func:`_simulate_core` by :class:`~mrig_sim.sensor.batch_readout.BatchSamples`."""
    from . import readout_kernel as rk  # noqa: PLC0415
    from .batch_readout import BatchSamples, profile_angles, profile_rates  # noqa: PLC0415

    run = BatchSamples(pset, profile, duration, output_rate, model=gyro)
    cols: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    status = "ok"
    # the output columns RunResult keeps (a copy per block: the rest is freed)
    keep = [rk.O_THETA, rk.O_MAJOR, rk.O_QUAD, rk.O_ENERGY, rk.O_ANGLE, rk.O_RATE,
            rk.O_CONTACT, rk.O_RATE_VAR, rk.O_ANGLE_VAR, rk.O_VALIDITY]
    at = {c: i for i, c in enumerate(keep)}
    for block in run.blocks():
        contact = np.nonzero(block.contact)[0]
        stop = int(contact[0]) + 1 if len(contact) else len(block.stamps_ns)
        cols.append((block.time[:stop], block.state[:stop], block.outputs[:stop, keep]))
        if progress is not None:
            progress(float(block.time[stop - 1]))
        if len(contact):
            status = "contact"
            break
    t = np.concatenate([c[0] for c in cols])
    states = np.concatenate([c[1] for c in cols])
    o = np.concatenate([c[2] for c in cols])
    del cols

    def col(c: int) -> np.ndarray:
        return np.ascontiguousarray(o[:, at[c]])

    res = RunResult(
        model=gyro, profile=profile, time=t, true_rate=profile_rates(profile, t),
        true_angle=profile_angles(profile, t), state=states, modal_angle=col(rk.O_THETA),
        major=col(rk.O_MAJOR), quadrature=col(rk.O_QUAD), energy=col(rk.O_ENERGY),
        estimated_angle=col(rk.O_ANGLE), estimated_rate=col(rk.O_RATE),
        contact_amplitude=col(rk.O_CONTACT), status=status, message="",
        rate_variance=col(rk.O_RATE_VAR), angle_variance=col(rk.O_ANGLE_VAR),
        valid=o[:, at[rk.O_VALIDITY]] == rk.V_OK)
    _finish(res, duration)
    res.summary["control"] = run.core.control_state()
    return res


def _simulate_per_sample(pset: ParameterSet, gyro: GyroModel, profile: RateProfile,
                         duration: float, output_rate: float,
                         progress: Callable[[float], None] | None) -> RunResult:
    """:func:`_simulate_core` by :meth:`GyroCore.advance` / :meth:`GyroCore.sample` per
    sample (the node's path)."""
    from mrig_sim.node.inputs import ProfileRateInput  # noqa: PLC0415 - pure Python, no rclpy

    from .core import GyroCore  # noqa: PLC0415

    core = GyroCore(pset, model=gyro)
    n_out = int(math.floor(duration * output_rate + 1e-9))
    period_ns = 1e9 / output_rate
    source = ProfileRateInput(profile, origin=0.0)
    rows: list[tuple] = []
    t_prev = 0.0
    status = "ok"
    saturated_samples = 0
    for k in range(n_out + 1):
        t = int(round(k * period_ns)) / 1e9
        if k > 0:
            for t0, t1, r0, r1 in source.segments(t_prev, t):
                status = core.advance(t1 - t0, r0, r1)
        t_prev = t
        s = core.sample()
        r = s.reading
        rows.append((t, float(profile.rate(t)), s.true_angle, *core.state, r.modal_angle,
                     r.major, r.quadrature, r.energy, r.estimated_angle, r.estimated_rate,
                     r.contact_amplitude, s.rate_variance, s.angle_variance, float(s.valid)))
        saturated_samples += bool(core.control_saturated())
        if progress is not None:
            progress(t)
        if status != "ok":
            break
    arr = np.array(rows)
    res = RunResult(
        model=core.model, profile=profile, time=arr[:, 0], true_rate=arr[:, 1],
        true_angle=np.array([profile.angle(t) for t in arr[:, 0]]), state=arr[:, 3:7],
        modal_angle=arr[:, 7], major=arr[:, 8], quadrature=arr[:, 9], energy=arr[:, 10],
        estimated_angle=arr[:, 11], estimated_rate=arr[:, 12], contact_amplitude=arr[:, 13],
        status=status, message="", rate_variance=arr[:, 14], angle_variance=arr[:, 15],
        valid=arr[:, 16].astype(bool))
    _finish(res, duration)
    # the loops at the end of the run (docs/model.md 17); open loop: the mode only
    res.summary["control"] = core.control_state() | (
        {"saturated_samples": saturated_samples} if core.model.control is not None else {})
    return res


def _result(gyro: GyroModel, profile: RateProfile, duration: float, t: np.ndarray,
            states: np.ndarray, true_angle: np.ndarray, true_rate: np.ndarray,
            status: str) -> RunResult:
    first = instantaneous_precession_rate(gyro.flow, states[0], float(true_rate[0]))
    eta = gyro.readout_eta              # calibrated on eta_eff (docs/model.md section 7)
    ro = readout_arrays(states, t, eta, first / eta if math.isfinite(first) else 0.0)
    res = RunResult(
        model=gyro, profile=profile, time=t, true_rate=true_rate, true_angle=true_angle,
        state=states, modal_angle=ro["theta"], major=ro["r"], quadrature=ro["q"],
        energy=ro["E"], estimated_angle=ro["estimated_angle"],
        estimated_rate=ro["estimated_rate"], contact_amplitude=ro["contact_amplitude"],
        status=status, message="")
    _finish(res, duration)
    return res


def _finish(res: RunResult, duration: float) -> None:
    """Status message and summary of a finished run."""
    gyro, t, status = res.model, res.time, res.status
    if status == "contact":
        res.message = (f"contact at t = {t[-1]:.6g} s: the rim reached the electrodes "
                       f"(rim amplitude r >= 1); lower excitation.ac_voltage / dc_voltage")
    elif res.major[-1] < DECAYED_AMPLITUDE:
        res.status = "decayed"
        res.message = (f"the oscillation decayed (r = {res.major[-1]:.2e} < "
                       f"{DECAYED_AMPLITUDE:g} of the gap): the pump is below threshold "
                       f"(growth rate {gyro.rest_growth_rate:.1f} 1/s)")
    res.summary = summarize(res, duration)


def summarize(res: RunResult, duration: float) -> dict:
    """The ``--json`` summary (see ``mrig-sim simulate --help``)."""
    coeffs = res.model.coefficients
    window = _last_constant_window(res.profile, duration, float(res.time[-1]))
    prediction = res.model.precession_prediction
    measured = analytic = paper = math.nan
    seg = None
    if window is not None:
        lo, hi, rate = window
        sel = (res.time >= lo - 1e-12) & (res.time <= hi + 1e-12)
        if np.count_nonzero(sel) >= 3:
            tt, th = res.time[sel], res.modal_angle[sel]
            measured, turns = whole_turn_mean_rate(tt, th)
            analytic = prediction.mean_rate(rate)
            # elementwise: the same floats as the scalar formula per sample
            paper = float(np.mean(free_precession_rate(coeffs, rate, res.major[sel],
                                                       res.quadrature[sel])))
            if not math.isfinite(analytic):    # no pumped limit cycle: free law (4.7)
                analytic = paper
            seg = {"t_start": lo, "t_end": hi, "true_rate_rad_s": rate, "half_turns": turns}
    return {
        "status": res.status,
        "message": res.message,
        "duration_s": float(res.time[-1]),
        "samples": int(len(res.time)),
        "true_angle_rad": float(res.true_angle[-1]),
        "estimated_angle_rad": float(res.estimated_angle[-1]),
        "measured_precession_rate_rad_s": measured,
        "analytic_precession_rate_rad_s": analytic,
        "lock_in_rate_rad_s": prediction.lock_in_rate,
        "drift_amplitude_rad_s": prediction.drift_amplitude,
        "paper_precession_rate_rad_s": paper,
        "analytic_law": ("whole_angle" if res.model.control is not None else "adler")
        if math.isfinite(prediction.drift_amplitude) else "eq4.7",
        "analytic_linear_rate_rad_s": (prediction.eta * seg["true_rate_rad_s"] if seg
                                       else math.nan),
        "scale_factor_correction": res.model.scale_factor_correction,
        "rate_segment": seg,
        "energy": float(res.energy[-1]),
        "quadrature": float(res.quadrature[-1]),
        "amplitude_max": float(np.max(res.contact_amplitude)),
        "eta": coeffs.eta,
        "detuning": coeffs.detuning,
    }


class _Advancer(Protocol):
    """Advances a model over [t0, t1] with the rate going linearly from r0 to r1."""

    def __call__(self, t0: float, t1: float, r0: float, r1: float) -> str: ...

    def state(self) -> np.ndarray: ...


def _full_advancer(gyro: GyroModel, x0: np.ndarray,
                   params: Mapping[str, object] | None = None) -> _Advancer:
    """The fast modal ODE: DOP853 without noise; with ``noise.thermomechanical`` a fixed-step
    RK4 with the fluctuation-dissipation force (:func:`integrate_fast_with_noise`)."""
    system = gyro.system
    thermal = None
    if params is not None and params["noise.thermomechanical"] and float(
            params["environment.temperature"]) > 0.0:
        cov = fast_force_covariance(system, gyro.config.geometry.gap,
                                    float(params["environment.temperature"]),
                                    gyro.coefficients.modal_mass, 1.0)
        thermal = (np.linalg.cholesky(cov),
                   np.random.default_rng([int(params["seed"]), THERMAL_STREAM]))
    w, nu = system.omega, system.nu
    y = np.array([x0[0], x0[2], nu * x0[1], nu * x0[3]])   # psi = 0 at t = 0
    if gyro.control is not None:
        return _full_controlled_advancer(gyro, x0, y, thermal)
    holder = {"y": y, "tau": 0.0}

    def slow(yv: np.ndarray, tau: float) -> np.ndarray:
        psi = nu * tau
        c, s = math.cos(psi), math.sin(psi)
        return np.array([yv[0] * c - yv[2] / nu * s, yv[0] * s + yv[2] / nu * c,
                         yv[1] * c - yv[3] / nu * s, yv[1] * s + yv[3] / nu * c])

    class Full:
        def __call__(self, t0, t1, r0, r1):
            tau0, tau1 = w * t0, w * t1
            if thermal is not None:
                holder["y"] = integrate_fast_with_noise(system, holder["y"], tau0, tau1, r0, r1,
                                                        thermal[0], thermal[1])
                holder["tau"] = tau1
                return "contact" if max(abs(holder["y"][0]), abs(holder["y"][1])) >= 1.0 \
                    else "ok"

            def rhs(tau, yy):
                frac = (tau - tau0) / (tau1 - tau0)
                return system.full_rhs(tau, yy, (r0 + (r1 - r0) * frac) / w)

            sol = solve_ivp(rhs, (tau0, tau1), holder["y"], method="DOP853", rtol=1e-10,
                            atol=1e-12)
            holder["y"], holder["tau"] = sol.y[:, -1], tau1
            if not rim_amplitude(self.state()) < 1.0:      # orientation-invariant, also NaN
                return "contact"
            return "ok"

        def state(self):
            return tuple(slow(holder["y"], holder["tau"]))

    return Full()


def _full_controlled_advancer(gyro: GyroModel, x0: np.ndarray, y: np.ndarray,
                              thermal) -> _Advancer:
    """``--model full`` under whole_angle: the fast modal ODE with the loops' actuator forces
    and the loop states (:func:`~mrig_sim.dynamics.control.full_controlled_rhs`); DOP853,
    or with the thermal force fixed-step RK4 (32 steps per period, force held per step as in
    :func:`~mrig_sim.dynamics.noise.integrate_fast_with_noise`)."""
    from mrig_sim.dynamics.control import full_controlled_rhs  # noqa: PLC0415
    from mrig_sim.dynamics.noise import FAST_STEPS_PER_PERIOD  # noqa: PLC0415

    system, law = gyro.system, gyro.control
    w, nu = system.omega, system.nu
    holder = {"y": np.concatenate([y, law.initial_loop_state(x0)]), "tau": 0.0}

    class FullControlled:
        def __call__(self, t0, t1, r0, r1):
            tau0, tau1 = w * t0, w * t1

            def rhs(tau, yy, acc=None):
                frac = (tau - tau0) / (tau1 - tau0)
                out = full_controlled_rhs(system, law, tau, yy, (r0 + (r1 - r0) * frac) / w)
                if acc is not None:
                    out[2:4] += acc
                return out

            if thermal is None:
                sol = solve_ivp(rhs, (tau0, tau1), holder["y"], method="DOP853", rtol=1e-10,
                                atol=1e-12)
                holder["y"] = sol.y[:, -1]
            else:
                count = max(1, math.ceil((tau1 - tau0) * FAST_STEPS_PER_PERIOD
                                         / (2.0 * math.pi)))
                h = (tau1 - tau0) / count
                forces = (thermal[1].standard_normal((count, 2)) @ (
                    thermal[0].T / math.sqrt(h))) @ system.mass_inverse.T
                yy = holder["y"]
                for i in range(count):
                    t, acc = tau0 + i * h, forces[i]
                    k0 = rhs(t, yy, acc)
                    k1 = rhs(t + 0.5 * h, yy + 0.5 * h * k0, acc)
                    k2 = rhs(t + 0.5 * h, yy + 0.5 * h * k1, acc)
                    k3 = rhs(t + h, yy + h * k2, acc)
                    yy = yy + (h / 6.0) * (k0 + 2.0 * (k1 + k2) + k3)
                holder["y"] = yy
            holder["tau"] = tau1
            if not rim_amplitude(self.state()) < 1.0:      # orientation-invariant, also NaN
                return "contact"
            return "ok"

        def state(self):
            yv, psi = holder["y"], nu * holder["tau"]
            c, s = math.cos(psi), math.sin(psi)
            return (yv[0] * c - yv[2] / nu * s, yv[0] * s + yv[2] / nu * c,
                    yv[1] * c - yv[3] / nu * s, yv[1] * s + yv[3] / nu * c)

    return FullControlled()
