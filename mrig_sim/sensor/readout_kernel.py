"""The sensor readout as compiled code: ONE definition for the node's tick and the batch run.

:func:`sample_step` is the whole of :meth:`mrig_sim.sensor.core.GyroCore.sample` after the
slow flow has been advanced: the pick-off chain's channel noise (AR(1), generator
``default_rng([seed, 2])``), the demodulated estimate, the orbital elements and the unwrapped
pattern angle, the rotation-angle estimate and rate output, the data-valid state machine
(start-up, decayed with its noise output and re-referencing, clipped, contact, overrun), and
the reported white variances.  :class:`~mrig_sim.sensor.core.GyroCore` calls it once per
sample (the node's tick); :func:`readout_run` calls it in a compiled loop over every sample of
a batch run (``mrig-sim simulate``): the same function on the same inputs, so the two paths
give the same bits (``test/test_readout_kernel.py``).

The open-loop thermal-noise factor (a 4x4 eigenproblem, :func:`~mrig_sim.dynamics.noise.
angle_diffusion_factor`, refreshed every FACTOR_PERIOD s) stays numpy in Python: when a refresh
is due, :func:`sample_step` returns :data:`NEED_FACTOR` after the first half of the sample
(the estimate and its validity); the caller stores the factor in the readout state and calls
again with ``resume=True`` for the second half.  :func:`readout_run` returns the index of
such a sample and is resumed there.

Arrays (float64): ``cfg`` (the chain's constants for a parameter set, :data:`CFG_FIELDS`),
``rs`` (the readout's mutable state, :data:`STATE_FIELDS`), ``inp`` (one sample's inputs,
:data:`INPUT_FIELDS`) and ``out`` (one sample's outputs, :data:`OUTPUT_FIELDS`).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numba
import numpy as np

import mrig_sim.dynamics as _dynamics
from mrig_sim.dynamics.terms import flow_rhs

#: the compiled code of this package that njit functions here and in batch_readout.py
#: inline (numba's cache is keyed on the caller's own source file only)
DYNAMICS_DEPENDENCIES = tuple(str(Path(_dynamics.__file__).with_name(n)) for n in (
    "terms.py", "exact_electrostatics.py", "control.py", "kernel.py"))


def drop_stale_cache(module_file: str, dependencies: Sequence[str]) -> int:
    """Delete numba's cached code of ``module_file`` when a source it inlines is newer than
    it (numba would load the stale code: it checks the caller's own file only); called at
    import, before any function is compiled or loaded.  Returns the files removed."""
    src = Path(module_file)
    stem = src.stem
    places = [src.parent / "__pycache__"]
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        places += [p for p in Path(root).rglob("__pycache__")] + [Path(root)]
    files = [f for d in places if d.is_dir() for f in d.glob(f"{stem}.*.nb[ic]")
             if "sensor" in str(f.parent)]
    if not files:
        return 0
    newest = max((os.stat(d).st_mtime for d in dependencies if os.path.exists(d)),
                 default=0.0)
    if newest <= min(f.stat().st_mtime for f in files):
        return 0
    removed = 0
    for f in files:
        try:
            f.unlink()
            removed += 1
        except OSError:
            pass
    return removed


drop_stale_cache(__file__, DYNAMICS_DEPENDENCIES)

#: validity codes (index into VALIDITY)
VALIDITY = ("ok", "start-up", "decayed", "clipped", "contact", "overrun")
V_OK, V_START_UP, V_DECAYED, V_CLIPPED, V_CONTACT, V_OVERRUN = range(6)
#: stepper status codes of a sample
STATUS = ("ok", "contact", "overrun")
#: period [s] of the refresh of the open-loop thermal-noise factor (a 4x4 eigenproblem)
FACTOR_PERIOD = 0.5
#: floor of the reported rate variance [(rad/s)^2]
VARIANCE_FLOOR = 1e-12
#: cap of the reported variances (finite in the message for any amplitude)
MAX_VARIANCE = 1e12
#: return code of :func:`sample_step`: the thermal factor is due (see the module docstring)
NEED_FACTOR = 1

CFG_FIELDS = ("eta", "mode_number", "channel_variance", "bandwidth", "floor", "clip2",
              "settling_time", "thermal_coef", "angle_coef", "arw", "publish_rate",
              "output_range", "unmeasured_variance", "open_loop")
(C_ETA, C_MODE, C_VAR, C_BW, C_FLOOR, C_CLIP2, C_SETTLE, C_THERMAL, C_ANGLE, C_ARW,
 C_PUBLISH, C_RANGE, C_UNMEASURED, C_OPEN_LOOP) = range(len(CFG_FIELDS))

STATE_FIELDS = ("n0", "n1", "n2", "n3", "noise_started", "unwrapped", "theta0", "last_angle",
                "has_last_time", "last_time", "out_angle", "angle_offset", "was_decayed",
                "lost_rate_var", "lost_angle_var", "has_last_sample", "last_sample_time",
                "thermal_factor", "has_factor_time", "factor_time")
(S_N0, S_N1, S_N2, S_N3, S_STARTED, S_UNWRAP, S_THETA0, S_LAST_ANGLE, S_HAS_LAST_TIME,
 S_LAST_TIME, S_OUT_ANGLE, S_OFFSET, S_WAS_DECAYED, S_LOST_RATE, S_LOST_ANGLE,
 S_HAS_LAST_SAMPLE, S_LAST_SAMPLE, S_FACTOR, S_HAS_FACTOR_TIME, S_FACTOR_TIME) = range(
    len(STATE_FIELDS))

INPUT_FIELDS = ("time", "since_reset", "noise_angle", "rate", "skipped_angle2", "contact",
                "overrun", "ideal")
(I_TIME, I_SINCE, I_NOISE, I_RATE, I_SKIPPED2, I_CONTACT, I_OVERRUN, I_IDEAL) = range(
    len(INPUT_FIELDS))

OUTPUT_FIELDS = ("major", "quadrature", "energy", "momentum", "modal_angle", "physical_angle",
                 "estimated_angle", "estimated_rate", "contact_amplitude", "ideal_rate",
                 "rate_variance", "angle_variance", "validity", "status", "a_hat", "m_hat",
                 "b_hat", "n_hat", "dt", "reading_angle")
(O_MAJOR, O_QUAD, O_ENERGY, O_MOMENTUM, O_THETA, O_PHYS, O_ANGLE, O_RATE, O_CONTACT,
 O_IDEAL, O_RATE_VAR, O_ANGLE_VAR, O_VALIDITY, O_STATUS, O_AH, O_MH, O_BH, O_NH, O_DT,
 O_READ_ANGLE) = range(len(OUTPUT_FIELDS))


def new_state() -> np.ndarray:
    """A readout state at power-on (thermal factor 1, nothing sampled yet)."""
    rs = np.zeros(len(STATE_FIELDS))
    rs[S_FACTOR] = 1.0
    return rs


@numba.njit(cache=True)
def _pmin(a, b):
    """Python's ``min(a, b)`` (the first argument unless the second is smaller)."""
    return b if b < a else a


@numba.njit(cache=True)
def _pmax(a, b):
    """Python's ``max(a, b)``."""
    return b if b > a else a


@numba.njit(cache=True)
def precession_rate(x0, x1, x2, x3, rate, coef):
    """d theta/dt [rad/s] of the open-loop slow flow at (a, m, b, n) and the base rate
    (the formula of ``SlowFlowStepper.precession_rate``); NaN when A or B is zero."""
    da, dm, db, dn = flow_rhs(x0, x1, x2, x3, rate, coef)
    big_a, big_b = complex(x0 + x3, x2 - x1), complex(x0 - x3, x2 + x1)
    if big_a == 0 or big_b == 0:
        return math.nan
    return 0.5 * ((complex(da + dn, db - dm) / big_a).imag
                  + (complex(da - dn, db + dm) / big_b).imag)


@numba.njit(cache=True)
def wrapped_angle(a, m, b, n):
    """Modal pattern angle in (-pi/2, pi/2] (:func:`~mrig_sim.dynamics.orbital.orbital_elements`)."""
    return 0.5 * math.atan2(2.0 * (a * b + m * n), a * a + m * m - b * b - n * n)


class NormalStream:
    """The readout generator's standard normals, drawn ahead in arrays and taken in order by
    the compiled code (``buf`` from ``cursor[0]`` on): the same numbers in the same order as
    drawing them one by one (numpy fills an array with the same sequence), and no
    :class:`numpy.random.Generator` passed per call (numba types one on every call, ~10 us).
    At most :data:`DRAWS_PER_SAMPLE` are taken per sample."""

    def __init__(self, rng: np.random.Generator, chunk: int = 1024) -> None:
        self.rng = rng
        self.chunk = int(chunk)
        self.buf = np.zeros(0)
        self.cursor = np.zeros(1, dtype=np.int64)

    def reserve(self, count: int) -> None:
        """At least ``count`` normals available from the cursor on."""
        cur = int(self.cursor[0])
        if len(self.buf) - cur >= count:
            return
        fresh = self.rng.standard_normal(max(int(count), self.chunk))
        self.buf = np.concatenate((self.buf[cur:], fresh))
        self.cursor[0] = 0


#: normals a sample takes at most (four channel noises, one decayed output)
DRAWS_PER_SAMPLE = 5


@numba.njit(cache=True)
def _normal(zb, zc):
    v = zb[zc[0]]
    zc[0] += 1
    return v


@numba.njit(cache=True)
def channel_noise(cfg, rs, zb, zc, dt, w):
    """The four demodulated channel noises [gap fraction] of a sample ``dt`` [s] after the
    previous one into ``w`` (4,): stationary start after a reset, then AR(1) with
    phi = exp(-2 pi B dt), four normals per sample from the readout stream ``zb``/``zc``
    (:class:`NormalStream`; none when the noise is off)."""
    var = cfg[C_VAR]
    if var <= 0.0:
        w[0] = w[1] = w[2] = w[3] = 0.0
        return
    z0 = _normal(zb, zc)
    z1 = _normal(zb, zc)
    z2 = _normal(zb, zc)
    z3 = _normal(zb, zc)
    if rs[S_STARTED] == 0.0:
        sd = math.sqrt(var)
        rs[S_N0], rs[S_N1], rs[S_N2], rs[S_N3] = sd * z0, sd * z1, sd * z2, sd * z3
        rs[S_STARTED] = 1.0
    else:
        phi = math.exp(-2.0 * math.pi * cfg[C_BW] * _pmax(dt, 0.0))
        sd = math.sqrt(var * (1.0 - phi * phi))
        rs[S_N0] = phi * rs[S_N0] + sd * z0
        rs[S_N1] = phi * rs[S_N1] + sd * z1
        rs[S_N2] = phi * rs[S_N2] + sd * z2
        rs[S_N3] = phi * rs[S_N3] + sd * z3
    w[0], w[1], w[2], w[3] = rs[S_N0], rs[S_N1], rs[S_N2], rs[S_N3]


@numba.njit(cache=True)
def reacquire(cfg, rs, zb, zc, x, time, has_time, draw):
    """After power-on / reset: channel noise restarted (stationary), one estimate of ``x``
    drawn (``draw``; power-on: the true state, no draw), the angle estimate zeroed on its
    pattern angle at ``time`` (``has_time`` 0: none yet), the decayed bookkeeping cleared."""
    rs[S_STARTED] = 0.0
    rs[S_N0] = rs[S_N1] = rs[S_N2] = rs[S_N3] = 0.0
    rs[S_OUT_ANGLE] = rs[S_OFFSET] = rs[S_WAS_DECAYED] = 0.0
    rs[S_LOST_RATE] = rs[S_LOST_ANGLE] = 0.0
    rs[S_HAS_LAST_SAMPLE] = 0.0
    w = np.zeros(4)
    if draw:
        channel_noise(cfg, rs, zb, zc, 0.0, w)
    theta = wrapped_angle(x[0] + w[0], x[1] + w[1], x[2] + w[2], x[3] + w[3])
    rs[S_UNWRAP] = theta
    rs[S_THETA0] = theta
    rs[S_LAST_ANGLE] = 0.0
    rs[S_HAS_LAST_TIME] = has_time
    rs[S_LAST_TIME] = time


@numba.njit(cache=True)
def _white_variances(cfg, rs, amplitude, dt, since_reset):
    """White part of the noise model at major axis ``amplitude``: variance of the rate output
    over an output interval [(rad/s)^2] and of the angle estimate [rad^2]."""
    arw = cfg[C_ARW]
    inv_r2 = 1.0 / (amplitude * amplitude)
    thermal = cfg[C_THERMAL] * rs[S_FACTOR] * inv_r2     # D_theta / eta^2
    dt_out = dt if dt > 0.0 else 1.0 / cfg[C_PUBLISH]
    angle_white = cfg[C_ANGLE] * inv_r2                  # = PickoffChain.angle_variance
    rho = math.exp(-2.0 * math.pi * cfg[C_BW] * dt_out)
    rate_var = ((arw * arw + thermal) / dt_out
                + 2.0 * angle_white * (1.0 - rho) / (dt_out * dt_out) + VARIANCE_FLOOR)
    angle_var = (arw * arw + thermal) * since_reset + angle_white + VARIANCE_FLOOR
    return rate_var, angle_var


@numba.njit(cache=True)
def sample_step(x, inp, cfg, coef, rs, zb, zc, out, resume):
    """One sample of the sensor output (see the module docstring) into ``out``.

    ``x`` the true slow state (4,), ``inp`` the sample's inputs (:data:`INPUT_FIELDS`;
    ``ideal`` is used only in closed loop, open loop computes it from ``coef``), ``zb``/``zc``
    the readout generator's normals (:class:`NormalStream`).  Returns 0, or :data:`NEED_FACTOR` (first half done; call again with
    ``resume`` True after setting the factor)."""
    time = inp[I_TIME]
    eta = cfg[C_ETA]
    if not resume:
        rate = inp[I_RATE]
        if cfg[C_OPEN_LOOP] != 0.0:
            ideal = precession_rate(x[0], x[1], x[2], x[3], rate, coef) / eta
        else:
            ideal = inp[I_IDEAL] / eta
        if not math.isfinite(ideal):
            ideal = 0.0          # amplitude exactly zero: the pattern angle is undefined
        has_last = rs[S_HAS_LAST_SAMPLE] != 0.0
        dt = time - rs[S_LAST_SAMPLE] if has_last else 0.0
        rs[S_HAS_LAST_SAMPLE] = 1.0
        rs[S_LAST_SAMPLE] = time
        w = out[O_AH:O_AH + 4]
        channel_noise(cfg, rs, zb, zc, dt, w)
        a, m, b, n = x[0] + w[0], x[1] + w[1], x[2] + w[2], x[3] + w[3]
        out[O_AH], out[O_MH], out[O_BH], out[O_NH] = a, m, b, n
        # the readout of the estimate (orbital elements, unwrapped angle, rate)
        abs_a = 0.5 * math.hypot(a + n, b - m)
        abs_b = 0.5 * math.hypot(a - n, b + m)
        wrapped = wrapped_angle(a, m, b, n)
        delta = (wrapped - rs[S_UNWRAP] + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        rs[S_UNWRAP] += delta
        theta = rs[S_UNWRAP]
        angle = (theta - rs[S_THETA0]) / eta + inp[I_NOISE]
        if rs[S_HAS_LAST_TIME] != 0.0 and time > rs[S_LAST_TIME]:
            est_rate = (angle - rs[S_LAST_ANGLE]) / (time - rs[S_LAST_TIME])
        else:
            est_rate = ideal
        rs[S_LAST_ANGLE], rs[S_HAS_LAST_TIME], rs[S_LAST_TIME] = angle, 1.0, time
        major = abs_a + abs_b
        out[O_MAJOR], out[O_QUAD] = major, abs_a - abs_b
        out[O_ENERGY] = 0.5 * (a * a + b * b + m * m + n * n)
        out[O_MOMENTUM] = a * n - b * m
        out[O_THETA], out[O_PHYS] = theta, theta / cfg[C_MODE]
        out[O_READ_ANGLE], out[O_RATE] = angle, est_rate
        out[O_CONTACT] = 0.5 * (math.hypot(a + n, b - m) + math.hypot(a - n, b + m))
        out[O_IDEAL], out[O_DT] = ideal, dt
        if inp[I_CONTACT] != 0.0:
            validity = V_CONTACT
        elif major < cfg[C_FLOOR]:
            validity = V_DECAYED
        elif _pmax(a * a + m * m, b * b + n * n) > cfg[C_CLIP2]:
            validity = V_CLIPPED
        elif inp[I_SINCE] < cfg[C_SETTLE] or not has_last:
            validity = V_START_UP
        else:
            validity = V_OK
        if inp[I_OVERRUN] != 0.0 and validity == V_OK:
            validity = V_OVERRUN      # the compute budget cut a step since the last sample
        out[O_VALIDITY] = validity
        if validity == V_OK and cfg[C_THERMAL] > 0.0 and cfg[C_OPEN_LOOP] != 0.0 and (
                rs[S_HAS_FACTOR_TIME] == 0.0
                or time - rs[S_FACTOR_TIME] >= FACTOR_PERIOD):
            # (under whole_angle the factor is 1: the closed-loop phase reduction gives
            # exactly sigma^2 / r^2, docs/model.md 17.7)
            return NEED_FACTOR
    validity = int(out[O_VALIDITY])
    dt = out[O_DT]
    major = out[O_MAJOR]
    floor = cfg[C_FLOOR]
    rng_out = cfg[C_RANGE]
    since = inp[I_SINCE]
    rate_var, angle_var = _white_variances(cfg, rs, _pmax(major, floor), dt, since)
    if validity == V_DECAYED or (rs[S_WAS_DECAYED] != 0.0 and validity != V_CONTACT):
        # never a rate from a pattern below the floor: output the readout's noise and keep
        # the angle output the integral of the rate output; re-reference on recovery
        out_rate = math.sqrt(rate_var) * _normal(zb, zc)
        out_rate = _pmax(-rng_out, _pmin(rng_out, out_rate))
        rs[S_OUT_ANGLE] += out_rate * dt
        rs[S_OFFSET] = rs[S_OUT_ANGLE] - out[O_READ_ANGLE]
        rs[S_WAS_DECAYED] = 1.0 if validity == V_DECAYED else 0.0
        if validity == V_OK:
            validity = V_DECAYED          # the first sample back: re-acquired
        rate_var, _ = _white_variances(cfg, rs, _pmax(major, 1e-12), dt, since)
        # peak hold while lost (the estimated amplitude is noise itself), and the angle
        # uncertainty integrates the output noise: both grow until re-acquired
        rs[S_LOST_RATE] = _pmax(rs[S_LOST_RATE], rate_var + rng_out * rng_out)
        rs[S_LOST_ANGLE] += rs[S_LOST_RATE] * dt * dt
        rate_var, angle_var = rs[S_LOST_RATE], rs[S_LOST_ANGLE]
    else:
        rs[S_LOST_RATE], rs[S_LOST_ANGLE] = 0.0, 0.0
        out_rate = _pmax(-rng_out, _pmin(rng_out, out[O_RATE]))
        rs[S_OUT_ANGLE] = out[O_READ_ANGLE] + rs[S_OFFSET]
    if validity != V_OK and rs[S_LOST_RATE] == 0.0:
        big = rng_out * rng_out
        rate_var, angle_var = rate_var + big, angle_var + big
    status = 1 if inp[I_CONTACT] != 0.0 else 0
    if inp[I_OVERRUN] != 0.0 and status == 0:
        status = 2
        rate_var = _pmax(rate_var, cfg[C_UNMEASURED])
    angle_var += inp[I_SKIPPED2]
    out[O_ANGLE], out[O_RATE] = rs[S_OUT_ANGLE], out_rate
    out[O_RATE_VAR] = _pmin(rate_var, MAX_VARIANCE)
    out[O_ANGLE_VAR] = _pmin(angle_var, MAX_VARIANCE)
    out[O_VALIDITY] = validity
    out[O_STATUS] = status
    return 0


@numba.njit(cache=True, nogil=True)
def readout_run(start, resume, states, inputs, cfg, coef, rs, zb, zc, outputs):
    """:func:`sample_step` for samples ``start, start + 1, ...`` of a run (``states`` (N, 4),
    ``inputs`` (N, len(INPUT_FIELDS)), ``outputs`` (N, len(OUTPUT_FIELDS))); ``resume``: the
    first half of sample ``start`` is done.  Returns N when done, or the index of a sample
    whose thermal factor is due (call again from there with ``resume`` True)."""
    n = states.shape[0]
    for k in range(start, n):
        code = sample_step(states[k], inputs[k], cfg, coef, rs, zb, zc, outputs[k],
                           resume and k == start)
        if code == NEED_FACTOR:
            return k
    return n


def run_readout(states: np.ndarray, inputs: np.ndarray, cfg: np.ndarray, coef: np.ndarray,
                rs: np.ndarray, normals: NormalStream, refresh_factor) -> np.ndarray:
    """The outputs (N, len(OUTPUT_FIELDS)) of a whole run; ``refresh_factor(xhat)`` gives the
    open-loop thermal factor at the estimate (4,) when it is due (see the module docstring)."""
    n = len(states)
    outputs = np.zeros((n, len(OUTPUT_FIELDS)))
    states = np.ascontiguousarray(states, dtype=np.float64)
    inputs = np.ascontiguousarray(inputs, dtype=np.float64)
    normals.reserve(DRAWS_PER_SAMPLE * n)
    zb, zc = normals.buf, normals.cursor
    k = readout_run(0, False, states, inputs, cfg, coef, rs, zb, zc, outputs)
    while k < n:
        rs[S_FACTOR] = refresh_factor(outputs[k, O_AH:O_AH + 4].copy())
        rs[S_HAS_FACTOR_TIME], rs[S_FACTOR_TIME] = 1.0, inputs[k, I_TIME]
        k = readout_run(k, True, states, inputs, cfg, coef, rs, zb, zc, outputs)
    return outputs
