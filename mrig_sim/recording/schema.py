"""ROS 2 message definitions (MCAP schemas) as rosbag2 writes them.

rosbag2's MCAP plugin stores, per message type, the root ``.msg`` text followed by every
dependency, depth first, each dependency list in sorted order and each type once::

    <root .msg text>
    ================================================================================
    MSG: std_msgs/Header
    <Header.msg text>
    ...

Dependency names are written as in the ``.msg`` files (``std_msgs/Header``, no ``/msg/``);
a type without a package is in the package of the file that uses it. The ``.msg`` files are
looked up in ``<prefix>/share/<package>/msg/<Type>.msg`` for every prefix in
``AMENT_PREFIX_PATH`` and then ``sys.prefix`` (a venv with ROS wheels is an ament prefix).
The type hash (``RIHS01_...``) is read from the sibling ``<Type>.json`` (``type_hashes``).
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .errors import InvalidArgumentError, UnknownMessageTypeError

#: Schema encoding for ``.msg`` definitions.
SCHEMA_ENCODING = "ros2msg"

_DELIMITER = "=" * 80 + "\n"
_TYPENAME_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
# Same expression as rosbag2_storage_mcap's MSG_FIELD_TYPE_REGEX (field type at a line start).
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
# rosbag2 lists these; ``wstring`` is added here (rosbag2 would fall back to IDL on it).
_PRIMITIVES = frozenset(
    {
        "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
        "int32", "uint32", "int64", "uint64", "string", "wstring",
    }
)  # fmt: skip
_MAX_DEPTH = 50


@dataclass(frozen=True)
class MessageDefinition:
    """Everything a bag needs to describe one message type.

    Attributes:
        msg_type: Full type name, ``package/msg/Type``.
        text: Concatenated ``.msg`` definition (MCAP schema data, UTF-8).
        encoding: Schema encoding, always ``ros2msg``.
        type_hash: ``RIHS01_<sha256 hex>`` from the type's ``.json``; ``""`` if not installed.
        msg_path: The root ``.msg`` file used.
    """

    msg_type: str
    text: str
    encoding: str
    type_hash: str
    msg_path: Path


def normalize_type_name(msg_type: str) -> str:
    """Return ``package/msg/Type`` for ``package/msg/Type`` or ``package/Type``."""
    if not isinstance(msg_type, str):
        msg = f"message type must be a str like 'sensor_msgs/msg/Imu', got {msg_type!r}"
        raise InvalidArgumentError(msg)
    match = _TYPENAME_RE.match(msg_type)
    if not match:
        msg = f"message type {msg_type!r} is not of the form 'package/msg/Type'"
        raise InvalidArgumentError(msg)
    package, namespace, name = match.groups()
    return f"{package}/{(namespace or 'msg/')}{name}"


def share_prefixes() -> list[Path]:
    """Ament prefixes searched for ``share/<pkg>``: AMENT_PREFIX_PATH entries, then sys.prefix."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    seen: list[Path] = []
    for prefix in prefixes:
        path = Path(prefix)
        if path not in seen:
            seen.append(path)
    return seen


def _find_file(package: str, namespace: str, name: str, suffix: str,
               prefixes: tuple[Path, ...]) -> Path | None:  # fmt: skip
    for prefix in prefixes:
        candidate = prefix / "share" / package / namespace / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    return None


def _split(type_name: str) -> tuple[str, str, str]:
    match = _TYPENAME_RE.match(type_name)
    if not match:
        msg = f"type name {type_name!r} is not understood (expected 'package/Type')"
        raise UnknownMessageTypeError(msg)
    package, namespace, name = match.groups()
    return package, (namespace or "msg/").rstrip("/"), name


def parse_dependencies(text: str, package: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, sorted, as rosbag2 resolves them."""
    deps: set[str] = set()
    for match in _FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)


def _load_text(type_name: str, prefixes: tuple[Path, ...], root: str) -> tuple[str, Path]:
    package, namespace, name = _split(type_name)
    path = _find_file(package, namespace, name, ".msg", prefixes)
    if path is None:
        searched = ", ".join(str(p / "share" / package / namespace) for p in prefixes)
        what = "" if type_name == root else f" (needed by {root})"
        msg = (
            f"no message definition for {type_name!r}{what}: {name}.msg not found in "
            f"{searched}; is the package installed in this environment?"
        )
        raise UnknownMessageTypeError(msg)
    return path.read_bytes().decode("utf-8"), path


def _type_hash(msg_type: str, msg_path: Path) -> str:
    json_path = msg_path.with_suffix(".json")
    try:
        data = json.loads(json_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == msg_type:
            return str(entry.get("hash_string", ""))
    return ""


@lru_cache(maxsize=256)
def _cached_definition(msg_type: str, prefixes: tuple[Path, ...]) -> MessageDefinition:
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            msg = f"reached max recursion depth resolving definition of {msg_type}"
            raise UnknownMessageTypeError(msg)
        text, _ = _load_text(type_name, prefixes, msg_type)
        result = text
        package = _split(type_name)[0]
        for dep in parse_dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + _DELIMITER + f"MSG: {dep}\n" + append(dep, depth - 1)
        return result

    _, root_path = _load_text(msg_type, prefixes, msg_type)
    full_text = append(msg_type, _MAX_DEPTH)
    return MessageDefinition(
        msg_type=msg_type,
        text=full_text,
        encoding=SCHEMA_ENCODING,
        type_hash=_type_hash(msg_type, root_path),
        msg_path=root_path,
    )


def get_message_definition(msg_type: str, prefixes: list[Path] | None = None) -> MessageDefinition:
    """Build the rosbag2-style definition of ``msg_type`` (e.g. ``"sensor_msgs/msg/Imu"``).

    Args:
        msg_type: ``package/msg/Type`` (``package/Type`` is accepted and normalised).
        prefixes: Ament prefixes to search; default :func:`share_prefixes`.

    Raises:
        UnknownMessageTypeError: The ``.msg`` of the type or of a dependency is not installed.
        InvalidArgumentError: The name is malformed.
    """
    full = normalize_type_name(msg_type)
    search = tuple(prefixes) if prefixes is not None else tuple(share_prefixes())
    return _cached_definition(full, search)
