"""Canonical CDR: zero the alignment padding and drop trailing bytes of serialised messages.

``rclpy.serialization.serialize_message`` (rclpy 7.1.6 / rmw_fastrtps, Jazzy) returns a buffer
whose alignment padding bytes are *uninitialised memory* (they differ from process to process),
and for some types (e.g. ``rcl_interfaces/msg/ParameterEvent``) a length that is the estimated
size, several bytes more than the message: ``rosbags`` then refuses the message ("CDR message
size mismatch"). Readers ignore padding, so :func:`canonicalize` walks the message with its
definition, sets every padding byte to 0 and cuts the buffer where the message ends. The result
is what a CDR serialiser that zeroes padding writes, and identical messages give identical bytes.

Layout rules (XCDR1 / plain CDR as used by ROS 2 Jazzy, little endian): a 4-byte encapsulation
header, then fields in order; a primitive is aligned to its size (at most 8) relative to the
byte after the header; strings are a uint32 length (including the NUL) and the bytes;
sequences a uint32 count and the elements (primitive elements aligned only if count > 0);
fixed arrays the elements; nested messages have no alignment of their own, and a message
without fields holds one uint8 (``structure_needs_at_least_one_member``).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

from .errors import RecordingError

_PRIM_SIZE = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8,
}  # fmt: skip
_SECTION_SEP = "\n" + "=" * 80 + "\n"
_TYPE_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_/]*)(?:<=\d+)?(?:\[(<=)?(\d*)\])?$")
_U32 = struct.Struct("<I")
_HEADER = 4


class CdrLayoutError(RecordingError):
    """A definition cannot be laid out (e.g. ``wstring``) or data does not match it."""


@dataclass(frozen=True)
class _Field:
    kind: str  # "prim", "string", "struct"
    size: int  # primitive size (alignment), 0 otherwise
    ref: str  # struct type key for kind == "struct"
    count: int | None  # None: scalar, >= 0: fixed array, -1: sequence


def _key(name: str) -> str:
    """``pkg/msg/Type`` or ``pkg/Type`` -> ``pkg/Type``."""
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}" if len(parts) >= 2 else name


def _parse_fields(text: str, package: str) -> list[_Field]:
    fields: list[_Field] = []
    for raw in text.split("\n"):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        tokens = line.split(None, 2)
        if len(tokens) < 2:
            continue
        type_token, name = tokens[0], tokens[1]
        if "=" in name or (len(tokens) > 2 and tokens[2].startswith("=")):
            continue  # constant
        match = _TYPE_RE.match(type_token)
        if not match:
            msg = f"cannot parse field type {type_token!r}"
            raise CdrLayoutError(msg)
        base, bounded, length = match.groups()
        if "[" not in type_token:
            count = None
        elif bounded or length == "":
            count = -1
        else:
            count = int(length)
        if base in _PRIM_SIZE:
            fields.append(_Field("prim", _PRIM_SIZE[base], "", count))
        elif base == "string":
            fields.append(_Field("string", 0, "", count))
        elif base == "wstring":
            msg = "wstring fields are not supported"
            raise CdrLayoutError(msg)
        else:
            ref = _key(base) if "/" in base else f"{package}/{base}"
            fields.append(_Field("struct", 0, ref, count))
    if not fields:
        fields.append(_Field("prim", 1, "", None))
    return fields


class CdrLayout:
    """Layout of one message type, built from its rosbag2 schema text (see ``schema.py``)."""

    def __init__(self, msg_type: str, schema_text: str) -> None:
        self.msg_type = msg_type
        self._types: dict[str, list[_Field]] = {}
        sections = schema_text.split(_SECTION_SEP)
        root = _key(msg_type)
        self._root = root
        self._types[root] = _parse_fields(sections[0], root.split("/")[0])
        for section in sections[1:]:
            head, _, body = section.partition("\n")
            if not head.startswith("MSG: "):
                msg = f"unsupported schema section {head!r} in {msg_type}"
                raise CdrLayoutError(msg)
            name = _key(head[5:].strip())
            self._types[name] = _parse_fields(body, name.split("/")[0])
        for fields in list(self._types.values()):
            for f in fields:
                if f.kind == "struct" and f.ref not in self._types:
                    alt = "std_msgs/Header" if f.ref.endswith("/Header") else None
                    if alt is None or alt not in self._types:
                        msg = f"{msg_type}: no definition for nested type {f.ref}"
                        raise CdrLayoutError(msg)

    def canonicalize(self, data: bytes | bytearray | memoryview) -> bytes:
        """Return ``data`` with padding zeroed and cut at the end of the message.

        Raises:
            CdrLayoutError: Not little-endian CDR, or the bytes do not fit the definition.
        """
        buf = bytes(data)
        if len(buf) < _HEADER or buf[0] != 0 or buf[1] not in (0x01, 0x03):
            msg = f"{self.msg_type}: not little-endian CDR (header {buf[:4].hex()})"
            raise CdrLayoutError(msg)
        pads: list[tuple[int, int]] = []
        try:
            end = self._walk(buf, _HEADER, self._root, pads)
        except (struct.error, IndexError) as exc:
            msg = f"{self.msg_type}: data does not match the definition ({exc})"
            raise CdrLayoutError(msg) from None
        if end > len(buf):
            msg = f"{self.msg_type}: data is {len(buf)} bytes, the message needs {end}"
            raise CdrLayoutError(msg)
        if not pads and end == len(buf):
            return buf
        out = bytearray(buf[:end])
        for start, stop in pads:
            out[start:stop] = bytes(stop - start)
        return bytes(out)

    def _fields(self, key: str) -> list[_Field]:
        fields = self._types.get(key)
        if fields is None:
            fields = self._types["std_msgs/Header"]
        return fields

    def _walk(self, buf: bytes, pos: int, key: str, pads: list[tuple[int, int]]) -> int:
        size_limit = len(buf)
        for f in self._fields(key):
            if f.kind == "prim":
                if f.count == -1:
                    pos, n = _count(buf, pos, f, pads)
                    if n:
                        pos = _align(pos, f.size, pads)
                        pos += n * f.size
                else:
                    pos = _align(pos, f.size, pads)
                    pos += f.size * (1 if f.count is None else f.count)
            elif f.kind == "string":
                pos, n = _count(buf, pos, f, pads)
                for _ in range(n):
                    pos = _align(pos, 4, pads)
                    (length,) = _U32.unpack_from(buf, pos)
                    pos += 4 + length
                    if pos > size_limit:
                        raise IndexError("string runs past the end")
            else:
                pos, n = _count(buf, pos, f, pads)
                if n > size_limit:
                    raise IndexError("sequence longer than the data")
                for _ in range(n):
                    pos = self._walk(buf, pos, f.ref, pads)
            if pos > size_limit:
                raise IndexError("field runs past the end")
        return pos


def _count(buf: bytes, pos: int, f: _Field, pads: list[tuple[int, int]]) -> tuple[int, int]:
    """(position after the count, element count) of field ``f``: a 4-aligned uint32 prefix
    for a sequence (count -1), else the fixed array length (1 for a scalar)."""
    if f.count == -1:
        pos = _align(pos, 4, pads)
        (n,) = _U32.unpack_from(buf, pos)
        return pos + 4, n
    return pos, 1 if f.count is None else f.count


def _align(pos: int, alignment: int, pads: list[tuple[int, int]]) -> int:
    if alignment <= 1:
        return pos
    rel = pos - _HEADER
    pad = (-rel) % alignment
    if pad:
        pads.append((pos, pos + pad))
    return pos + pad
