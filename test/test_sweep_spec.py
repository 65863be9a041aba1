"""mrig-sim sweep without a cluster: SPEC validation, SeedSequence sampling, the chunk runner,
the metrics and the summary."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from mrig_sim.cli.main import main
from mrig_sim.params import schema as param_schema
from mrig_sim.sweep import report
from mrig_sim.sweep.errors import SweepSpecError
from mrig_sim.sweep.metrics import DEG_RT_H_PER_RAD_RT_S, Measurement, measure, static_arw
from mrig_sim.sweep.runner import run_chunk, run_one
from mrig_sim.sweep.sampling import run_seed_sequence, sample_run
from mrig_sim.sweep.spec import CONTROL_PARAMETER, Protocol, parse_spec

SMALL = {
    "runs": 5, "seed": 3,
    "parameters": {"excitation.dc_voltage": 10.0, "noise.angle_random_walk": 1e-4},
    "vary": {"defects.density_amplitude": {"dist": "lognormal", "mean": -21.0, "sigma": 1.0},
             "defects.density_angle": {"dist": "uniform", "low": 0.0, "high": 6.283185307},
             "resonator.quality_factor": {"dist": "normal", "mean": 68230, "std": 3000}},
    "protocol": {"rate_profile": "constant:1", "duration": 0.2, "static_duration": 0.2,
                 "output_rate": 200},
    "limits": {"lock_in_rate_rad_s": [0.0, 0.01]},
}


#: every noise source off (the deterministic physics only)
QUIET = {"noise.thermomechanical": False, "noise.readout": False}


def _with(**changes):
    tree = {k: (dict(v) if isinstance(v, dict) else v) for k, v in SMALL.items()}
    for key, value in changes.items():
        section, _, sub = key.partition("__")
        if sub:
            tree[section][sub.replace("_DOT_", ".")] = value
        else:
            tree[section] = value
    return tree


def _cli(tmp_path, tree, capsys):
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(tree))
    out = tmp_path / "out"
    code = main(["sweep", str(spec), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    return code, err, out


@pytest.mark.parametrize("tree, needle", [
    (_with(vary__defects_DOT_no_such_thing={"dist": "normal", "mean": 0, "std": 1}),
     "vary.defects.no_such_thing: unknown parameter"),
    (_with(vary__resonator_DOT_quality_factor={"dist": "gaussian", "mean": 1, "std": 1}),
     "vary.resonator.quality_factor.dist: unknown distribution 'gaussian'"),
    (_with(vary__resonator_DOT_quality_factor={"dist": "normal", "mean": 1, "std": -1}),
     "vary.resonator.quality_factor.std: -1 is negative"),
    (_with(vary__resonator_DOT_quality_factor={"dist": "uniform", "low": 2, "high": 1}),
     "uniform needs low < high"),
    (_with(vary__resonator_DOT_mode_number={"dist": "normal", "mean": 3, "std": 1}),
     "resonator.mode_number is a int; use dist: choice"),
    (_with(vary__excitation_DOT_detuning_mode={"dist": "choice", "values": ["bogus"]}),
     "excitation.detuning_mode: 'bogus' is not allowed"),
    (_with(runs=-3), "runs: -3 is out of range"),
    (_with(runs=2.5), "runs: expected an integer"),
    (_with(parameters__geometry_DOT_gap=-1.0), "parameters.geometry.gap: -1.0 is out of range"),
    (_with(parameters__seed=4), "parameters.seed: set per run from the SPEC's seed"),
    (_with(protocol__balance="yes"), "protocol.balance: expected true or false"),
    (_with(protocol__balance=True, protocol__trim_error_v=-0.01),
     "protocol.trim_error_v: expected a number of volts in [0, 10]"),
    (_with(protocol__balance=True, protocol__trim_error_v=float("nan")),
     "protocol.trim_error_v: expected a number of volts in [0, 10]"),
    (_with(protocol__balance=True, protocol__trim_error_v=float("inf")),
     "protocol.trim_error_v: expected a number of volts in [0, 10]"),
    (_with(protocol__balance=True, protocol__trim_error_v="10mV"),
     "protocol.trim_error_v: expected a number of volts in [0, 10]"),
    (_with(protocol__trim_error_v=0.01), "protocol.trim_error_v: only meaningful with balance"),
    (_with(protocol__control_mode="closed"), "protocol.control_mode: 'closed' is not allowed"),
    (_with(protocol__rate_profile="wobble:1"), "protocol.rate_profile: rate profile 'wobble:1'"),
    (_with(metrics=["split_hz", "bogus"]), "metrics: unknown metric 'bogus'"),
    (_with(limits={"drift_deg_h": [-1, 1]}), "limits.drift_deg_h: the metric is not in"),
    (_with(limits={"status": [0, 1]}), "limits.status: not a numeric metric"),
    (_with(surprise=1), "SPEC: unknown key 'surprise'"),
])
def test_spec_errors_exit_2_with_one_line(tmp_path, capsys, tree, needle):
    if "limits.drift" in needle:
        tree["metrics"] = ["split_hz", "status"]
    code, err, out = _cli(tmp_path, tree, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mrig-sim: error: ") and needle in lines[0], lines[0]
    assert not out.exists()                      # nothing was created


def test_missing_and_broken_spec_files(tmp_path, capsys):
    code = main(["sweep", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "nope.yaml: not found" in err[0]
    bad = tmp_path / "bad.yaml"
    bad.write_text("runs: [1,\n")
    code = main(["sweep", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "not valid YAML" in err[0]


def test_sweep_has_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--scheduler" in text and "--resume" in text and "--chunk-size" in text


def test_every_schema_parameter_can_be_varied():
    """Names come from the schema at run time: every core parameter (also ones added to the
    schema later) is accepted with a distribution of its type; 'seed' is reserved."""
    for spec in param_schema.SPECS:
        if spec.name == "seed" or spec.kind not in ("float", "int", "str", "bool"):
            continue
        if spec.name == CONTROL_PARAMETER:      # reserved for protocol.control_mode
            with pytest.raises(SweepSpecError, match="protocol.control_mode"):
                parse_spec({"runs": 1, "vary": {spec.name: {"dist": "choice",
                                                            "values": [spec.default]}}})
            continue
        dist = ({"dist": "uniform", "low": 0.1, "high": 0.2} if spec.kind == "float"
                else {"dist": "choice", "values": [spec.default]})
        parsed = parse_spec({"runs": 1, "vary": {spec.name: dist}})
        assert parsed.varied_names == (spec.name,)
    with pytest.raises(SweepSpecError, match="seed: set per run"):
        parse_spec({"runs": 1, "vary": {"seed": {"dist": "choice", "values": [1]}}})


def test_run_seeds_are_seedsequence_spawns():
    """run i's stream is SeedSequence(seed).spawn(n)[i]: independent of chunking."""
    children = np.random.SeedSequence(11).spawn(4)
    for i, child in enumerate(children):
        mine = run_seed_sequence(11, i)
        assert mine.spawn_key == child.spawn_key
        assert np.array_equal(mine.generate_state(4), child.generate_state(4))
    spec = parse_spec(SMALL)
    a, sa = sample_run(spec.seed, 2, spec.vary)
    b, sb = sample_run(spec.seed, 2, spec.vary)
    c, sc = sample_run(spec.seed, 3, spec.vary)
    assert (a, sa) == (b, sb) and a != c and sa != sc
    # a distribution added to 'vary' does not change the noise seeds of the runs
    more = parse_spec(_with(vary__electrodes_DOT_coverage={"dist": "uniform", "low": 0.5,
                                                          "high": 1.0}))
    assert sample_run(more.seed, 2, more.vary)[1] == sa


