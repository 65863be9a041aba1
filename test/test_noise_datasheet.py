"""Datasheet terms: bias instability (1/f) and rate random walk have the requested Allan
figures at any output rate, `mrig-sim allan` reads them back, and the core integrates them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mrig_sim.cli.main import main
from mrig_sim.params import ParameterSet
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.datasheet_noise import BiasNoise

B = 1e-4       # rad/s (20.6 deg/h)
K = 1e-4       # rad/s^1.5


def _csv(path, rate_hz: float, duration: float, bi: float, rrw: float, seed: int):
    """A rate record of the datasheet process alone, in the simulate --csv layout."""
    noise = BiasNoise(bi, rrw, np.random.default_rng(seed))
    n = int(duration * rate_hz)
    dt = 1.0 / rate_hz
    rate = np.array([noise.advance(dt) for _ in range(n)]) / dt   # mean rate per interval
    t = np.arange(1, n + 1) * dt
    np.savetxt(path, np.column_stack([t, rate]), delimiter=",",
               header="t_s,estimated_rate_rad_s", comments="")
    return path


@pytest.mark.parametrize("rate_hz", [10.0, 100.0])
@pytest.mark.parametrize("term", ["bias_instability", "rate_random_walk"])
def test_allan_reads_back_the_requested_figures(tmp_path, capsys, rate_hz, term):
    """2000 s records: the fitted figure within 15 % of the request at 10 and 100 Hz.
    Flicker noise has a large long-tau scatter: 2000 s (~60 tau of 30 s) keeps the fitted B
    within a few %; a 150-s record of the full gyro gave 0.87-0.94 B (two seeds)."""
    bi, rrw = (B, 0.0) if term == "bias_instability" else (0.0, K)
    path = _csv(tmp_path / "r.csv", rate_hz, 2000.0, bi, rrw, seed=17)
    assert main(["allan", str(path), "--json", "--skip", "0",
                 "--set", f"noise.{term}={bi or rrw}"]) == 0
    out = json.loads(capsys.readouterr().out)
    if term == "bias_instability":
        assert out["bias_instability_rad_s"] == pytest.approx(B, rel=0.15)
        assert out["bias_instability_deg_h"] == pytest.approx(B * 180 / np.pi * 3600, rel=0.15)
    else:
        assert out["rrw_rad_s_rt_s"] == pytest.approx(K, rel=0.15)
        assert out["rrw_deg_h_rt_h"] == pytest.approx(K * 180 / np.pi * 3600 * 60, rel=0.15)


def test_the_core_integrates_the_datasheet_bias():
    """Same seed with and without the datasheet terms: every other stream is the same, so the
    angle outputs differ by exactly the integral of the bias process (own generator)."""
    base = {"publish_rate": 50.0, "seed": 6}
    plain = GyroCore(ParameterSet(base))
    biased = GyroCore(ParameterSet({**base, "noise.bias_instability": B,
                                    "noise.rate_random_walk": K}))
    ref = BiasNoise(B, K, np.random.default_rng([6, 3]))
    integral = 0.0
    for _ in range(200):
        plain.advance(0.02, 0.3)
        biased.advance(0.02, 0.3)
        integral += ref.advance(0.02)
        a, b = plain.sample(), biased.sample()
        assert np.array_equal(plain.state, biased.state)
        assert b.reading.estimated_angle - a.reading.estimated_angle == pytest.approx(
            integral, abs=1e-12)
    assert abs(integral) > 1e-5                       # the bias is really there
    # not white noise: the reported (white-only) variances do not include it
    assert a.rate_variance == b.rate_variance and a.angle_variance == b.angle_variance
