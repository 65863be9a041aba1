"""The compiled integrator of the slow flow: numba RK4 on the stepper's sub-step rule.

The same arithmetic as the pure-Python reference :class:`~mrig_sim.dynamics.stepper.SlowFlowStepper`
(the reference is kept; ``test/test_kernel.py`` checks bit-identity), with the right-hand side
from :mod:`mrig_sim.dynamics.terms` (coefficients as data: a parameter change is a new array,
never a recompile):

* :func:`integrate_step`: one output interval (``dt`` seconds, the base rate held or ramped
  linearly) -- RK4 sub-steps ``h = dt / ceil(dt / h_max)`` with ``h_max = min(max_step,
  0.5 / rho)`` (rho re-evaluated when |x|^2 or |rate| moved by 10 %), the additive
  thermomechanical increment ``B sqrt(h) z`` after each sub-step, the Stratonovich voltage
  noise by Heun's scheme, the rim-maximum contact check with the refinement of a non-finite
  sub-step, and the per-tick cap ``max_substeps`` (overrun);
* :func:`run_controlled_substeps`, :func:`integrate_controlled_step`,
  :func:`integrate_controlled_segments`: the same under the whole-angle loops
  (:data:`~mrig_sim.dynamics.terms.CONTROLLED_STATES` components as one array: the slow state
  and the ``control.LOOP_STATES`` loop states, the field
  :func:`~mrig_sim.dynamics.terms.controlled_flow_rhs`; the noise on the slow state; the
  reference's ``_step_controlled`` contact rule; h_max from max(rho, the loops' rho));
* :func:`integrate_segments`: a whole run (every segment of every output interval) in one call;
* :func:`integrate_ensemble`: many independent parameter sets and seeds in one call.

Random numbers: with a :class:`numpy.random.Generator` the kernel draws from it in the
reference's order (the thermal ``(count, 4)`` normals of a step before its sub-steps, then the
voltage ones), so the numbers are numpy's; numba reproduces numpy's Generator algorithms (the
tests check it).  With an integer seed instead (the ensemble) it draws from numba's own
per-thread generator seeded with it (deterministic per seed, not numpy's stream).

State arrays passed in and out (float64): ``x`` (4,), ``cache`` (4,) = [valid, |x|^2, |rate|,
rho] of the sub-step bound, ``counters`` (5,) = [time, substeps, overruns, skipped_time,
status] with status 0 ok, 1 contact; return codes 0 ok, 1 contact, 2 overrun, -1 no finite
sub-step (rho not finite and no cap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numba import types
from numba.extending import overload

from .control import LOOP_STATES
from .terms import CONTROLLED_STATES, controlled_flow_rhs, flow_rhs, stiffness

OK, CONTACT, OVERRUN, NO_STEP = 0, 1, 2, -1
#: sub-step bound as a fraction of 1/rho (stepper.STABILITY_FRACTION)
STABILITY_FRACTION = 0.5


def normal(rng):  # pragma: no cover - replaced by the overload inside numba
    """One standard normal from ``rng`` (a Generator, or an int: numba's seeded generator)."""
    raise NotImplementedError


@overload(normal)
def _normal_overload(rng):
    if isinstance(rng, types.NumPyRandomGeneratorType):
        return lambda rng: rng.standard_normal()
    if isinstance(rng, types.Integer):
        return lambda rng: np.random.standard_normal()
    return None


@numba.njit(cache=True, fastmath=False)
def _rk4(x0, x1, x2, x3, h, r0, rm, r1, coef):
    k0 = flow_rhs(x0, x1, x2, x3, r0, coef)
    hh = 0.5 * h
    k1 = flow_rhs(x0 + hh * k0[0], x1 + hh * k0[1], x2 + hh * k0[2], x3 + hh * k0[3], rm, coef)
    k2 = flow_rhs(x0 + hh * k1[0], x1 + hh * k1[1], x2 + hh * k1[2], x3 + hh * k1[3], rm, coef)
    k3 = flow_rhs(x0 + h * k2[0], x1 + h * k2[1], x2 + h * k2[2], x3 + h * k2[3], r1, coef)
    s = h / 6.0
    return (x0 + s * (k0[0] + 2.0 * (k1[0] + k2[0]) + k3[0]),
            x1 + s * (k0[1] + 2.0 * (k1[1] + k2[1]) + k3[1]),
            x2 + s * (k0[2] + 2.0 * (k1[2] + k2[2]) + k3[2]),
            x3 + s * (k0[3] + 2.0 * (k1[3] + k2[3]) + k3[3]))


@numba.njit(cache=True, fastmath=False)
def _finite(y0, y1, y2, y3):
    return (math.isfinite(y0) and math.isfinite(y1) and math.isfinite(y2)
            and math.isfinite(y3))


@numba.njit(cache=True, fastmath=False)
def _refined(x0, x1, x2, x3, h, r0, slope, coef):
    """SlowFlowStepper._refined_substep: 2, 4, 8, ... pieces after a non-finite sub-step;
    returns (y0, y1, y2, y3, at_gap)."""
    y0, y1, y2, y3 = x0, x1, x2, x3
    for level in range(1, 21):
        pieces = 2 ** level
        hp = h / pieces
        y0, y1, y2, y3 = x0, x1, x2, x3
        ok = True
        for k in range(pieces):
            ra = r0 + slope * k * hp
            rm, rb = ra + slope * 0.5 * hp, ra + slope * hp
            z0, z1, z2, z3 = _rk4(y0, y1, y2, y3, hp, ra, rm, rb, coef)
            if not _finite(z0, z1, z2, z3):
                ok = False
                break
            y0, y1, y2, y3 = z0, z1, z2, z3
            if 0.5 * (math.hypot(y0 + y3, y2 - y1) + math.hypot(y0 - y3, y2 + y1)) >= 1.0:
                return y0, y1, y2, y3, True
        if ok:
            return y0, y1, y2, y3, False
    return y0, y1, y2, y3, True


@numba.njit(cache=True, fastmath=False)
def substep_length(x, cache, rate, coef, max_step, rho_floor):
    """h_max [s] at the state and rate (SlowFlowStepper.substep_for; updates ``cache``);
    ``rho_floor`` [1/s]: the loops' rho (0 in open loop), taken as Python's
    ``max(rho, rho_floor)`` (NaN rho stays NaN: then max_step)."""
    amp2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2] + x[3] * x[3]
    if (cache[0] == 0.0 or abs(amp2 - cache[1]) > 0.1 * max(cache[1], 1e-12)
            or abs(abs(rate) - cache[2]) > 0.1 * max(cache[2], 1.0)):
        cache[3] = stiffness(x[0], x[1], x[2], x[3], rate, coef)
        cache[0], cache[1], cache[2] = 1.0, amp2, abs(rate)
    rho = cache[3]
    if rho_floor > rho:
        rho = rho_floor
    return min(max_step, STABILITY_FRACTION / rho) if rho > 0 else max_step


