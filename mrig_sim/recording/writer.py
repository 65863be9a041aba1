"""Rosbag2 bag writer on ``rosbags``' rosbag2 Writer (MCAP storage, typestore CDR).

What rosbags' Writer does not do, and the little done here instead:

* **Chunk boundaries and durability.** rosbags' MCAP storage closes a chunk only at 1 MiB (and
  keeps it in a buffered file). :class:`BagWriter` holds the messages of the chunk in progress
  itself and hands them to rosbags at :meth:`BagWriter.flush` (or after ``chunk_size`` bytes),
  then ends the chunk with the storage's ``close_chunk()`` and flushes its file object
  (``storage.bio``) to the OS: after a SIGKILL every finished chunk is on disk.
* **custom_data after a crash.** rosbags writes ``custom_data`` only on close. It is also kept
  in ``<bag>/.custom_data.yaml`` (pyyaml, replaced atomically whenever it changes, deleted
  after ``metadata.yaml`` is written), where :func:`~mrig_sim.recording.recover_bag` finds it.
* **A full disk.** Before a chunk is written the free space of the bag's file system is checked
  against the chunk plus what closing the bag needs (summary, ``metadata.yaml``, a margin). If
  it does not fit, the chunk is dropped, the bag is closed with everything before it (a
  complete bag) and :class:`DiskFullError` is raised.

Not available from rosbags' MCAP storage (0.11): lz4 chunks (zstd or none only), chunk CRCs
(written as 0: a torn chunk is still detected by its length, a flipped bit in an uncompressed
chunk is not), the ``topic_type_hash`` channel metadata key and message sequence numbers
(rosbag2 readers take the hash from ``metadata.yaml``); ``ros_distro`` reads ``rosbags``.
The storage file is ``<bag>/<bag>.mcap`` (rosbag2 itself writes ``<bag>_0.mcap``).

Determinism: no wall-clock value is written anywhere; identical calls give a byte-identical
``.mcap`` and ``metadata.yaml`` (for the same bag directory name and library versions).
"""

from __future__ import annotations

import os
import threading
from collections import defaultdict
from numbers import Integral
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import yaml
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.storage_mcap import (
    McapWriter,
    PendingChunk,
    write_record,
    write_string,
    write_uint16,
    write_uint32,
    write_uint64,
)

from .errors import (
    BagClosedError,
    BagExistsError,
    DiskFullError,
    InvalidArgumentError,
    MessageTypeMismatchError,
    RecordingError,
    TopicConflictError,
    UnknownTopicError,
)
from .qos import QosProfile, resolve_qos
from .typestore import (
    TYPESTORE,
    message_definition,
    normalize_type_name,
    rclpy_to_cdr,
    rclpy_type_name,
)

_MAX_TIME = 2**63 - 1
#: hand blocks of messages to rosbags' MCAP storage with numpy (:meth:`BagWriter.write_block`,
#: :func:`_close_chunk`); False: rosbags' per-message calls (the same bytes; the tests compare)
BULK = True
#: largest chunk_size: rosbags' storage closes a chunk by itself above 1 MiB
MAX_CHUNK_SIZE = 512 * 1024
#: file next to the MCAP holding custom_data while the bag is open
CUSTOM_DATA_FILE = ".custom_data.yaml"
METADATA_FILENAME = "metadata.yaml"
#: bytes per message record in an MCAP chunk besides the payload (opcode, length, header)
_RECORD_OVERHEAD = 31
#: free bytes kept besides the estimate of what closing the bag writes
FREE_SPACE_MARGIN = 64 * 1024
COMPRESSIONS = ("zstd", "none")


def mcap_file_name(bag_dir: Path) -> str:
    """Name of the storage file of a bag directory (rosbags: ``<dirname>.mcap``)."""
    return f"{Path(bag_dir).name}.mcap"


