"""Recover a bag whose writer was killed: ``python -m mrig_sim.recording BAG_DIR``.

A killed :class:`~mrig_sim.recording.BagWriter` leaves ``<bag>/<bag>.mcap`` without summary,
footer or ``metadata.yaml``; the file holds every chunk that was complete when the process died
(the writer hands each finished chunk to the OS), possibly followed by a torn record.

:func:`recover_bag` reads the MCAP sequentially (record parsing of the ``mcap`` library),
checking each record's length against the bytes present, decompressing each chunk (and checking
its CRC where one is written; rosbags writes none), and stops at the first incomplete or
corrupt record. The messages before it are rewritten with :class:`BagWriter` (rosbags) into a
complete bag; the original is kept as ``<bag>.mcap.truncated`` (a hard link taken before the
atomic replace, so no state of the directory loses data). ``custom_data`` is restored from
``.custom_data.yaml`` (which the writer keeps while the bag is open), plus ``recovered_from``
naming the kept file.

If the MCAP turns out to be complete (the writer died after finishing it but before writing
``metadata.yaml``) it is left untouched and ``metadata.yaml`` is written from the bag info the
MCAP holds. A complete bag (with ``metadata.yaml``) is left alone: the command line says
"nothing to do" and exits 0.
"""

from __future__ import annotations

import argparse
import os
import shutil
import struct
import sys
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import BinaryIO

import yaml

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from rosbags.rosbag2.metadata import parse_qos

from .errors import BagCompleteError, RecordingError, RecoveryError
from .qos import QosProfile
from .typestore import TYPESTORE
from .writer import (
    CUSTOM_DATA_FILE,
    METADATA_FILENAME,
    BagWriter,
    _fsync_path,
    _write_atomic,
    mcap_file_name,
)

#: MCAP metadata record in which rosbag2 (and rosbags) store the bag info on close
ROSBAG2_METADATA_RECORD = "rosbag2"

_MAGIC = b"\x89MCAP0\r\n"
_TRUNCATED_SUFFIX = ".truncated"
_TMP_SUFFIX = ".recovering"


@dataclass
class _Scan:
    """What was found in the readable prefix of an MCAP file."""

    complete: bool = False
    stop_reason: str = ""
    valid_bytes: int = 0
    compression: str | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    serialized_metadata: str = ""
    messages: int = 0


def _read_exact(stream: BinaryIO, size: int) -> bytes | None:
    data = stream.read(size)
    return data if len(data) == size else None


def _records(stream: BinaryIO, scan: _Scan, file_size: int):
    """Yield (opcode, body) of complete records; record why the scan stopped in ``scan``."""
    if _read_exact(stream, 8) != _MAGIC:
        msg = "not an MCAP file (bad magic)"
        raise RecoveryError(msg)
    pos = 8
    scan.valid_bytes = pos
    while True:
        head = _read_exact(stream, 9)
        if head is None:
            scan.stop_reason = f"end of file at byte {pos}"
            return
        opcode, length = struct.unpack("<BQ", head)
        if length > file_size - pos - 9:
            scan.stop_reason = (
                f"record (opcode 0x{opcode:02x}) at byte {pos} is truncated: "
                f"{length} bytes announced, {file_size - pos - 9} present"
            )
            return
        body = _read_exact(stream, length)
        if body is None:  # pragma: no cover - file shrank while reading
            scan.stop_reason = f"record at byte {pos} is truncated"
            return
        yield opcode, body, pos
        pos += 9 + length
        scan.valid_bytes = pos
        if opcode == Opcode.FOOTER:
            scan.complete = _read_exact(stream, 8) == _MAGIC
            scan.stop_reason = "footer" if scan.complete else "footer without end magic"
            return


def _parse(record_type: type, body: bytes):
    stream = ReadDataStream(BytesIO(body))
    if record_type is Message:
        return Message.read(stream, len(body))
    return record_type.read(stream)


