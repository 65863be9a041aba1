"""A parameter set whose resolved pump detuning leaves the model's range is refused up front,
and the voltage-noise field is built for any valid set (the seeded node fuzz's failure:
outer radius 0.0866 m at W = 61 V)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from mrig_sim.dynamics.model import GyroModel
from mrig_sim.params import ParameterError, ParameterSet
from mrig_sim.sensor.core import GyroCore

#: tongue centre sigma1 = -0.55 (the electrostatic softening e P0 / k ~ 0.8 of the stiffness)
BIG_DISK = {"geometry.outer_radius": 0.0866, "excitation.dc_voltage": 61.18}


def test_tongue_centre_outside_the_detuning_range_is_refused():
    with pytest.raises(ParameterError, match=r"^excitation\.dc_voltage: .*sigma1 = -0\.55.*"
                                             r"\[-0\.1, 0\.1\]"):
        GyroModel.from_parameters(ParameterSet(BIG_DISK))
    # the same disk at a low voltage (sigma1 small) is fine
    ok = GyroModel.from_parameters(ParameterSet({**BIG_DISK, "excitation.dc_voltage": 5.0}))
    assert -0.1 <= ok.coefficients.detuning <= 0.1


def test_cli_exits_2_naming_the_parameter():
    cmd = [sys.executable, "-m", "mrig_sim.cli", "simulate", "--duration", "0.01", "--quiet",
           "--rate-profile", "constant:0.5",
           "--set", "geometry.outer_radius=0.0866", "--set", "excitation.dc_voltage=61.18"]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert "excitation.dc_voltage" in res.stderr and "[-0.1, 0.1]" in res.stderr, res.stderr


def test_voltage_noise_at_the_top_of_the_voltage_range():
    # dF/dW by a central difference at W +- 1e-3: W + 1e-3 passes 200 V; a derived value, not
    # a user's (before: ParameterError 'excitation.dc_voltage: 200.0005 is out of range')
    core = GyroCore(ParameterSet({"excitation.dc_voltage": 199.9995,
                                  "excitation.voltage_noise_density": 1e-4}))
    assert core.advance(1e-3, 1.0) == "ok"