@numba.njit(cache=True, fastmath=False)
def plan_step(x, cache, coef, max_step, dt, rate, rate_end, max_substeps, rho_floor):
    """(count, h, skipped) of a step of ``dt`` [s] (count -1: no finite sub-step; see
    :func:`integrate_step`); ``rho_floor`` as in :func:`substep_length`."""
    h_max = substep_length(x, cache, max(abs(rate), abs(rate_end)), coef, max_step,
                           rho_floor)
    capped = max_substeps >= 0
    if h_max > 0.0:
        planned = max(1.0, np.ceil(dt / h_max - 1e-9))     # float: may exceed int64
    elif capped:
        planned = math.inf
    else:
        return -1, 0.0, 0.0
    if capped and planned > max_substeps:
        count, h = max_substeps, h_max
        return count, h, dt - count * h
    if planned > 2.0 ** 62:         # uncapped and unbounded: refuse rather than loop forever
        return -1, 0.0, 0.0
    count = int(planned)
    h = dt / count
    skipped = 0.0
    return count, h, skipped


@numba.njit(cache=True, fastmath=False, inline="always")
def _noise_increment(y0, y1, y2, y3, i, thermal, z, sc, mult, dws, gcoef):
    """Sub-step ``i``'s noise after the deterministic RK4 stage (open loop and controlled alike):
    the additive thermal increment w_j = sum_k z_k (B^T sqrt h)_kj, then the Stratonovich
    voltage noise by Heun (docs/model.md 11 and 13)."""
    if thermal:
        w0 = z[i, 0] * sc[0, 0] + z[i, 1] * sc[1, 0] + z[i, 2] * sc[2, 0] + z[i, 3] * sc[3, 0]
        w1 = z[i, 0] * sc[0, 1] + z[i, 1] * sc[1, 1] + z[i, 2] * sc[2, 1] + z[i, 3] * sc[3, 1]
        w2 = z[i, 0] * sc[0, 2] + z[i, 1] * sc[1, 2] + z[i, 2] * sc[2, 2] + z[i, 3] * sc[3, 2]
        w3 = z[i, 0] * sc[0, 3] + z[i, 1] * sc[1, 3] + z[i, 2] * sc[2, 3] + z[i, 3] * sc[3, 3]
        y0, y1, y2, y3 = y0 + w0, y1 + w1, y2 + w2, y3 + w3
    if mult:
        dw = dws[i]
        a0, a1, a2, a3 = flow_rhs(y0, y1, y2, y3, 0.0, gcoef)
        b0, b1, b2, b3 = flow_rhs(y0 + a0 * dw, y1 + a1 * dw, y2 + a2 * dw, y3 + a3 * dw,
                                  0.0, gcoef)
        hd = 0.5 * dw
        y0, y1 = y0 + hd * (a0 + b0), y1 + hd * (a1 + b1)
        y2, y3 = y2 + hd * (a2 + b2), y3 + hd * (a3 + b3)
    return y0, y1, y2, y3


