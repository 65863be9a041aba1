"""The compiled whole-run path (sensor/batch_readout.py) against the node's per-sample path.

Both call the same compiled readout (sensor/readout_kernel.sample_step); the whole-run path
computes GyroCore.advance's per-segment sums (clock, true angle, angle random walk) as numpy
cumulative sums and integrates the slow flow in one kernel call per block.  Everything is
required bit-identical (no tolerance): the same floats in the same order.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mrig_sim.params import ParameterSet
from mrig_sim.recording.batch import write_batch_bag
from mrig_sim.sensor import readout_kernel as rk
from mrig_sim.sensor.batch_readout import (
    BatchSamples,
    block_segments,
    output_stamps,
    profile_angles,
    profile_rates,
    supported,
)
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.run import BATCH_ENV, simulate

PROFILES = ("steps:0@0,0.5@0.3,-1@0.6", "sine:1,0.05,0.1", "ramp:0,2,0.7", "constant:0.3")
CASES = ({}, {"excitation.voltage_noise_density": 1e-6},
         # below threshold: decays -> the 'decayed' branch (noise output, re-referencing)
         {"noise.thermomechanical": False, "excitation.ac_voltage": 1.0},
         {"electrostatics.model": "quartic", "noise.readout": False})


def _params(extra):
    return ParameterSet({"noise.angle_random_walk": 2.9e-6, "seed": 3, **extra})


def _both(monkeypatch, fn):
    """(per-sample path with rosbags' per-message writes, compiled whole-run path)."""
    from mrig_sim.recording import writer

    monkeypatch.setenv(BATCH_ENV, "per-sample")
    monkeypatch.setattr(writer, "BULK", False)
    ref = fn()
    monkeypatch.delenv(BATCH_ENV)
    monkeypatch.setattr(writer, "BULK", True)
    return ref, fn()


@pytest.mark.parametrize("spec", PROFILES)
@pytest.mark.parametrize("extra", CASES)
def test_simulate_blocks_equal_the_per_sample_path(monkeypatch, spec, extra):
    prof = parse_profile(spec)
    ref, new = _both(monkeypatch, lambda: simulate(_params(extra), prof, 1.23, 1000.0))
    assert supported(new.model, _params(extra)) is None
    a, b = ref.csv_rows(), new.csv_rows()
    assert a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True)
    assert np.array_equal(ref.true_angle, new.true_angle)
    assert np.array_equal(ref.angle_variance, new.angle_variance)
    assert json.dumps(ref.summary, sort_keys=True) == json.dumps(new.summary, sort_keys=True)


def test_decayed_case_exercises_the_decayed_branch(monkeypatch):
    res = simulate(_params(CASES[2]), parse_profile("constant:0.3"), 1.0, 1000.0)
    assert res.status == "decayed" and not res.valid[-1]


def test_contact_stops_both_paths_at_the_same_sample(monkeypatch):
    extra = {"excitation.ac_voltage": 9.0, "noise.readout": False}
    ref, new = _both(monkeypatch, lambda: simulate(_params(extra), parse_profile(
        "constant:0.1"), 2.0, 1000.0))
    assert ref.status == new.status
    assert np.array_equal(ref.csv_rows(), new.csv_rows(), equal_nan=True)


def test_per_sample_core_equals_one_block_run():
    """GyroCore.advance / sample by hand (the node's tick) == BatchSamples, in blocks of 7."""
    params = _params({})
    prof = parse_profile("steps:0@0,1@0.0105,-0.5@0.02")
    run = BatchSamples(params, prof, 0.05, 1000.0)
    blocks = list(run.blocks(size=7))
    out = np.concatenate([b.outputs for b in blocks])
    core = GyroCore(run.params)
    from mrig_sim.node.inputs import ProfileRateInput

    src = ProfileRateInput(prof, origin=0.0)
    times = output_stamps(0.05, 1000.0) / 1e9
    for k, t in enumerate(times):
        if k:
            for t0, t1, r0, r1 in src.segments(float(times[k - 1]), float(t)):
                core.advance(t1 - t0, r0, r1)
        s = core.sample()
        row = out[k]
        assert (s.reading.estimated_angle, s.reading.estimated_rate, s.rate_variance,
                s.angle_variance, s.reading.major, s.ideal_rate) == (
            row[rk.O_ANGLE], row[rk.O_RATE], row[rk.O_RATE_VAR], row[rk.O_ANGLE_VAR],
            row[rk.O_MAJOR], row[rk.O_IDEAL])
        assert s.validity == rk.VALIDITY[int(row[rk.O_VALIDITY])]
        assert core.true_angle == np.concatenate([b.true_angle for b in blocks])[k]


