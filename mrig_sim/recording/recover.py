"""Recover a bag whose writer was killed: ``python -m mrig_sim.recording BAG_DIR``.

A killed :class:`~mrig_sim.recording.BagWriter` leaves ``<bag>/<bag>_0.mcap`` without summary,
footer or ``metadata.yaml``; the file holds every chunk that was complete when the process died
(the writer never buffers finished chunks in user space), possibly followed by a torn record.

:func:`recover_bag` reads the MCAP sequentially, record by record, checking each record's length
against the bytes present and each chunk's CRC, and stops at the first incomplete or corrupt
record. Everything before it (schemas, channels, messages, metadata, attachments) is rewritten
into a complete, indexed MCAP; the original is kept as ``<bag>_0.mcap.truncated`` (a hard link
taken before the atomic replace, so no state of the directory loses data), and ``metadata.yaml``
is written. ``custom_data`` set on the writer is restored from the MCAP's
``mrig_sim/custom_data`` records, plus ``recovered_from`` naming the kept file.

If the MCAP turns out to be complete (the writer died after finishing it but before writing
``metadata.yaml``) it is left untouched and only ``metadata.yaml`` is written.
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

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from ._mcap_io import CUSTOM_DATA_RECORD, ROSBAG2_METADATA_RECORD, McapSink
from .errors import RecoveryError
from .metadata import (
    METADATA_FILENAME,
    TopicSummary,
    bag_info,
    metadata_yaml,
    serialized_metadata,
    write_metadata_atomic,
)
from .writer import mcap_file_name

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
    custom: dict[str, str] = field(default_factory=dict)
    start: int | None = None
    end: int | None = None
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

    def __init__(self, scan: _Scan, sink: McapSink | None) -> None:
        self.scan = scan
        self.sink = sink
        self.schema_map: dict[int, int] = {}
        self.channel_map: dict[int, int] = {}

    def schema(self, schema: Schema) -> None:
        if schema.id in self.scan.schemas or schema.id == 0:
            return
        self.scan.schemas[schema.id] = schema
        if self.sink is not None:
            self.schema_map[schema.id] = self.sink.add_schema(
                schema.name, schema.encoding, schema.data
            )

    def channel(self, channel: Channel) -> None:
        if channel.id in self.scan.channels:
            return
        self.scan.channels[channel.id] = channel
        self.scan.counts[channel.id] = 0
        if self.sink is not None:
            self.channel_map[channel.id] = self.sink.add_channel(
                channel.topic,
                channel.message_encoding,
                self.schema_map.get(channel.schema_id, 0),
                dict(channel.metadata),
            )

    def message(self, message: Message) -> None:
        if message.channel_id not in self.scan.channels:
            return  # a message without its channel cannot be interpreted
        scan = self.scan
        scan.counts[message.channel_id] += 1
        scan.messages += 1
        scan.start = message.log_time if scan.start is None else min(scan.start, message.log_time)
        scan.end = message.log_time if scan.end is None else max(scan.end, message.log_time)
        if self.sink is not None:
            self.sink.add_message(
                self.channel_map[message.channel_id],
                message.log_time,
                message.publish_time,
                message.data,
                message.sequence,
            )


def _scan_file(path: Path, sink: McapSink | None) -> _Scan:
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
                    if meta.name == CUSTOM_DATA_RECORD:
                        scan.custom.update(meta.metadata)
                    elif meta.name != ROSBAG2_METADATA_RECORD and sink is not None:
                        sink.add_metadata(meta.name, dict(meta.metadata))
                elif opcode == Opcode.ATTACHMENT and sink is not None:
                    att: Attachment = _parse(Attachment, body)
                    sink.add_attachment(
                        att.create_time, att.log_time, att.name, att.media_type, att.data
                    )
                elif opcode == Opcode.FOOTER:
                    _parse(Footer, body)
                # DataEnd, indexes, statistics, summary offsets: rebuilt by the new writer.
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


def _topics(scan: _Scan) -> list[TopicSummary]:
    topics = []
    for cid, channel in scan.channels.items():
        schema = scan.schemas.get(channel.schema_id)
        topics.append(
            TopicSummary(
                name=channel.topic,
                msg_type=schema.name if schema is not None else "",
                offered_qos_profiles=channel.metadata.get("offered_qos_profiles", ""),
                type_description_hash=channel.metadata.get("topic_type_hash", ""),
                message_count=scan.counts.get(cid, 0),
                serialization_format=channel.message_encoding,
            )
        )
    return topics


def recover_bag(path: str | Path) -> int:
    """Make a crashed bag directory complete again; return the number of messages recovered.

    Args:
        path: Bag directory written by a killed :class:`BagWriter` (no ``metadata.yaml``).

    Returns:
        Messages in the recovered bag (all messages of every complete chunk).

    Raises:
        RecoveryError: ``metadata.yaml`` exists (the bag is complete), there is no single
            ``.mcap``, it is not an MCAP file, or a previous ``.truncated`` copy is in the way.
    """
    bag_dir = Path(path)
    if not bag_dir.is_dir():
        msg = f"{str(bag_dir)!r} is not a bag directory"
        raise RecoveryError(msg)
    if (bag_dir / METADATA_FILENAME).exists():
        msg = f"{str(bag_dir)!r} has a {METADATA_FILENAME}: the bag is complete, nothing to do"
        raise RecoveryError(msg)
    mcap_path = _find_mcap(bag_dir)

    probe = _scan_file(mcap_path, None)
    custom = dict(probe.custom)
    if probe.complete:
        scan = probe
    else:
        kept = mcap_path.with_name(mcap_path.name + _TRUNCATED_SUFFIX)
        if kept.exists():
            msg = f"{str(kept)!r} exists already; move it away before recovering again"
            raise RecoveryError(msg)
        tmp = mcap_path.with_name(mcap_path.name + _TMP_SUFFIX)
        tmp.unlink(missing_ok=True)  # left over by an interrupted recovery
        sink = McapSink(tmp, compression=probe.compression or "zstd", chunk_size=1024 * 1024)
        try:
            scan = _scan_file(mcap_path, sink)
            custom = dict(scan.custom)
            custom["recovered_from"] = kept.name
            info = _info(mcap_path, scan, custom)
            sink.add_metadata(CUSTOM_DATA_RECORD, custom)
            sink.add_metadata(
                ROSBAG2_METADATA_RECORD, {"serialized_metadata": serialized_metadata(info)}
            )
            sink.finish(fsync=True)
        except BaseException:
            sink.abort()
            tmp.unlink(missing_ok=True)
            raise
        try:
            os.link(mcap_path, kept)
        except OSError:
            shutil.copy2(mcap_path, kept)
        os.replace(tmp, mcap_path)
    write_metadata_atomic(bag_dir, metadata_yaml(_info(mcap_path, scan, custom)))
    return scan.messages


def _info(mcap_path: Path, scan: _Scan, custom: dict[str, str]) -> dict:
    return bag_info(
        relative_file=mcap_path.name,
        topics=_topics(scan),
        start_ns=scan.start,
        end_ns=scan.end,
        custom_data=custom,
    )


def main(argv: list[str] | None = None) -> int:
    """Command line: recover each bag directory given; exit status 1 on any failure."""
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
        except RecoveryError as exc:
            print(f"{bag}: {exc}", file=sys.stderr)
            status = 1
        else:
            print(f"{bag}: recovered {count} messages")
    return status


if __name__ == "__main__":
    sys.exit(main())
