"""MCAP file output shared by :class:`BagWriter` and :func:`recover_bag`.

The ``mcap`` library's Writer buffers a chunk in memory and writes each finished chunk (plus
its message indexes) in one go. Here it writes to an *unbuffered* file, so every finished chunk
is in the operating system's page cache as soon as the Writer emits it: a process killed with
SIGKILL loses at most the chunk being built (see ``recover_bag``). Chunks carry the CRC of their
uncompressed data, so a torn chunk is detected on recovery.
"""

from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from mcap.writer import CompressionType, Writer

from .. import __version__
from .errors import InvalidArgumentError

#: MCAP profile written (required by rosbags).
PROFILE = "ros2"
#: Metadata record holding rosbag2's serialized bag metadata (written on close).
ROSBAG2_METADATA_RECORD = "rosbag2"
#: Metadata record(s) holding ``custom_data`` entries, written as they are set so that a
#: crashed bag keeps them; merged in file order on recovery.
CUSTOM_DATA_RECORD = "mrig_sim/custom_data"

COMPRESSIONS: dict[str, CompressionType] = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}

try:
    _MCAP_VERSION = version("mcap")
except PackageNotFoundError:  # pragma: no cover
    _MCAP_VERSION = "unknown"

#: Header ``library`` field (no time or host data, for byte-identical output).
LIBRARY = f"mrig_sim.recording/{__version__}; mcap-python/{_MCAP_VERSION}"


def compression_type(name: str) -> CompressionType:
    """Map ``"zstd"``, ``"lz4"``, ``"none"`` (or ``""``) to the mcap enum."""
    key = "none" if name == "" else name
    try:
        return COMPRESSIONS[key]
    except (KeyError, TypeError):
        msg = f"unknown compression {name!r}; use one of {sorted(COMPRESSIONS)}"
        raise InvalidArgumentError(msg) from None


class WriteThroughFile:
    """Minimal binary stream for ``mcap.writer.Writer``: no user-space buffer.

    ``write`` goes straight to ``os.write`` (looping on short writes); ``tell`` is tracked in
    memory. Created with ``O_EXCL``: an existing file is never overwritten.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o644)
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        total = len(view)
        while view:
            view = view[os.write(self._fd, view) :]
        self._pos += total
        return total

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered; present for the Writer's ``flush`` call."""

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class McapSink:
    """An MCAP file being written: ros2 profile, chunked, indexed, write-through."""

    def __init__(self, path: Path, *, compression: str, chunk_size: int) -> None:
        ctype = compression_type(compression)
        self.path = path
        self.compression = "none" if compression == "" else compression
        self._file = WriteThroughFile(path)
        try:
            self._writer = Writer(
                self._file,  # type: ignore[arg-type]
                chunk_size=chunk_size,
                compression=ctype,
                enable_crcs=True,
            )
            self._writer.start(profile=PROFILE, library=LIBRARY)
        except BaseException:
            self._file.close()
            raise

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        return self._writer.register_schema(name=name, encoding=encoding, data=data)

    def add_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]
    ) -> int:
        return self._writer.register_channel(
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=metadata,
        )

    def add_message(
        self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int
    ) -> None:
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time,
            data=data,
            publish_time=publish_time,
            sequence=sequence,
        )

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def add_attachment(
        self, create_time: int, log_time: int, name: str, media_type: str, data: bytes
    ) -> None:
        self._writer.add_attachment(create_time, log_time, name, media_type, data)

    def flush(self, fsync: bool = False) -> None:
        """Finish the chunk in progress (if it has messages) and write it out."""
        flush = getattr(self._writer, "flush", None)
        if flush is not None:
            flush()
        else:  # pragma: no cover - mcap < 1.2 has no Writer.flush
            self._writer._Writer__finalize_chunk()  # type: ignore[attr-defined]
        if fsync:
            self._file.fsync()

    def finish(self, fsync: bool = True) -> None:
        """Write the last chunk, the summary (schemas, channels, statistics, indexes), footer."""
        try:
            self._writer.finish()
            if fsync:
                self._file.fsync()
        finally:
            self._file.close()

    def abort(self) -> None:
        """Close the file without a summary (it stays recoverable)."""
        self._file.close()
