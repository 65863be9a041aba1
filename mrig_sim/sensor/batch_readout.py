"""A whole batch run, block by block: the compiled slow flow, then the compiled readout.

:class:`BatchSamples` produces what :class:`~mrig_sim.sensor.core.GyroCore` gives when it is
driven sample by sample as ``mrig-sim simulate`` and the batch bag drive it (stamps
``round(k 1e9 / rate)`` ns, the profile's segments of
:class:`~mrig_sim.node.inputs.ProfileRateInput`, seeded noise), without a Python call per
sample:

1. the segments of a block of output intervals (numpy; a Python loop only over intervals
   that hold a profile breakpoint);
2. the slow states at the samples: one call of :func:`mrig_sim.dynamics.kernel.
   integrate_segments` per block, continuing the same state, sub-step cache and generators
   (``default_rng([seed, 1])`` thermal, ``default_rng([seed, 4])`` voltage);
3. what ``GyroCore.advance`` accumulates per segment, in the same order: the clock and the
   time since reset (``cumsum`` of the segment lengths: sequential, the same sums), the true
   angle and the datasheet angle random walk (normals from ``default_rng(seed)``, one per
   segment of positive length, drawn as one array: numpy's stream is the same);
4. the readout: :func:`mrig_sim.sensor.readout_kernel.readout_run` -- the very function the
   node's ``GyroCore.sample`` calls.

So the outputs equal the per-sample path's bit for bit (``test/test_batch_readout.py``).
Supported: open loop without the datasheet bias terms (``noise.bias_instability`` and
``noise.rate_random_walk`` 0); :func:`supported` says why not otherwise, and the callers then
step ``GyroCore`` per sample.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numba
import numpy as np

from mrig_sim.dynamics import kernel
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.noise import angle_diffusion_factor
from mrig_sim.params import ParameterSet

from . import readout_kernel as rk
from .batch_kernel import _noise_setup
from .core import THERMAL_STREAM, VOLTAGE_STREAM, GyroCore
from .profiles import RateProfile

NS = 1_000_000_000
#: output samples per block (memory: ~300 bytes per sample); the slow flow of block i + 1 is
#: integrated in a worker thread (the kernel call releases the GIL) while block i is read out
#: and written
BLOCK_SAMPLES = 10_000

#: integrate the next block in a worker thread (False: in the calling thread; same numbers)
PIPELINE = True

rk.drop_stale_cache(__file__, (*rk.DYNAMICS_DEPENDENCIES, rk.__file__))


@numba.njit(cache=True, nogil=True)
def _integrate_segments(x, cache, counters, coef, gcoef, max_step, seg_dt, seg_r0, seg_r1,
                        seg_out, out_states, diff_t, rng_t, sigma_v, rng_v):
    """:func:`mrig_sim.dynamics.kernel.integrate_segments` (no sub-step cap) without the GIL."""
    return kernel.integrate_segments(x, cache, counters, coef, gcoef, max_step, seg_dt, seg_r0,
                                     seg_r1, seg_out, out_states, -1, diff_t, rng_t, sigma_v,
                                     rng_v)


def supported(model: GyroModel, params: ParameterSet) -> str | None:
    """None when :class:`BatchSamples` runs these parameters, else why not."""
    if model.control is not None:
        return "control.mode whole_angle (the loops' states are stepped per sample)"
    if float(params["noise.bias_instability"]) > 0.0 or float(
            params["noise.rate_random_walk"]) > 0.0:
        return "noise.bias_instability / noise.rate_random_walk (stepped per sample)"
    from mrig_sim.dynamics.stepper import kernel_unsupported  # noqa: PLC0415

    return kernel_unsupported(model.flow)


@numba.njit(cache=True)
def _sine(offset, amplitude, frequency, t):
    """``RateProfile.rate`` of a sine profile at every t (libm sin, as math.sin)."""
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        out[i] = offset + amplitude * math.sin(2.0 * math.pi * frequency * t[i])
    return out


@numba.njit(cache=True)
def _sine_angle(offset, amplitude, w, t):
    """``RateProfile.angle`` of a sine profile at every t."""
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        osc = amplitude * (1.0 - math.cos(w * t[i])) / w if w > 0 else 0.0
        out[i] = offset * t[i] + osc
    return out


def profile_rates(profile: RateProfile, t: np.ndarray) -> np.ndarray:
    """``profile.rate(t)`` at every t [rad/s] (the same floats as the scalar calls)."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    if profile.kind == "sine":
        return _sine(profile.offset, profile.amplitude, profile.frequency, t)
    if profile.kind == "steps":
        idx = np.searchsorted(profile.times, t, side="right") - 1
        vals = np.asarray(profile.values, dtype=float)
        return np.where(idx < 0, 0.0, vals[np.maximum(idx, 0)])
    return np.interp(t, profile.times, profile.values)