def test_vectorised_profile_helpers_equal_the_scalar_calls():
    t = np.linspace(0.0, 3.0, 3001) + 1e-7
    for spec in PROFILES + ("file-like:", ):
        if spec.startswith("file"):
            continue
        p = parse_profile(spec)
        assert np.array_equal(profile_rates(p, t), [p.rate(float(v)) for v in t])
        assert np.array_equal(profile_angles(p, t), [p.angle(float(v)) for v in t])
    stamps = output_stamps(2.0, 300.0)
    assert stamps.tolist() == [int(round(k * 1e9 / 300.0)) for k in range(601)]
    p = parse_profile("steps:0@0,0.5@0.3001,-1@0.6002")      # knots between stamps
    dt, r0, r1, rows = block_segments(p, stamps / 1e9)
    from mrig_sim.node.inputs import ProfileRateInput

    src = ProfileRateInput(p, origin=0.0)
    segs = [s for k in range(1, 601) for s in src.segments(stamps[k - 1] / 1e9,
                                                             stamps[k] / 1e9)]
    assert dt.tolist() == [b - a for a, b, _, _ in segs]
    assert r0.tolist() == [s[2] for s in segs] and r1.tolist() == [s[3] for s in segs]
    assert np.count_nonzero(rows >= 0) == 600 and len(segs) > 600


def test_bias_and_whole_angle_fall_back_to_per_sample():
    p = _params({"noise.bias_instability": 1e-5})
    core = GyroCore(p)
    assert "bias" in supported(core.model, p)
    p = _params({"control.mode": "whole_angle"})
    assert "whole_angle" in supported(GyroCore(p).model, p)


def _mcap(path: Path) -> bytes:
    return next(path.glob("*.mcap")).read_bytes()


@pytest.mark.parametrize("extra", [{}, CASES[2], {"resonator_topics_rate": 300.0}])
def test_bag_blocks_equal_the_per_sample_bag_byte_for_byte(monkeypatch, tmp_path, extra):
    """The whole-run bag and the per-sample bag: the same .mcap bytes (same directory name)."""
    prof = parse_profile("steps:0@0,0.5@0.7,-1@1.4")
    params = _params(extra)

    def bag(sub):
        d = tmp_path / sub
        d.mkdir()
        return write_batch_bag(d / "bag", params, prof, 2.5, 1000.0)

    ref, new = _both(monkeypatch, lambda: bag("ref" if not (tmp_path / "ref").exists()
                                              else "new"))
    assert (ref.messages, ref.samples, ref.status) == (new.messages, new.samples, new.status)
    assert ref.final_estimated_angle == new.final_estimated_angle
    assert ref.final_true_angle == new.final_true_angle
    assert _mcap(tmp_path / "ref" / "bag") == _mcap(tmp_path / "new" / "bag")
    assert ((tmp_path / "ref" / "bag" / "metadata.yaml").read_text()
            == (tmp_path / "new" / "bag" / "metadata.yaml").read_text())
    assert math.isfinite(new.final_estimated_angle)


@pytest.mark.parametrize("pipeline", [True, False])
def test_worker_thread_pipeline_gives_the_same_numbers(monkeypatch, pipeline):
    """The next block's kernel in a worker thread or in the caller: the same run, in blocks
    small enough that several overlap."""
    import mrig_sim.sensor.batch_readout as br

    params = _params({"excitation.voltage_noise_density": 1e-6})
    prof = parse_profile("steps:0@0,1@0.0305,-0.5@0.07")
    monkeypatch.setattr(br, "PIPELINE", False)
    ref = np.concatenate([b.outputs for b in BatchSamples(params, prof, 0.2, 1000.0).blocks()])
    monkeypatch.setattr(br, "PIPELINE", pipeline)
    new = np.concatenate([b.outputs for b in BatchSamples(params, prof, 0.2, 1000.0).blocks(
        size=17)])
    assert np.array_equal(ref, new)


def test_stale_numba_cache_of_an_inlining_module_is_dropped(tmp_path):
    """A cached function that inlines a newer source is deleted at import (numba itself
    checks only the caller's own file)."""
    import os
    import time as _time

    pkg = tmp_path / "sensor"
    (pkg / "__pycache__").mkdir(parents=True)
    mod, dep = pkg / "mod.py", tmp_path / "dep.py"
    mod.write_text("x = 1\n")
    cache = pkg / "__pycache__"
    cached = [cache / "mod.f-1.py311.nbi", cache / "mod.f-1.py311.1.nbc"]
    for f in cached:
        f.write_bytes(b"")
    dep.write_text("y = 1\n")
    old = _time.time() - 100
    os.utime(dep, (old, old))
    assert rk.drop_stale_cache(str(mod), [str(dep)]) == 0          # dependency older: kept
    assert all(f.exists() for f in cached)
    os.utime(dep, None)                                              # edited now
    for f in cached:
        os.utime(f, (old + 50, old + 50))
    assert rk.drop_stale_cache(str(mod), [str(dep)]) == 2
    assert not any(f.exists() for f in cached)
