"""The sweep's chunk runner (one compiled call per chunk) against the per-run path.

Bit-identity, not a tolerance: the chunk kernel draws the same numpy normals in the same order
as ``simulate`` (so the states are equal), the readout replay draws the pick-off noise as
GyroCore does, and every metric is then computed by the same functions on the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest

from mrig_sim.dynamics.balance import adler_vector, pair_trims
from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterSet
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.sensor.profiles import parse_profile
from mrig_sim.sensor.run import simulate
from mrig_sim.sweep import balancing
from mrig_sim.sweep.ensemble import modal_angles, sample_clock, step_chunk
from mrig_sim.sweep.runner import _basis_for, run_chunk, run_chunk_per_run
from mrig_sim.sweep.spec import parse_spec

#: as-fabricated disks (study II of the README: 1e-5..1e-4 density, stiffness, gap
#: harmonics), short runs
FAB = {
    "runs": 4, "seed": 2027,
    "parameters": {"excitation.dc_voltage": 10.0, "excitation.ac_voltage": 4.0,
                   "noise.angle_random_walk": 2.9e-6},
    "vary": {"defects.density_amplitude": {"dist": "lognormal", "mean": -10.36, "sigma": 0.59},
             "defects.density_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307},
             "defects.gap_amplitude": {"dist": "lognormal", "mean": -10.36, "sigma": 0.59},
             "defects.gap_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307},
             "resonator.quality_factor": {"dist": "normal", "mean": 68230, "std": 3000}},
    "protocol": {"rate_profile": "constant:1", "duration": 0.3, "output_rate": 200,
                 "static_duration": 0.3},
    "metrics": ["split_hz", "lock_in_rate_rad_s", "drift_deg_h", "scale_factor_error_ppm",
                "arw_deg_rt_h", "status"],
    "limits": {"lock_in_rate_rad_s": [0.0, 0.01]},
}


def _spec(**protocol):
    tree = {k: (dict(v) if isinstance(v, dict) else v) for k, v in FAB.items()}
    tree["protocol"] = {**FAB["protocol"], **protocol}
    return parse_spec(tree)


@pytest.mark.parametrize("mode", ["open_loop", "whole_angle"])
def test_chunk_states_and_modal_angle_are_simulates(mode):
    """Three disks in one call: one nominal, one as-fabricated, one pumped at ac 40 V (open
    loop: contact): states, sample count, status and the readout's modal angle of ``simulate``
    exactly, its major axis within 1 ulp."""
    profile = parse_profile("steps:0@0,1@0.1,-2@0.2", 0.3)
    psets = [ParameterSet({"seed": 11, "control.mode": mode}),
             ParameterSet({"seed": 12, "control.mode": mode, "defects.density_amplitude": 3e-5,
                           "defects.gap_amplitude": 5e-5, "defects.gap_angle": 0.4}),
             ParameterSet({"seed": 13, "control.mode": mode, "excitation.ac_voltage": 40.0})]
    models = [GyroModel.from_parameters(p, basis=_basis_for(p)) for p in psets]
    chunk = step_chunk(psets, models, profile, 0.3, 200.0)
    clock = sample_clock(profile, 0.3, 200.0)
    for i, (p, g) in enumerate(zip(psets, models, strict=True)):
        ref = simulate(p, profile, 0.3, output_rate=200.0, basis=g.basis)
        rows = int(chunk.rows[i])
        assert rows == len(ref.time) and chunk.status[i] == (
            "contact" if ref.status == "contact" else "ok")
        assert np.array_equal(chunk.states[i, :rows], ref.state)
        theta, major = modal_angles(chunk.states[i], rows, clock, p, g,
                                    chunk.status[i] == "contact")
        assert np.array_equal(theta, ref.modal_angle)
        # the major axis within 1 ulp: simulate's readout is compiled (libm hypot), this one
        # is orbital_elements (CPython's own math.hypot); they differ in the last bit at most
        np.testing.assert_array_max_ulp(major, ref.major, maxulp=1)
    if mode == "open_loop":      # not vacuous (under whole_angle the amplitude loop holds it)
        assert chunk.status[2] == "contact" and chunk.rows[2] < len(chunk.time)


@pytest.mark.parametrize("protocol", [
    {},                                                        # every metric, with ARW
    {"balance": True, "trim_error_v": 0.01},
    {"control_mode": "whole_angle", "balance": True},
    {"rate_profile": "constant:0"},                            # drift only, no mirrored run
])
def test_chunk_runner_rows_equal_the_per_run_path(protocol):
    spec = _spec(**protocol)
    fast = run_chunk(spec, 0, spec.runs)
    ref = run_chunk_per_run(spec, 0, spec.runs)
    assert fast.schema == ref.schema
    _assert_same(fast, ref)
    assert set(fast.column("status").to_pylist()) <= {"ok", "decayed", "balance_failed"}
    # split into other chunks: the same rows
    _assert_same(pa.concat_tables([run_chunk(spec, 0, 1), run_chunk(spec, 1, spec.runs)]), fast)


def _assert_same(a: pa.Table, b: pa.Table) -> None:
    """Equal value for value, bit for bit (NaN equal to NaN: Table.equals says NaN != NaN)."""
    assert a.column_names == b.column_names and a.num_rows == b.num_rows
    for name in a.column_names:
        for x, y in zip(a.column(name).to_pylist(), b.column(name).to_pylist(), strict=True):
            same = x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x)
                              and math.isnan(y))
            assert same, (name, x, y)


def test_tracked_adler_vector_is_adler_vectors():
    """The balancing Newton's F (ideal cycle refined from the untrimmed one, no root search)
    against dynamics/balance.py's adler_vector at trims up to 2 V: equal to 1e-12 of |F|
    (both are the same fixed point to round-off: the refinement is polished to it)."""
    p = ParameterSet({"defects.density_amplitude": 4e-5, "defects.gap_amplitude": 2e-5,
                      "defects.gap_angle": 1.1})
    basis = _basis_for(p)
    config = ResonatorConfig.from_parameters(p)
    before, pred = adler_vector(basis, balancing._coefficients(basis, config, (0.0,) * 4))
    assert math.isfinite(float(np.linalg.norm(before)))
    for u in ([0.1, -0.2], [0.5, 0.3], [2.0, -1.0]):
        coeffs = balancing._coefficients(basis, config, pair_trims(np.array(u)))
        ref = adler_vector(basis, coeffs, pred._steady)[0]
        got = balancing.tracked_adler_vector(basis, coeffs, pred._steady)
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.linalg.norm(before) + 1e-12, (u, got, ref)