@numba.njit(cache=True, fastmath=False)
def run_substeps(x, cache, counters, coef, gcoef, count, h, skipped, dt, rate, rate_end,
                 diff_t, z, dws):
    """The ``count`` RK4 sub-steps of length ``h`` of a planned step with the normals ``z``
    (count x 4; thermal, unused when ``diff_t`` is all zero) and the voltage increments
    ``dws`` (count; unused when ``gcoef`` is empty).  Returns the step's code."""
    slope = (rate_end - rate) / dt
    thermal = False
    for k in range(4):
        for j in range(4):
            if diff_t[k, j] != 0.0:
                thermal = True
    sc = diff_t * math.sqrt(h)
    mult = gcoef.shape[0] > 0
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    for i in range(count):
        r0 = rate + slope * (i * h)
        rm = r0 + slope * 0.5 * h
        r1 = r0 + slope * h
        y0, y1, y2, y3 = _rk4(x0, x1, x2, x3, h, r0, rm, r1, coef)
        y0, y1, y2, y3 = _noise_increment(y0, y1, y2, y3, i, thermal, z, sc, mult, dws, gcoef)
        # rim maximum r = |A| + |B| >= 1: contact (also NaN)
        if not (math.hypot(y0 + y3, y2 - y1) + math.hypot(y0 - y3, y2 + y1) < 2.0):
            at_gap = True
            if _finite(y0, y1, y2, y3):
                x0, x1, x2, x3 = y0, y1, y2, y3
            else:
                x0, x1, x2, x3, at_gap = _refined(x0, x1, x2, x3, h, r0, slope, coef)
                cache[0] = 0.0
            if not at_gap:
                continue
            x[0], x[1], x[2], x[3] = x0, x1, x2, x3
            counters[0] += (i + 1) * h
            counters[1] += i + 1
            counters[4] = 1.0
            return CONTACT
        x0, x1, x2, x3 = y0, y1, y2, y3
    x[0], x[1], x[2], x[3] = x0, x1, x2, x3
    counters[0] += dt
    counters[1] += count
    if skipped > 0.0:
        counters[2] += 1.0
        counters[3] += skipped
        return OVERRUN
    return int(counters[4])


