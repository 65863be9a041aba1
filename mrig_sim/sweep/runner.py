"""The chunk runner: runs ``[start, stop)`` of a sweep and returns their rows as an Arrow table.

The engine calls a :data:`ChunkRunner` ``runner(spec, start, stop) -> pyarrow.Table`` and
nothing else touches the physics.  Each run is *prepared* (:func:`prepare`: sampled with
:func:`~mrig_sim.sweep.sampling.sample_run`, its ParameterSet and cached Ritz basis, and with
``protocol.balance`` the trims of :func:`~mrig_sim.sweep.balancing.balance_run`), then
*measured*, then *finished* into its row (:func:`finish`).  :func:`run_chunk` (the default)
measures a chunk's runs together, stepping them in one compiled call per rate profile
(:mod:`mrig_sim.sweep.chunk`); :func:`run_chunk_per_run` is the reference path, each run
through ``simulate`` (:mod:`mrig_sim.sweep.metrics`).  Both give the same table bit for bit
(``test/test_sweep_ensemble.py``).
"""

from __future__ import annotations

import math
import traceback
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa

from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.params import schema as param_schema
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.resonator.reduction import ReducedBasis, reduce_structure

from .balancing import BALANCE_COLUMNS, balance_run
from .metrics import STATUS_RANK, Measurement, measure
from .sampling import sample_run, trim_error
from .spec import NUMERIC_METRICS, SweepSpec

#: ``runner(spec, start, stop)`` -> the rows of runs start..stop-1 (see the module docstring)
ChunkRunner = Callable[[SweepSpec, int, int], pa.Table]
#: Ritz reductions kept per worker process (a geometry change costs 40-60 ms)
BASIS_CACHE_SIZE = 8
_BASES: OrderedDict[tuple, ReducedBasis] = OrderedDict()

_ARROW_TYPES = {"float": pa.float64(), "int": pa.int64(), "str": pa.string(),
                "bool": pa.bool_()}


def table_schema(spec: SweepSpec) -> pa.Schema:
    """Columns of results.parquet: run, seed, sampled parameters, metrics, status, pass."""
    specs = param_schema.SPECS_BY_NAME
    fields = [pa.field("run", pa.int64()), pa.field("seed", pa.int64())]
    fields += [pa.field(n, _ARROW_TYPES[specs[n].kind]) for n in spec.varied_names]
    fields += [pa.field(m, pa.float64()) for m in spec.metrics if m in NUMERIC_METRICS]
    if spec.protocol.balance:
        fields += [pa.field(c, pa.float64()) for c in BALANCE_COLUMNS]
    fields += [pa.field("status", pa.string()), pa.field("message", pa.string()),
               pa.field("pass", pa.bool_())]
    return pa.schema(fields)


def _basis_for(params: ParameterSet) -> ReducedBasis:
    config = ResonatorConfig.from_parameters(params)
    key = (config.geometry, config.material, config.mode_number)
    basis = _BASES.get(key)
    if basis is None:
        basis = reduce_structure(config.geometry, config.material, config.mode_number)
        _BASES[key] = basis
        while len(_BASES) > BASIS_CACHE_SIZE:
            _BASES.popitem(last=False)
    else:
        _BASES.move_to_end(key)
    return basis


def passes(spec: SweepSpec, status: str, values: dict[str, float]) -> bool:
    """True when the run is ``ok`` and every limited metric is inside its [low, high]."""
    if status != "ok":
        return False
    for name, lo, hi in spec.limits:
        v = values.get(name, math.nan)
        if not math.isfinite(v):
            return False
        if (not math.isnan(lo) and v < lo) or (not math.isnan(hi) and v > hi):
            return False
    return True


def _error_message(exc: Exception) -> str:
    frame = traceback.extract_tb(exc.__traceback__)[-1]
    return (f"{type(exc).__name__}: {exc} (at {Path(frame.filename).name}:"
            f"{frame.lineno})").replace("\n", " ")


@dataclass
class Prepared:
    """A run before its measurement: the row so far, its parameters (None: invalid) and
    Ritz basis (balanced when ``protocol.balance``), the balance columns, status, message."""

    run: int
    row: dict[str, object]
    params: ParameterSet | None
    basis: ReducedBasis | None = None
    extra: dict[str, float] = field(default_factory=dict)
    status: str = "ok"
    message: str = ""


