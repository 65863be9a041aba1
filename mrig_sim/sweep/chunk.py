"""The default chunk runner: a chunk's runs measured together (one compiled call per profile).

Same rows as the per-run reference :func:`mrig_sim.sweep.runner.run_chunk_per_run`, bit for
bit (``test/test_sweep_ensemble.py``), at a fraction of its cost:

* each run is prepared (sampled, balanced) and its :class:`GyroModel` built **once** (the
  per-run path builds it three times: measure, and each ``simulate``);
* ``split_hz``, ``lock_in_rate_rad_s``: :func:`~mrig_sim.sweep.metrics.analytic_metrics` on
  that model;
* ``drift_deg_h``, ``scale_factor_error_ppm``: the profile and its mirror image each stepped
  for every run of the chunk in one call of :func:`~mrig_sim.sweep.ensemble.step_chunk`
  (numpy's noise streams: the states of ``simulate``), the readout's modal angle replayed on
  the states (:func:`~mrig_sim.sweep.ensemble.modal_angles`), and the mean precession over the
  settled window as ``simulate``'s summary computes it.  Not computed: the rest of that summary
  (the paper-law rate over every sample, ~65 ms a run, which no metric uses) and the Python
  readout chain of every sample (validity, variances, ARW angle noise: not in these metrics);
* ``arw_deg_rt_h``: the static segment through :class:`~mrig_sim.sensor.core.GyroCore` per run
  as before (:func:`~mrig_sim.sweep.metrics.static_arw`: its rate output *is* the readout
  chain).

A run that raises anywhere becomes an ``error`` row (one-line message) and leaves the others
alone; an exception inside the shared compiled call is traced to its run by stepping the
chunk's runs one at a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.dynamics.orbital import whole_turn_mean_rate
from mrig_sim.sensor.profiles import RateProfile, parse_profile
from mrig_sim.sensor.readout import DECAYED_AMPLITUDE
from mrig_sim.sensor.run import _last_constant_window

from .ensemble import ChunkStates, modal_angles, sample_clock, step_chunk
from .metrics import (DEG_PER_H_PER_RAD_S, Measurement, analytic_metrics, mirrored,
                      static_arw)
from .runner import Prepared, finish, prepare, table_schema
from .spec import Protocol, SweepSpec


@dataclass
class _Run:
    """A run being measured: prepared, its model, its measurement, and what stopped it."""

    prep: Prepared
    model: GyroModel
    m: Measurement
    error: Exception | None = None
    rate: float = math.nan          # [rad/s] of the + run's window (NaN: none)
    w_plus: float = math.nan        # [rad/s] mean rate output of the + run


def _step(runs: list[_Run], profile: RateProfile, protocol: Protocol
          ) -> list[tuple[_Run, ChunkStates, int]]:
    """States of ``runs`` under ``profile``: one call for all; when that raises, one call per
    run, and a run whose own call raises gets the error.  Returns (run, states, index)."""
    def call(rs: list[_Run]) -> ChunkStates:
        return step_chunk([r.prep.params for r in rs], [r.model for r in rs], profile,
                          protocol.duration, protocol.output_rate)
    try:
        states = call(runs)
        return [(r, states, i) for i, r in enumerate(runs)]
    except Exception:                   # noqa: BLE001 -- find the run that raised
        out = []
        for r in runs:
            try:
                out.append((r, call([r]), 0))
            except Exception as exc:    # noqa: BLE001
                r.error = exc
        return out


def _window_rate(run: _Run, cs: ChunkStates, i: int, clock: np.ndarray, profile: RateProfile,
                 protocol: Protocol) -> tuple[float, float]:
    """(mean rate output [rad/s], window rate R [rad/s]) of one stepped run, with the status
    and summary of ``simulate`` (:func:`mrig_sim.sweep.metrics._output_rate`)."""
    rows, contact = int(cs.rows[i]), cs.status[i] == "contact"
    theta, major = modal_angles(cs.states[i], rows, clock, run.prep.params, run.model, contact)
    t = cs.time[:rows]
    if contact:                          # the messages of mrig_sim.sensor.run._finish
        run.m.worsen("contact", f"contact at t = {t[-1]:.6g} s: the rim reached the "
                                f"electrodes (rim amplitude r >= 1); lower "
                                f"excitation.ac_voltage / dc_voltage")
    elif major[-1] < DECAYED_AMPLITUDE:
        run.m.worsen("decayed", f"the oscillation decayed (r = {major[-1]:.2e} < "
                                f"{DECAYED_AMPLITUDE:g} of the gap): the pump is below "
                                f"threshold (growth rate {run.model.rest_growth_rate:.1f} 1/s)")
    window = _last_constant_window(profile, protocol.duration, float(t[-1]))
    if window is not None:
        lo, hi, rate = window
        sel = (t >= lo - 1e-12) & (t <= hi + 1e-12)
        if np.count_nonzero(sel) >= 3:
            measured, _ = whole_turn_mean_rate(t[sel], theta[sel])
            return measured / run.model.readout_eta, float(rate)
    run.m.worsen("error", f"rate profile {profile.spec!r} has no constant-rate segment to "
                          f"measure drift and scale factor on")
    return math.nan, math.nan


def _rates(runs: list[_Run], profile: RateProfile, protocol: Protocol) -> list[float]:
    """The mean rate output of every run under ``profile`` (NaN for a run that raised)."""
    clock = sample_clock(profile, protocol.duration, protocol.output_rate)
    out = {}
    for r, cs, i in _step(runs, profile, protocol):
        try:
            out[id(r)] = _window_rate(r, cs, i, clock, profile, protocol)
        except Exception as exc:        # noqa: BLE001 -- one bad run must not stop a sweep
            r.error = exc
    return [out.get(id(r), (math.nan, math.nan)) for r in runs]


def _drift_and_scale_factor(runs: list[_Run], protocol: Protocol) -> None:
    """Drift [deg/h] and scale-factor error [ppm] of every run, rate-table style (+ and
    mirrored profile), as :func:`mrig_sim.sweep.metrics._drift_and_scale_factor`."""
    profile = parse_profile(protocol.rate_profile, protocol.duration)
    for r, (w, rate) in zip(runs, _rates(runs, profile, protocol), strict=True):
        r.w_plus, r.rate = w, rate
        r.m.values["drift_deg_h"] = r.m.values["scale_factor_error_ppm"] = math.nan
        if math.isfinite(rate) and rate == 0.0:
            r.m.values["drift_deg_h"] = w * DEG_PER_H_PER_RAD_S
    turn = [r for r in runs if r.error is None and math.isfinite(r.rate) and r.rate != 0.0]
    if not turn:
        return
    for r, (w_minus, _) in zip(turn, _rates(turn, mirrored(profile), protocol), strict=True):
        bias = 0.5 * (r.w_plus + w_minus)
        scale = (r.w_plus - w_minus) / (2.0 * r.rate)
        r.m.values["drift_deg_h"] = bias * DEG_PER_H_PER_RAD_S
        r.m.values["scale_factor_error_ppm"] = (scale - 1.0) * 1e6


def run_chunk_ensemble(spec: SweepSpec, start: int, stop: int) -> pa.Table:
    """The rows of runs start..stop-1 (see the module docstring)."""
    rows: dict[int, dict[str, object]] = {}
    runs: list[_Run] = []
    for i in range(start, stop):
        prep = prepare(spec, i)
        if prep.params is None:
            rows[i] = finish(spec, prep, None)
            continue
        try:
            model = GyroModel.from_parameters(prep.params, basis=prep.basis)
            m = Measurement({})
            analytic_metrics(prep.params, model, spec.metrics, m)
        except Exception as exc:        # noqa: BLE001 -- one bad run must not stop a sweep
            rows[i] = finish(spec, prep, None, exc)
            continue
        runs.append(_Run(prep, model, m))
    if runs and ("drift_deg_h" in spec.metrics or "scale_factor_error_ppm" in spec.metrics):
        _drift_and_scale_factor(runs, spec.protocol)
    if "arw_deg_rt_h" in spec.metrics:
        for r in runs:
            if r.error is None:
                try:
                    r.m.values["arw_deg_rt_h"] = static_arw(r.prep.params, r.model,
                                                            spec.protocol, r.m)
                except Exception as exc:  # noqa: BLE001
                    r.error = exc
    for r in runs:
        rows[r.prep.run] = finish(spec, r.prep, None if r.error else r.m, r.error)
    return pa.Table.from_pylist([rows[i] for i in range(start, stop)],
                                schema=table_schema(spec))
