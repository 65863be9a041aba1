"""The true angle of a node bag with topic input, integrated exactly as the node integrated it.

The node records every ``angular_rate`` message it accepted into the bag, with the node-clock
time of its arrival as the log time (``NodeRecorder.write_input``), and integrates the true rate
piecewise: the last rate held, each message taking effect at its arrival, zero after
``rate_input.timeout`` without a message, non-finite and ``|z| > rate_input.max_rate`` values
dropped (:class:`mrig_sim.node.inputs.TopicRateInput`).  :func:`replayed_true_angle` feeds the
recorded messages through the same class over the intervals between the recorded samples, so
the integral is the node's own up to float round-off (~1e-15 rad per sample), where the older
rule (the rate recorded at each sample held over the interval before it) is off by
|delta rate| x (time from the arrival to the next sample) at every change of the input.
"""

from __future__ import annotations

import math

import numpy as np

from .bagdata import BagData, _open

#: input message type -> its z rate [rad/s] (the node's RATE_INPUT_TYPES, by bag type name)
RATE_FIELDS = {
    "geometry_msgs/msg/Vector3Stamped": lambda m: m.vector.z,
    "geometry_msgs/msg/TwistStamped": lambda m: m.twist.angular.z,
    "sensor_msgs/msg/Imu": lambda m: m.angular_velocity.z,
    "nav_msgs/msg/Odometry": lambda m: m.twist.twist.angular.z,
}
#: parameters whose change during the run would need a replay with changing rules
_RULE_NAMES = ("rate_input.timeout", "rate_input.max_rate", "rate_input.source",
               "rate_input.type")


def recorded_input(data: BagData) -> tuple[np.ndarray, np.ndarray] | None:
    """(log time [ns], z [rad/s]) of the recorded angular_rate messages, or None."""
    topics = [(name, t) for name, t in data.topics.items()
              if name.rsplit("/", 1)[-1] == "angular_rate" and t in RATE_FIELDS]
    if len(topics) != 1:
        return None
    name, msgtype = topics[0]
    reader = _open(data.path)
    try:
        conns = [c for c in reader.connections if c.topic == name]
        field = RATE_FIELDS[msgtype]
        rows = [(ts, float(field(reader.deserialize(raw, c.msgtype))))
                for c, ts, raw in reader.messages(connections=conns)]
    finally:
        reader.close()
    if not rows:
        return None
    arr = np.array(rows, dtype=object)
    return np.array(arr[:, 0], dtype=np.int64), np.array(arr[:, 1], dtype=float)


def replayed_true_angle(data: BagData) -> np.ndarray | None:
    """True angle at each sample [rad] from the recorded input (None when the bag has none,
    or changed the input rules during the run)."""
    from mrig_sim.node.inputs import TopicRateInput  # noqa: PLC0415

    params = data.parameters
    if params.get("rate_input.source", "topic") != "topic" or data.source != "node":
        return None
    if any(k in _RULE_NAMES for ev in data.events for k in ev.changed):
        return None
    recorded = recorded_input(data)
    if recorded is None:
        return None
    stamps_ns, z = recorded
    t0 = int(data.t0_ns)
    src = TopicRateInput(float(params.get("rate_input.timeout", 0.5)),
                         float(params.get("rate_input.max_rate", 100.0)), origin=0.0)
    for ts, value in zip(stamps_ns, z, strict=True):
        src.offer((int(ts) - t0) / 1e9, value if math.isfinite(value) else math.nan)
    t = data.t
    inc = np.zeros(len(t))
    for k in range(1, len(t)):
        inc[k] = sum(0.5 * (r0 + r1) * (b - a)
                     for a, b, r0, r1 in src.segments(float(t[k - 1]), float(t[k])))
    return np.cumsum(inc)