@numba.njit(cache=True, fastmath=False, inline="always")
def _rk4_controlled(y, h, r0, slope, coef, law, work):
    """One RK4 sub-step of :func:`~mrig_sim.dynamics.terms.controlled_flow_rhs` from ``y``
    (:data:`~mrig_sim.dynamics.terms.CONTROLLED_STATES` components), base rate r0 + slope t;
    the arithmetic of the reference's :func:`~mrig_sim.dynamics.control.controlled_substep`
    component by component.  ``work`` (6, len(y)): rows 0-3 the stages, 4 the stage state;
    the new state is written to row 5."""
    n = CONTROLLED_STATES            # a compile-time constant: the loops unroll
    hh = 0.5 * h
    rm, r1 = r0 + slope * hh, r0 + slope * h
    k0, k1, k2, k3, ys, out = work[0], work[1], work[2], work[3], work[4], work[5]
    controlled_flow_rhs(y, r0, coef, law, k0)
    for j in range(n):
        ys[j] = y[j] + hh * k0[j]
    controlled_flow_rhs(ys, rm, coef, law, k1)
    for j in range(n):
        ys[j] = y[j] + hh * k1[j]
    controlled_flow_rhs(ys, rm, coef, law, k2)
    for j in range(n):
        ys[j] = y[j] + h * k2[j]
    controlled_flow_rhs(ys, r1, coef, law, k3)
    s = h / 6.0
    for j in range(n):
        out[j] = y[j] + s * (k0[j] + 2.0 * (k1[j] + k2[j]) + k3[j])


@numba.njit(cache=True, fastmath=False)
def run_controlled_substeps(x, loop, cache, counters, coef, law, gcoef, count, h, skipped, dt,
                            rate, rate_end, diff_t, z, dws):
    """:func:`run_substeps` with the whole-angle loops (``loop`` (LOOP_STATES,) the loop
    states, advanced in place; ``law`` the packed control law): RK4 on the
    :data:`~mrig_sim.dynamics.terms.CONTROLLED_STATES` components, the thermal and voltage
    noise on the slow state after each sub-step as in the open loop, then one test (the
    reference's ``_step_controlled``): a non-finite sum of all components or the rim
    maximum >= 1 freezes the last finite state as contact (no refinement).  Returns the
    step's code."""
    if loop.shape[0] != LOOP_STATES:
        raise ValueError("run_controlled_substeps: loop must have control.LOOP_STATES entries")
    slope = (rate_end - rate) / dt
    thermal = False
    for k in range(4):
        for j in range(4):
            if diff_t[k, j] != 0.0:
                thermal = True
    sc = diff_t * math.sqrt(h)
    mult = gcoef.shape[0] > 0
    n = CONTROLLED_STATES
    work = np.empty((7, n))
    y, yn = work[6], work[5]            # the state; the sub-step's result (_rk4_controlled)
    y[0], y[1], y[2], y[3] = x[0], x[1], x[2], x[3]
    for j in range(LOOP_STATES):
        y[4 + j] = loop[j]
    touched = False
    for i in range(count):
        _rk4_controlled(y, h, rate + slope * (i * h), slope, coef, law, work)
        y0, y1, y2, y3 = yn[0], yn[1], yn[2], yn[3]
        y0, y1, y2, y3 = _noise_increment(y0, y1, y2, y3, i, thermal, z, sc, mult, dws, gcoef)
        # one test for all components, summed as the reference does (y0 + .. + y3 + sum(loop))
        loop_sum = 0.0
        for j in range(4, n):
            loop_sum += yn[j]
        finite = math.isfinite(y0 + y1 + y2 + y3 + loop_sum)
        contact = not finite or not (math.hypot(y0 + y3, y2 - y1)
                                     + math.hypot(y0 - y3, y2 + y1) < 2.0)
        if finite:
            y[0], y[1], y[2], y[3] = y0, y1, y2, y3
            for j in range(4, n):
                y[j] = yn[j]
        if contact:
            counters[0] += (i + 1) * h
            counters[1] += i + 1
            counters[4] = 1.0
            touched = True
            break
    x[0], x[1], x[2], x[3] = y[0], y[1], y[2], y[3]
    for j in range(LOOP_STATES):
        loop[j] = y[4 + j]
    if touched:
        return CONTACT
    counters[0] += dt
    counters[1] += count
    if skipped > 0.0:
        counters[2] += 1.0
        counters[3] += skipped
        return OVERRUN
    return int(counters[4])


