"""A whole batch run's slow states in one compiled call, and ensembles of runs.

:func:`integrate_run` integrates every output interval of ``mrig-sim simulate`` (averaged
model: the stamps, profile segments and seeded physical noise of
:func:`mrig_sim.sensor.run.simulate`, which drives :class:`~mrig_sim.sensor.core.GyroCore`
sample by sample) in one call of :func:`mrig_sim.dynamics.kernel.integrate_segments`.  The
states are bit-identical to the ``state`` columns of ``simulate`` (``test/test_kernel.py``):
the same sub-steps, the same normals from ``default_rng([seed, 1])`` (thermal) and
``default_rng([seed, 4])`` (voltage noise).  The readout chain (pick-off noise, the
demodulator's estimate, validity, variances) is not in it: it stays the node's Python code in
``GyroCore.sample`` so that the node, the bag and the CSV share one implementation.

:func:`run_ensemble` steps many parameter sets and seeds together (one compiled call, a numba
``prange`` over the runs) for the Monte Carlo sweep: per run the states at the output samples,
the counters and the status.  Its noise comes from numba's generator seeded with each run's
``seed`` (deterministic per seed, independent of the other runs; not numpy's stream, so not
the same numbers as ``simulate``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mrig_sim.dynamics import kernel
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.noise import voltage_sensitivity
from mrig_sim.params import ParameterSet

from .core import THERMAL_STREAM, VOLTAGE_STREAM, thermal_diffusion
from .profiles import RateProfile


def output_times(duration: float, output_rate: float) -> np.ndarray:
    """The sample stamps [s] of ``simulate`` (integer nanoseconds, as the bag's)."""
    from .batch_readout import output_stamps  # noqa: PLC0415 - it imports this module

    return output_stamps(duration, output_rate) / 1e9


def run_segments(profile: RateProfile, times: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(dt, rate_start, rate_end, output row) of every step of a run: the segments of
    :class:`~mrig_sim.node.inputs.ProfileRateInput` between consecutive stamps (row k after
    the last segment of interval k; -1 otherwise); vectorised,
    :func:`mrig_sim.sensor.batch_readout.block_segments` (the same floats)."""
    from .batch_readout import block_segments  # noqa: PLC0415 - it imports this module

    dt, r0, r1, interval = block_segments(profile, np.asarray(times, dtype=float))
    rows = np.where(interval >= 0, interval + 1, -1).astype(np.int64)
    return dt, r0, r1, rows


@dataclass(frozen=True)
class RunStates:
    """Slow states of a run at its output samples (row 0: the initial state)."""

    time: np.ndarray        # (N,) [s]
    state: np.ndarray       # (N, 4): a, m, b, n
    status: str             # ok | contact (the rest of the run is frozen at the gap)
    substeps: int


def _noise_setup(model: GyroModel, pset: ParameterSet):
    diffusion = thermal_diffusion(model, pset)
    v_n = float(pset["excitation.voltage_noise_density"])
    gflow = voltage_sensitivity(model) if v_n > 0.0 else None
    return diffusion, gflow, v_n / math.sqrt(2.0)


def integrate_run(params: Mapping[str, object], profile: RateProfile, duration: float,
                  output_rate: float = 1000.0, model: GyroModel | None = None) -> RunStates:
    """The slow states of ``simulate(params, profile, duration, output_rate)`` (averaged
    model) at every output sample, integrated in one compiled call."""
    pset = params if isinstance(params, ParameterSet) else ParameterSet(params)
    gyro = model if model is not None else GyroModel.from_parameters(pset)
    times = output_times(duration, output_rate)
    dt, r0, r1, rows = run_segments(profile, times)
    diffusion, gflow, sigma_v = _noise_setup(gyro, pset)
    seed = int(pset["seed"])
    x = np.array(gyro.initial_state(), dtype=float)
    states = np.empty((len(times), 4))
    states[0] = x
    counters = np.zeros(5)
    gcoef = np.zeros(0) if gflow is None else gflow.packed()
    rng_t = np.random.default_rng([seed, THERMAL_STREAM])
    rng_v = np.random.default_rng([seed, VOLTAGE_STREAM])
    law = gyro.control
    if law is None:
        kernel.integrate_segments(
            x, np.zeros(4), counters, gyro.flow.packed(), gcoef, gyro.max_step, dt, r0, r1,
            rows, states, -1, np.ascontiguousarray(diffusion.T), rng_t, sigma_v, rng_v)
    else:               # the whole-angle loops, from the law's power-on loop state
        kernel.integrate_controlled_segments(
            x, np.array(law.initial_loop_state(x), dtype=float), np.zeros(4), counters,
            gyro.flow.packed(), law.packed, law.spectral_radius(gyro.flow), gcoef,
            gyro.max_step, dt, r0, r1, rows, states, -1, np.ascontiguousarray(diffusion.T),
            rng_t, sigma_v, rng_v)
    return RunStates(times, states, "contact" if counters[4] == 1.0 else "ok",
                     int(counters[1]))


def run_ensemble(param_sets: Sequence[Mapping[str, object]], profile: RateProfile,
                 duration: float, output_rate: float = 1000.0,
                 models: Sequence[GyroModel] | None = None) -> kernel.EnsembleResult:
    """Many independent parameter sets (each with its own ``seed``) over one rate profile,
    integrated together (:func:`mrig_sim.dynamics.kernel.ensemble`); ``states[r]`` has a row
    per output sample of :func:`output_times` (row 0: the initial state)."""
    psets = [p if isinstance(p, ParameterSet) else ParameterSet(p) for p in param_sets]
    gyros = list(models) if models is not None else [GyroModel.from_parameters(p)
                                                     for p in psets]
    if any(g.control is not None for g in gyros):
        from mrig_sim.params.errors import ParameterError  # noqa: PLC0415

        raise ParameterError("control.mode: run_ensemble integrates open_loop runs only "
                             "(whole_angle: integrate_run per run)")
    times = output_times(duration, output_rate)
    dt, r0, r1, rows = run_segments(profile, times)
    runs = []
    for p, g in zip(psets, gyros, strict=True):
        diffusion, gflow, sigma_v = _noise_setup(g, p)
        runs.append((g.flow, g.initial_state(), g.max_step, diffusion, gflow, sigma_v,
                     int(p["seed"])))
    res = kernel.ensemble(runs, dt, r0, r1, rows, len(times))
    res.states[:, 0] = [g.initial_state() for g in gyros]
    return res
