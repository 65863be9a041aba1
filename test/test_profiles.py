"""Rate profiles: SPEC parsing, values, breakpoints, errors."""

from __future__ import annotations

import math

import pytest

from mrig_sim.sensor.errors import ProfileError
from mrig_sim.sensor.profiles import parse_profile


def test_profiles_values_and_segments(tmp_path):
    assert parse_profile("constant:0.5").rate(3.0) == 0.5
    steps = parse_profile("steps:0@0,1.5@1,-2@2.5")
    assert [steps.rate(t) for t in (0.5, 1.0, 2.0, 2.5, 9.0)] == [0, 1.5, 1.5, -2, -2]
    assert steps.breakpoints(0.0, 3.0) == [1.0, 2.5]
    assert steps.constant_segments(3.0) == [(0.0, 1.0, 0.0), (1.0, 2.5, 1.5), (2.5, 3.0, -2.0)]
    sine = parse_profile("sine:2,0.5,1")
    assert sine.rate(0.5) == pytest.approx(1.0 + 2.0 * math.sin(math.pi * 0.5))
    ramp = parse_profile("ramp:0,4", duration=2.0)
    assert ramp.rate(1.0) == 2.0 and ramp.rate(5.0) == 4.0
    path = tmp_path / "rate.csv"
    path.write_text("t,rate\n0,0\n1,2\n2,2\n")
    table = parse_profile(f"file:{path}")
    assert table.rate(0.5) == 1.0 and table.rate(10.0) == 2.0


@pytest.mark.parametrize("spec,fragment", [
    ("bogus", "KIND:ARGS"), ("walk:1", "unknown kind"), ("constant:x", "not a number"),
    ("constant:nan", "not finite"), ("constant:inf", "not finite"),
    ("constant:5000", "outside"), ("steps:1@1,2@0.5", "increasing"), ("steps:1", "RATE@TIME"),
    ("sine:1", "sine:AMP"), ("ramp:0,1", "ramp time"), ("file:/nonexistent.csv", "cannot read"),
])
def test_bad_specs_name_the_problem(spec, fragment):
    with pytest.raises(ProfileError, match=fragment):
        parse_profile(spec)


def test_bad_csv(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("0,1\n1,nan\n")
    with pytest.raises(ProfileError, match="non-finite"):
        parse_profile(f"file:{path}")


@pytest.mark.parametrize("spec", ["constant:0.7", "steps:0@0,1.5@1,-2@2.5", "sine:2,0.5,1",
                                  "ramp:0,4,2"])
def test_angle_is_the_integral_of_the_rate(spec):
    from scipy.integrate import quad

    prof = parse_profile(spec)
    for t in (0.3, 1.0, 2.7, 4.0):
        ref = quad(prof.rate, 0.0, t, points=[1.0, 2.0, 2.5], limit=200)[0]
        assert prof.angle(t) == pytest.approx(ref, rel=1e-9, abs=1e-12)
