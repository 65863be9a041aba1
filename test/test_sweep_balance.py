"""mrig-sim sweep with protocol.balance / trim_error_v / control_mode, without a cluster (the
Dask runs of a balanced SPEC are in test_sweep_dask.py)."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest
import yaml

from mrig_sim.cli.main import main
from mrig_sim.params import ParameterSet
from mrig_sim.params import schema as param_schema
from mrig_sim.resonator.parameters import ResonatorConfig
from mrig_sim.resonator.reduction import reduce_structure
from mrig_sim.dynamics.balance import balance
from mrig_sim.sweep.balancing import BALANCE_COLUMNS, TRIM_COLUMNS
from mrig_sim.sweep.runner import run_chunk, run_one
from mrig_sim.sweep.sampling import trim_error
from mrig_sim.sweep.spec import CONTROL_PARAMETER, parse_spec

#: every noise source off: the deterministic physics only
QUIET = {"noise.thermomechanical": False, "noise.readout": False}
#: as-fabricated-like disks (1e-5 .. 1e-4 density and gap harmonics): trims of 0.1 .. 2 V
AS_FABRICATED = {
    "runs": 4, "seed": 11, "parameters": QUIET,
    "vary": {"defects.density_amplitude": {"dist": "lognormal", "mean": -10.4, "sigma": 0.5},
             "defects.density_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307},
             "defects.gap_amplitude": {"dist": "lognormal", "mean": -10.4, "sigma": 0.5},
             "defects.gap_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307}},
    "protocol": {"balance": True},
    "metrics": ["split_hz", "lock_in_rate_rad_s", "status"],
}


def _tree(**protocol) -> dict:
    tree = {k: (dict(v) if isinstance(v, dict) else v) for k, v in AS_FABRICATED.items()}
    tree["protocol"] = {**tree["protocol"], **protocol}
    return tree


def _one_disk(params: dict, **protocol) -> dict:
    spec = parse_spec({"runs": 1, "parameters": {**QUIET, **params},
                       "protocol": {"duration": 2.0, **protocol},
                       "metrics": ["split_hz", "lock_in_rate_rad_s", "scale_factor_error_ppm",
                                   "status"]})
    return run_one(spec, 0)


def test_balance_on_unlocks_a_small_defect_and_off_leaves_it_locked():
    """delta_rho = 1e-6 (F = 8.68 rad/s, docs/model.md 7.2): without trims the pattern is
    locked at 1 rad/s (lock-in 16 rad/s, measured rate ~0: SF error ~ -1e6 ppm).  Balanced,
    F's first harmonic is nulled and the lock-in left is the 4/6 theta residue of the trims'
    rim harmonics, 0.017 rad/s (docs/model.md 7.3) / |eta| = 0.03 rad/s; the simulated disk
    then precesses at eta Omega within a few % over a 2 s window (F/(eta Omega) = 0.03 at
    most, angle-dependent in a window shorter than a half-turn)."""
    disk = {"defects.density_amplitude": 1e-6, "defects.density_angle": 0.4}
    off = _one_disk(disk, balance=False)
    on = _one_disk(disk, balance=True)
    assert off["status"] == on["status"] == "ok"
    assert off["lock_in_rate_rad_s"] == pytest.approx(8.6816 / 0.54, rel=5e-3)
    assert off["scale_factor_error_ppm"] < -0.99e6                  # locked
    assert not set(BALANCE_COLUMNS) & set(off)
    assert on["drift_amplitude_before_rad_s"] == pytest.approx(8.6816, rel=1e-3)
    # Newton's floor: 1e-12 relative or the round-off of F (1e-10 rad/s at most, 7.3 table)
    assert on["drift_amplitude_after_rad_s"] < 1e-9
    assert 0.0 < on["lock_in_rate_rad_s"] < 0.1
    assert abs(on["scale_factor_error_ppm"]) < 5e4                  # precesses
    # trims are the antisymmetric pairs; the small-amplitude split is not nulled (7.3)
    t = [on[c] for c in TRIM_COLUMNS]
    assert t[0] == -t[2] and t[1] == -t[3] and math.hypot(t[0], t[1]) > 1e-3
    assert 0.0 < on["split_after_hz"] < on["split_hz"]


def test_sweep_trims_are_the_balance_commands_answer():
    """The sweep's drift-only Newton gives the trims of dynamics.balance.balance (mrig-sim
    balance) for the sampled disk: both stop at |F| <= 1e-12 |F before| on the same residual,
    so the trims agree to the Jacobian's conditioning x that, far below 1 uV."""
    spec = parse_spec(_tree())
    row = run_one(spec, 1)
    params = ParameterSet({k: row[k] for k in spec.varied_names} | QUIET)
    config = ResonatorConfig.from_parameters(params)
    ref = balance(reduce_structure(config.geometry, config.material, config.mode_number), config)
    assert [row[c] for c in TRIM_COLUMNS] == pytest.approx(list(ref.trim_voltages), abs=1e-7)
    assert row["drift_amplitude_before_rad_s"] == pytest.approx(
        ref.drift_amplitude_before_rad_s, rel=1e-9)
    assert row["split_after_hz"] == pytest.approx(abs(ref.split_after_hz), rel=1e-6)