def test_distributions_have_their_moments():
    """Sample moments of 4000 draws within 5 standard errors (deterministic seeds)."""
    tree = {"runs": 1, "vary": {
        "resonator.quality_factor": {"dist": "normal", "mean": 5000.0, "std": 100.0},
        "excitation.dc_voltage": {"dist": "uniform", "low": 2.0, "high": 4.0},
        "defects.density_amplitude": {"dist": "lognormal", "mean": -10.0, "sigma": 0.5},
        "excitation.detuning_mode": {"dist": "choice", "values": ["fixed", "tongue_center"],
                                     "p": [0.25, 0.75]}}}
    spec = parse_spec(tree)
    draws = [sample_run(1, i, spec.vary)[0] for i in range(4000)]
    n = len(draws)
    q = np.array([d["resonator.quality_factor"] for d in draws])
    assert abs(q.mean() - 5000.0) < 5 * 100 / math.sqrt(n)
    assert abs(q.std() - 100.0) < 5 * 100 / math.sqrt(2 * n)
    w = np.array([d["excitation.dc_voltage"] for d in draws])
    assert w.min() >= 2.0 and w.max() < 4.0 and abs(w.mean() - 3.0) < 5 * (2 / math.sqrt(12 * n))
    ln = np.log([d["defects.density_amplitude"] for d in draws])
    assert abs(ln.mean() + 10.0) < 5 * 0.5 / math.sqrt(n)
    fixed = sum(d["excitation.detuning_mode"] == "fixed" for d in draws) / n
    assert abs(fixed - 0.25) < 5 * math.sqrt(0.25 * 0.75 / n)