def prepare(spec: SweepSpec, run: int) -> Prepared:
    """Sample run ``run``, build its parameters and basis, balance it when asked."""
    sampled, noise_seed = sample_run(spec.seed, run, spec.vary)
    row: dict[str, object] = {"run": run, "seed": noise_seed, **sampled}
    extra = dict.fromkeys(BALANCE_COLUMNS, math.nan) if spec.protocol.balance else {}
    try:
        params = ParameterSet({**spec.base, **sampled, **spec.protocol.parameter_overrides(),
                               "seed": noise_seed})
    except ParameterError as exc:
        return Prepared(run, row, None, extra=extra, status="invalid", message=str(exc))
    prep = Prepared(run, row, params, extra=extra)
    try:
        prep.basis = _basis_for(params)
        if spec.protocol.balance:
            outcome = balance_run(params, prep.basis, trim_error(spec.seed, run,
                                                                 spec.protocol.trim_error_v))
            prep.params, prep.status, prep.message = (outcome.params, outcome.status,
                                                      outcome.message)
            extra.update(outcome.columns)
    except Exception as exc:         # noqa: BLE001 -- one bad run must not stop a sweep
        prep.params, prep.status, prep.message = None, "error", _error_message(exc)
    return prep


def finish(spec: SweepSpec, prep: Prepared, m: Measurement | None,
           error: Exception | None = None) -> dict[str, object]:
    """The row of a prepared run after its measurement ``m`` (None: not measured) or the
    exception that stopped it (then status ``error`` and every metric NaN)."""
    numeric = [k for k in spec.metrics if k in NUMERIC_METRICS]
    values = dict.fromkeys(numeric, math.nan)
    status, message = prep.status, prep.message
    if error is not None:
        status, message = "error", _error_message(error)
    elif m is not None:
        if STATUS_RANK.get(m.status, 4) > STATUS_RANK.get(status, 4):
            status, message = m.status, m.message
        values.update({k: v for k, v in m.values.items() if k in values})
    for k, v in values.items():
        if not math.isfinite(v):
            values[k] = math.nan            # never inf in the results
    row = dict(prep.row)
    row.update(values)
    row.update({k: (float(v) if math.isfinite(v) else math.nan)
                for k, v in prep.extra.items()})
    row.update(status=status, message=message, **{"pass": passes(spec, status, values)})
    return row


def run_one(spec: SweepSpec, run: int) -> dict[str, object]:
    """The row of run ``run`` on the per-run path (each run through ``simulate``): sampled
    values, metrics, balance columns, status, message, pass.

    With ``protocol.balance`` the disk is balanced first (:mod:`mrig_sim.sweep.balancing`)
    and measured with the applied trims; a failed balance is the run's status.
    """
    prep = prepare(spec, run)
    if prep.params is None:
        return finish(spec, prep, None)
    try:
        m = measure(prep.params, spec.protocol, spec.metrics, prep.basis)
    except Exception as exc:         # noqa: BLE001 -- one bad run must not stop a sweep
        return finish(spec, prep, None, exc)
    return finish(spec, prep, m)


def run_chunk_per_run(spec: SweepSpec, start: int, stop: int) -> pa.Table:
    """The reference :data:`ChunkRunner`: runs start..stop-1 one after the other through
    ``simulate`` (:func:`run_one`); :func:`run_chunk` gives the same table faster."""
    rows = [run_one(spec, i) for i in range(start, stop)]
    return pa.Table.from_pylist(rows, schema=table_schema(spec))


def run_chunk(spec: SweepSpec, start: int, stop: int) -> pa.Table:
    """The default :data:`ChunkRunner`: the chunk's runs stepped together in one compiled
    call per rate profile (:mod:`mrig_sim.sweep.chunk`); the table of
    :func:`run_chunk_per_run`, bit for bit."""
    from .chunk import run_chunk_ensemble  # noqa: PLC0415 - chunk imports this module

    return run_chunk_ensemble(spec, start, stop)
