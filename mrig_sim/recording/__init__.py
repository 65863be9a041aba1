"""Record rosbag2 bags (MCAP storage) from Python, without a ROS graph.

A bag is a directory ``<name>/`` holding ``<name>.mcap`` (ROS 2 CDR messages, ``ros2msg``
schemas, profile ``ros2``, zstd chunks, indexed) and ``metadata.yaml`` (rosbag2 format version
9), written by ``rosbags``' rosbag2 Writer with its MCAP storage; messages are serialised by the
rosbags typestore (ROS 2 Jazzy), whose CDR has zeroed padding. ``ros2 bag``, ``rosbags`` and the
``mcap`` tools read it. Nothing here calls ``rclpy.init``.

Writing::

    from mrig_sim.recording import BagWriter, unique_bag_path

    with BagWriter(unique_bag_path("runs/gyro"), custom_data={"seed": "42"}) as bag:
        bag.add_topic("/imu", "sensor_msgs/msg/Imu")                 # reliable, keep_last 10
        bag.write("/imu", imu_msg, stamp_ns)          # an rclpy or rosbags message; log time ns
        bag.write_many("/imu", payloads, stamps_ns)   # CDR built by recording.payloads
        bag.flush()                                   # end the chunk: durable after SIGKILL

Crash safety and recovery: each finished chunk reaches the OS at once, so a writer killed with
SIGKILL leaves an MCAP whose complete chunks are intact, but no summary and no
``metadata.yaml``. Run::

    python -m mrig_sim.recording <bag_dir>      # or recover_bag(bag_dir) -> count

Determinism: no wall-clock time is written anywhere, and the typestore writes zeroed CDR padding
(rclpy's serialiser leaves uninitialised bytes there), so identical writes give byte-identical
files.

Modules: :mod:`.writer` (BagWriter, the parts rosbags' Writer does not do), :mod:`.recover`,
:mod:`.typestore` (definitions, type hashes, canonical CDR), :mod:`.payloads` (CDR of message
blocks from numpy arrays), :mod:`.qos` (offered QoS profiles), :mod:`.batch` (offline runs),
:mod:`.errors`.
"""

from __future__ import annotations

from .errors import (
    BagClosedError,
    BagCompleteError,
    BagExistsError,
    DiskFullError,
    InvalidArgumentError,
    MessageTypeMismatchError,
    RecordingError,
    RecoveryError,
    TopicConflictError,
    UnknownMessageTypeError,
    UnknownTopicError,
)
from .payloads import StampedLayout
from .qos import QOS_PRESETS, QosProfile
from .recover import recover_bag
from .typestore import TYPESTORE, canonical_cdr, message_definition
from .writer import BagWriter, mcap_file_name, unique_bag_path

__all__ = [
    "QOS_PRESETS",
    "TYPESTORE",
    "BagClosedError",
    "BagCompleteError",
    "BagExistsError",
    "BagWriter",
    "DiskFullError",
    "InvalidArgumentError",
    "MessageTypeMismatchError",
    "QosProfile",
    "RecordingError",
    "RecoveryError",
    "StampedLayout",
    "TopicConflictError",
    "UnknownMessageTypeError",
    "UnknownTopicError",
    "canonical_cdr",
    "mcap_file_name",
    "message_definition",
    "recover_bag",
    "unique_bag_path",
]