def test_chunks_give_the_same_rows_as_one_chunk():
    spec = parse_spec(SMALL)
    whole = run_chunk(spec, 0, 5)
    parts = [run_chunk(spec, lo, hi) for lo, hi in ((0, 2), (2, 3), (3, 5))]
    import pyarrow as pa
    assert pa.concat_tables(parts).equals(whole)
    assert whole.column("run").to_pylist() == [0, 1, 2, 3, 4]
    assert set(whole.column_names) >= {"run", "seed", "defects.density_amplitude",
                                       "lock_in_rate_rad_s", "status", "pass"}


def test_out_of_range_sample_is_an_invalid_row_not_a_crash():
    spec = parse_spec(_with(vary__excitation_DOT_dc_voltage={"dist": "normal", "mean": 0.0,
                                                            "std": 1.0}))
    rows = [run_one(spec, i) for i in range(4)]
    bad = [r for r in rows if r["excitation.dc_voltage"] < 0]
    assert bad, "some W < 0 expected from N(0, 1) in 4 draws (seeded)"
    for r in bad:
        assert r["status"] == "invalid" and r["pass"] is False
        assert "excitation.dc_voltage" in r["message"]
        assert math.isnan(r["lock_in_rate_rad_s"])


def test_ideal_disk_metrics():
    """No defects: zero split, zero lock-in; the +/- rate runs agree to numerical precision:
    bias and scale-factor error are the eq. 4.7 r q term only (checked against
    free_precession_rate), and that is far below 1 ppm here."""
    from mrig_sim.params import ParameterSet
    from mrig_sim.resonator.parameters import Geometry, Material
    from mrig_sim.resonator.reduction import reduce_structure

    basis = reduce_structure(Geometry(), Material(), 3)
    params = ParameterSet(QUIET)
    m = measure(params, Protocol(duration=0.4, output_rate=200), ("split_hz",
                "lock_in_rate_rad_s", "drift_deg_h", "scale_factor_error_ppm"), basis)
    assert m.status == "ok"
    # round-off of two eigenvalues near 4.5 MHz: a few ulps, 100 eps x 4.5 MHz = 1e-7 Hz
    assert m.values["split_hz"] == pytest.approx(0.0, abs=1e-7)
    assert m.values["lock_in_rate_rad_s"] == pytest.approx(0.0, abs=1e-9)
    assert abs(m.values["scale_factor_error_ppm"]) < 1.0
    assert abs(m.values["drift_deg_h"]) < 1.0


def test_defect_split_and_lock_in_grow_linearly_with_the_density_defect():
    """Both analytic metrics are first order in d_rho (a ratio of 10 within 1 %)."""
    from mrig_sim.params import ParameterSet
    from mrig_sim.resonator.parameters import Geometry, Material
    from mrig_sim.resonator.reduction import reduce_structure

    basis = reduce_structure(Geometry(), Material(), 3)
    metrics = ("split_hz", "lock_in_rate_rad_s")
    lo = measure(ParameterSet({"defects.density_amplitude": 1e-9}), Protocol(), metrics, basis)
    hi = measure(ParameterSet({"defects.density_amplitude": 1e-8}), Protocol(), metrics, basis)
    for k in metrics:
        assert hi.values[k] / lo.values[k] == pytest.approx(10.0, rel=1e-2)


def _mean_arw(values: dict, seeds=range(4)) -> float:
    from mrig_sim.dynamics.model import GyroModel
    from mrig_sim.params import ParameterSet

    out = []
    for seed in seeds:
        params = ParameterSet({**values, "seed": seed, "defects.density_amplitude": 1e-9})
        out.append(static_arw(params, GyroModel.from_parameters(params),
                              Protocol(static_duration=2.0, output_rate=500.0),
                              Measurement({})))
    return sum(out) / len(out)


# The fit over 500 samples (2 s at 500 Hz, second half) scatters by 9-12 % between seeds
# (relative std over seeds 0-7, measured); the mean of seeds 0-3 by ~6 %: 15 % is ~2.5 of
# those, and the seeds are fixed, so each check is deterministic.
@pytest.mark.parametrize("arw", [3e-5, 1e-4])
def test_static_segment_arw_estimate_of_the_arw_parameter(arw):
    """Only noise.angle_random_walk on: the estimate is that parameter."""
    est = _mean_arw({**QUIET, "noise.angle_random_walk": arw})
    assert est == pytest.approx(arw * DEG_RT_H_PER_RAD_RT_S, rel=0.15)