def unique_bag_path(path: str | Path) -> Path:
    """Return ``path`` if nothing exists there, else the first free ``path_1``, ``path_2``, ...

    Only a hint (another process may take the name first); :meth:`BagWriter.create_unique`
    picks a name and creates the bag race free.
    """
    base = Path(path)
    if not base.exists() and not base.is_symlink():
        return base
    index = 1
    while True:
        candidate = base.with_name(f"{base.name}_{index}")
        if not candidate.exists() and not candidate.is_symlink():
            return candidate
        index += 1


def free_bytes(path: Path) -> int:
    """Bytes available to this (unprivileged) process on the file system of ``path``."""
    st = os.statvfs(path)
    return int(st.f_bavail) * int(st.f_frsize)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _fsync_path(path: Path, directory: bool = False) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


class BagWriter:
    """Write a rosbag2 bag directory ``<path>/`` (``<name>.mcap`` + ``metadata.yaml``).

    The directory must not exist (:class:`BagExistsError`). Log time = publish time = the given
    timestamp (ns). Messages are CDR with zeroed padding (rclpy messages are re-serialised
    through the rosbags typestore). Read by ``ros2 bag``, ``rosbags`` and ``mcap``.

    Args:
        path: Bag directory to create (parents are created).
        compression: Chunk compression, ``"zstd"`` (default) or ``"none"``.
        chunk_size: Bytes of messages (uncompressed) after which a chunk is written
            (at most :data:`MAX_CHUNK_SIZE`); :meth:`flush` ends one earlier.
        custom_data: Initial ``custom_data`` (str -> str).

    Thread safety: every method takes an internal lock.

    Example::

        with BagWriter("run1") as bag:
            bag.add_topic("/imu", "sensor_msgs/msg/Imu")
            bag.write("/imu", imu_msg, stamp_ns)
    """

    def __init__(self, path: str | Path, *, compression: str = "zstd",
                 chunk_size: int = 256 * 1024,
                 custom_data: dict[str, str] | None = None) -> None:
        bag_dir = Path(path)
        if compression not in COMPRESSIONS and compression != "":
            msg = f"unknown compression {compression!r}; use one of {list(COMPRESSIONS)}"
            raise InvalidArgumentError(msg)
        if (not isinstance(chunk_size, int) or isinstance(chunk_size, bool)
                or not 1 <= chunk_size <= MAX_CHUNK_SIZE):
            msg = f"chunk_size must be an int in [1, {MAX_CHUNK_SIZE}] bytes, got {chunk_size!r}"
            raise InvalidArgumentError(msg)
        initial = dict(custom_data or {})
        for key, value in initial.items():
            _check_custom(key, value)
        if bag_dir.exists() or bag_dir.is_symlink():
            msg = f"bag path {str(bag_dir)!r} exists already; not overwriting"
            raise BagExistsError(msg)
        bag_dir.parent.mkdir(parents=True, exist_ok=True)
        self._bag = Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        if compression == "zstd":
            self._bag.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._bag.open()
        except Exception as exc:  # rosbags' WriterError: the directory appeared meanwhile
            if bag_dir.exists():
                msg = f"bag path {str(bag_dir)!r} exists already; not overwriting"
                raise BagExistsError(msg) from None
            raise RecordingError(str(exc)) from exc
        self._bag.storage.bio.flush()      # the MCAP header is on disk from the start
        self._lock = threading.RLock()
        self._path = bag_dir
        self._chunk_size = chunk_size
        self._connections: dict[str, Any] = {}
        self._qos: dict[str, QosProfile] = {}
        self._pending: list[tuple[Any, int, bytes]] = []
        self._pending_bytes = 0
        self._schema_bytes = 0
        self._chunks = 0
        self._count = 0
        self._dropped = 0
        self._closed = False
        self._full = False
        self._custom: dict[str, str] = {}
        if initial:
            self._custom.update(initial)
            self._save_custom()

    @classmethod
    def create_unique(cls, path: str | Path, **kwargs: Any) -> BagWriter:
        """Create a bag at ``path`` or, if taken, at ``path_1``, ``path_2``, ... (race free)."""
        while True:
            try:
                return cls(unique_bag_path(path), **kwargs)
            except BagExistsError:
                continue

    # -- properties -------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The bag directory."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """The storage file ``<path>/<name>.mcap``."""
        return self._path / mcap_file_name(self._path)

    @property
    def message_count(self) -> int:
        """Messages in the bag (written to it, or pending in the chunk in progress)."""
        return self._count

    @property
    def dropped(self) -> int:
        """Messages dropped because the disk was full."""
        return self._dropped

    @property
    def closed(self) -> bool:
        """True after :meth:`close` (or after a full disk closed the bag)."""
        return self._closed

    @property
    def disk_full(self) -> bool:
        """True once a chunk did not fit on the disk (the bag was then closed)."""
        return self._full

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics, name -> message type."""
        with self._lock:
            return {name: c.msgtype for name, c in self._connections.items()}

    # -- writing ----------------------------------------------------------------------------
    def add_topic(self, topic: str, msg_type: str, qos: str | QosProfile = "reliable") -> None:
        """Register a topic (once per name; the same type and QoS again is a no-op).

        Args:
            topic: Fully qualified topic name, e.g. ``"/imu/data"``.
            msg_type: ``package/msg/Type`` (a type of the ROS 2 Jazzy typestore).
            qos: Offered QoS: ``"reliable"`` (reliable, volatile, keep_last 10; default),
                ``"transient_local"`` (keep_last 1), ``"best_effort"`` (keep_last 5) or a
                :class:`QosProfile`.

        Raises:
            UnknownMessageTypeError, TopicConflictError, InvalidArgumentError.
        """
        if not isinstance(topic, str) or not topic.startswith("/") or len(topic) < 2:
            msg = f"topic must be a fully qualified name like '/imu', got {topic!r}"
            raise InvalidArgumentError(msg)
        profile = resolve_qos(qos)
        text, rihs01 = message_definition(msg_type)
        full = normalize_type_name(msg_type)
        with self._lock:
            self._check_open()
            existing = self._connections.get(topic)
            if existing is not None:
                if existing.msgtype == full and self._qos[topic] == profile:
                    return
                msg = (f"topic {topic!r} is registered as {existing.msgtype} with "
                       f"{self._qos[topic]}; cannot re-register as {full} with {profile}")
                raise TopicConflictError(msg)
            new_type = full not in {c.msgtype for c in self._connections.values()}
            self._connections[topic] = self._bag.add_connection(
                topic, full, msgdef=text, rihs01=rihs01,
                offered_qos_profiles=[profile.to_rosbags()])
            self._qos[topic] = profile
            self._schema_bytes += 200 + len(topic) + (len(text) if new_type else 0)

    def write(self, topic: str, message: Any, timestamp_ns: int) -> None:
        """Append a message object (rclpy or rosbags typestore) to ``topic``.

        Raises:
            UnknownTopicError, MessageTypeMismatchError, BagClosedError, InvalidArgumentError.
        """
        conn = self._connection(topic)
        actual = getattr(message, "__msgtype__", None) or rclpy_type_name(message)
        if actual != conn.msgtype:
            msg = (f"message of type {actual or type(message).__name__} written to {topic!r}, "
                   f"which is registered as {conn.msgtype}")
            raise MessageTypeMismatchError(msg)
        if hasattr(message, "__msgtype__"):
            data = bytes(TYPESTORE.serialize_cdr(message, conn.msgtype))
        else:
            data = rclpy_to_cdr(message, conn.msgtype)
        self.write_many(topic, [data], [timestamp_ns])

    def write_serialized(self, topic: str, data: bytes, timestamp_ns: int) -> None:
        """Append CDR bytes (little endian, zeroed padding, e.g. from
        :mod:`~mrig_sim.recording.payloads`) to ``topic``; stored as given."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            msg = f"data must be bytes, got {type(data).__name__}"
            raise InvalidArgumentError(msg)
        self.write_many(topic, [bytes(data)], [timestamp_ns])

    def write_many(self, topic: str, payloads: list[bytes], timestamps_ns) -> None:
        """Append many CDR payloads to ``topic`` (one lock; timestamps int ns, same length).

        Raises:
            DiskFullError: a chunk did not fit on the disk (the bag is closed; see the module
                docstring). UnknownTopicError, BagClosedError, InvalidArgumentError.
        """
        conn = self._connection(topic)
        stamps = list(timestamps_ns)
        if not all(isinstance(t, Integral) and not isinstance(t, bool) for t in stamps):
            msg = f"timestamps must be int nanoseconds, got {stamps[:3]!r}"
            raise InvalidArgumentError(msg)
        stamps = [int(t) for t in stamps]
        if len(stamps) != len(payloads):
            msg = f"{len(payloads)} payloads but {len(stamps)} timestamps"
            raise InvalidArgumentError(msg)
        if stamps and not (0 <= min(stamps) and max(stamps) <= _MAX_TIME):
            msg = f"timestamps must be in [0, 2**63) ns, got {min(stamps)}..{max(stamps)}"
            raise InvalidArgumentError(msg)
        with self._lock:
            self._check_open()
            pending = self._pending
            size = 0
            for t, data in zip(stamps, payloads):
                pending.append((conn, t, data))
                size += len(data) + _RECORD_OVERHEAD
            self._pending_bytes += size
            self._count += len(stamps)
            if self._pending_bytes >= self._chunk_size:
                self._write_chunk()

    def write_block(self, topic: str, payloads: np.ndarray, timestamps_ns: np.ndarray) -> None:
        """Append ``n`` CDR payloads of one size to ``topic``: ``payloads`` (n, size) uint8
        (:meth:`~mrig_sim.recording.payloads.StampedLayout.build_block`), ``timestamps_ns``
        (n,) int ns.  The same bag bytes as :meth:`write_many` of the rows; the chunk's
        message records are then built with numpy (see :meth:`_write_records`).

        Raises: as :meth:`write_many`.
        """
        conn = self._connection(topic)
        stamps = np.asarray(timestamps_ns)
        block = np.asarray(payloads)
        if stamps.dtype.kind not in "iu" or stamps.ndim != 1:
            msg = f"timestamps must be int nanoseconds, got dtype {stamps.dtype}"
            raise InvalidArgumentError(msg)
        if block.dtype != np.uint8 or block.ndim != 2 or len(block) != len(stamps):
            msg = (f"payloads must be a (n, size) uint8 array for {len(stamps)} timestamps, "
                   f"got {block.dtype} {block.shape}")
            raise InvalidArgumentError(msg)
        if len(stamps) == 0:
            return
        if not (0 <= int(stamps.min()) and int(stamps.max()) <= _MAX_TIME):
            msg = f"timestamps must be in [0, 2**63) ns, got {stamps.min()}..{stamps.max()}"
            raise InvalidArgumentError(msg)
        with self._lock:
            self._check_open()
            self._pending.append((conn, stamps.astype(np.int64), np.ascontiguousarray(block)))
            self._pending_bytes += len(stamps) * (block.shape[1] + _RECORD_OVERHEAD)
            self._count += len(stamps)
            if self._pending_bytes >= self._chunk_size:
                self._write_chunk()

    def _write_records(self, conn, stamps: np.ndarray, block: np.ndarray) -> None:
        """Hand a block of messages to rosbags' MCAP storage: what ``Writer.write`` and
        ``McapWriter.write`` do per message (message record 0x05: uint64 length, uint16
        channel, uint32 sequence 0, uint64 log and publish time, payload; the chunk's
        message index, times and counts), for the whole block with numpy -- rosbags' per-message
        Python costs ~15 us a message.  Where that does not hold (the storage is not the
        MCAP writer these fields belong to, per-message compression, or the block would pass
        the storage's own 1 MiB chunk limit, where it closes a chunk between two messages),
        the messages go through ``Writer.write`` one by one."""
        bag = self._bag
        storage = bag.storage
        chunk = getattr(storage, "chunk", None)
        n, size = block.shape
        rec_len = size + _RECORD_OVERHEAD
        if (not BULK or chunk is None or bag.compression_mode == CompressionMode.MESSAGE
                or not all(hasattr(chunk, a) for a in ("bio", "msgs", "message_start_time"))
                or not hasattr(bag, "min_timestamp")
                or chunk.bio.tell() + n * rec_len > 2**20):
            for t, row in zip(stamps.tolist(), block, strict=True):
                bag.write(conn, t, row.tobytes())
            return
        rec = np.empty((n, rec_len), dtype=np.uint8)
        rec[:, 0] = 0x05
        rec[:, 1:9] = np.array([rec_len - 9], dtype="<u8").view(np.uint8)
        rec[:, 9:11] = np.array([conn.id], dtype="<u2").view(np.uint8)
        rec[:, 11:15] = 0
        ts = stamps.astype("<u8").view(np.uint8).reshape(n, 8)
        rec[:, 15:23] = ts
        rec[:, 23:31] = ts
        rec[:, 31:] = block
        base = chunk.bio.tell()
        chunk.bio.write(rec.data)
        lo, hi = int(stamps.min()), int(stamps.max())
        storage.message_start_time = min(lo, storage.message_start_time)
        storage.message_end_time = max(hi, storage.message_end_time)
        storage.channel_stats[conn.id] += n
        chunk.message_start_time = min(lo, chunk.message_start_time)
        chunk.message_end_time = max(hi, chunk.message_end_time)
        offsets = base + rec_len * np.arange(n, dtype=np.int64)
        chunk.msgs[conn.id].extend(zip(stamps.tolist(), offsets.tolist(), strict=True))
        bag.counts[conn.id] += n
        bag.min_timestamp = min(lo, bag.min_timestamp)
        bag.max_timestamp = max(hi, bag.max_timestamp)

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one ``custom_data`` entry (str -> str); kept for recovery at once."""
        _check_custom(key, value)
        with self._lock:
            self._check_open()
            self._custom[key] = value
            self._save_custom()

    def flush(self, fsync: bool = False) -> None:
        """End the chunk in progress and hand it to the OS (no-op without messages).

        After ``flush()`` every message written so far survives a SIGKILL; with ``fsync=True``
        also a power loss. Flush e.g. once a second, not per message (each flush is a chunk).

        Raises:
            DiskFullError: the chunk did not fit (the bag is then closed without it).
        """
        with self._lock:
            self._check_open()
            self._write_chunk()
            if fsync:
                os.fsync(self._bag.storage.bio.fileno())

    def close(self) -> None:
        """Write the last chunk, the MCAP summary and ``metadata.yaml``; fsync. Idempotent.

        ``metadata.yaml`` is written last and atomically: its presence means the bag is
        complete. On a full disk the last chunk is dropped (:attr:`dropped`) and the bag is
        closed without it; no exception.
        """
        with self._lock:
            if self._closed:
                return
            try:
                self._write_chunk()
            except DiskFullError:
                return                   # closed by _write_chunk
            self._finish()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------------
    def _connection(self, topic: str):
        conn = self._connections.get(topic)
        if conn is None:
            self._check_open()
            msg = f"topic {topic!r} was not added; call add_topic() first"
            raise UnknownTopicError(msg)
        return conn

    def _check_open(self) -> None:
        if self._closed:
            msg = f"bag {str(self._path)!r} is closed"
            raise BagClosedError(msg)

    def _closing_bytes(self) -> int:
        """Upper estimate of what closing writes: summary, metadata record and file."""
        custom = sum(len(k) + len(v) + 8 for k, v in self._custom.items())
        topics = 700 * max(1, len(self._connections))
        return (self._schema_bytes + 120 * (self._chunks + 1) + 2 * (custom + topics)
                + FREE_SPACE_MARGIN)

    def _write_chunk(self) -> None:
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        size, self._pending_bytes = self._pending_bytes, 0
        # zstd never grows a chunk by more than a few bytes per 128 KiB block
        need = size + size // 64 + 1024 + self._closing_bytes()
        available = free_bytes(self._path)
        if available < need:
            self._full = True
            self._dropped += len(pending)
            self._count -= len(pending)
            self._finish()
            msg = (f"disk full at {str(self._path)!r}: {available} bytes free, a chunk of "
                   f"{size} bytes and closing the bag need {need}; the bag was closed with "
                   f"{self._count} messages, {len(pending)} dropped")
            raise DiskFullError(msg)
        bag = self._bag
        for conn, t, data in pending:
            if isinstance(t, np.ndarray):          # a block (write_block)
                self._write_records(conn, t, data)
            else:
                bag.write(conn, t, data)
        storage = bag.storage
        if BULK and isinstance(storage, McapWriter) and hasattr(storage, "chunk"):
            _close_chunk(storage)
        else:
            storage.close_chunk()
        storage.bio.flush()
        self._chunks += 1

    def _finish(self) -> None:
        self._closed = True
        for key, value in self._custom.items():
            self._bag.set_custom_data(key, value)
        try:
            self._bag.close()
        except BaseException:
            self._bag.abort()
            raise
        mcap = self.mcap_path
        _fsync_path(mcap)
        _fsync_path(self._path / METADATA_FILENAME)
        (self._path / CUSTOM_DATA_FILE).unlink(missing_ok=True)
        _fsync_path(self._path, directory=True)

    def _save_custom(self) -> None:
        _write_atomic(self._path / CUSTOM_DATA_FILE,
                      yaml.safe_dump(self._custom, sort_keys=True, allow_unicode=True))

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"BagWriter({str(self._path)!r}, {state}, {self._count} messages)"


def _close_chunk(storage: McapWriter) -> None:
    """``McapWriter.close_chunk`` of rosbags 0.11 with its per-message loop (two uint64 per
    message of the chunk's message index records) as one numpy conversion: the same records
    in the same order (``test/test_batch_readout.py`` compares the bytes with BULK off)."""
    from io import BytesIO  # noqa: PLC0415

    chunk = storage.chunk
    rec = BytesIO()
    write_uint64(rec, chunk.message_start_time)
    write_uint64(rec, chunk.message_end_time)
    write_uint64(rec, chunk.bio.tell())
    write_uint32(rec, 0)
    compressed = storage.compressor(chunk.bio.getvalue())
    write_string(rec, storage.compression)
    write_uint64(rec, len(compressed))
    rec.write(compressed)
    chunk_start = storage.bio.tell()
    write_record(storage.bio, 0x06, rec)
    chunk_end = storage.bio.tell()
    offsets: list[tuple[int, int]] = []
    for cid, msgs in chunk.msgs.items():
        offsets.append((cid, storage.bio.tell()))
        rec = BytesIO()
        write_uint16(rec, cid)
        write_uint32(rec, len(msgs) * 16)
        rec.write(np.array(msgs, dtype="<u8").reshape(len(msgs), 2).tobytes())
        write_record(storage.bio, 0x07, rec)
    rec = BytesIO()
    write_uint64(rec, chunk.message_start_time)
    write_uint64(rec, chunk.message_end_time)
    write_uint64(rec, chunk_start)
    write_uint64(rec, chunk_end - chunk_start)
    write_uint32(rec, len(offsets) * 10)
    for cid, offset in offsets:
        write_uint16(rec, cid)
        write_uint64(rec, offset)
    write_uint64(rec, storage.bio.tell() - chunk_end)
    write_string(rec, storage.compression)
    write_uint64(rec, len(compressed))
    write_uint64(rec, chunk.bio.tell())
    storage.chunks.append(rec)
    storage.chunk = PendingChunk(2**63 - 1, 0, BytesIO(), defaultdict(list))


def _check_custom(key: object, value: object) -> None:
    if not isinstance(key, str) or not key:
        msg = f"custom_data keys must be non-empty str, got {key!r}"
        raise InvalidArgumentError(msg)
    if not isinstance(value, str):
        msg = f"custom_data values must be str, got {value!r} for {key!r}"
        raise InvalidArgumentError(msg)
