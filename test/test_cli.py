"""The mrig-sim command line: help, JSON outputs, errors without tracebacks."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mrig_sim.cli.main import build_parser, main

SUBCOMMANDS = ["params", "modes", "coefficients", "simulate"]


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_every_subcommand_has_help(sub, capsys):
    with pytest.raises(SystemExit) as exc:
        main([sub, "--help"])
    assert exc.value.code == 0
    assert "usage: mrig-sim " + sub in capsys.readouterr().out


def test_modes_json(capsys, tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text("mrig_gyro:\n  ros__parameters:\n    defects:\n      density_amplitude: 1.0e-6\n"
                   "      density_angle: 0.6\n    publish_rate: 500.0\n")
    code, out, _ = run(["modes", "--config", str(cfg), "--json"], capsys)
    assert code == 0
    data = json.loads(out)
    for key in ("frequency_hz", "eta", "bryan_factor", "modal_mass_kg", "frequencies_hz",
                "principal_axis_rad"):
        assert key in data
    assert data["frequency_hz"] == pytest.approx(4.5313e6, rel=5e-4)
    assert data["bryan_factor"] == pytest.approx(data["eta"] / 3)
    f1, f2 = data["frequencies_hz"]
    assert f1 < data["frequency_hz"] < f2
    assert data["principal_axis_rad"] != 0.0


def test_coefficients_json_and_set(capsys):
    code, out, _ = run(["coefficients", "--json", "--set", "excitation.dc_voltage=12",
                        "--set", "excitation.detuning_mode=fixed"], capsys)
    assert code == 0
    data = json.loads(out)
    c = data["coefficients"]
    assert c["detuning"] == -6.5e-4
    assert c["cubic_total"] == pytest.approx(c["cubic_geometric"] + c["cubic_electrostatic"])
    assert data["static_frequency_shift_hz"] < 0


def test_simulate_json_and_csv(capsys, tmp_path):
    csv = tmp_path / "run.csv"
    code, out, _ = run(["simulate", "--rate-profile", "steps:0@0,1@0.2", "--duration", "0.4",
                        "--json", "--csv", str(csv), "--quiet",
                        "--set", "noise.thermomechanical=false", "--set", "noise.readout=false"],
                       capsys)
    assert code == 0
    s = json.loads(out)
    assert s["status"] == "ok"
    assert s["true_angle_rad"] == pytest.approx(0.2)
    assert s["estimated_angle_rad"] == pytest.approx(0.2, rel=1e-6)
    lines = csv.read_text().splitlines()
    assert lines[0].startswith("t_s,true_rate_rad_s,a,m,b,n,theta_rad,r,q,estimated_angle_rad")
    assert len(lines) == 402


@pytest.mark.parametrize("args,fragment", [
    (["modes", "--set", "geometry.inner_radius=5e-4"], "geometry.inner_radius"),
    (["modes", "--set", "material.poisson_ratio=0.7"], "(-1, 0.5)"),
    (["modes", "--set", "nope=1"], "unknown parameter"),
    (["modes", "--set", "resonator.quality_factor=abc"], "expected a float"),
    (["modes", "--config", "/nonexistent.yaml"], "cannot read"),
    (["simulate", "--rate-profile", "constant:nan", "--duration", "1"], "not finite"),
    (["simulate", "--rate-profile", "constant:1", "--duration", "-1"], "positive"),
])
def test_errors_are_one_line_and_exit_2(args, fragment, capsys):
    code, out, err = run(args, capsys)
    assert code == 2
    assert fragment in err and "Traceback" not in err
    assert err.startswith("mrig-sim: error:")


def test_module_entry_point_runs():
    """`python -m mrig_sim.cli modes` in a new interpreter (timing lives in bench/)."""
    proc = subprocess.run([sys.executable, "-m", "mrig_sim.cli", "modes"], capture_output=True,
                          text=True, check=True)
    assert "natural frequency" in proc.stdout


def test_parser_lists_subcommands():
    text = build_parser().format_help()
    for sub in SUBCOMMANDS:
        assert sub in text
