"""Bag-based regression: the committed reference bags (test/data) are reproduced sample-exactly
by their documented commands, and ``mrig-sim compare`` detects what a regression is."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mrig_sim.analysis.compare import Tolerances, compare_bags
from mrig_sim.analysis.references import REFERENCES, readme_text, write_reference
from mrig_sim.cli.main import main

DATA = Path(__file__).parent / "data"
BASE = ["simulate", "--rate-profile", "steps:0@0,1@0.3,-1@0.6", "--duration", "0.9",
        "--output-rate", "40", "--quiet", "--set", "noise.thermomechanical=false",
        "--set", "noise.readout=false"]


@pytest.mark.parametrize("ref", REFERENCES, ids=[r.name for r in REFERENCES])
def test_reference_bag_is_reproduced(ref, tmp_path, capsys):
    bag = write_reference(ref, tmp_path, main)
    reference = DATA / ref.name
    assert (reference / "metadata.yaml").is_file(), "run mrig-sim regen-references"
    assert reference.stat().st_size and sum(p.stat().st_size for p in reference.iterdir()) \
        < 100_000                                               # kilobytes, not megabytes
    rc = main(["compare", str(bag), str(reference), "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rep["mode"] == "exact"
    assert rc == 0, rep["differences"][:3] or rep["problems"] or rep["parameters"]
    assert rep["passed"] and not rep["differences"]


def test_reference_readme_is_current():
    assert (DATA / "README.md").read_text() == readme_text("test/data")
    assert sorted(p.name for p in DATA.iterdir() if p.is_dir()) == sorted(
        r.name for r in REFERENCES)


def test_regen_references_command(tmp_path, capsys):
    out = tmp_path / "data"
    assert main(["regen-references", "--out", str(out), "--only", "threshold"]) == 0
    assert (out / "threshold" / "threshold.mcap").is_file()
    assert (out / "README.md").is_file() and "wrote" in capsys.readouterr().out
    assert main(["compare", str(out / "threshold"), str(DATA / "threshold")]) == 0
    capsys.readouterr()
    # again: replaces the bag (never an error for an existing reference)
    assert main(["regen-references", "--out", str(out), "--only", "threshold"]) == 0
    assert main(["regen-references", "--out", str(out), "--only", "nope"]) == 2


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("cmp")
    made = {}
    for name, extra in (("ref", []), ("rerun", []),
                        ("dc", ["--set", "excitation.dc_voltage=10.1"]),
                        ("flip", ["--rate-profile", "steps:0@0,-1@0.3,1@0.6"])):
        assert main([*BASE, *extra, "--out", str(root / name), "--json"]) == 0
        made[name] = root / name
    return made


def test_compare_passes_an_identical_rerun(bags, capsys):
    assert main(["compare", str(bags["rerun"]), str(bags["ref"])]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "9 with byte-identical payloads" in out
    rep = compare_bags(bags["rerun"], bags["ref"])
    assert rep["bit_identical"] and rep["first_difference"] is None


def test_compare_detects_a_one_percent_dc_voltage_change(bags, capsys):
    assert main(["compare", str(bags["dc"]), str(bags["ref"]), "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert rep["parameters"] == [{"name": "excitation.dc_voltage", "value": 10.1,
                                  "reference": 10.0}]
    fields = {(d["topic"], d["field"]) for d in rep["differences"]}
    assert ("/resonator/orbit", "vector.x") in fields          # the amplitude moved
    assert ("/resonator/amplitudes", "quaternion.x") in fields
    first, worst = rep["first_difference"], rep["worst_difference"]
    assert first["first"]["time_s"] == 0.0                      # the parameter event
    assert worst["worst_ratio"] > 1e6
    # the outputs differ even when the parameter difference itself is forgiven
    assert main(["compare", str(bags["dc"]), str(bags["ref"]), "--ignore-parameters"]) == 1
    out = capsys.readouterr().out
    assert "REGRESSION" in out and "/resonator/orbit:vector.x" in out


def test_compare_detects_a_sign_flip_of_the_rate(bags, capsys):
    assert main(["compare", str(bags["flip"]), str(bags["ref"]), "--ignore-parameters",
                 "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    by_field = {(d["topic"], d["field"]): d for d in rep["differences"]}
    d = by_field[("/imu", "angular_velocity.z")]
    assert d["first"]["value"] == pytest.approx(-d["first"]["reference"])
    assert d["first"]["time_s"] == pytest.approx(0.325)
    assert ("/resonator/rate", "vector.x") in by_field


def test_per_field_tolerances(bags):
    """Tolerances by pattern: with everything numeric loosened, the dc bag passes except the
    exact fields; loosening only one topic leaves the others failing."""
    loose = Tolerances.parse(rtol=["1"], atol=["1e3"])
    rep = compare_bags(bags["dc"], bags["ref"], tol=loose, ignore_parameters=True)
    assert rep["passed"], rep["differences"][:2]
    only_orbit = Tolerances.parse(rtol=["*/orbit:*=1"])
    rep = compare_bags(bags["dc"], bags["ref"], tol=only_orbit, ignore_parameters=True)
    topics = {d["topic"] for d in rep["differences"]}
    assert "/resonator/orbit" not in topics and "/resonator/amplitudes" in topics
    with pytest.raises(ValueError, match="not a number"):
        Tolerances.parse(rtol=["x=abc"])


def test_compare_modes_and_errors(bags, capsys):
    # forcing the statistical rule on two batch bags: same inputs -> pass
    assert main(["compare", str(bags["rerun"]), str(bags["ref"]), "--mode",
                 "statistical"]) == 0
    assert "statistical comparison" in capsys.readouterr().out
    assert main(["compare", str(bags["flip"]), str(bags["ref"]), "--mode",
                 "statistical", "--ignore-parameters"]) == 1
    assert "different input" in capsys.readouterr().out
    assert main(["compare", str(bags["ref"]), str(bags["ref"]), "--rtol", "-1"]) == 2
    assert ">= 0" in capsys.readouterr().err