def test_trim_error_is_reproducible_bounded_and_chunking_independent():
    exact = run_chunk(parse_spec(_tree()), 0, 4)
    spec = parse_spec(_tree(trim_error_v=0.01))
    whole = run_chunk(spec, 0, 4)
    assert pa.concat_tables([run_chunk(spec, 0, 1), run_chunk(spec, 1, 4)]).equals(whole)
    assert run_chunk(spec, 2, 3).equals(whole.slice(2, 1))
    err = np.array([[whole.column(c)[i].as_py() - exact.column(c)[i].as_py()
                     for c in TRIM_COLUMNS] for i in range(4)])
    assert np.all(np.abs(err) <= 0.01) and np.all(err != 0.0)
    assert len(np.unique(err)) == err.size                  # independent per group and run
    # the sampled disks are the same with and without the error (the third stream)
    for name in spec.varied_names + ("seed",):
        assert whole.column(name).equals(exact.column(name))
    # 10 mV moves F by |dF/du| x 10 mV: 0.1-10 rad/s for these disks, never back to ~1e-10
    after = np.array(whole.column("drift_amplitude_after_rad_s").to_pylist())
    assert np.all(after > 1e-3) and np.all(np.isfinite(after))
    assert np.all(np.array(exact.column("drift_amplitude_after_rad_s").to_pylist()) < 1e-8)


def test_trim_error_distribution():
    """U[-X, X] per group: mean 0 and variance X^2 / 3 (5 sigma of 4000 draws), zero for X = 0."""
    x = 0.01
    draws = np.array([trim_error(7, i, x) for i in range(1000)]).ravel()
    assert np.all(np.abs(draws) <= x)
    assert abs(draws.mean()) < 5 * x / math.sqrt(3 * draws.size)
    # var of the sample variance of U: (X^4 / 5 - X^4 / 9) / n
    assert abs(draws.var() - x * x / 3) < 5 * x * x * math.sqrt((1 / 5 - 1 / 9) / draws.size)
    assert trim_error(7, 3, 0.0) == (0.0, 0.0, 0.0, 0.0)
    assert trim_error(7, 3, x) == trim_error(7, 3, x) != trim_error(8, 3, x)