class _Copier:
    """Receives the recovered records, writes them to ``sink`` (if any) and counts them."""

    def __init__(self, scan: _Scan, sink: BagWriter | None) -> None:
        self.scan = scan
        self.sink = sink
        self.topics: dict[int, str] = {}

    def schema(self, schema: Schema) -> None:
        if schema.id not in self.scan.schemas and schema.id != 0:
            self.scan.schemas[schema.id] = schema

    def channel(self, channel: Channel) -> None:
        if channel.id in self.scan.channels:
            return
        self.scan.channels[channel.id] = channel
        self.scan.counts[channel.id] = 0
        schema = self.scan.schemas.get(channel.schema_id)
        if self.sink is not None and schema is not None:
            profiles = parse_qos(channel.metadata.get("offered_qos_profiles", ""))
            qos = QosProfile.from_rosbags(profiles[0]) if profiles else "reliable"
            self.sink.add_topic(channel.topic, schema.name, qos)
            self.topics[channel.id] = channel.topic

    def message(self, message: Message) -> None:
        if message.channel_id not in self.scan.channels:
            return  # a message without its channel cannot be interpreted
        scan = self.scan
        scan.counts[message.channel_id] += 1
        scan.messages += 1
        if self.sink is not None:
            self.sink.write_serialized(self.topics[message.channel_id], message.data,
                                       message.log_time)


def _check_messages(records: list, scan: _Scan) -> None:
    """Raise if a message of the chunk is not a well-formed CDR message of its channel's type.

    rosbags writes no chunk CRC: this (and zstd's frame checks) is what tells a corrupt chunk
    from a good one; a changed float inside a message goes unnoticed."""
    schemas = dict(scan.schemas)
    channels = dict(scan.channels)
    for rec in records:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            channel = channels.get(rec.channel_id)
            schema = schemas.get(channel.schema_id) if channel is not None else None
            if schema is not None and schema.name in TYPESTORE.fielddefs:
                TYPESTORE.deserialize_cdr(rec.data, schema.name)   # strict: size must match


def _scan_file(path: Path, sink: BagWriter | None) -> _Scan:
    scan = _Scan()
    copier = _Copier(scan, sink)
    size = path.stat().st_size
    with path.open("rb") as stream:
        for opcode, body, pos in _records(stream, scan, size):
            try:
                if opcode == Opcode.HEADER:
                    _parse(Header, body)
                elif opcode == Opcode.SCHEMA:
                    copier.schema(_parse(Schema, body))
                elif opcode == Opcode.CHANNEL:
                    copier.channel(_parse(Channel, body))
                elif opcode == Opcode.MESSAGE:
                    copier.message(_parse(Message, body))
                elif opcode == Opcode.CHUNK:
                    chunk: Chunk = _parse(Chunk, body)
                    records = breakup_chunk(chunk, validate_crc=True)
                    _check_messages(records, scan)
                    if scan.compression is None:
                        scan.compression = chunk.compression or "none"
                    for rec in records:
                        if isinstance(rec, Schema):
                            copier.schema(rec)
                        elif isinstance(rec, Channel):
                            copier.channel(rec)
                        elif isinstance(rec, Message):
                            copier.message(rec)
                elif opcode == Opcode.METADATA:
                    meta: Metadata = _parse(Metadata, body)
                    if meta.name == ROSBAG2_METADATA_RECORD:
                        scan.serialized_metadata = meta.metadata.get("serialized_metadata", "")
                elif opcode == Opcode.FOOTER:
                    _parse(Footer, body)
                # DataEnd, indexes, statistics, summary offsets, attachments: not rosbag2 data
                # (rosbags' writer makes no attachments); rebuilt by the new writer.
            except Exception as exc:  # any parse error ends the valid prefix
                scan.complete = False
                scan.stop_reason = f"unreadable record (opcode 0x{opcode:02x}) at byte {pos}: {exc}"
                scan.valid_bytes = pos
                break
    return scan


def _find_mcap(bag_dir: Path) -> Path:
    expected = bag_dir / mcap_file_name(bag_dir)
    if expected.is_file():
        return expected
    candidates = sorted(bag_dir.glob("*.mcap"))
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        msg = f"no .mcap file in {str(bag_dir)!r}"
    else:
        msg = f"several .mcap files in {str(bag_dir)!r}: {[c.name for c in candidates]}"
    raise RecoveryError(msg)


