"""Dask orchestration of a sweep: one task per chunk of runs, chunk files, resume, assembly.

Output directory layout::

    DIR/sweep.json                  manifest: SPEC digest, runs, chunk size (checked on --resume)
    DIR/chunks/chunk_000012.parquet rows of chunk 12 = runs [12 K, 13 K), written atomically
    DIR/results.parquet             all rows in run order (after the completeness check)

A task is ``runner(spec, start, stop)`` on a worker; the rows come back to this process,
which writes the chunk file (temporary file + ``os.replace``, so a chunk file is complete
or absent).  Dask re-runs the task of a worker that dies (``distributed.scheduler.
allowed-failures``) and retries one that raises (``retries``); because a chunk file is keyed
by its chunk index and written once, a retried chunk can never add rows twice, and the final
assembly checks that the ``run`` column is exactly ``0 .. runs-1`` (no duplicate, none lost).
"""

from __future__ import annotations

import logging
import os
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from .errors import SweepError
from .runner import ChunkRunner, run_chunk, table_schema
from .spec import DEFAULT_CHUNK_SIZE, SweepSpec

MANIFEST = "sweep.json"
CHUNK_DIR = "chunks"
RESULTS = "results.parquet"
#: retries of a chunk whose task raised (a dead worker's chunk is re-run by the scheduler)
TASK_RETRIES = 3
MANIFEST_VERSION = 1


@dataclass
class SweepRun:
    """What one call of :func:`run_sweep` did (the bench reads the timings)."""

    workers: int
    chunk_size: int
    chunks_total: int
    chunks_run: int
    runs_run: int
    wall_s: float          # submit of the first chunk .. last chunk file written
    compute_s: float       # sum over chunks of the runner's own time on the workers
    table: pa.Table

    @property
    def overhead_fraction(self) -> float:
        """1 - compute / (workers x wall): the share of worker time not spent in runs."""
        if self.chunks_run == 0 or self.wall_s <= 0:
            return float("nan")
        return 1.0 - self.compute_s / (self.workers * self.wall_s)