@pytest.mark.parametrize("params, needle", [
    ({"excitation.ac_voltage": 0.5, "defects.density_amplitude": 1e-6},
     "no stable pumped standing wave"),
    ({"defects.density_amplitude": 1e-3}, "Newton stopped at"),
])
def test_failed_balance_is_a_status(params, needle):
    """Below the pump threshold there is no F to null; at delta_rho = 1e-3 the drift-null
    trims would put a group below 0 V (Newton stops at the edge).  Either is a status, never
    an exception; the run is measured untrimmed, so the split (and the lock-in where a pumped
    state exists) stay finite, and it does not pass."""
    row = _one_disk(params, balance=True)
    assert row["status"] == "balance_failed" and needle in row["message"]
    assert row["pass"] is False
    assert math.isfinite(row["split_hz"])
    if "excitation.ac_voltage" not in params:
        assert math.isfinite(row["lock_in_rate_rad_s"])
        assert math.isfinite(row["drift_amplitude_before_rad_s"])


def _cli_error(tmp_path, capsys, tree) -> str:
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(tree))
    code = main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "out").exists()
    return err[0]


def test_control_mode_maps_onto_the_schema_parameter(tmp_path, capsys):
    """protocol.control_mode sets the schema's control.mode on every run (looked up at parse
    and run time), and a SPEC may not set control.mode directly."""
    assert CONTROL_PARAMETER in param_schema.SPECS_BY_NAME
    assert parse_spec(_tree(control_mode="open_loop")).protocol.parameter_overrides() == {
        CONTROL_PARAMETER: "open_loop"}
    spec = parse_spec(_tree(balance=False, control_mode="whole_angle"))
    assert spec.protocol.parameter_overrides() == {CONTROL_PARAMETER: "whole_angle"}
    assert run_one(spec, 0)["status"] == "ok"
    tree = _tree(control_mode="whole_angle")
    tree["parameters"] = {**QUIET, CONTROL_PARAMETER: "open_loop"}
    assert "parameters.control.mode: set by protocol.control_mode" in _cli_error(
        tmp_path, capsys, tree)


@pytest.mark.parametrize("defect, f_rad_s", [
    # Lynch's closed form omega delta / (4 Q) = 1.0432 rad/s at the defaults (model.md 7.2)
    ({"defects.damping_mismatch": 1e-2}, 1.0432),
    # the gap acts through the electrostatic split: F = 2.603 rad/s for g = 4e-4 (model.md 7.2)
    ({"defects.gap_amplitude": 4e-4, "defects.gap_angle": 0.3}, 2.603),
])
def test_lock_in_counts_every_defect_kind(defect, f_rad_s):
    """lock_in_rate_rad_s reduces against the symmetric disk of mrig-sim balance, so a gap
    or damping defect is not part of the reference (the earlier metric gave 0 for both).
    One defect kind has a pure 2 theta F (residual harmonics <= 1e-13 F, ~g F for the gap),
    so max|F| / |eta| is F / |eta| to 4 digits."""
    from mrig_sim.dynamics.model import GyroModel

    row = _one_disk(defect, balance=False)
    eta = abs(GyroModel.from_parameters(ParameterSet(QUIET)).coefficients.eta)
    assert row["lock_in_rate_rad_s"] == pytest.approx(f_rad_s / eta, rel=2e-4)


def test_lock_in_of_a_disk_with_large_trims_is_finite():
    """Run 23 of the README's balanced study (delta_rho = 7.5e-5, trims up to 1.97 V): the
    phase root search misses the trimmed ideal disk's pumped cycle; refined from the untrimmed
    one it is found, and the lock-in is finite (it was NaN, i.e. a spurious failure).  The
    first-order residue of the trims' 4/6 theta harmonics: a few rad/s (docs/model.md 7.3:
    2.6 rad/s at delta_rho = 1e-4)."""
    from dataclasses import replace
    from pathlib import Path

    from mrig_sim.sweep.spec import load_spec

    spec = load_spec(Path(__file__).parent.parent / "docs" / "sweep" / "fab_balanced.yaml")
    row = run_one(replace(spec, metrics=("lock_in_rate_rad_s", "status")), 23)
    assert row["status"] == "ok" and max(abs(row[c]) for c in TRIM_COLUMNS) > 1.5
    assert 0.5 < row["lock_in_rate_rad_s"] < 50.0
