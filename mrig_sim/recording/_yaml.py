"""Minimal deterministic YAML emitter for rosbag2 metadata (block style, 2-space indent).

Only what ``metadata.yaml`` and the QoS strings need: ``dict`` (insertion order kept), ``list``,
``str``, ``int``, ``bool``, ``None`` and :class:`RawYaml` (an already serialised YAML node that
is inserted verbatim, re-indented). The layout follows what yaml-cpp's emitter gives rosbag2, so
files look like the ones ``ros2 bag record`` writes. No third-party YAML library is needed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

_PLAIN_RE = re.compile(r"^[A-Za-z_/][A-Za-z0-9_./\-]*$")
_RESERVED = frozenset(
    {"true", "false", "yes", "no", "on", "off", "y", "n", "null", "nan", "inf", "~"}
)


@dataclass(frozen=True)
class RawYaml:
    """A YAML node given as text (e.g. a QoS list taken from an MCAP channel)."""

    text: str


def quote(value: str) -> str:
    """Return ``value`` as a YAML scalar: plain when unambiguous, else double-quoted."""
    if _PLAIN_RE.match(value) and value.lower() not in _RESERVED:
        return value
    out = ['"']
    for char in value:
        code = ord(char)
        if char == '"':
            out.append('\\"')
        elif char == "\\":
            out.append("\\\\")
        elif char == "\n":
            out.append("\\n")
        elif char == "\t":
            out.append("\\t")
        elif code < 0x20 or 0x7F <= code <= 0x9F:
            out.append(f"\\x{code:02x}")
        elif code in (0x2028, 0x2029, 0xFEFF) or 0xD800 <= code <= 0xDFFF:
            out.append(f"\\u{code:04x}")
        else:
            out.append(char)
    out.append('"')
    return "".join(out)


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return quote(value)
    msg = f"cannot emit {type(value).__name__} as YAML"
    raise TypeError(msg)


def _is_block(value: Any) -> bool:
    return isinstance(value, RawYaml) or (isinstance(value, (dict, list)) and len(value) > 0)


def _raw_lines(raw: RawYaml, indent: int) -> list[str]:
    text = raw.text.strip("\n")
    if not text.strip():
        return [" " * indent + "[]"]
    return [(" " * indent + line) if line.strip() else "" for line in text.split("\n")]


def _lines(value: Any, indent: int) -> list[str]:
    pad = " " * indent
    if isinstance(value, RawYaml):
        return _raw_lines(value, indent)
    if isinstance(value, dict):
        if not value:
            return [pad + "{}"]
        lines: list[str] = []
        for key, item in value.items():
            if _is_block(item):
                lines.append(f"{pad}{_scalar(key)}:")
                lines.extend(_lines(item, indent + 2))
            elif isinstance(item, dict):
                lines.append(f"{pad}{_scalar(key)}: {{}}")
            elif isinstance(item, list):
                lines.append(f"{pad}{_scalar(key)}: []")
            else:
                lines.append(f"{pad}{_scalar(key)}: {_scalar(item)}")
        return lines
    if isinstance(value, list):
        if not value:
            return [pad + "[]"]
        lines = []
        for item in value:
            if _is_block(item) and not isinstance(item, RawYaml):
                sub = _lines(item, indent + 2)
                sub[0] = pad + "- " + sub[0][indent + 2 :]
                lines.extend(sub)
            elif isinstance(item, RawYaml):
                msg = "RawYaml is only supported as a mapping value"
                raise TypeError(msg)
            elif isinstance(item, dict):
                lines.append(pad + "- {}")
            elif isinstance(item, list):
                lines.append(pad + "- []")
            else:
                lines.append(f"{pad}- {_scalar(item)}")
        return lines
    return [pad + _scalar(value)]


def dump(value: Any) -> str:
    """Serialise ``value`` (see module docstring) to YAML text without a trailing newline."""
    return "\n".join(_lines(value, 0))
