"""examples/planar_ekf.py (gyro + wheel-odometry EKF) on short bags written by simulate --out.

The bound for the ideal disk, |EKF heading - truth| <= 1e-6 rad, is the sum of what can move
the fused heading away from the true one (examples/README.md): (1) the gyro's own angle error:
on the ideal disk only the RK4 start-up transient, <= 1e-7 rad (README, "Analysing a bag",
accuracy); (2) leakage of the odometry into the fused rate, weight GYRO_VAR_FLOOR /
ODOM_W_SIGMA^2 = 4e-10 on an odometry rate error of ~0.05 rad/s over ~3 s: ~1e-11 rad; (3) the
truth rule: exact for a steps profile, the model's own rule for a sine. So 1e-6 rad is ten times
the largest term; odometry alone is off by more than 1e-3 rad on the same path (its 3 % scale
error and 0.05 rad/s noise), which shows the bound separates a gyro-led fusion from the rest.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mrig_sim.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "planar_ekf.py"
IDEAL_BOUND = 1e-6      # rad; see the module docstring


def _bag(tmp_path, name, profile, *sets, duration=2.5):
    out = tmp_path / name
    args = ["simulate", "--rate-profile", profile, "--duration", str(duration),
            "--output-rate", "50", "--out", str(out), "--quiet"]
    for s in sets:
        args += ["--set", s]
    assert main(args) == 0
    return out


def _run_example(*bags):
    proc = subprocess.run([sys.executable, str(EXAMPLE), *map(str, bags), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize("profile", ["steps:0@0,0.6@0.5,-0.3@1.5,0.4@2", "sine:0.5,0.2"])
def test_ideal_disk_heading_error_below_bound(tmp_path, profile, capsys):
    bag = _bag(tmp_path, "ideal", profile)
    (result,) = _run_example(bag)
    assert result["samples"] == 126 and result["duration_s"] == pytest.approx(2.5)
    assert ("exact" in result["truth"]) == profile.startswith("steps")
    ekf = result["ekf_heading_error_rad"]
    assert ekf["max_abs"] < IDEAL_BOUND, ekf
    assert result["gyro_only_heading_error_rad"]["max_abs"] < IDEAL_BOUND
    assert result["odometry_only_heading_error_rad"]["max_abs"] > 1e-3
    assert abs(result["true_heading_final_rad"]) > 0.1      # the path really turns
    capsys.readouterr()
    assert main(["analyze", str(bag), "--json"]) == 0       # same bag, the package's reader
    summary = json.loads(capsys.readouterr().out)["summary"]
    assert summary


def test_imperfect_disk_is_outside_the_ideal_bound_and_table_prints(tmp_path):
    bag = _bag(tmp_path, "imperfect", "sine:0.5,0.2", "defects.density_amplitude=1e-9",
               "defects.density_angle=0.3", "noise.angle_random_walk=2.9e-6", "seed=1")
    (result,) = _run_example(bag)
    assert "density_amplitude=1e-09" in result["case"]
    assert result["gyro_only_heading_error_rad"]["max_abs"] > 100 * IDEAL_BOUND
    assert result["ekf_heading_error_rad"]["max_abs"] > 100 * IDEAL_BOUND
    proc = subprocess.run([sys.executable, str(EXAMPLE), str(bag)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and "imperfect" in proc.stdout and "EKF heading" in proc.stdout


def test_example_imports_only_numpy_rosbags_and_the_standard_library():
    import ast

    tree = ast.parse(EXAMPLE.read_text())
    roots = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
             for a in n.names}
    roots |= {n.module.split(".")[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom) and n.module}
    assert roots - set(sys.stdlib_module_names) == {"numpy", "rosbags"}


def test_robot_localization_configuration_fuses_the_gyro_rate_only():
    import yaml

    doc = yaml.safe_load((ROOT / "examples" / "robot_localization_ekf.yaml").read_text())
    p = doc["ekf_filter_node"]["ros__parameters"]
    names = ["x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "vroll", "vpitch", "vyaw",
             "ax", "ay", "az"]
    assert [n for n, on in zip(names, p["imu0_config"]) if on] == ["vyaw"]
    assert [n for n, on in zip(names, p["odom0_config"]) if on] == ["vx", "vyaw"]
    assert p["two_d_mode"] is True and p["imu0"] == "/imu"
    q = p["process_noise_covariance"]
    assert len(q) == 225 and {i for i, v in enumerate(q) if v} == {6 * 16, 11 * 16}
