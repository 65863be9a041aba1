"""The node's rosbag2 (MCAP) recording: a thin layer over :class:`mrig_sim.recording.BagWriter`.

What a bag from the node holds:

* every message the node publishes (``imu``, ``resonator/*``, ``/diagnostics``) with its
  header stamp as log time, on the fully qualified (namespaced, remapped) topic names;
* the input rate messages as received (topic ``angular_rate``, the configured type; log time =
  arrival on the node clock), including dropped ones;
* ``/parameter_events`` (``rcl_interfaces/msg/ParameterEvent``): one event with every
  parameter as ``new_parameters`` when the bag opens, then one per accepted change;
* ``custom_data``: ``parameters`` (JSON of the full parameter set at the start), ``seed``,
  ``package_version``, ``mrig_sim_source`` = ``node``, ``node_name``.

The bag is flushed once a second (each flush ends an MCAP chunk), so a SIGKILL loses at most
the last second; ``python -m mrig_sim.recording BAG_DIR`` recovers the rest.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path

import mrig_sim
from mrig_sim.recording import BagWriter

from .messages import PARAMETER_EVENTS, TOPICS, TopicSpec, parameter_event_message
from .parameters import parameters_json


def default_bag_path(now: float | None = None) -> Path:
    """``mrig_gyro_<YYYYmmdd_HHMMSS>`` in the working directory."""
    return Path(time.strftime("mrig_gyro_%Y%m%d_%H%M%S", time.localtime(now)))


class NodeRecorder:
    """One open bag of the node (create with :meth:`open`)."""

    def __init__(self, writer: BagWriter, topic_names: Mapping[str, str], node_name: str) -> None:
        self.writer = writer
        self.names = dict(topic_names)
        self.node_name = node_name
        self.input_topic: str | None = None
        self.counts: dict[str, int] = {}

    @classmethod
    def open(cls, path: str, params: Mapping[str, object], topic_names: Mapping[str, str],
             node_name: str, t_ns: int, extra_custom: Mapping[str, str] | None = None
             ) -> NodeRecorder:
        """Create the bag (``path`` '' -> default name; taken -> ``_1``, ``_2``...)."""
        target = Path(path) if path else default_bag_path()
        custom = {
            "parameters": parameters_json(params),
            "seed": str(params["seed"]),
            "package_version": mrig_sim.__version__,
            "mrig_sim_source": "node",
            "node_name": node_name,
        }
        custom.update(extra_custom or {})
        writer = BagWriter.create_unique(target, custom_data=custom)
        rec = cls(writer, topic_names, node_name)
        for key, spec in TOPICS.items():
            writer.add_topic(rec.names[key], spec.type_name, spec.bag_qos())
        writer.add_topic(PARAMETER_EVENTS.name, PARAMETER_EVENTS.type_name,
                         PARAMETER_EVENTS.bag_qos())
        rec.write_parameter_event(t_ns, new=dict(params))
        return rec

    @property
    def path(self) -> Path:
        return self.writer.path

    def set_input(self, topic: str, spec: TopicSpec) -> None:
        """Register the input topic (once; its type cannot change within a bag)."""
        self.writer.add_topic(topic, spec.type_name, spec.bag_qos())
        self.input_topic = topic

    def write(self, key: str, msg, t_ns: int) -> None:
        self.writer.write(self.names[key], msg, t_ns)
        self.counts[key] = self.counts.get(key, 0) + 1

    def write_serialized(self, key: str, data: bytes, t_ns: int) -> None:
        """CDR bytes of ``key``'s type (from ``rclpy.serialization.serialize_message``)."""
        self.writer.write_serialized(self.names[key], data, t_ns)
        self.counts[key] = self.counts.get(key, 0) + 1

    def write_input(self, msg, t_ns: int) -> None:
        if self.input_topic is not None:
            self.writer.write(self.input_topic, msg, t_ns)

    def write_parameter_event(self, t_ns: int, changed: Mapping[str, object] | None = None,
                              new: Mapping[str, object] | None = None) -> None:
        self.writer.write(PARAMETER_EVENTS.name,
                          parameter_event_message(self.node_name, t_ns, changed, new), t_ns)

    def flush(self) -> None:
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
