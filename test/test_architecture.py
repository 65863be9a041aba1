"""The physics core runs without ROS: importing it must not import rclpy."""

from __future__ import annotations

import subprocess
import sys

CORE = ["mrig_sim.params", "mrig_sim.resonator.eigen", "mrig_sim.resonator.reduction",
        "mrig_sim.dynamics.model", "mrig_sim.dynamics.analytic", "mrig_sim.dynamics.stepper",
        "mrig_sim.sensor.core", "mrig_sim.sensor.run", "mrig_sim.sensor.profiles"]


def test_core_imports_no_rclpy():
    code = ("import sys\n" + "".join(f"import {m}\n" for m in CORE)
            + "bad = sorted(m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.'))\n"
            + "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"the core imported {out}"


def test_core_runs_a_simulation_without_ros():
    from mrig_sim.params import ParameterSet
    from mrig_sim.sensor.core import GyroCore

    core = GyroCore(ParameterSet())
    for _ in range(100):
        core.advance(1e-3, 1.0)
    assert core.sample().reading.estimated_angle > 0.09
