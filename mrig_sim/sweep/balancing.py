"""``protocol.balance``: the model's trims applied to each sampled disk before its run.

Each balanced run solves the drift-null trims of :mod:`mrig_sim.dynamics.balance`
(docs/model.md section 7.3): Newton on the Adler amplitude ``(F_c, F_s)`` of the conservative
defects on the pumped limit cycle, over the antisymmetric group pairs
``(u_c, u_s, -u_c, -u_s)``.  Only that Newton runs here: ``mrig-sim balance`` also solves the
split-null trims and the damping drift for its report, which a sweep does not use (about half
of its cost).  Then ``protocol.trim_error_v`` adds a per-group error ``e_g ~ U[-X, X]`` V
(independent per group, from the run's own SeedSequence child: see
:func:`mrig_sim.sweep.sampling.trim_error`), and the run is made with the trims
``t_g + e_g``.  ``split_after_hz`` and ``drift_amplitude_after_rad_s`` are evaluated at those
applied trims (with the error), ``drift_amplitude_before_rad_s`` with zero trims.

A balance that fails (no stable pumped state, Newton short of its tolerance, trims outside
the voltage range [0, 200] V of the groups) gives ``status = balance_failed`` with a one-line
message; the run is then made with the trims of the parameters (untrimmed), so its metrics
stay finite where they are measurable, and it does not pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mrig_sim.dynamics.balance import adler_vector, newton, pair_trims, split_hz
from mrig_sim.dynamics.precession import (ideal_coefficients, reduce_on_cycle,
                                          refine_standing_wave)
from mrig_sim.dynamics.scale_factor import left_null_vector
from mrig_sim.dynamics.slow_flow import SlowFlow
from mrig_sim.dynamics.system import ModalSystem
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.resonator.reduction import ModalCoefficients, ReducedBasis, modal_coefficients

#: Newton converged when |F| after <= this fraction of |F| before, plus BALANCE_ATOL.  The
#: Newton of dynamics/balance.py reaches 1e-12 relative or the round-off floor of F, measured
#: 1e-10..1e-9 rad/s for F before 0.65..870 rad/s (docs/model.md 7.3 table): 1e-8 relative
#: leaves that floor four decades of room and still flags a Newton that stalled.
BALANCE_RTOL = 1e-8
BALANCE_ATOL = 1e-9
#: the sweep's Newton stops at |F| <= this x |F before| (dynamics/balance.py goes on to 1e-12
#: or its noise floor, which cost 10-24 more evaluations on disks whose floor is above 1e-12
#: relative): 100x inside BALANCE_RTOL, and |F| ~ 3e-8 rad/s is 7 decades below the 4 theta /
#: 6 theta lock-in the trims leave (~1 rad/s)
NEWTON_STOP_RTOL = 1e-10
#: Gauss-Newton steps after refine_standing_wave's 1e-9 stop (quadratic: one reaches the
#: round-off of the cycle; without them F differed from adler_vector's by up to 5e-9 rad/s
#: and the Newton stalled there)
POLISH_STEPS = 2
#: columns a balanced sweep adds to results.parquet (V, V, V, V, rad/s, Hz, rad/s)
TRIM_COLUMNS = ("trim_voltage_0", "trim_voltage_1", "trim_voltage_2", "trim_voltage_3")
BALANCE_COLUMNS = TRIM_COLUMNS + ("drift_amplitude_before_rad_s", "split_after_hz",
                                  "drift_amplitude_after_rad_s")


@dataclass(frozen=True)
class BalanceOutcome:
    """What balancing did to one run: the parameters to run with, the columns, the status."""

    params: ParameterSet
    columns: dict[str, float]
    status: str = "ok"
    message: str = ""


def _coefficients(basis: ReducedBasis, config: ResonatorConfig,
                  trims: tuple[float, float, float, float],
                  no_damping: bool = True) -> ModalCoefficients:
    defects = replace(config.defects, damping_mismatch=0.0) if no_damping else config.defects
    ex = replace(config.excitation, trim_voltages=trims)
    return modal_coefficients(basis, config.quality_factor, ex, defects,
                              config.electrode_coverage, config.electrostatics_model)


def tracked_adler_vector(basis: ReducedBasis, coeffs: ModalCoefficients,
                         guess: np.ndarray | None) -> np.ndarray:
    """(F_c, F_s) [rad/s] of :func:`~mrig_sim.dynamics.balance.adler_vector`, with the ideal
    disk's pumped standing wave refined from ``guess`` (Gauss-Newton,
    :func:`~mrig_sim.dynamics.precession.refine_standing_wave`) instead of found by the root
    search over the phase: the trims move that cycle only through the mean V^2 of the groups
    (second order in the trims), so the untrimmed disk's cycle is a close guess.  The root
    search was 65 % of an evaluation (7.4 of 11.3 ms, profiled on the disks of study II).
    Falls back to adler_vector when the refinement does not converge."""
    if guess is not None:
        ideal = SlowFlow.from_system(ModalSystem.from_coefficients(
            ideal_coefficients(basis, coeffs)))
        steady = refine_standing_wave(ideal, guess)
        if steady is not None:
            for _ in range(POLISH_STEPS):   # refine stops at |f| <= 1e-9 |J x|: polish
                steady = steady - np.linalg.lstsq(ideal.jacobian(steady, 0.0),
                                                  ideal.rhs(steady, 0.0), rcond=1e-12)[0]
            actual = SlowFlow.from_system(ModalSystem.from_coefficients(coeffs))
            pred = reduce_on_cycle(coeffs, ideal, actual, steady,
                                   left_null_vector(ideal, steady))
            two = 2.0 * pred.drift_angle
            return np.array([-pred.drift_amplitude * math.sin(two),
                             pred.drift_amplitude * math.cos(two)])
    return adler_vector(basis, coeffs, guess)[0]


def _failed(params: ParameterSet, columns: dict[str, float], message: str) -> BalanceOutcome:
    return BalanceOutcome(params, columns, "balance_failed", message)


def balance_run(params: ParameterSet, basis: ReducedBasis,
                trim_error: tuple[float, float, float, float]) -> BalanceOutcome:
    """Balance the disk of ``params`` (its own trims are ignored) and add ``trim_error`` [V].

    See the module docstring; never raises for a disk that cannot be balanced.
    """
    columns = dict.fromkeys(BALANCE_COLUMNS, math.nan)
    config = ResonatorConfig.from_parameters(params)
    zero = (0.0, 0.0, 0.0, 0.0)
    before_vec, before = adler_vector(basis, _coefficients(basis, config, zero))
    scale = float(np.linalg.norm(before_vec))
    columns["drift_amplitude_before_rad_s"] = scale
    if not math.isfinite(scale):
        return _failed(params, columns, "balance: no stable pumped standing wave inside the gap "
                                        "at these voltages: the drift amplitude F is undefined")
    guess = getattr(before, "_steady", None)

    def drift(u: np.ndarray) -> np.ndarray:
        if not np.any(u):
            return before_vec           # Newton's start: the untrimmed disk, evaluated above
        try:
            coeffs = _coefficients(basis, config, pair_trims(u))
        except ParameterError:          # a group outside [0, 200] V: Newton backtracks
            return np.full(2, math.nan)
        return tracked_adler_vector(basis, coeffs, guess)

    u, residual, _ = newton(drift, scale, rtol=NEWTON_STOP_RTOL)
    left = float(np.linalg.norm(residual))
    if not left <= BALANCE_RTOL * scale + BALANCE_ATOL:
        return _failed(params, columns, f"balance: Newton stopped at |F| = {left:.3g} rad/s "
                                        f"from {scale:.3g} rad/s (trims "
                                        + ", ".join(f"{t:+.4g}" for t in pair_trims(u))
                                        + " V; a group at the edge of [0, 200] V?)")
    trims = tuple(float(t + e) for t, e in zip(pair_trims(u), trim_error, strict=True))
    columns.update(zip(TRIM_COLUMNS, trims, strict=True))
    try:
        trimmed = params.updated({"excitation.trim_voltages": trims})
    except ParameterError as exc:
        return _failed(params, columns, f"balance: the trims are out of range ({exc})")
    after = _coefficients(basis, config, trims)
    after_vec, _ = adler_vector(basis, after, guess)
    columns["split_after_hz"] = abs(split_hz(after))
    columns["drift_amplitude_after_rad_s"] = float(np.linalg.norm(after_vec))
    return BalanceOutcome(trimmed, columns)