def default_workers() -> int:
    """Cores this process may use (the LocalCluster default size)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not on Linux
        return os.cpu_count() or 1


def chunk_bounds(runs: int, chunk_size: int) -> list[tuple[int, int]]:
    """[start, stop) of every chunk."""
    return [(lo, min(lo + chunk_size, runs)) for lo in range(0, runs, chunk_size)]


def chunk_path(out: Path, index: int) -> Path:
    return out / CHUNK_DIR / f"chunk_{index:06d}.parquet"


def write_atomic(table: pa.Table, path: Path) -> None:
    """Write a Parquet file so that ``path`` is either absent or complete."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _read_chunk(path: Path, start: int, stop: int) -> pa.Table | None:
    """The chunk's table if the file holds exactly runs start..stop-1, else None."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowInvalid):
        return None
    runs = table.column("run").to_numpy() if "run" in table.column_names else None
    if runs is None or not np.array_equal(runs, np.arange(start, stop)):
        return None
    return table


def _manifest(spec: SweepSpec, chunk_size: int) -> dict:
    return {"version": MANIFEST_VERSION, "spec_digest": spec.digest(), "runs": spec.runs,
            "chunk_size": chunk_size, "spec": spec.canonical()}


def check_output(out: Path, spec: SweepSpec, chunk_size: int, resume: bool) -> None:
    """Refuse a DIR that holds another sweep (or any sweep, without --resume); writes nothing."""
    import json  # noqa: PLC0415

    manifest_path = out / MANIFEST
    want = _manifest(spec, chunk_size)
    if manifest_path.exists():
        if not resume:
            raise SweepError(f"--out {out}: holds a sweep already; add --resume to finish it or "
                             f"choose a new directory")
        try:
            have = json.loads(manifest_path.read_text())
        except (OSError, ValueError):
            raise SweepError(f"--out {out}: {MANIFEST} is unreadable; not a sweep directory")
        for key in ("spec_digest", "chunk_size", "version"):
            if have.get(key) != want[key]:
                what = "SPEC" if key == "spec_digest" else key.replace("_", " ")
                raise SweepError(f"--resume: the {what} differs from the sweep in {out} "
                                 f"({have.get(key)!r} there); use the same SPEC and "
                                 f"--chunk-size {have.get('chunk_size')}")
    elif out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise SweepError(f"--out {out}: exists and is not an (empty) sweep directory")


def init_output(out: Path, spec: SweepSpec, chunk_size: int) -> None:
    """Create DIR/chunks and write the manifest (atomically) if it is not there yet."""
    import json  # noqa: PLC0415

    (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    manifest_path = out / MANIFEST
    if not manifest_path.exists():
        tmp = manifest_path.with_name(f".{MANIFEST}.tmp")
        tmp.write_text(json.dumps(_manifest(spec, chunk_size), indent=2, sort_keys=True,
                                  allow_nan=True) + "\n")
        os.replace(tmp, manifest_path)


@contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[tuple[object, int]]:
    """A dask.distributed Client and its worker count: the given scheduler, or a LocalCluster
    of ``workers`` single-threaded processes on 127.0.0.1 without a dashboard."""
    from distributed import Client, LocalCluster  # noqa: PLC0415 (slow import)

    if scheduler is not None:
        if workers is not None:
            raise SweepError("--workers sizes the local cluster; with --scheduler the "
                             "cluster's own workers are used")
        if "://" not in scheduler:
            raise SweepError(f"--scheduler {scheduler!r}: expected an address such as "
                             f"tcp://127.0.0.1:8786")
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        try:
            n = len(client.scheduler_info().get("workers", {}))
            if n == 0:
                client.wait_for_workers(1, timeout=30)
                n = len(client.scheduler_info().get("workers", {}))
            yield client, n
        finally:
            client.close()
        return
    n = default_workers() if workers is None else workers
    if n < 1:
        raise SweepError(f"--workers: {n} is out of range; expected >= 1")
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None, silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        try:
            yield client, n
        finally:
            client.close()
    finally:
        cluster.close()


def _chunk_task(runner: ChunkRunner, spec: SweepSpec, start: int,
                stop: int) -> tuple[pa.Table, float]:
    """What a worker runs: the chunk's rows and the runner's own time [s]."""
    t0 = time.perf_counter()
    table = runner(spec, start, stop)
    return table, time.perf_counter() - t0


def assemble(out: Path, spec: SweepSpec, chunk_size: int) -> pa.Table:
    """Concatenate the chunk files; check that every run is there exactly once."""
    tables = []
    for k, (lo, hi) in enumerate(chunk_bounds(spec.runs, chunk_size)):
        table = _read_chunk(chunk_path(out, k), lo, hi)
        if table is None:
            raise SweepError(f"{chunk_path(out, k)}: missing or incomplete; run again with "
                             f"--resume")
        tables.append(table)
    table = pa.concat_tables(tables).cast(table_schema(spec))
    runs = table.column("run").to_numpy()
    if len(np.unique(runs)) != len(runs):
        raise SweepError(f"{out}: duplicate run rows in the chunk files")
    if not np.array_equal(runs, np.arange(spec.runs)):
        raise SweepError(f"{out}: the chunk files do not hold runs 0..{spec.runs - 1} in order")
    return table


def run_sweep(spec: SweepSpec, out: Path, scheduler: str | None = None,
              workers: int | None = None, chunk_size: int | None = None,
              resume: bool = False, quiet: bool = False,
              runner: ChunkRunner = run_chunk) -> SweepRun:
    """Run every unfinished chunk of ``spec`` on Dask and write DIR/results.parquet.

    Nothing is written before the cluster is up, so a bad --scheduler leaves DIR as it was.
    """
    k_size = DEFAULT_CHUNK_SIZE if chunk_size is None else chunk_size
    if k_size < 1:
        raise SweepError(f"--chunk-size: {k_size} is out of range; expected >= 1")
    out = Path(out)
    check_output(out, spec, k_size, resume)
    bounds = chunk_bounds(spec.runs, k_size)
    todo = [k for k, (lo, hi) in enumerate(bounds)
            if _read_chunk(chunk_path(out, k), lo, hi) is None]
    done_runs = spec.runs - sum(bounds[k][1] - bounds[k][0] for k in todo)
    wall = compute = 0.0
    n_workers = workers or 0
    if todo:
        from distributed import as_completed  # noqa: PLC0415

        with dask_client(scheduler, workers) as (client, n_workers):
            # after the cluster is up: a failed start writes nothing
            init_output(out, spec, k_size)
            token = uuid.uuid4().hex[:8]
            show = not quiet and sys.stderr.isatty()
            bar = tqdm(total=spec.runs, initial=done_runs, unit="run", desc="sweep",
                       disable=not show)
            t0 = time.perf_counter()
            futures = {}
            for k in todo:
                lo, hi = bounds[k]
                fut = client.submit(_chunk_task, runner, spec, lo, hi, pure=False,
                                    retries=TASK_RETRIES, key=f"mrig-sweep-{token}-chunk-{k}")
                futures[fut] = k
            try:
                for fut in as_completed(list(futures)):
                    k = futures[fut]
                    try:
                        table, seconds = fut.result()
                    except Exception as exc:
                        raise SweepError(f"chunk {k} (runs {bounds[k][0]}..{bounds[k][1] - 1}) "
                                         f"failed after retries: {type(exc).__name__}: {exc}; "
                                         f"finished chunks are kept, rerun with --resume") from None
                    write_atomic(table, chunk_path(out, k))
                    compute += seconds
                    fut.release()
                    bar.update(bounds[k][1] - bounds[k][0])
            finally:
                bar.close()
            wall = time.perf_counter() - t0
    table = assemble(out, spec, k_size)
    write_atomic(table, out / RESULTS)
    return SweepRun(workers=n_workers, chunk_size=k_size, chunks_total=len(bounds),
                    chunks_run=len(todo), runs_run=spec.runs - done_runs, wall_s=wall,
                    compute_s=compute, table=table)

