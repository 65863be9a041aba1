"""CDR payloads of many stamped messages at once, straight from numpy arrays.

The gyro's per-step messages (``sensor_msgs/msg/Imu``, ``geometry_msgs/msg/Vector3Stamped``,
``geometry_msgs/msg/QuaternionStamped``) are a ``std_msgs/Header`` followed only by float64
fields. For one ``frame_id`` their CDR is therefore a fixed byte string in which only the
stamp (bytes 4-12: int32 sec, uint32 nanosec after the 4-byte encapsulation header) and the
float64 tail (the last ``8 k`` bytes, 8-aligned, no padding in between) change. The same
holds for ``resonator/control`` (``std_msgs/msg/Float64MultiArray`` with its fixed layout
label, :mod:`mrig_sim.sensor.control_row`): there only the ``data`` tail changes (no stamp).

:class:`StampedLayout` takes that fixed string from the rosbags typestore (its serialiser
writes zeroed padding), then fills a whole block of messages with numpy: a (n, size) byte array,
the stamps and the floats written as columns. ``test_recording`` checks every payload against
``TYPESTORE.serialize_cdr`` of the same message.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mrig_sim.sensor.control_row import CONTROL_LABEL, CONTROL_NAMES

from .typestore import TYPESTORE

NS = 1_000_000_000

#: float64 fields after the header, in CDR order (the row layout of :meth:`StampedLayout.build`)
FLOAT_FIELDS: dict[str, tuple[str, ...]] = {
    "sensor_msgs/msg/Imu": (
        *(f"orientation.{c}" for c in "xyzw"),
        *(f"orientation_covariance[{i}]" for i in range(9)),
        *(f"angular_velocity.{c}" for c in "xyz"),
        *(f"angular_velocity_covariance[{i}]" for i in range(9)),
        *(f"linear_acceleration.{c}" for c in "xyz"),
        *(f"linear_acceleration_covariance[{i}]" for i in range(9)),
    ),
    "geometry_msgs/msg/Vector3Stamped": ("vector.x", "vector.y", "vector.z"),
    "geometry_msgs/msg/QuaternionStamped": tuple(f"quaternion.{c}" for c in "xyzw"),
    # resonator/control: no header (frame_id and stamp unused), a fixed layout label
    "std_msgs/msg/Float64MultiArray": tuple(f"data[{i}]" for i in range(len(CONTROL_NAMES))),
}
#: types without a std_msgs/Header: :meth:`StampedLayout.build` writes no stamp
UNSTAMPED = frozenset({"std_msgs/msg/Float64MultiArray"})


def _zero_message(msg_type: str, frame_id: str):
    """A typestore message of ``msg_type`` with every float zero and ``frame_id`` set."""
    ts = TYPESTORE.types
    if msg_type == "std_msgs/msg/Float64MultiArray":
        size = len(CONTROL_NAMES)
        dim = ts["std_msgs/msg/MultiArrayDimension"](label=CONTROL_LABEL, size=size,
                                                      stride=size)
        return ts[msg_type](layout=ts["std_msgs/msg/MultiArrayLayout"](dim=[dim],
                                                                        data_offset=0),
                            data=np.zeros(size, dtype=np.float64))
    header = ts["std_msgs/msg/Header"](stamp=ts["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                      frame_id=frame_id)
    if msg_type == "sensor_msgs/msg/Imu":
        quat = ts["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0)
        vec = ts["geometry_msgs/msg/Vector3"]

        def cov():
            return np.zeros(9, dtype=np.float64)

        return ts[msg_type](header=header, orientation=quat, orientation_covariance=cov(),
                            angular_velocity=vec(x=0.0, y=0.0, z=0.0),
                            angular_velocity_covariance=cov(),
                            linear_acceleration=vec(x=0.0, y=0.0, z=0.0),
                            linear_acceleration_covariance=cov())
    if msg_type == "geometry_msgs/msg/Vector3Stamped":
        return ts[msg_type](header=header, vector=ts["geometry_msgs/msg/Vector3"](
            x=0.0, y=0.0, z=0.0))
    if msg_type == "geometry_msgs/msg/QuaternionStamped":
        return ts[msg_type](header=header, quaternion=ts["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=0.0, w=0.0))
    msg = f"no fixed payload layout for {msg_type!r}; use one of {sorted(FLOAT_FIELDS)}"
    raise ValueError(msg)


@dataclass(frozen=True)
class StampedLayout:
    """Fixed CDR layout of one stamped float64 message type for one ``frame_id``."""

    msg_type: str
    frame_id: str
    template: np.ndarray      # uint8, the zero message (stamp 0, floats 0)
    floats: int               # number of float64 fields in the tail

    @classmethod
    def of(cls, msg_type: str, frame_id: str) -> StampedLayout:
        """The layout of ``msg_type`` with ``frame_id`` (see the module docstring)."""
        data = bytes(TYPESTORE.serialize_cdr(_zero_message(msg_type, frame_id), msg_type))
        floats = len(FLOAT_FIELDS[msg_type])
        if (len(data) - 8 * floats) % 8 != 4:      # the tail is 8-aligned after the 4-byte
            msg = f"unexpected CDR layout of {msg_type}"          # encapsulation header
            raise ValueError(msg)
        return cls(msg_type, frame_id, np.frombuffer(data, dtype=np.uint8).copy(), floats)

    @property
    def size(self) -> int:
        """Bytes of one payload."""
        return int(self.template.size)

    def build(self, stamps_ns: np.ndarray, values: np.ndarray) -> list[bytes]:
        """Payloads of ``n`` messages: ``stamps_ns`` (n,) int64 [ns], ``values`` (n, floats) in
        the order of :data:`FLOAT_FIELDS`. Non-finite values are stored as given (the callers
        replace them first)."""
        block = self.build_block(stamps_ns, values)
        size = self.size
        raw = block.tobytes()
        return [raw[i:i + size] for i in range(0, len(raw), size)]

    def build_block(self, stamps_ns: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The payloads of :meth:`build` as one (n, size) uint8 array (row i: message i)."""
        t = np.asarray(stamps_ns, dtype=np.int64)
        vals = np.ascontiguousarray(values, dtype="<f8").reshape(len(t), self.floats)
        n, size = len(t), self.size
        block = np.empty((n, size), dtype=np.uint8)
        block[:] = self.template
        if self.msg_type not in UNSTAMPED:
            stamp = np.empty((n, 2), dtype="<u4")
            stamp[:, 0] = (t // NS).astype("<i4").view("<u4")
            stamp[:, 1] = (t % NS).astype("<u4")
            block[:, 4:12] = stamp.view(np.uint8).reshape(n, 8)
        block[:, size - 8 * self.floats:] = vals.view(np.uint8).reshape(n, 8 * self.floats)
        return block