@numba.njit(cache=True, fastmath=False)
def _draw_normals(count, h, diff_t, rng_t, gcoef, sigma_v, rng_v):
    """The normals of ``count`` sub-steps of length h [s], drawn as the reference draws them:
    the thermal (count, 4) block from ``rng_t`` (empty when ``diff_t`` is all zero), then the
    ``count`` voltage increments sigma_v sqrt(h) N from ``rng_v`` (empty without ``gcoef``)."""
    thermal = False
    for k in range(4):
        for j in range(4):
            if diff_t[k, j] != 0.0:
                thermal = True
    z = np.empty((count if thermal else 0, 4))
    if thermal:
        for i in range(count):
            for j in range(4):
                z[i, j] = normal(rng_t)
    mult = gcoef.shape[0] > 0
    dws = np.empty(count if mult else 0)
    if mult:
        cv = sigma_v * math.sqrt(h)
        for i in range(count):
            dws[i] = cv * normal(rng_v)
    return z, dws


@numba.njit(cache=True, fastmath=False)
def integrate_step(x, cache, counters, coef, gcoef, max_step, dt, rate, rate_end,
                   max_substeps, diff_t, rng_t, sigma_v, rng_v):
    """Advance ``x`` by ``dt`` [s], base rate ``rate`` -> ``rate_end`` [rad/s].

    ``gcoef``: packed dF/dW of the voltage noise (empty: none), ``sigma_v`` its strength;
    ``diff_t``: B^T (4x4; all zero: no thermal noise); ``max_substeps`` < 0: no cap.  The
    normals are drawn as the reference draws them: the thermal (count, 4) block from
    ``rng_t``, then ``count`` voltage normals from ``rng_v``.  Returns the step's code.
    """
    if counters[4] == 1.0 or dt == 0.0:
        counters[0] += dt
        return int(counters[4])
    count, h, skipped = plan_step(x, cache, coef, max_step, dt, rate, rate_end, max_substeps,
                                  0.0)
    if count < 0:
        return NO_STEP
    z, dws = _draw_normals(count, h, diff_t, rng_t, gcoef, sigma_v, rng_v)
    return run_substeps(x, cache, counters, coef, gcoef, count, h, skipped, dt, rate,
                        rate_end, diff_t, z, dws)


@numba.njit(cache=True, fastmath=False)
def integrate_segments(x, cache, counters, coef, gcoef, max_step, seg_dt, seg_r0, seg_r1,
                       seg_out, out_states, max_substeps, diff_t, rng_t, sigma_v, rng_v):
    """A whole run in one call: segment k advances ``seg_dt[k]`` [s] with the rate
    ``seg_r0[k] -> seg_r1[k]`` [rad/s]; after it, when ``seg_out[k] >= 0``, the state is
    written to ``out_states[seg_out[k]]``.  Returns the per-segment codes (int8 array)."""
    n = seg_dt.shape[0]
    codes = np.zeros(n, dtype=np.int8)
    for k in range(n):
        codes[k] = integrate_step(x, cache, counters, coef, gcoef, max_step, seg_dt[k],
                                  seg_r0[k], seg_r1[k], max_substeps, diff_t, rng_t,
                                  sigma_v, rng_v)
        if seg_out[k] >= 0:
            out_states[seg_out[k], 0] = x[0]
            out_states[seg_out[k], 1] = x[1]
            out_states[seg_out[k], 2] = x[2]
            out_states[seg_out[k], 3] = x[3]
    return codes


