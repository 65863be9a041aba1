"""The node's Imu as CDR bytes built from its float row, for ``Publisher.publish(bytes)``.

rclpy publishes ``bytes`` as an already serialised message (``publish_raw``), skipping the
conversion of the Python message object to C and its serialisation: at 1 kHz that and filling
the message object (:func:`~mrig_sim.node.messages.fill_imu`, ~15 us) cost ~3 % of a core more
than packing the 37 floats of :func:`~mrig_sim.node.messages.imu_row` into a fixed byte string.

The byte string is the recorder's: :class:`mrig_sim.recording.StampedLayout` (the rosbags
typestore's CDR of the zero message with ``frame_id``, zeroed padding), the stamp at bytes
4-12 (int32 sec, uint32 nanosec) and the floats as its tail -- so a published Imu and the one
in the bag are the same bytes. ``test_node_units`` checks them against
``rclpy.serialization`` of :func:`~mrig_sim.node.messages.imu_message`.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from mrig_sim.recording import StampedLayout

IMU_TYPE = "sensor_msgs/msg/Imu"
NS = 1_000_000_000
_STAMP = struct.Struct("<iI")
_FLOATS = 37
_ROW = struct.Struct(f"<{_FLOATS}d")


class ImuPayload:
    """CDR of one Imu from (stamp [ns], frame_id, :func:`imu_row`); the layout is cached per
    ``frame_id``."""

    def __init__(self) -> None:
        self._frame_id: str | None = None
        self._head = b""
        self._middle = b""

    def _layout(self, frame_id: str) -> None:
        layout = StampedLayout.of(IMU_TYPE, frame_id)
        if layout.floats != _FLOATS:
            msg = f"unexpected Imu layout: {layout.floats} float64 fields"
            raise ValueError(msg)
        data = layout.template.tobytes()
        self._head = data[:4]
        self._middle = data[12:layout.size - 8 * _FLOATS]
        self._frame_id = frame_id

    def build(self, t_ns: int, frame_id: str, row: Sequence[float]) -> bytes:
        """The serialised Imu stamped ``t_ns`` (>= 0) with the 37 floats of ``row``."""
        if frame_id != self._frame_id:
            self._layout(frame_id)
        sec, nanosec = divmod(max(0, int(t_ns)), NS)
        return b"".join((self._head, _STAMP.pack(sec, nanosec), self._middle, _ROW.pack(*row)))