def test_static_segment_arw_with_every_noise_source_matches_the_prediction():
    """Default noise (thermomechanical + readout chain) plus 3e-5 rad/s^0.5: the estimate
    agrees with the ARW predicted from the parameters (mrig_sim.analysis.allan.predicted_adev,
    white rate terms in quadrature; the readout's white angle noise is not ARW); the second
    difference of the rate would have read 3.5x more (the angle noise)."""
    import numpy as np

    from mrig_sim.analysis.allan import predicted_adev
    from mrig_sim.params import ParameterSet

    values = {"noise.angle_random_walk": 3e-5}
    _, predicted = predicted_adev(ParameterSet(values), np.array([1.0]))
    assert _mean_arw(values) == pytest.approx(predicted * DEG_RT_H_PER_RAD_RT_S, rel=0.15)


def test_static_segment_without_noise_has_zero_arw():
    from mrig_sim.dynamics.model import GyroModel
    from mrig_sim.params import ParameterSet

    params = ParameterSet({**QUIET, "defects.density_amplitude": 1e-9})
    m = Measurement({})
    est = static_arw(params, GyroModel.from_parameters(params),
                     Protocol(static_duration=0.5, output_rate=200.0), m)
    assert m.status == "ok" and est == pytest.approx(0.0, abs=1e-6)


def test_summary_yield_and_quantiles():
    spec = parse_spec(SMALL)
    table = run_chunk(spec, 0, 5)
    s = report.summarize(spec, table)
    passed = sum(table.column("pass").to_pylist())
    assert s["runs"] == 5 and s["passed"] == passed and s["yield"] == passed / 5
    lock = sorted(table.column("lock_in_rate_rad_s").to_pylist())
    assert s["metrics"]["lock_in_rate_rad_s"]["quantiles"]["0.5"] == pytest.approx(lock[2])
    lo, hi = s["yield_ci95"]
    assert lo <= s["yield"] <= hi
    assert report.wilson_interval(0, 10)[0] == 0.0 and report.wilson_interval(10, 10)[1] == 1.0
    # Wilson interval of 50 / 100: 0.5 +- 0.0961 (textbook value)
    a, b = report.wilson_interval(50, 100)
    assert a == pytest.approx(0.4038, abs=1e-4) and b == pytest.approx(0.5962, abs=1e-4)


@pytest.mark.parametrize("extra, needle", [
    (["--chunk-size", "0"], "--chunk-size: 0 is out of range"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "--workers sizes the local"),
    (["--scheduler", "127.0.0.1:8786"], "expected an address such as tcp://"),
])
def test_bad_engine_options_exit_2_and_write_nothing(tmp_path, capsys, extra, needle):
    """Checked before any cluster starts or connects (so no network is touched here)."""
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SMALL))
    out = tmp_path / "out"
    code = main(["sweep", str(spec), "--out", str(out), "--quiet", *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_sweep_runner_imports_no_rclpy():
    """The chunk runner is core code (it runs on Dask workers without a ROS install)."""
    import subprocess
    import sys

    code = ("import sys\nimport mrig_sim.sweep.runner, mrig_sim.sweep.engine, "
            "mrig_sim.sweep.report\nprint(any(m == 'rclpy' or m.startswith('rclpy.') "
            "for m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


@pytest.mark.parametrize("where", ["per_run", "analytic", "stepping"])
def test_a_run_that_raises_is_an_error_row(monkeypatch, where):
    """Fault injection: an exception inside one run's measurement becomes status 'error'
    with a one-line message; the other runs of the chunk are unaffected.  ``per_run``: in
    the reference path's measure(); ``analytic``: in the chunk runner's per-run metrics;
    ``stepping``: inside the chunk's shared compiled call (traced back to its run)."""
    from mrig_sim.sweep import chunk, runner

    metrics = ["split_hz", "drift_deg_h", "status"] if where == "stepping" else [
        "split_hz", "status"]
    spec = parse_spec(_with(metrics=metrics, limits={},
                            protocol={"duration": 0.05, "output_rate": 200}))
    bad = sample_run(spec.seed, 1, spec.vary)[1]

    def raising(real):
        def flaky(*args):
            seeds = [int(p["seed"]) for p in (args[0] if where == "stepping" else [args[0]])]
            if bad in seeds:
                raise RuntimeError("injected\nfailure")
            return real(*args)
        return flaky

    target = {"per_run": (runner, "measure"), "analytic": (chunk, "analytic_metrics"),
              "stepping": (chunk, "step_chunk")}[where]
    monkeypatch.setattr(*target, raising(getattr(*target)))
    run = runner.run_chunk_per_run if where == "per_run" else runner.run_chunk
    rows = run(spec, 0, 3).to_pylist()
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert rows[1]["message"].startswith("RuntimeError: injected failure (at ")
    assert "\n" not in rows[1]["message"] and rows[1]["pass"] is False
    assert math.isnan(rows[1]["split_hz"]) and rows[0]["split_hz"] > 0