@numba.njit(cache=True, fastmath=False)
def integrate_controlled_step(x, loop, cache, counters, coef, law, rho_floor, gcoef, max_step,
                              dt, rate, rate_end, max_substeps, diff_t, rng_t, sigma_v, rng_v):
    """:func:`integrate_step` under the whole-angle loops: ``loop`` (LOOP_STATES,) the loop
    states (advanced in place), ``law`` the packed law, ``rho_floor`` [1/s] the loops' rho
    (``ControlLaw.spectral_radius``); the normals drawn in the same order."""
    if counters[4] == 1.0 or dt == 0.0:
        counters[0] += dt
        return int(counters[4])
    count, h, skipped = plan_step(x, cache, coef, max_step, dt, rate, rate_end, max_substeps,
                                  rho_floor)
    if count < 0:
        return NO_STEP
    z, dws = _draw_normals(count, h, diff_t, rng_t, gcoef, sigma_v, rng_v)
    return run_controlled_substeps(x, loop, cache, counters, coef, law, gcoef, count, h,
                                   skipped, dt, rate, rate_end, diff_t, z, dws)


@numba.njit(cache=True, fastmath=False)
def integrate_controlled_segments(x, loop, cache, counters, coef, law, rho_floor, gcoef,
                                  max_step, seg_dt, seg_r0, seg_r1, seg_out, out_states,
                                  max_substeps, diff_t, rng_t, sigma_v, rng_v):
    """:func:`integrate_segments` under the whole-angle loops (see
    :func:`integrate_controlled_step`); the loop states are not written out."""
    n = seg_dt.shape[0]
    codes = np.zeros(n, dtype=np.int8)
    for k in range(n):
        codes[k] = integrate_controlled_step(x, loop, cache, counters, coef, law, rho_floor,
                                             gcoef, max_step, seg_dt[k], seg_r0[k],
                                             seg_r1[k], max_substeps, diff_t, rng_t,
                                             sigma_v, rng_v)
        if seg_out[k] >= 0:
            out_states[seg_out[k], 0] = x[0]
            out_states[seg_out[k], 1] = x[1]
            out_states[seg_out[k], 2] = x[2]
            out_states[seg_out[k], 3] = x[3]
    return codes


@numba.njit(cache=True, fastmath=False, parallel=True)
def integrate_ensemble(x0s, coefs, coef_len, gcoefs, gcoef_len, max_steps, diff_ts,
                       sigma_vs, seeds, seg_dt, seg_r0, seg_r1, seg_out, n_out):
    """Many independent runs over the same segments (numba ``prange`` over the runs).

    Run r: initial state ``x0s[r]``, packed flow ``coefs[r, :coef_len[r]]``, voltage-noise
    field ``gcoefs[r, :gcoef_len[r]]`` (length 0: none) of strength ``sigma_vs[r]``, sub-step
    bound ``max_steps[r]``, B^T ``diff_ts[r]``, seed ``seeds[r]`` (numba's generator, seeded
    at the start of the run).  Returns (states (R, n_out, 4), counters (R, 5), codes (R, n)).
    """
    runs = x0s.shape[0]
    n = seg_dt.shape[0]
    states = np.full((runs, n_out, 4), np.nan)
    counters = np.zeros((runs, 5))
    codes = np.zeros((runs, n), dtype=np.int8)
    for r in numba.prange(runs):
        np.random.seed(seeds[r])
        x = x0s[r].copy()
        cache = np.zeros(4)
        cnt = np.zeros(5)
        coef = coefs[r, :coef_len[r]]
        gcoef = gcoefs[r, :gcoef_len[r]]
        out = np.empty((n_out, 4))
        c = integrate_segments(x, cache, cnt, coef, gcoef, max_steps[r], seg_dt, seg_r0,
                               seg_r1, seg_out, out, -1, diff_ts[r], seeds[r],
                               sigma_vs[r], seeds[r])
        states[r] = out
        counters[r] = cnt
        codes[r] = c
    return states, counters, codes