def profile_angles(profile: RateProfile, t: np.ndarray) -> np.ndarray:
    """``profile.angle(t)`` at every t [rad] (the same sums as the scalar calls)."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    if profile.kind == "sine":
        return _sine_angle(profile.offset, profile.amplitude, 2.0 * math.pi * profile.frequency,
                           t)
    if profile.kind == "constant":
        return float(profile.values[0]) * t
    knots = np.array([0.0] + [float(k) for k in profile.times if k > 0.0])
    prefix = [0.0]              # the sum over whole knot intervals, in the scalar's order
    total = 0.0
    for lo, hi in zip(knots[:-1], knots[1:], strict=True):
        lo, hi = float(lo), float(hi)
        if profile.kind == "steps":
            total += profile.rate(lo) * (hi - lo)
        else:
            total += 0.5 * (profile.rate(lo) + profile.rate(hi)) * (hi - lo)
        prefix.append(total)
    idx = np.searchsorted(knots[1:], t, side="left")      # knots k with 0 < k < t
    lo = knots[idx]
    rate_lo = profile_rates(profile, lo)
    if profile.kind == "steps":
        piece = rate_lo * (t - lo)
    else:
        piece = 0.5 * (rate_lo + profile_rates(profile, t)) * (t - lo)
    return np.asarray(prefix)[idx] + piece


def output_stamps(duration: float, output_rate: float) -> np.ndarray:
    """Sample stamps [ns] of a batch run: ``round(k * 1e9 / output_rate)`` (int64)."""
    n_out = int(math.floor(duration * output_rate + 1e-9))
    period_ns = 1e9 / output_rate
    k = np.arange(n_out + 1, dtype=np.float64)
    stamps = np.rint(k * period_ns).astype(np.int64)   # round half even, as Python's round
    return stamps


def block_segments(profile: RateProfile, times: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(dt, rate_start, rate_end, interval) of every segment of the intervals
    ``times[k-1] .. times[k]``; ``interval`` is k - 1 on the interval's last segment, -1
    otherwise (:meth:`ProfileRateInput.segments` with origin 0, vectorised)."""
    from mrig_sim.node.inputs import ProfileRateInput  # noqa: PLC0415 - pure Python

    t0, t1 = times[:-1], times[1:]
    n = len(t1)
    if profile.kind in ("sine", "constant"):
        split = np.zeros(n, dtype=bool)
    else:
        knots = np.asarray(profile.times, dtype=float)
        left = np.searchsorted(knots, t0, side="right")   # first knot > t0
        split = (left < len(knots)) & (knots[np.minimum(left, len(knots) - 1)] < t1)
    eps_lo = 1e-12 * np.maximum(1.0, np.abs(t0))
    eps_hi = 1e-12 * np.maximum(1.0, np.abs(t1))
    r0 = profile_rates(profile, t0 + eps_lo)
    r1 = profile_rates(profile, t1 - eps_hi)
    dt = t1 - t0
    rows = np.arange(n, dtype=np.int64)
    if not split.any():
        return dt, r0, r1, rows
    source = ProfileRateInput(profile, origin=0.0)
    parts_dt, parts_r0, parts_r1, parts_row = [], [], [], []
    start = 0
    for k in np.nonzero(split)[0]:
        parts_dt.append(dt[start:k])
        parts_r0.append(r0[start:k])
        parts_r1.append(r1[start:k])
        parts_row.append(rows[start:k])
        segs = source.segments(float(t0[k]), float(t1[k]))
        parts_dt.append(np.array([b - a for a, b, _, _ in segs]))
        parts_r0.append(np.array([s[2] for s in segs]))
        parts_r1.append(np.array([s[3] for s in segs]))
        parts_row.append(np.array([-1] * (len(segs) - 1) + [k], dtype=np.int64))
        start = k + 1
    parts_dt.append(dt[start:])
    parts_r0.append(r0[start:])
    parts_r1.append(r1[start:])
    parts_row.append(rows[start:])
    return (np.concatenate(parts_dt), np.concatenate(parts_r0), np.concatenate(parts_r1),
            np.concatenate(parts_row))