def _saved_custom_data(bag_dir: Path) -> dict[str, str]:
    path = bag_dir / CUSTOM_DATA_FILE
    if not path.is_file():
        return {}
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        msg = f"{str(path)!r} is unreadable: {exc}"
        raise RecoveryError(msg) from None
    return {str(k): str(v) for k, v in data.items()}


def recover_bag(path: str | Path) -> int:
    """Make a crashed bag directory complete again; return the number of messages recovered.

    Args:
        path: Bag directory written by a killed :class:`BagWriter` (no ``metadata.yaml``).

    Returns:
        Messages in the recovered bag (all messages of every complete chunk).

    Raises:
        BagCompleteError: ``metadata.yaml`` exists (the bag is complete, nothing to do).
        RecoveryError: there is no single ``.mcap``, it is not an MCAP file, or a previous
            ``.truncated`` copy is in the way.
    """
    bag_dir = Path(path)
    if not bag_dir.is_dir():
        msg = f"{str(bag_dir)!r} is not a bag directory"
        raise RecoveryError(msg)
    if (bag_dir / METADATA_FILENAME).exists():
        msg = f"{str(bag_dir)!r} has a {METADATA_FILENAME}: the bag is complete, nothing to do"
        raise BagCompleteError(msg)
    mcap_path = _find_mcap(bag_dir)
    probe = _scan_file(mcap_path, None)
    if probe.complete and probe.serialized_metadata:
        # finished MCAP, killed before metadata.yaml: the MCAP holds the bag info already
        info = yaml.safe_load(probe.serialized_metadata)
        _write_atomic(bag_dir / METADATA_FILENAME,
                      yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
        (bag_dir / CUSTOM_DATA_FILE).unlink(missing_ok=True)
        return probe.messages
    kept = mcap_path.with_name(mcap_path.name + _TRUNCATED_SUFFIX)
    if kept.exists():
        msg = f"{str(kept)!r} exists already; move it away before recovering again"
        raise RecoveryError(msg)
    custom = _saved_custom_data(bag_dir)
    custom["recovered_from"] = kept.name
    work = bag_dir / _TMP_SUFFIX
    shutil.rmtree(work, ignore_errors=True)       # left over by an interrupted recovery
    work.mkdir()
    try:
        sink = BagWriter(work / bag_dir.name, custom_data=custom,
                         compression="zstd" if probe.compression == "zstd" else "none")
        try:
            scan = _scan_file(mcap_path, sink)
        finally:
            sink.close()
        try:
            os.link(mcap_path, kept)
        except OSError:
            shutil.copy2(mcap_path, kept)
        target = bag_dir / mcap_file_name(bag_dir)
        os.replace(sink.mcap_path, target)
        if mcap_path != target:
            mcap_path.unlink()
        os.replace(sink.path / METADATA_FILENAME, bag_dir / METADATA_FILENAME)
        _fsync_path(bag_dir, directory=True)
    except RecordingError as exc:
        raise RecoveryError(f"cannot rewrite {str(mcap_path)!r}: {exc}") from exc
    finally:
        shutil.rmtree(work, ignore_errors=True)
    (bag_dir / CUSTOM_DATA_FILE).unlink(missing_ok=True)
    return scan.messages


def main(argv: list[str] | None = None) -> int:
    """Command line: recover each bag directory given. Exit status 0 when every bag is
    complete afterwards (a bag that was complete already is reported, not an error), 1 on
    any failure."""
    parser = argparse.ArgumentParser(
        prog="python -m mrig_sim.recording",
        description="Recover rosbag2 (MCAP) bags whose writer was killed.",
    )
    parser.add_argument("bags", nargs="+", type=Path, help="bag directories")
    args = parser.parse_args(argv)
    status = 0
    for bag in args.bags:
        try:
            count = recover_bag(bag)
        except BagCompleteError as exc:
            print(f"{bag}: {exc}")
        except RecoveryError as exc:
            print(f"{bag}: {exc}", file=sys.stderr)
            status = 1
        else:
            print(f"{bag}: recovered {count} messages")
    return status


if __name__ == "__main__":
    sys.exit(main())
