"""Record rosbag2 bags (MCAP storage) from Python, without a ROS graph.

A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` (ROS 2 CDR messages, ``ros2msg``
schemas, profile ``ros2``, chunked and indexed) and ``metadata.yaml`` (rosbag2 format version 9,
as written by ROS 2 Jazzy). ``ros2 bag info/play``, the ``rosbags`` library and the ``mcap``
tools read it. Nothing here calls ``rclpy.init`` or creates a node: messages are serialised with
``rclpy.serialization.serialize_message`` only.

Writing::

    from mrig_sim.recording import BagWriter, unique_bag_path

    with BagWriter(unique_bag_path("runs/gyro"), custom_data={"seed": "42"}) as bag:
        bag.add_topic("/imu", "sensor_msgs/msg/Imu")                 # reliable, keep_last 10
        bag.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", qos="transient_local")
        bag.write("/imu", imu_msg, stamp_ns)                          # log time, ns
        bag.flush()                                                   # optional, see below

Crash safety and recovery: finished chunks (``chunk_size`` bytes, or whatever was written
before :meth:`BagWriter.flush`) reach the OS immediately, so a writer killed with SIGKILL leaves
an MCAP whose complete chunks are intact, but no summary and no ``metadata.yaml``. Run::

    python -m mrig_sim.recording <bag_dir>      # or recover_bag(bag_dir) -> count

:func:`recover_bag` reads the MCAP up to the last complete, CRC-valid record, rewrites a complete
MCAP (the original is kept as ``<name>_0.mcap.truncated``) and writes ``metadata.yaml``,
including the ``custom_data`` the writer had set. It returns the number of messages recovered.

Determinism: messages are stored as *canonical* CDR (padding bytes zeroed, trailing bytes cut;
:mod:`.cdr`), because ``serialize_message`` leaves uninitialised memory in the padding and, for
some types, extra bytes at the end that make ``rosbags`` reject the message. No wall-clock time
is written anywhere, so identical writes give byte-identical files.

Modules: :mod:`.writer` (BagWriter), :mod:`.recover`, :mod:`.schema` (message definitions and
type hashes), :mod:`.cdr` (canonical CDR), :mod:`.qos` (offered QoS profiles),
:mod:`.metadata` (metadata.yaml), :mod:`.errors`.
"""

from __future__ import annotations

from .cdr import CdrLayout, CdrLayoutError
from .errors import (
    BagClosedError,
    BagExistsError,
    InvalidArgumentError,
    MessageTypeMismatchError,
    RecordingError,
    RecoveryError,
    TopicConflictError,
    UnknownMessageTypeError,
    UnknownTopicError,
)
from .qos import QOS_PRESETS, QosProfile
from .recover import recover_bag
from .schema import MessageDefinition, get_message_definition
from .writer import BagWriter, mcap_file_name, unique_bag_path

__all__ = [
    "QOS_PRESETS",
    "BagClosedError",
    "BagExistsError",
    "BagWriter",
    "CdrLayout",
    "CdrLayoutError",
    "InvalidArgumentError",
    "MessageDefinition",
    "MessageTypeMismatchError",
    "QosProfile",
    "RecordingError",
    "RecoveryError",
    "TopicConflictError",
    "UnknownMessageTypeError",
    "UnknownTopicError",
    "get_message_definition",
    "mcap_file_name",
    "recover_bag",
    "unique_bag_path",
]