@dataclass(frozen=True)
class SampleBlock:
    """Samples ``k0 .. k0 + n - 1`` of a run."""

    k0: int
    stamps_ns: np.ndarray      # (n,) int64
    state: np.ndarray          # (n, 4) true slow state a, m, b, n
    inputs: np.ndarray         # (n, len(rk.INPUT_FIELDS))
    outputs: np.ndarray        # (n, len(rk.OUTPUT_FIELDS))
    true_angle: np.ndarray     # (n,) the core's accumulated true angle [rad]

    @property
    def time(self) -> np.ndarray:
        return self.stamps_ns / 1e9

    @property
    def contact(self) -> np.ndarray:
        return self.inputs[:, rk.I_CONTACT] != 0.0


class BatchSamples:
    """A run's samples in blocks (see the module docstring); ``core`` is a fresh
    :class:`GyroCore` of the run's parameters (its model, generators and readout state)."""

    def __init__(self, params: Mapping[str, object], profile: RateProfile, duration: float,
                 output_rate: float, model: GyroModel | None = None) -> None:
        pset = params if isinstance(params, ParameterSet) else ParameterSet(params)
        # as simulate and the batch bag run the core: publish_rate = the output rate
        pset = pset.updated({"publish_rate": float(output_rate),
                             "rate_input.source": "profile",
                             "rate_input.profile": profile.spec})
        self.params = pset
        self.core = GyroCore(pset, model=model)
        why = supported(self.core.model, pset)
        if why is not None:
            raise ValueError(f"BatchSamples: not supported: {why}")
        self.profile = profile
        self.stamps_ns = output_stamps(duration, output_rate)
        gyro = self.core.model
        diffusion, gflow, sigma_v = _noise_setup(gyro, pset)
        seed = int(pset["seed"])
        self._diffusion = diffusion
        self._diff_t = np.ascontiguousarray(diffusion.T)
        self._gcoef = np.zeros(0) if gflow is None else gflow.packed()
        self._sigma_v = sigma_v
        self._rng_t = np.random.default_rng([seed, THERMAL_STREAM])
        self._rng_v = np.random.default_rng([seed, VOLTAGE_STREAM])
        self._x = np.array(gyro.initial_state(), dtype=float)
        self._cache = np.zeros(4)
        self._counters = np.zeros(5)
        self.substeps = 0
        #: wall time [s] spent so far: segments + sums (numpy), kernel, readout
        self.wall = {"segments": 0.0, "kernel": 0.0, "readout": 0.0}

    @property
    def samples(self) -> int:
        return len(self.stamps_ns)

    def _factor(self, xhat: np.ndarray) -> float:
        return angle_diffusion_factor(self.core.model.flow, xhat, self._diffusion)

    def _integrate(self, lo: int, k1: int, first: int):
        """The kernel over the intervals ending at samples ``lo + 1 .. k1 - 1`` (worker
        thread): (dt, r0, r1, rows, states at those samples, codes, wall split)."""
        times = self.stamps_ns[lo:k1] / 1e9
        w0 = time.perf_counter()
        dt, r0, r1, rows = block_segments(self.profile, times)
        out = np.empty((k1 - lo - 1, 4))
        w1 = time.perf_counter()
        codes = _integrate_segments(
            self._x, self._cache, self._counters, self.core.model.flow.packed(), self._gcoef,
            self.core.model.max_step, dt, r0, r1, rows, out, self._diff_t, self._rng_t,
            self._sigma_v, self._rng_v)
        return dt, r0, r1, rows, out, codes, w1 - w0, time.perf_counter() - w1

    def blocks(self, size: int = BLOCK_SAMPLES,
               ends: Sequence[int] | None = None) -> Iterator[SampleBlock]:
        """Every sample of the run, ``size`` at a time (or ending before each index of the
        increasing ``ends``, the last one the number of samples), in order (a generator: the
        run's state advances as the blocks are taken)."""
        from concurrent.futures import ThreadPoolExecutor  # noqa: PLC0415

        core, gyro = self.core, self.core.model
        coef = gyro.flow.packed()
        arw = float(self.params["noise.angle_random_walk"])
        n_all = self.samples
        if ends is None:
            ends = list(range(size, n_all, size)) + [n_all]
        starts = [0, *ends[:-1]]
        clock = since = true_angle = noise = 0.0

        def submit(pool, i):
            k0 = starts[i]
            args = (max(k0 - 1, 0), ends[i], 1 if k0 == 0 else 0)
            if not PIPELINE:
                from concurrent.futures import Future  # noqa: PLC0415

                done: Future = Future()
                done.set_result(self._integrate(*args))
                return done
            return pool.submit(self._integrate, *args)

        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="mrig batch kernel") as pool:
            pending = submit(pool, 0)
            for i, (k0, k1) in enumerate(zip(starts, ends, strict=True)):
                dt, r0, r1, rows, out, codes, w_seg, w_kernel = pending.result()
                if i + 1 < len(ends):          # the next block's slow flow, meanwhile
                    pending = submit(pool, i + 1)
                w2 = time.perf_counter()
                n = k1 - k0
                first = 1 if k0 == 0 else 0
                states = np.empty((n, 4))
                inputs = np.zeros((n, len(rk.INPUT_FIELDS)))
                angles = np.empty(n)
                if first:                # sample 0: the state at t = 0 before any step
                    states[0] = gyro.initial_state()
                    angles[0] = 0.0
                states[first:] = out
                last = rows >= 0
                # GyroCore.advance's sums, segment by segment in order
                clocks = np.cumsum(np.concatenate(([clock], dt)))[1:]
                sinces = np.cumsum(np.concatenate(([since], dt)))[1:]
                truths = np.cumsum(np.concatenate(([true_angle], 0.5 * (r0 + r1) * dt)))[1:]
                inc = np.zeros(len(dt))
                if arw > 0.0:
                    pos = dt > 0.0
                    z = core._rng.standard_normal(int(np.count_nonzero(pos)))
                    inc[pos] = arw * np.sqrt(dt[pos]) * z
                noises = np.cumsum(np.concatenate(([noise], inc)))[1:]
                sel = slice(first, n)
                inputs[sel, rk.I_TIME] = clocks[last]
                inputs[sel, rk.I_SINCE] = sinces[last]
                inputs[sel, rk.I_NOISE] = noises[last]
                inputs[sel, rk.I_RATE] = r1[last]
                inputs[sel, rk.I_CONTACT] = (codes[last] == kernel.CONTACT).astype(float)
                angles[first:] = truths[last]
                if len(dt):
                    clock, since, true_angle, noise = (clocks[-1], sinces[-1], truths[-1],
                                                       noises[-1])
                w3 = time.perf_counter()
                outputs = rk.run_readout(states, inputs, core._cfg, coef, core._rs,
                                         core._normals, self._factor)
                w4 = time.perf_counter()
                self.wall["segments"] += w_seg + (w3 - w2)
                self.wall["kernel"] += w_kernel
                self.wall["readout"] += w4 - w3
                self.substeps = int(self._counters[1])
                yield SampleBlock(k0, self.stamps_ns[k0:k1], states, inputs, outputs, angles)