@dataclass(frozen=True)
class EnsembleResult:
    """Per-run outputs of :func:`ensemble`.

    Attributes:
        states: (R, n_out, 4) slow states (a, m, b, n) at the output samples.
        counters: (R, 5) [time s, substeps, overruns, skipped s, status] at the end.
        codes: (R, n_segments) step codes (0 ok, 1 contact, 2 overrun).
        status: per run ``ok`` or ``contact``.
        wall_s: wall time of the compiled call [s].
    """

    states: np.ndarray
    counters: np.ndarray
    codes: np.ndarray
    status: tuple[str, ...]
    wall_s: float


def ensemble(runs, seg_dt: np.ndarray, seg_r0: np.ndarray, seg_r1: np.ndarray,
             seg_out: np.ndarray, n_out: int) -> EnsembleResult:
    """Step many independent parameter sets and seeds over the same rate segments together.

    ``runs``: sequence of ``(flow, x0, max_step, diffusion, voltage_flow, sigma_v, seed)``:
    the :class:`~mrig_sim.dynamics.slow_flow.SlowFlow`, initial state (4,), sub-step bound
    [s], thermal B (4x4 or None), dF/dW field (SlowFlow or None) with its strength
    [V s^0.5] and an int seed of the run's noise (numba's generator; deterministic per seed,
    not numpy's stream).  Segments as in :func:`integrate_segments`.  One compiled call with a
    ``prange`` over the runs (run r's result does not depend on the others).
    """
    import time  # noqa: PLC0415

    runs = list(runs)
    if not runs:
        raise ValueError("ensemble: no runs")
    coefs = [np.asarray(r[0].packed()) for r in runs]
    gco = [np.asarray(r[4].packed()) if r[4] is not None else np.zeros(0) for r in runs]
    width = max(len(c) for c in coefs)
    gwidth = max(1, max(len(c) for c in gco))
    cmat = np.zeros((len(runs), width))
    gmat = np.zeros((len(runs), gwidth))
    for i, (c, g) in enumerate(zip(coefs, gco, strict=True)):
        cmat[i, :len(c)] = c
        gmat[i, :len(g)] = g
    diff_t = np.array([np.zeros((4, 4)) if r[3] is None else np.asarray(r[3], float).T
                       for r in runs])
    start = time.perf_counter()
    states, counters, codes = integrate_ensemble(
        np.array([np.asarray(r[1], float).reshape(4) for r in runs]), cmat,
        np.array([len(c) for c in coefs], dtype=np.int64), gmat,
        np.array([len(g) for g in gco], dtype=np.int64),
        np.array([float(r[2]) for r in runs]), np.ascontiguousarray(diff_t),
        np.array([float(r[5]) for r in runs]), np.array([int(r[6]) for r in runs],
                                                         dtype=np.int64),
        np.ascontiguousarray(seg_dt, dtype=float), np.ascontiguousarray(seg_r0, dtype=float),
        np.ascontiguousarray(seg_r1, dtype=float), np.ascontiguousarray(seg_out,
                                                                        dtype=np.int64),
        int(n_out))
    wall = time.perf_counter() - start
    return EnsembleResult(states, counters, codes,
                          tuple("contact" if c[4] == 1.0 else "ok" for c in counters), wall)
