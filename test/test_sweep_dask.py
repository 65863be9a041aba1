"""mrig-sim sweep on a real Dask LocalCluster (127.0.0.1, inside the loopback-only namespace):
results independent of workers and chunking, --resume, and a worker killed mid-sweep."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

if os.environ.get("MRIG_SIM_NETNS") != "1":
    pytest.fail("Dask cluster tests must run inside tools/run_tests.sh (loopback-only network "
                "namespace, MRIG_SIM_NETNS=1)", pytrace=False)

from distributed import Client, LocalCluster  # noqa: E402

from mrig_sim.cli.main import main  # noqa: E402
from mrig_sim.sweep.engine import chunk_path, run_sweep  # noqa: E402
from mrig_sim.sweep.runner import run_chunk  # noqa: E402
from mrig_sim.sweep.spec import parse_spec  # noqa: E402

#: small on purpose (2 shared cores): ~30 ms per run
TREE = {
    "runs": 7, "seed": 5,
    "parameters": {"noise.angle_random_walk": 1e-4},
    "vary": {"defects.density_amplitude": {"dist": "lognormal", "mean": -21.0, "sigma": 1.0},
             "defects.density_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307},
             "resonator.quality_factor": {"dist": "normal", "mean": 68230, "std": 3000}},
    "protocol": {"rate_profile": "constant:1", "duration": 0.1, "static_duration": 0.2,
                 "output_rate": 200},
    "limits": {"lock_in_rate_rad_s": [0.0, 0.01]},
}


def _spec_file(tmp_path: Path, tree: dict, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(tree))
    return path


@pytest.fixture(scope="module")
def reference():
    """The rows computed in this process without Dask (the runs are deterministic)."""
    spec = parse_spec(TREE)
    return run_chunk(spec, 0, spec.runs)


def test_results_do_not_depend_on_workers_or_chunk_size(tmp_path, capsys, reference):
    spec_path = _spec_file(tmp_path, TREE)
    outs = []
    for workers, chunk in ((1, 3), (2, 3), (2, 5)):
        out = tmp_path / f"w{workers}_k{chunk}"
        code = main(["sweep", str(spec_path), "--out", str(out), "--workers", str(workers),
                     "--chunk-size", str(chunk), "--quiet"])
        text = capsys.readouterr().out
        assert code == 0
        assert f"on {workers} workers" in text and "yield" in text
        outs.append(out)
    first = pq.read_table(outs[0] / "results.parquet")
    assert first.equals(reference)
    for out in outs[1:]:
        assert pq.read_table(out / "results.parquet").equals(first)
        assert (out / "results.parquet").read_bytes() == (outs[0] / "results.parquet").read_bytes()
    summary = json.loads((outs[0] / "summary.json").read_text())
    assert summary["runs"] == 7 and summary["passed"] == sum(first.column("pass").to_pylist())
    for name in ("histograms.png", "yield_vs_tolerance.png"):
        assert (outs[0] / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def cluster():
    """Two single-threaded worker processes under nannies (a killed worker is restarted)."""
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as lc, Client(lc) as client:
        yield lc, client


def test_resume_runs_only_missing_chunks(tmp_path, cluster, capsys, reference):
    lc, _ = cluster
    spec = parse_spec(TREE)
    out = tmp_path / "out"
    first = run_sweep(spec, out, scheduler=lc.scheduler_address, chunk_size=2, quiet=True)
    assert first.chunks_run == 4 and first.table.equals(reference)
    chunk_path(out, 1).unlink()
    (out / "results.parquet").unlink()
    again = run_sweep(spec, out, scheduler=lc.scheduler_address, chunk_size=2, resume=True,
                      quiet=True)
    assert (again.chunks_run, again.runs_run) == (1, 2)
    assert pq.read_table(out / "results.parquet").equals(reference)
    done = run_sweep(spec, out, scheduler=lc.scheduler_address, chunk_size=2, resume=True,
                     quiet=True)
    assert done.chunks_run == 0
    # a chunk file holding other runs (here: a copy of chunk 0, i.e. duplicate rows) and a
    # truncated one are not taken as done: both chunks run again, no row appears twice
    chunk_path(out, 2).write_bytes(chunk_path(out, 0).read_bytes())
    chunk_path(out, 3).write_bytes(chunk_path(out, 3).read_bytes()[:100])
    fixed = run_sweep(spec, out, scheduler=lc.scheduler_address, chunk_size=2, resume=True,
                      quiet=True)
    assert fixed.chunks_run == 2
    assert pq.read_table(out / "results.parquet").equals(reference)
    # without --resume, or with another SPEC or chunk size, the directory is refused (exit 2)
    spec_path = _spec_file(tmp_path, TREE)
    other = _spec_file(tmp_path, {**TREE, "seed": 6}, "other.yaml")
    for args, needle in (([str(spec_path)], "holds a sweep already"),
                         ([str(other), "--resume"], "the SPEC differs"),
                         ([str(spec_path), "--resume", "--chunk-size", "3"],
                          "the chunk size differs")):
        code = main(["sweep", *args, "--out", str(out), "--scheduler", lc.scheduler_address,
                     "--quiet"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and needle in err[0], err


def test_killed_worker_leaves_complete_results_without_duplicates(tmp_path, cluster):
    """SIGKILL a worker process while it runs a chunk: the scheduler re-runs that chunk on
    the other worker, and the result equals the in-process reference row for row."""
    lc, client = cluster
    tree = {**TREE, "runs": 14,
            "protocol": {**TREE["protocol"], "duration": 0.3, "static_duration": 0.3}}
    spec = parse_spec(tree)
    expected = run_chunk(spec, 0, spec.runs)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrig_sim.cli", "sweep", str(_spec_file(tmp_path, tree)),
         "--out", str(out), "--scheduler", lc.scheduler_address, "--chunk-size", "1",
         "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    try:
        deadline = time.monotonic() + 120
        while killed is None and time.monotonic() < deadline and proc.poll() is None:
            if (out / "chunks").exists() and any((out / "chunks").glob("chunk_*.parquet")):
                busy = {w: keys for w, keys in client.processing().items()
                        if any("mrig-sweep" in str(k) for k in keys)}
                if busy:
                    victim = sorted(busy)[0]
                    pid = client.run(os.getpid, workers=[victim])[victim]
                    os.kill(pid, signal.SIGKILL)
                    killed = (victim, pid, busy[victim])
            time.sleep(0.02)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "no worker was busy with a chunk to kill"
    assert proc.returncode == 0, stderr
    with pytest.raises(ProcessLookupError):
        os.kill(killed[1], 0)                    # really gone
    table = pq.read_table(out / "results.parquet")
    runs = table.column("run").to_pylist()
    assert runs == list(range(14))               # complete, in order, no duplicate row
    assert table.equals(expected)
    assert sorted(p.name for p in (out / "chunks").glob("*")) == [
        f"chunk_{k:06d}.parquet" for k in range(14)]   # no stray temporary files


#: balanced as-fabricated disks with a +-10 mV trim error: ~0.3 s per run (the balance)
BALANCED = {
    "runs": 5, "seed": 9,
    "vary": {"defects.density_amplitude": {"dist": "lognormal", "mean": -10.4, "sigma": 0.5},
             "defects.density_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307},
             "defects.gap_amplitude": {"dist": "lognormal", "mean": -10.4, "sigma": 0.5},
             "defects.gap_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307}},
    "protocol": {"balance": True, "trim_error_v": 0.01},
    "metrics": ["split_hz", "lock_in_rate_rad_s", "status"],
    "limits": {"lock_in_rate_rad_s": [0.0, 0.01]},
}


def test_balanced_sweep_with_trim_error_does_not_depend_on_workers_or_chunks(tmp_path, capsys,
                                                                            cluster):
    """The trims (and their random error, drawn from each run's own SeedSequence child) are
    per run: the Parquet file is byte-identical for 1 and 2 workers and chunk sizes 2 and 3,
    and equal to the rows computed in this process."""
    lc, _ = cluster
    spec = parse_spec(BALANCED)
    expected = run_chunk(spec, 0, spec.runs)
    spec_path = _spec_file(tmp_path, BALANCED)
    outs = []
    for workers, chunk in ((1, 2), (2, 3)):
        out = tmp_path / f"w{workers}_k{chunk}"
        assert main(["sweep", str(spec_path), "--out", str(out), "--workers", str(workers),
                     "--chunk-size", str(chunk), "--quiet"]) == 0
        outs.append(out)
    out = tmp_path / "external_k1"              # the module's 2-worker cluster, chunks of 1
    run_sweep(spec, out, scheduler=lc.scheduler_address, chunk_size=1, quiet=True)
    outs.append(out)
    capsys.readouterr()
    first = pq.read_table(outs[0] / "results.parquet")
    assert first.equals(expected)
    assert set(first.column_names) >= {"trim_voltage_0", "trim_voltage_3", "split_after_hz",
                                       "drift_amplitude_after_rad_s"}
    assert first.column("status").to_pylist() == ["ok"] * spec.runs
    for out in outs[1:]:
        assert (out / "results.parquet").read_bytes() == (outs[0] / "results.parquet").read_bytes()