@numba.njit(cache=True)
def _fin(v):
    return v if math.isfinite(v) else 0.0


@numba.njit(cache=True)
def _var(v, fallback):
    return v if (math.isfinite(v) and v > 0.0) else fallback


@numba.njit(cache=True)
def imu_rows(outputs, unmeasured, override):
    """The 37 float64 fields of each sample's Imu (``mrig_sim.node.messages.imu_row``: the
    same values, libm sin/cos as math's)."""
    n = outputs.shape[0]
    rows = np.zeros((n, 37))
    u = unmeasured
    for i in range(n):
        o = outputs[i]
        yaw = _fin(o[rk.O_ANGLE])
        rate = _fin(o[rk.O_RATE])
        angle_var = _var(o[rk.O_ANGLE_VAR], u)
        rate_var = override if override > 0.0 else _var(o[rk.O_RATE_VAR], u)
        half = 0.5 * yaw
        r = rows[i]
        r[2], r[3] = math.sin(half), math.cos(half)
        r[4], r[8], r[12] = u, u, angle_var
        r[15] = rate
        r[16], r[20], r[24] = u, u, rate_var
        r[28] = -1.0
    return rows


@numba.njit(cache=True)
def resonator_rows(states, inputs, outputs):
    """(orbit, pattern, rate, amplitudes) rows of each sample (``state_rows``)."""
    n = outputs.shape[0]
    orbit, pattern, rate, amps = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), \
        np.empty((n, 4))
    for i in range(n):
        o = outputs[i]
        orbit[i, 0], orbit[i, 1], orbit[i, 2] = _fin(o[rk.O_MAJOR]), _fin(o[rk.O_QUAD]), \
            _fin(o[rk.O_ENERGY])
        pattern[i, 0], pattern[i, 1], pattern[i, 2] = _fin(o[rk.O_THETA]), _fin(o[rk.O_PHYS]), \
            _fin(o[rk.O_MOMENTUM])
        true_rate = inputs[i, rk.I_RATE]
        ideal = o[rk.O_IDEAL]
        rate[i, 0], rate[i, 1], rate[i, 2] = _fin(true_rate), _fin(ideal), _fin(ideal - true_rate)
        for j in range(4):
            amps[i, j] = _fin(states[i, j])
    return orbit, pattern, rate, amps
