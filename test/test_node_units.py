"""The node's ROS-free parts: rate input bookkeeping, step clock, messages, descriptors, config.

No rclpy.init here (message classes and descriptors are plain Python objects).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from mrig_sim.node.inputs import ProfileRateInput, StepClock, TopicRateInput
from mrig_sim.node.messages import (
    RATE_INPUT_TYPES,
    TOPICS,
    diagnostics_message,
    parameter_event_message,
    sample_messages,
    yaw_quaternion,
)
from mrig_sim.node.parameters import coerce_overrides, declarations, descriptor_for
from mrig_sim.params import ALL_SPECS, SPECS_BY_NAME, ParameterSet, defaults, load_yaml
from mrig_sim.sensor.control_row import control_row
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.profiles import parse_profile

ROOT = Path(__file__).resolve().parents[1]


def integral(segments):
    return sum(0.5 * (r0 + r1) * (t1 - t0) for t0, t1, r0, r1 in segments)


def test_topic_input_holds_and_switches_at_arrival():
    inp = TopicRateInput(timeout=0.5, max_rate=10.0, origin=0.0)
    assert inp.offer(0.0125, 1.0) is None
    segs = inp.segments(0.0, 0.02)
    assert segs == [(0.0, 0.0125, 0.0, 0.0), (0.0125, 0.02, 1.0, 1.0)]
    # held between messages
    assert integral(inp.segments(0.02, 0.04)) == pytest.approx(0.02)
    assert inp.offer(0.045, -2.0) is None
    assert integral(inp.segments(0.04, 0.05)) == pytest.approx(0.005 * 1.0 - 0.005 * 2.0)


def test_topic_input_timeout_is_exact():
    inp = TopicRateInput(timeout=0.1, max_rate=10.0, origin=0.0)
    inp.offer(0.0, 2.0)
    segs = inp.segments(0.0, 0.25)
    assert integral(segs) == pytest.approx(0.2)     # 2 rad/s for exactly 0.1 s
    assert inp.timed_out(0.25) and not inp.timed_out(0.05)
    assert integral(inp.segments(0.25, 0.5)) == 0.0
    assert inp.current_rate(0.5) == 0.0


def test_topic_input_timeout_from_origin_without_messages():
    inp = TopicRateInput(timeout=0.5, max_rate=10.0, origin=1.0)
    assert not inp.timed_out(1.4)
    assert inp.timed_out(1.6)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 10.5, -11.0])
def test_topic_input_drops_bad_values(value):
    inp = TopicRateInput(timeout=0.5, max_rate=10.0, origin=0.0)
    inp.offer(0.0, 1.0)
    assert inp.offer(0.01, value) is not None
    assert inp.dropped == 1 and inp.received == 2
    assert integral(inp.segments(0.0, 0.1)) == pytest.approx(0.1)   # still 1.0 rad/s


def test_profile_input_splits_at_steps():
    prof = ProfileRateInput(parse_profile("steps:0.5@0,1.0@1"), origin=10.0)
    segs = prof.segments(10.9, 11.1)
    assert integral(segs) == pytest.approx(0.1 * 0.5 + 0.1 * 1.0)
    ramp = ProfileRateInput(parse_profile("ramp:0,1,1"), origin=0.0)
    assert integral(ramp.segments(0.0, 1.0)) == pytest.approx(0.5)


def test_step_clock_pause_jump_and_backwards():
    clock = StepClock(max_jump=0.1, origin_ns=5_000_000_000)
    first = clock.tick(5_000_000_000)
    assert first.dt == 0.0 and first.t1 == 0.0
    assert clock.tick(5_000_000_000) is None                  # paused: nothing
    tick = clock.tick(5_010_000_000)
    assert tick.dt == pytest.approx(0.01)
    jump = clock.tick(8_010_000_000)                         # +3 s
    assert jump.dt == pytest.approx(0.1) and jump.clamped == pytest.approx(2.9)
    assert clock.clamped_count == 1
    back = clock.tick(7_000_000_000)
    assert back.dt == 0.0 and back.backwards == pytest.approx(1.01)
    assert clock.tick(7_005_000_000).dt == pytest.approx(0.005)


def test_wall_clock_stalls_are_integrated_sim_time_jumps_clamped():
    """An overloaded process on the wall clock really missed that much rotation: integrate it
    (only a > 10 s stall, a suspend, is clamped); a /clock jump is clamped to time.max_jump."""
    from mrig_sim.node.gyro_node import WALL_CLOCK_MAX_JUMP, _max_jump

    params = ParameterSet({"time.max_jump": 0.1, "publish_rate": 200.0})
    assert _max_jump(params, sim_time=True) == pytest.approx(0.1)
    assert _max_jump(params, sim_time=False) == WALL_CLOCK_MAX_JUMP == 10.0
    clock = StepClock(_max_jump(params, sim_time=False))
    clock.tick(0)
    stall = clock.tick(724_000_000)                       # a 0.724 s stall
    assert stall.dt == pytest.approx(0.724) and stall.clamped == 0.0


def test_messages_from_a_sample_follow_rep145():
    params = ParameterSet({"noise.angle_random_walk": 1e-4})
    core = GyroCore(params)
    for _ in range(40):
        core.advance(0.005, 0.5)
    sample = core.sample()
    msgs = sample_messages(sample, core.state, params, 1_500_000_000,
                           control=control_row(core))
    assert set(msgs) == set(TOPICS) - {"diagnostics"}
    assert list(msgs["control"].data) == list(control_row(core))
    assert set(sample_messages(sample, core.state, params, 0)) == \
        set(TOPICS) - {"diagnostics", "control"}
    imu = msgs["imu"]
    assert imu.header.stamp.sec == 1 and imu.header.stamp.nanosec == 500_000_000
    assert imu.header.frame_id == "imu_link"
    yaw = 2.0 * math.atan2(imu.orientation.z, imu.orientation.w)
    assert yaw == pytest.approx(sample.reading.estimated_angle, abs=1e-12)
    assert yaw > 0.09 and imu.angular_velocity.z > 0.4        # +z rotation -> positive
    assert imu.angular_velocity.x == imu.angular_velocity.y == 0.0
    assert imu.linear_acceleration_covariance[0] == -1.0
    u = params["imu.unmeasured_axis_variance"]
    assert list(imu.angular_velocity_covariance) == [u, 0, 0, 0, u, 0, 0, 0,
                                                     sample.rate_variance]
    assert list(imu.orientation_covariance) == [u, 0, 0, 0, u, 0, 0, 0, sample.angle_variance]
    assert msgs["rate"].vector.x == 0.5
    assert msgs["amplitudes"].quaternion.x == core.state[0]
    override = params.updated({"imu.angular_velocity_variance": 1e-4})
    assert sample_messages(sample, core.state, override, 0)["imu"] \
        .angular_velocity_covariance[8] == 1e-4


def test_messages_never_carry_nan():
    core = GyroCore()
    sample = core.sample()
    bad = type(sample)(**{**sample.__dict__, "ideal_rate": math.nan, "drift": math.inf,
                          "rate_variance": math.nan, "angle_variance": -1.0})
    msgs = sample_messages(bad, [math.nan, 0.0, 0.0, 0.0], core.params, 0)
    assert msgs["rate"].vector.y == 0.0 and msgs["rate"].vector.z == 0.0
    assert msgs["amplitudes"].quaternion.x == 0.0
    imu = msgs["imu"]
    assert all(math.isfinite(v) for v in imu.angular_velocity_covariance)
    assert imu.orientation_covariance[8] == core.params["imu.unmeasured_axis_variance"]


def test_yaw_quaternion_and_other_builders():
    x, y, z, w = yaw_quaternion(math.pi / 2)
    assert (x, y) == (0.0, 0.0) and z == pytest.approx(w)
    diag = diagnostics_message(0, "WARN", "m", [("a", 1.5), ("b", True)])
    assert diag.status[0].level == b"\x01" and diag.status[0].values[1].value == "true"
    ev = parameter_event_message("/mrig_gyro", 5, changed={"excitation.dc_voltage": 12.0})
    assert ev.changed_parameters[0].value.double_value == 12.0 and ev.node == "/mrig_gyro"
    assert set(RATE_INPUT_TYPES) == set(SPECS_BY_NAME["rate_input.type"].choices)


def test_descriptors_cover_the_schema():
    decls = declarations()
    assert [d[0] for d in decls] == [s.name for s in ALL_SPECS]
    d = descriptor_for(SPECS_BY_NAME["excitation.dc_voltage"])
    assert "V" in d.description and "[0, 200] V" in d.description
    assert d.floating_point_range[0].from_value == 0.0
    assert d.floating_point_range[0].to_value == 200.0 and not d.read_only
    d = descriptor_for(SPECS_BY_NAME["geometry.inner_radius"])
    assert "(0, 0.1] m" in d.description and "outer_radius" in d.additional_constraints
    d = descriptor_for(SPECS_BY_NAME["resonator.mode_number"])
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (2, 20)
    d = descriptor_for(SPECS_BY_NAME["rate_input.type"])
    assert "imu" in d.additional_constraints and not d.floating_point_range


def test_integer_overrides_of_float_parameters_are_coerced():
    from rclpy.parameter import Parameter

    ov = {"excitation.dc_voltage": Parameter("excitation.dc_voltage", value=12),
          "seed": Parameter("seed", value=3)}
    assert coerce_overrides(ov) == ["excitation.dc_voltage"]
    assert ov["excitation.dc_voltage"].value == 12.0
    assert ov["seed"].type_ == Parameter.Type.INTEGER


def test_default_config_has_every_parameter_with_its_default():
    path = ROOT / "config" / "default.yaml"
    values = load_yaml(path)
    assert set(values) == {s.name for s in ALL_SPECS}
    for name, value in defaults().items():
        assert values[name] == value and type(values[name]) is type(value), name
    doc = yaml.safe_load(path.read_text())
    assert set(doc) == {"mrig_gyro"} and "ros__parameters" in doc["mrig_gyro"]
    ParameterSet(values)


def test_demo_profile_config_is_valid():
    values = load_yaml(ROOT / "config" / "profile_demo.yaml")
    params = ParameterSet(values)
    assert params["rate_input.source"] == "profile"
    parse_profile(str(params["rate_input.profile"]))


def test_reused_messages_are_byte_identical_to_fresh_ones():
    from rclpy.serialization import serialize_message

    from mrig_sim.node.messages import SampleMessages

    buffers = SampleMessages()
    core = GyroCore(ParameterSet({"noise.angle_random_walk": 1e-4, "frame_id": "a"}))
    for k in range(5):
        core.advance(0.01, 0.3 * k)
        sample = core.sample()
        params = core.params.updated({"frame_id": "ab"[k % 2]})
        t_ns = 123_456_789_000 + k * 10_000_000
        row = control_row(core)
        fresh = sample_messages(sample, core.state, params, t_ns, control=row)
        reused = buffers.fill(sample, core.state, params, t_ns, control=row)
        for key in fresh:
            assert serialize_message(fresh[key]) == serialize_message(reused[key]), key
            assert fresh[key] == reused[key]


@pytest.mark.parametrize("frame_id", ["imu_link", "a", "frame_of_seven"])
def test_raw_imu_bytes_are_the_imu_message(frame_id):
    """The node publishes the Imu as bytes built from imu_row (mrig_sim/node/raw_imu.py): they
    deserialise (rclpy) to the message fill_imu builds, and serialising that message gives the
    same bytes but for the alignment padding before the float tail, which rclpy's serialiser
    leaves unset and ours zeroes (frame_id lengths 8, 1, 14: several paddings)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu

    from mrig_sim.node.messages import imu_message, imu_row
    from mrig_sim.node.raw_imu import ImuPayload

    payload = ImuPayload()
    core = GyroCore(ParameterSet({"noise.angle_random_walk": 1e-4, "frame_id": frame_id}))
    params = core.params
    for k in range(4):
        core.advance(0.01, 0.3 * k)
        sample = core.sample()
        t_ns = 1_765_000_000_123_456_789 + k * 1_000_000
        raw = payload.build(t_ns, frame_id, imu_row(
            sample, float(params["imu.unmeasured_axis_variance"]),
            float(params["imu.angular_velocity_variance"])))
        msg = imu_message(sample, params, t_ns)
        assert deserialize_message(raw, Imu) == msg
        ref = serialize_message(msg)
        pad_from = 4 + 8 + 4 + len(frame_id) + 1     # encapsulation, stamp, string length+NUL
        tail = len(raw) - 8 * 37
        assert len(ref) == len(raw) and 0 <= tail - pad_from < 8
        assert ref[:pad_from] == raw[:pad_from] and ref[tail:] == raw[tail:]
        assert raw[pad_from:tail] == bytes(tail - pad_from)
