"""A chunk's runs stepped together in one compiled call, with numpy's noise streams.

:func:`step_chunk` integrates the slow states of many runs over one rate profile in a single
numba call (a ``prange`` over the runs), each run exactly as
:func:`mrig_sim.sensor.batch_kernel.integrate_run` integrates it -- and so bit-identically to
the ``state`` columns of ``mrig-sim simulate`` (``test/test_kernel.py`` checks integrate_run
against simulate; ``test/test_sweep_ensemble.py`` checks this against both): the same
sub-steps, the same normals from ``default_rng([seed, 1])`` (thermal) and
``default_rng([seed, 4])`` (voltage noise), passed to the kernel as numba typed lists of
numpy Generators.  That is why this is not :func:`~mrig_sim.sensor.batch_kernel.
run_ensemble`: its noise comes from numba's own per-thread generator (a different stream for
the same seed), so its metrics would not be those of the per-run path.  Both open_loop
(:func:`~mrig_sim.dynamics.kernel.integrate_segments`) and whole_angle runs
(:func:`~mrig_sim.dynamics.kernel.integrate_controlled_segments`, the loop states from
:meth:`ControlLaw.initial_loop_state`, whose length is taken from that array, never fixed
here) are stepped; one chunk has one control mode (``protocol.control_mode``).

:func:`modal_angles` then replays the pick-off chain of :class:`~mrig_sim.sensor.core.
GyroCore` on those states (the AR(1) channel noise from ``default_rng([seed, 2])`` in the
order ``GyroCore.sample`` draws it, including the extra draw of a decayed sample) and unwraps
the pattern angle with the readout's own functions: the modal angle of ``simulate`` sample for
sample, without the Python stepper.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from numba.typed import List as TypedList

from mrig_sim.dynamics import kernel
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import PatternAngleUnwrapper, orbital_elements
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.batch_kernel import _noise_setup, output_times, run_segments
from mrig_sim.sensor.core import READOUT_STREAM, THERMAL_STREAM, VOLTAGE_STREAM
from mrig_sim.sensor.pickoff import PickoffChain
from mrig_sim.sensor.profiles import RateProfile
from mrig_sim.sensor.readout import DECAYED_AMPLITUDE


@numba.njit(cache=True, fastmath=False, parallel=True)
def _integrate_chunk(x0s, loops, coefs, coef_len, laws, law_len, rho_floors, gcoefs,
                     gcoef_len, max_steps, diff_ts, sigma_vs, rngs_t, rngs_v, seg_dt, seg_r0,
                     seg_r1, seg_out, n_out, controlled):  # pragma: no cover - compiled
    """Runs r = 0..R-1 over the same segments, each with its own Generators ``rngs_t[r]``,
    ``rngs_v[r]`` (advanced in place); ``controlled``: the whole-angle kernel with the loop
    states ``loops[r]`` and the law ``laws[r, :law_len[r]]``.  Returns (states (R, n_out, 4),
    counters (R, 5), the output row of the first contact per run (-1: none))."""
    runs = x0s.shape[0]
    states = np.full((runs, n_out, 4), np.nan)
    counters = np.zeros((runs, 5))
    first_contact = np.full(runs, -1, dtype=np.int64)
    for r in numba.prange(runs):
        x = x0s[r].copy()
        loop = loops[r].copy()
        cache = np.zeros(4)
        cnt = np.zeros(5)
        out = np.full((n_out, 4), np.nan)
        out[0] = x
        coef = coefs[r, :coef_len[r]]
        gcoef = gcoefs[r, :gcoef_len[r]]
        if controlled:
            codes = kernel.integrate_controlled_segments(
                x, loop, cache, cnt, coef, laws[r, :law_len[r]], rho_floors[r], gcoef,
                max_steps[r], seg_dt, seg_r0, seg_r1, seg_out, out, -1, diff_ts[r],
                rngs_t[r], sigma_vs[r], rngs_v[r])
        else:
            codes = kernel.integrate_segments(
                x, cache, cnt, coef, gcoef, max_steps[r], seg_dt, seg_r0, seg_r1, seg_out, out,
                -1, diff_ts[r], rngs_t[r], sigma_vs[r], rngs_v[r])
        row = -1
        for k in range(codes.shape[0]):       # simulate() stops at the first contact sample
            if codes[k] == kernel.CONTACT:
                for j in range(k, codes.shape[0]):
                    if seg_out[j] >= 0:
                        row = seg_out[j]
                        break
                break
        states[r] = out
        counters[r] = cnt
        first_contact[r] = row
    return states, counters, first_contact


@dataclass(frozen=True)
class ChunkStates:
    """Slow states of a chunk's runs at the output samples of ``simulate``.

    ``states[r, :rows[r]]`` are run r's samples (row 0 the initial state); a run that hit the
    gap ends at its contact sample, as ``simulate`` does (``status[r] == "contact"``).
    """

    time: np.ndarray        # (N,) [s]
    states: np.ndarray      # (R, N, 4): a, m, b, n
    rows: np.ndarray        # (R,) samples per run
    status: tuple[str, ...]
    substeps: np.ndarray    # (R,) RK4 sub-steps per run


def _padded(arrays: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    width = max(1, max(len(a) for a in arrays))
    mat = np.zeros((len(arrays), width))
    for i, a in enumerate(arrays):
        mat[i, :len(a)] = a
    return mat, np.array([len(a) for a in arrays], dtype=np.int64)


def step_chunk(psets: Sequence[ParameterSet], models: Sequence[GyroModel],
               profile: RateProfile, duration: float, output_rate: float) -> ChunkStates:
    """Integrate every run of a chunk (``psets[r]`` with its ``seed``, ``models[r]`` built
    from it) over ``profile`` for ``duration`` [s], samples at ``output_rate`` [Hz], in one
    compiled call (see the module docstring).  All models must have the same control mode."""
    controlled = {m.control is not None for m in models}
    if len(controlled) != 1:
        raise ValueError("step_chunk: one control mode per chunk")
    is_controlled = controlled.pop()
    times = output_times(duration, output_rate)
    dt, r0, r1, out_rows = run_segments(profile, times)
    x0s, loops, laws, rhos, gco, diffs, sigmas = [], [], [], [], [], [], []
    rngs_t, rngs_v = TypedList(), TypedList()
    for p, g in zip(psets, models, strict=True):
        diffusion, gflow, sigma_v = _noise_setup(g, p)
        x = np.array(g.initial_state(), dtype=float)
        x0s.append(x)
        if is_controlled:
            loops.append(np.array(g.control.initial_loop_state(x), dtype=float))
            laws.append(np.asarray(g.control.packed, dtype=float))
            rhos.append(float(g.control.spectral_radius(g.flow)))
        else:
            loops.append(np.zeros(1))
            laws.append(np.zeros(0))
            rhos.append(0.0)
        gco.append(np.zeros(0) if gflow is None else np.asarray(gflow.packed(), dtype=float))
        diffs.append(np.ascontiguousarray(np.asarray(diffusion, dtype=float).T))
        sigmas.append(float(sigma_v))
        seed = int(p["seed"])
        rngs_t.append(np.random.default_rng([seed, THERMAL_STREAM]))
        rngs_v.append(np.random.default_rng([seed, VOLTAGE_STREAM]))
    coefs, coef_len = _padded([np.asarray(g.flow.packed(), dtype=float) for g in models])
    law_mat, law_len = _padded(laws)
    loop_mat, _ = _padded(loops)
    gmat, glen = _padded(gco)
    states, counters, contact_row = _integrate_chunk(
        np.array(x0s), loop_mat, coefs, coef_len, law_mat, law_len, np.array(rhos), gmat,
        glen, np.array([float(g.max_step) for g in models]), np.ascontiguousarray(diffs),
        np.array(sigmas), rngs_t, rngs_v, np.ascontiguousarray(dt, dtype=float),
        np.ascontiguousarray(r0, dtype=float), np.ascontiguousarray(r1, dtype=float),
        np.ascontiguousarray(out_rows, dtype=np.int64), len(times), is_controlled)
    rows = np.where(contact_row >= 0, contact_row + 1, len(times))
    status = tuple("contact" if c >= 0 else "ok" for c in contact_row)
    return ChunkStates(times, states, rows, status, counters[:, 1].astype(np.int64))


def sample_clock(profile: RateProfile, duration: float, output_rate: float) -> np.ndarray:
    """``GyroCore.time`` at each output sample of ``simulate``: the segment lengths summed in
    the order ``GyroCore.advance`` adds them (the pick-off correlation uses its differences)."""
    times = output_times(duration, output_rate)
    dt, _, _, out_rows = run_segments(profile, times)
    clock = np.zeros(len(times))
    t = 0.0
    for d, row in zip(dt.tolist(), out_rows.tolist(), strict=True):
        t += d
        if row >= 0:
            clock[row] = t
    return clock


def modal_angles(states: np.ndarray, rows: int, clock: np.ndarray, pset: ParameterSet,
                 model: GyroModel, contact: bool) -> tuple[np.ndarray, np.ndarray]:
    """(unwrapped modal angle [rad], major semi-axis) of ``simulate``'s readout at samples
    0..rows-1 of one run: the slow state plus the pick-off chain's AR(1) noise, drawn from
    ``default_rng([seed, 2])`` in GyroCore's order (4 per sample, the first a stationary
    start; 1 more for a decayed sample's output noise), unwrapped by :class:`PatternAngleUnwrapper`."""
    coeffs = model.coefficients
    chain = PickoffChain.from_parameters(pset, coeffs.omega, model.system.nu,
                                         coeffs.mode_number)
    var = chain.channel_variance
    floor = chain.amplitude_floor(DECAYED_AMPLITUDE)
    rng = np.random.default_rng([int(pset["seed"]), READOUT_STREAM])
    theta = np.empty(rows)
    major = np.empty(rows)
    noisy = var > 0.0
    z = rng.standard_normal(5 * rows).tolist() if noisy else []
    pos = 0
    n0 = n1 = n2 = n3 = 0.0
    unwrap = PatternAngleUnwrapper()         # GyroReadout: reset on the noise-free state
    unwrap.reset(orbital_elements(states[0]).wrapped_angle)
    dt_key = None
    phi = sd = 0.0
    last = None
    was_decayed = False
    for k in range(rows):
        dts = clock[k] - last if last is not None else 0.0
        last = clock[k]
        if noisy:                               # ChannelNoise.sample
            z0, z1, z2, z3 = z[pos], z[pos + 1], z[pos + 2], z[pos + 3]
            pos += 4
            if k == 0:                          # stationary start
                s0 = math.sqrt(var)
                n0, n1, n2, n3 = s0 * z0, s0 * z1, s0 * z2, s0 * z3
            else:
                if dt_key != dts:
                    phi = chain.correlation(max(dts, 0.0))
                    sd, dt_key = math.sqrt(var * (1.0 - phi * phi)), dts
                n0, n1, n2, n3 = (phi * n0 + sd * z0, phi * n1 + sd * z1,
                                  phi * n2 + sd * z2, phi * n3 + sd * z3)
        x = states[k]
        el = orbital_elements((float(x[0]) + n0, float(x[1]) + n1, float(x[2]) + n2,
                               float(x[3]) + n3))
        theta[k] = unwrap.update(el.wrapped_angle)
        major[k] = el.major
        at_gap = contact and k == rows - 1
        decayed = not at_gap and el.major < floor
        if decayed or (was_decayed and not at_gap):
            pos += 1                            # the decayed output's noise draw
            was_decayed = decayed
    return theta, major
