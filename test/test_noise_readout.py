"""Readout chain and output: a decayed resonator outputs noise (issue 14 item 3), the data-valid
flag, covariances from the white part of the noise model, CSV = bag, and ``mrig-sim allan``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mrig_sim.cli.main import main
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.pickoff import EPSILON_0, PickoffChain


def test_pickoff_gain_is_the_electrode_transduction():
    """G = V_b eps0 h a (2/n) sin(n dphi/2) omega nu / d for the Table 1 electrode (one of 24)."""
    core = GyroCore()
    p, m = core.params, core.model
    chain = PickoffChain.from_parameters(p, m.coefficients.omega, m.system.nu, 3)
    width = 2 * math.pi / 24
    expected = (10.0 * EPSILON_0 * 40e-6 * 420e-6 * (2 / 3) * math.sin(1.5 * width)
                * m.coefficients.omega * m.system.nu / 270e-9)
    assert chain.gain == pytest.approx(expected, rel=1e-12)
    assert chain.gain == pytest.approx(4.02e-5, rel=0.01)        # 40 uA per gap fraction
    # 16-bit ADC on +-50 uA at 20 MS/s: quantisation far below the 2 pA/Hz^0.5 amplifier
    assert chain.current_psd == pytest.approx((2e-12) ** 2, rel=1e-3)
    off = PickoffChain.from_parameters(p.updated({"noise.readout": False}),
                                       m.coefficients.omega, m.system.nu, 3)
    assert off.channel_variance == 0.0


@pytest.mark.parametrize("noise", [True, False], ids=["noise", "noise-off"])
def test_decayed_resonator_outputs_noise_never_the_rate(noise):
    """Pump below threshold (dW = 1 V < 1.733 V) while the base turns at 5 rad/s: once the
    amplitude is below the readout's floor the output is noise around 0 (not 5 rad/s), the
    flag says decayed, the reported variance is large and grows as the amplitude falls."""
    extra = {} if noise else {"noise.thermomechanical": False, "noise.readout": False}
    core = GyroCore(ParameterSet({"excitation.ac_voltage": 1.0, "publish_rate": 200.0,
                                  **extra}))
    assert core.model.rest_growth_rate < 0
    samples = []
    for _ in range(400):
        core.advance(5e-3, 5.0)
        samples.append(core.sample())
    decayed = [s for s in samples if s.validity == "decayed"]
    assert len(decayed) > 300 and not any(s.valid for s in decayed)
    rates = np.array([s.reading.estimated_rate for s in decayed])
    assert np.all(np.abs(rates - 5.0) > 1.0)          # never the true rate
    assert abs(np.mean(rates)) < 0.5 and np.all(np.abs(rates) <= 100.0)
    var = np.array([s.rate_variance for s in decayed])
    assert np.all(var > 100.0 ** 2)                   # large: output range^2 added
    assert np.all(np.diff(var) >= 0)                  # held at its peak while lost
    if noise:
        assert var[-1] > 2 * var[0]                   # grows as the amplitude falls
    angle_var = np.array([s.angle_variance for s in decayed])
    assert np.all(np.diff(angle_var) > 0)             # the lost angle's uncertainty grows
    # the angle output is the integral of the rate output (consistent for an EKF)
    a = np.array([s.reading.estimated_angle for s in decayed])
    assert np.allclose(np.diff(a), rates[1:] * 5e-3, atol=1e-12)
    health = core.health(decayed[-1])
    assert health.level == "WARN" and "decayed" in health.message


def test_start_up_and_normal_operation_flags():
    core = GyroCore(ParameterSet({"publish_rate": 1000.0}))
    first = core.sample()
    assert not first.valid and first.validity == "start-up" and first.rate_variance > 1e4
    for _ in range(1000):
        core.advance(1e-3, 0.0)
        s = core.sample()
    assert s.valid and s.validity == "ok"
    # white part only: thermal ARW^2/dt + readout angle noise, no drift term
    assert 1e-8 < s.rate_variance < 1e-3
    core.reset()
    assert core.sample().validity == "start-up"


def test_output_is_clipped_to_the_range():
    core = GyroCore(ParameterSet({"readout.output_range": 2.0, "publish_rate": 200.0}))
    for _ in range(100):
        core.advance(5e-3, 10.0)
        s = core.sample()
    assert s.reading.estimated_rate == pytest.approx(2.0) and s.valid


def test_clipped_adc_is_not_valid():
    core = GyroCore(ParameterSet({"readout.adc_full_scale": 1e-6, "publish_rate": 200.0}))
    for _ in range(100):
        core.advance(5e-3, 0.0)
    s = core.sample()
    assert s.validity == "clipped" and not s.valid


def test_csv_has_the_bags_noisy_output(tmp_path):
    """simulate --csv and --out (bag) carry the same noisy rate output, sample for sample."""
    from mrig_sim.analysis.bagdata import read_bag

    common = ["simulate", "--rate-profile", "steps:0@0,1@0.2", "--duration", "0.5",
              "--output-rate", "100", "--seed", "3", "--quiet"]
    assert main([*common, "--csv", str(tmp_path / "run.csv")]) == 0
    assert main([*common, "--out", str(tmp_path / "bag")]) == 0
    rows = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    bag = read_bag(tmp_path / "bag")
    assert len(rows) == bag.samples
    assert np.array_equal(rows["estimated_rate_rad_s"], bag.rate_out)
    assert np.array_equal(rows["rate_variance_rad2_s2"], bag.rate_var)
    assert np.std(np.diff(rows["estimated_rate_rad_s"][30:])) > 0     # noisy


def test_allan_command_fits_the_predicted_arw(tmp_path, capsys):
    """mrig-sim allan on a 30 s static CSV: the JSON keys, ARW within 15 % of the prediction
    (thermal + readout noise at default settings), and the plot."""
    csv = tmp_path / "static.csv"
    assert main(["simulate", "--rate-profile", "constant:0", "--duration", "30",
                 "--output-rate", "200", "--seed", "8", "--quiet", "--csv", str(csv)]) == 0
    capsys.readouterr()
    png = tmp_path / "allan.png"
    assert main(["allan", str(csv), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("tau_s", "adev_rad_s", "arw_deg_rt_h", "bias_instability_deg_h",
                "rrw_deg_h_rt_h"):
        assert key in out
    assert out["predicted_arw_rad_rt_s"] == pytest.approx(8.96e-6, rel=0.01)
    # the fit separates the readout's white angle noise (3 Q^2 / tau^2) from the ARW
    assert out["arw_rad_rt_s"] == pytest.approx(out["predicted_arw_rad_rt_s"], rel=0.15)
    adev, pred = np.array(out["adev_rad_s"]), np.array(out["predicted_adev_rad_s"])
    short = np.array(out["tau_s"]) < 0.3              # many samples: a few % scatter
    assert np.allclose(adev[short] / pred[short], 1.0, atol=0.15)
    assert png.stat().st_size > 10_000
    assert main(["allan", str(tmp_path / "nope.csv")]) == 2


def test_rate_variance_is_the_predicted_white_noise():
    """Readout off, at rest: the reported rate variance is ARW^2 / dt with the open-loop
    thermomechanical ARW predicted from the parameters (phase reduction), to 1 %."""
    from mrig_sim.dynamics.noise import predicted_thermal_arw

    core = GyroCore(ParameterSet({"publish_rate": 200.0, "noise.readout": False}))
    for _ in range(400):
        core.advance(5e-3, 2.0)
        s = core.sample()
    m = core.model
    arw = predicted_thermal_arw(m.flow, m.config.geometry.gap, 300.0,
                                m.coefficients.modal_mass)["open_loop"]
    assert s.valid and s.rate_variance == pytest.approx(arw ** 2 / 5e-3, rel=0.01)
