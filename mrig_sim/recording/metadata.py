"""``metadata.yaml`` of a rosbag2 bag directory (format version 9, ROS 2 Jazzy).

The same mapping (without the top-level ``rosbag2_bagfile_information`` key) is also stored in
the MCAP file as a Metadata record named ``rosbag2`` with the key ``serialized_metadata``, as
rosbag2's MCAP plugin does; rosbag2 uses it to know that channel QoS strings are version 9.

All times are integer nanoseconds (log time of the messages). Nothing else time dependent
(no wall-clock time, host or user name) is written, so the output is a function of the messages,
the topics, the file name and ``custom_data``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._yaml import RawYaml, dump

#: rosbag2 metadata format version written (Jazzy).
BAG_VERSION = 9
#: ``ros_distro`` field.
ROS_DISTRO = "jazzy"
#: Storage plugin identifier.
STORAGE_IDENTIFIER = "mcap"
#: Name of the file next to the MCAP.
METADATA_FILENAME = "metadata.yaml"


@dataclass
class TopicSummary:
    """One topic of a bag, as listed in ``topics_with_message_count``.

    Attributes:
        name: Fully qualified topic name.
        msg_type: ``package/msg/Type``.
        offered_qos_profiles: The YAML text stored in the channel metadata (kept verbatim so
            that ``metadata.yaml`` parses to exactly the same profiles).
        type_description_hash: ``RIHS01_...`` or ``""``.
        message_count: Messages on the topic.
        serialization_format: Always ``cdr`` here.
    """

    name: str
    msg_type: str
    offered_qos_profiles: str
    type_description_hash: str
    message_count: int = 0
    serialization_format: str = "cdr"


def bag_info(
    *,
    relative_file: str,
    topics: list[TopicSummary],
    start_ns: int | None,
    end_ns: int | None,
    custom_data: dict[str, str],
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping (key order as rosbag2 writes it).

    Args:
        relative_file: Storage file name inside the bag directory (``<bag>_0.mcap``).
        topics: Topics with counts.
        start_ns: Smallest message log time (ns), None when there are no messages.
        end_ns: Largest message log time (ns), None when there are no messages.
        custom_data: String map stored as ``custom_data`` (None in YAML when empty).
    """
    count = sum(t.message_count for t in topics)
    start = start_ns if (start_ns is not None and count) else 0
    duration = (end_ns - start_ns) if (start_ns is not None and end_ns is not None and count) else 0
    return {
        "version": BAG_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msg_type,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": RawYaml(t.offered_qos_profiles),
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [relative_file],
        "files": [
            {
                "path": relative_file,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }
        ],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }


def serialized_metadata(info: dict[str, Any]) -> str:
    """YAML of the bag info mapping alone (the MCAP ``rosbag2`` metadata record value)."""
    return dump(info)


def metadata_yaml(info: dict[str, Any]) -> str:
    """Full ``metadata.yaml`` text."""
    return dump({"rosbag2_bagfile_information": info}) + "\n"


def write_metadata_atomic(bag_dir: Path, text: str) -> Path:
    """Write ``metadata.yaml`` via a temporary file, fsync and rename (never a partial file)."""
    target = bag_dir / METADATA_FILENAME
    tmp = bag_dir / f".{METADATA_FILENAME}.tmp"
    data = text.encode("utf-8")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, target)
    _fsync_dir(bag_dir)
    return target


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
