"""Message types of a bag through the ``rosbags`` typestore (ROS 2 Jazzy): definitions, type
hashes and CDR serialisation with zeroed padding.

rclpy's ``serialize_message`` leaves whatever was in reused memory in the CDR padding bytes, so
two runs would give different bytes for the same message. :func:`canonical_cdr` turns such
bytes into the typestore's serialisation of the same message (every padding byte zero), which
is what the bag stores: identical messages give identical bytes in every process.
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any

from rosbags.typesys import Stores, get_typestore

from .errors import InvalidArgumentError, UnknownMessageTypeError

#: the typestore every bag of this package uses (ROS 2 Jazzy message definitions)
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def normalize_type_name(msg_type: str) -> str:
    """``package/msg/Type`` for ``package/msg/Type`` or ``package/Type``."""
    if not isinstance(msg_type, str) or msg_type.count("/") not in (1, 2) or " " in msg_type:
        msg = f"message type {msg_type!r} is not of the form 'package/msg/Type'"
        raise InvalidArgumentError(msg)
    parts = msg_type.split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if not all(p and (p[0].isalpha()) for p in parts):
        msg = f"message type {msg_type!r} is not of the form 'package/msg/Type'"
        raise InvalidArgumentError(msg)
    return "/".join(parts)


@lru_cache(maxsize=256)
def message_definition(msg_type: str) -> tuple[str, str]:
    """(``ros2msg`` definition text, ``RIHS01_...`` type hash) of ``msg_type``.

    Raises:
        UnknownMessageTypeError: The type is not in the Jazzy typestore.
        InvalidArgumentError: The name is malformed.
    """
    full = normalize_type_name(msg_type)
    if full not in TYPESTORE.fielddefs:
        msg = f"unknown message type {full!r}: not in the ROS 2 Jazzy typestore of rosbags"
        raise UnknownMessageTypeError(msg)
    text, _ = TYPESTORE.generate_msgdef(full, ros_version=2)
    return text, TYPESTORE.hash_rihs01(full)


def canonical_cdr(data: bytes | bytearray | memoryview, msg_type: str) -> bytes:
    """CDR of ``data`` (a little-endian CDR message of ``msg_type``) with zeroed padding.

    Bytes after the message are dropped: rclpy appends some for a few types (e.g.
    ``rcl_interfaces/msg/ParameterEvent``), which ``TYPESTORE.deserialize_cdr`` refuses; the
    typestore's per-type deserialiser (``get_msgdef``) reads the message and reports where it
    ends.

    Raises:
        InvalidArgumentError: ``data`` is not a little-endian CDR message of ``msg_type``.
    """
    raw = bytes(data)
    if len(raw) < 4 or raw[:2] != b"\x00\x01":
        msg = f"not a little-endian CDR message of {msg_type} ({len(raw)} bytes)"
        raise InvalidArgumentError(msg)
    msgdef = TYPESTORE.get_msgdef(msg_type)
    try:
        message, _ = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, TYPESTORE)
    except (struct.error, UnicodeDecodeError, ValueError, IndexError) as exc:
        msg = f"not a CDR message of {msg_type}: {exc}"
        raise InvalidArgumentError(msg) from None
    return bytes(TYPESTORE.serialize_cdr(message, msg_type))


def rclpy_type_name(message: Any) -> str | None:
    """``package/msg/Type`` of an rclpy message object (None if it does not look like one)."""
    cls = type(message)
    parts = getattr(cls, "__module__", "").split(".")
    if len(parts) >= 2 and parts[1] in ("msg", "srv", "action"):
        return f"{parts[0]}/{parts[1]}/{cls.__name__}"
    return None


def rclpy_to_cdr(message: Any, msg_type: str) -> bytes:
    """Canonical CDR of an rclpy message (``rclpy.serialization`` only; no ``rclpy.init``)."""
    from rclpy.serialization import serialize_message  # noqa: PLC0415  (lazy: rclpy optional)

    return canonical_cdr(serialize_message(message), msg_type)
