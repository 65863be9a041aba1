"""The physics core runs without ROS: importing it must not import rclpy."""

from __future__ import annotations

import subprocess
import sys

CORE = ["mrig_sim.params", "mrig_sim.resonator.eigen", "mrig_sim.resonator.reduction",
        "mrig_sim.dynamics.model", "mrig_sim.dynamics.analytic", "mrig_sim.dynamics.stepper",
        "mrig_sim.sensor.core", "mrig_sim.sensor.run", "mrig_sim.sensor.profiles",
        "mrig_sim.sensor.calibration", "mrig_sim.node.balance_worker",
        "mrig_sim.sensor.control_row"]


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


def test_analysis_does_not_import_the_cli():
    """The CLI imports the analysis package, never the other way round (issue 8 item 11)."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "mrig_sim" / "analysis"
    for path in root.rglob("*.py"):      # the figures package included
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                assert not (mod.startswith("mrig_sim.cli") or (node.level >= 2
                                                                and mod.startswith("cli"))), path
            elif isinstance(node, ast.Import):
                assert not any(a.name.startswith("mrig_sim.cli") for a in node.names), path
