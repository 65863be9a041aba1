"""``resonator/control`` (issue 9 item 7): the row from the core, its CDR in the bags, and the
batch bag read back by independent readers (rosbags AnyReader, the mcap library)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from mrig_sim.dynamics.balance import split_hz, static_principal_axis
from mrig_sim.params import ParameterSet
from mrig_sim.recording import StampedLayout, canonical_cdr
from mrig_sim.recording.batch import write_batch_bag
from mrig_sim.sensor.control_row import (
    CONTROL_FIELDS,
    CONTROL_INDEX,
    CONTROL_LABEL,
    control_row,
)
from mrig_sim.sensor.core import GyroCore
from mrig_sim.sensor.profiles import parse_profile

TYPE = "std_msgs/msg/Float64MultiArray"
TRIMS = [0.0, 0.05, 0.0, -0.02]
WHOLE_ANGLE = {"control.mode": "whole_angle", "noise.thermomechanical": False,
               "noise.readout": False, "excitation.trim_voltages": TRIMS}


DAMPING_FIELDS = ("damping_mismatch_identified", "damping_axis_identified",
                  "damping_compensation_u_d", "saturated_damping_compensation")


def _value(row, name: str) -> float:
    return row[CONTROL_INDEX[name]]


def test_open_loop_row_has_zero_loop_states_and_the_static_voltages():
    core = GyroCore(ParameterSet({"excitation.trim_voltages": TRIMS}))
    core.advance(0.01, 0.3)
    row = control_row(core)
    assert len(row) == len(CONTROL_FIELDS) and all(math.isfinite(v) for v in row)
    assert _value(row, "mode") == 0.0
    for name in ("amplitude_setpoint", "amplitude_filtered", "amplitude_error",
                 "quadrature_filtered", "pump_command_u_a", "quadrature_command_u_q",
                 "saturated_amplitude", "saturated_quadrature", *DAMPING_FIELDS):
        assert _value(row, name) == 0.0, name
    w, dw = float(core.params["excitation.dc_voltage"]), float(core.params["excitation.ac_voltage"])
    for g in range(4):
        assert _value(row, f"dc_voltage_g{g}") == w + TRIMS[g]
        # sqrt((W + t)^2 + 2 (W + t) dW + dW^2) - (W + t) = dW up to rounding (a few ulp of W)
        assert _value(row, f"meander_amplitude_g{g}") == pytest.approx(dw, abs=1e-12)
        assert _value(row, f"trim_voltage_g{g}") == TRIMS[g]
    coeffs = core.model.coefficients
    assert _value(row, "split_hz") == split_hz(coeffs) != 0.0      # the trims split the pair
    assert _value(row, "split_axis") == static_principal_axis(coeffs)


def test_whole_angle_row_holds_the_setpoint_and_matches_the_loop_state():
    core = GyroCore(ParameterSet(WHOLE_ANGLE))
    for _ in range(60):                        # 0.3 s: many loop time constants (1/k_A 10 ms)
        core.advance(0.005, 0.5)
    core.sample()
    row = control_row(core)
    st = core.control_state()
    setpoint = float(core.params["control.amplitude_setpoint"])
    assert _value(row, "mode") == 1.0
    assert _value(row, "amplitude_setpoint") == setpoint
    # the 1 % criterion for the amplitude loop, on the filtered amplitude it publishes
    assert abs(_value(row, "amplitude_filtered") - setpoint) < 0.01 * setpoint
    assert _value(row, "amplitude_error") == st["amplitude_error"]
    assert _value(row, "quadrature_filtered") == st["quadrature_filtered"]
    assert _value(row, "pump_command_u_a") == st["pump_command"]
    assert _value(row, "quadrature_command_u_q") == st["quadrature_command_v2"]
    assert [_value(row, f"dc_voltage_g{g}") for g in range(4)] == st["group_dc_voltages_v"]
    assert [_value(row, f"meander_amplitude_g{g}") for g in range(4)] == \
        st["group_meander_amplitudes_v"]
    assert _value(row, "saturated_amplitude") == _value(row, "saturated_quadrature") == 0.0
    assert [_value(row, f"trim_voltage_g{g}") for g in range(4)] == TRIMS


def test_damping_compensation_fields_are_the_diagnostics_values():
    # control.damping_compensation (docs/model.md 17.8): the identified delta, its axis and the
    # command u_D on the topic are /diagnostics' values; 0 under whole_angle without it
    comp = {**WHOLE_ANGLE, "initial.amplitude": 0.4, "control.damping_compensation": True,
            "control.identification_rate": 50.0, "defects.damping_mismatch": 1e-2,
            "defects.damping_angle": 0.2}
    core = GyroCore(ParameterSet(comp))
    for _ in range(200):                       # 1 s at 5 rad/s: the pattern turns, delta shows
        core.advance(0.005, 5.0)
    row = control_row(core)
    st = core.control_state()
    assert _value(row, "damping_mismatch_identified") == st["damping_mismatch_identified"] > 0.0
    assert _value(row, "damping_axis_identified") == st["damping_axis_identified_rad"]
    assert _value(row, "damping_compensation_u_d") == st["damping_compensation_command"] != 0.0
    assert _value(row, "saturated_damping_compensation") == 0.0
    off = GyroCore(ParameterSet(WHOLE_ANGLE))
    off.advance(0.01, 0.5)
    assert [_value(control_row(off), name) for name in DAMPING_FIELDS] == [0.0] * 4


def test_saturated_loop_sets_its_flag_and_stays_finite():
    # from 0.05 of the gap the amplitude loop asks for more pump than the voltage range gives
    # during the build-up (test_control.test_saturation_flags_and_stays_finite): flagged on
    # the topic while saturated, 0 again once it settles
    core = GyroCore(ParameterSet({**WHOLE_ANGLE, "initial.amplitude": 0.05}))
    flags = []
    for _ in range(600):
        core.advance(1e-3, 0.0)
        row = control_row(core)
        assert all(math.isfinite(v) for v in row)
        assert _value(row, "saturated_amplitude") == float(core.control_saturated() ==
                                                           ["amplitude"])
        assert _value(row, "saturated_quadrature") == 0.0
        flags.append(_value(row, "saturated_amplitude"))
    assert sum(flags) >= 3 and flags[-1] == 0.0


def test_control_payload_equals_the_rclpy_message():
    """The bag's numpy-built payload is byte for byte the CDR of the message the node
    publishes (rclpy serialisation, canonical padding)."""
    from rclpy.serialization import serialize_message

    from mrig_sim.node.messages import TOPICS, control_message

    core = GyroCore(ParameterSet(WHOLE_ANGLE))
    core.advance(0.02, 0.2)
    row = control_row(core)
    msg = control_message(row)
    assert TOPICS["control"].type_name == TYPE
    assert msg.layout.dim[0].label == CONTROL_LABEL and list(msg.data) == list(row)
    (recorded,) = StampedLayout.of(TYPE, "imu_link").build(np.array([123]), np.array([row]))
    assert recorded == canonical_cdr(serialize_message(msg), TYPE)
    bad = control_message([math.nan, math.inf] + [0.0] * (len(row) - 2))
    assert list(bad.data)[:2] == [0.0, 0.0]


def _read(path):
    with AnyReader([path]) as reader:
        out: dict[str, list] = {}
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, bytes(raw),
                                                   reader.deserialize(raw, conn.msgtype)))
        types = {t: info.msgtype for t, info in reader.topics.items()}
    return out, types


def test_batch_bag_holds_the_control_topic(tmp_path):
    params = ParameterSet(WHOLE_ANGLE)
    profile = parse_profile("constant:0.5")
    runs = [write_batch_bag(tmp_path / name, params, profile, 0.5, 400.0)
            for name in ("a", "b")]
    got, types = _read(runs[0].path)
    assert types["/resonator/control"] == TYPE
    control, orbit = got["/resonator/control"], got["/resonator/orbit"]
    # the rate and QoS of the other resonator/* topics: same log times (100 Hz default)
    assert [ts for ts, _, _ in control] == [ts for ts, _, _ in orbit]
    assert len(control) == 51
    setpoint = float(params["control.amplitude_setpoint"])
    for (_, _, msg), (_, _, orb) in zip(control, orbit, strict=True):
        row = list(msg.data)
        assert msg.layout.dim[0].label == CONTROL_LABEL and len(row) == len(CONTROL_FIELDS)
        assert _value(row, "mode") == 1.0 and _value(row, "amplitude_setpoint") == setpoint
        assert [_value(row, f"trim_voltage_g{g}") for g in range(4)] == TRIMS
    last = list(control[-1][2].data)
    # settled: the filtered amplitude is the orbit's r (filter lag of a constant: none), and
    # both at the set-point within the 1 %
    assert _value(last, "amplitude_filtered") == pytest.approx(orbit[-1][2].vector.x, rel=1e-3)
    assert abs(_value(last, "amplitude_error")) < 0.01 * setpoint
    assert abs(_value(last, "quadrature_filtered")) < 1e-3
    # the same messages through the mcap library (an independent reader, its own decoder)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap_file = next(runs[0].path.glob("*.mcap"))
    with mcap_file.open("rb") as stream:
        decoded = [msg.data for _, _, _, msg in make_reader(
            stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/resonator/control"])]
    assert [list(d) for d in decoded] == [list(m.data) for _, _, m in control]
    # determinism: a second run gives the same bytes
    other, _ = _read(runs[1].path)
    assert [raw for _, raw, _ in other["/resonator/control"]] == [raw for _, raw, _ in control]


def test_open_loop_batch_bag_also_has_the_topic(tmp_path):
    run = write_batch_bag(tmp_path / "o", ParameterSet({}), parse_profile("constant:0"), 0.1,
                          100.0)
    got, _ = _read(run.path)
    rows = [list(m.data) for _, _, m in got["/resonator/control"]]
    assert len(rows) == 11 and all(_value(r, "mode") == 0.0 for r in rows)
    assert all(math.isfinite(v) for r in rows for v in r)


def test_analyze_summarises_the_control_topic_per_segment(tmp_path, capsys):
    from mrig_sim.analysis.analyze import analyze, format_table
    from mrig_sim.analysis.bagdata import read_bag

    run = write_batch_bag(tmp_path / "w", ParameterSet(WHOLE_ANGLE),
                          parse_profile("steps:0@0,2@0.4"), 0.8, 200.0)
    rep = analyze(read_bag(run.path)).report
    got, _ = _read(run.path)
    rows = [(ts, list(m.data)) for ts, _, m in got["/resonator/control"]]
    t0 = got["/imu"][0][0]
    for seg in rep["segments"]:
        st = seg["control"]
        # independently: the rows AnyReader gives in the segment's fit window
        inside = [r for ts, r in rows
                  if seg["fit_t_start"] - 1e-9 <= (ts - t0) / 1e9 <= seg["t_end"] + 1e-9]
        assert st["samples"] == len(inside) > 5 and st["whole_angle_fraction"] == 1.0
        err = np.array([_value(r, "amplitude_error") for r in inside])
        q = np.array([_value(r, "quadrature_filtered") for r in inside])
        assert st["amplitude_error_mean"] == pytest.approx(np.mean(err), rel=1e-12, abs=1e-18)
        assert st["quadrature_abs_max"] == np.max(np.abs(q))
        assert st["amplitude_saturated_fraction"] == 0.0
    open_run = write_batch_bag(tmp_path / "o", ParameterSet({}), parse_profile("constant:0"),
                               0.2, 100.0)
    (seg,) = analyze(read_bag(open_run.path)).report["segments"]
    assert seg["control"]["whole_angle_fraction"] == 0.0
    assert seg["control"]["amplitude_error_mean"] is None
    assert "segment 0 control" not in format_table(analyze(read_bag(open_run.path)).report)
