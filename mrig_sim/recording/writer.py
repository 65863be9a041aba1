"""Rosbag2 bag writer (MCAP storage, ROS 2 CDR, ros2msg schemas); no ROS graph needed."""

from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from .cdr import CdrLayout, CdrLayoutError
from ._mcap_io import CUSTOM_DATA_RECORD, ROSBAG2_METADATA_RECORD, McapSink, compression_type
from .errors import (
    BagClosedError,
    BagExistsError,
    InvalidArgumentError,
    MessageTypeMismatchError,
    TopicConflictError,
    UnknownTopicError,
)
from .metadata import (
    TopicSummary,
    bag_info,
    metadata_yaml,
    serialized_metadata,
    write_metadata_atomic,
)
from .qos import QosProfile, qos_yaml, resolve_qos
from .schema import get_message_definition

#: Message encoding of every channel.
MESSAGE_ENCODING = "cdr"
_MAX_TIME = 2**64 - 1


def mcap_file_name(bag_dir: Path) -> str:
    """Name of the (single) storage file of a bag directory: ``<dirname>_0.mcap``."""
    return f"{bag_dir.name}_0.mcap"


def unique_bag_path(path: str | Path) -> Path:
    """Return ``path`` if nothing exists there, else the first free ``path_1``, ``path_2``, ...

    Only a hint (another process may take the name before it is used); use
    :meth:`BagWriter.create_unique` to pick a name and create the bag atomically.
    """
    base = Path(path)
    if not base.exists():
        return base
    index = 1
    while True:
        candidate = base.with_name(f"{base.name}_{index}")
        if not candidate.exists():
            return candidate
        index += 1


@dataclass
class _Topic:
    summary: TopicSummary
    channel_id: int
    qos: QosProfile
    layout: CdrLayout | None
    next_sequence: int = 1
    warned: bool = False


def _message_type_name(message: Any) -> str | None:
    """``package/msg/Type`` of an rclpy message object (None if it does not look like one)."""
    cls = type(message)
    module = getattr(cls, "__module__", "")
    parts = module.split(".")
    if len(parts) >= 2 and parts[1] in ("msg", "srv", "action"):
        return f"{parts[0]}/{parts[1]}/{cls.__name__}"
    return None


class BagWriter:
    """Write a rosbag2 bag directory: ``<path>/<name>_0.mcap`` plus ``metadata.yaml``.

    The directory is created here and must not exist (:class:`BagExistsError`). Messages are
    ROS 2 CDR (``rclpy.serialization.serialize_message``); log time = publish time = the given
    timestamp (ns). The result is read by ``ros2 bag``, ``rosbags`` and ``mcap``.

    Durability: chunks are written through to the OS as soon as they are complete (after at
    most ``chunk_size`` bytes of messages) or when :meth:`flush` is called. After a crash
    (SIGKILL, power loss after an fsync) the MCAP holds every complete chunk, and
    :func:`mrig_sim.recording.recover_bag` turns the directory into a complete bag.

    Thread safety: all methods take an internal lock; serialisation happens outside it.

    Determinism: identical calls give a byte-identical ``.mcap`` and ``metadata.yaml``, as long
    as the bag directory name (it is in the embedded metadata) and the library versions match.
    Messages are stored as canonical CDR (:mod:`mrig_sim.recording.cdr`): rclpy's serialiser
    leaves uninitialised bytes in the padding, which would otherwise differ between runs.

    Args:
        path: Bag directory to create (parents are created).
        compression: Chunk compression, ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
        chunk_size: Uncompressed chunk size (bytes) at which a chunk is finished and written.
        custom_data: Initial ``custom_data`` (str -> str), e.g. seed, parameters, version.

    Example::

        with BagWriter("run1") as bag:
            bag.add_topic("/imu", "sensor_msgs/msg/Imu")
            bag.write("/imu", imu_msg, stamp_ns)
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compression: str = "zstd",
        chunk_size: int = 256 * 1024,
        custom_data: dict[str, str] | None = None,
    ) -> None:
        bag_dir = Path(path)
        compression_type(compression)
        if not isinstance(chunk_size, int) or isinstance(chunk_size, bool) or chunk_size < 1:
            msg = f"chunk_size must be a positive int (bytes), got {chunk_size!r}"
            raise InvalidArgumentError(msg)
        initial = dict(custom_data or {})
        for key, value in initial.items():
            _check_custom(key, value)
        if bag_dir.exists() or bag_dir.is_symlink():
            msg = f"bag path {str(bag_dir)!r} exists already; not overwriting"
            raise BagExistsError(msg)
        try:
            bag_dir.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            msg = f"bag path {str(bag_dir)!r} exists already; not overwriting"
            raise BagExistsError(msg) from None

        self._lock = threading.RLock()
        self._path = bag_dir
        self._mcap_path = bag_dir / mcap_file_name(bag_dir)
        try:
            self._sink = McapSink(self._mcap_path, compression=compression, chunk_size=chunk_size)
        except BaseException:
            self._mcap_path.unlink(missing_ok=True)
            bag_dir.rmdir()  # created above, nothing else in it
            raise
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._custom: dict[str, str] = {}
        self._start: int | None = None
        self._end: int | None = None
        self._count = 0
        self._closed = False
        if initial:
            self._custom.update(initial)
            self._sink.add_metadata(CUSTOM_DATA_RECORD, dict(initial))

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
        """The storage file ``<path>/<name>_0.mcap``."""
        return self._mcap_path

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._count

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics, name -> message type."""
        with self._lock:
            return {name: t.summary.msg_type for name, t in self._topics.items()}

    # -- writing ----------------------------------------------------------------------------

    def add_topic(self, topic: str, msg_type: str, qos: str | QosProfile = "reliable") -> None:
        """Register a topic: MCAP schema (once per type) and channel.

        Args:
            topic: Fully qualified topic name, e.g. ``"/imu/data"``.
            msg_type: ``package/msg/Type``, e.g. ``"sensor_msgs/msg/Imu"``.
            qos: Offered QoS: ``"reliable"`` (reliable, volatile, keep_last 10; default),
                ``"transient_local"`` (latched, keep_last 1, e.g. /tf_static),
                ``"best_effort"`` (sensor data, keep_last 5) or a :class:`QosProfile`.

        Registering the same topic again with the same type and QoS does nothing.

        Raises:
            UnknownMessageTypeError: No ``.msg`` for the type (or a dependency) is installed.
            TopicConflictError: The topic exists with another type or QoS.
            InvalidArgumentError: Malformed topic name, type name or QoS.
        """
        if not isinstance(topic, str) or not topic.startswith("/") or len(topic) < 2:
            msg = f"topic must be a fully qualified name like '/imu', got {topic!r}"
            raise InvalidArgumentError(msg)
        profile = resolve_qos(qos)
        definition = get_message_definition(msg_type)
        with self._lock:
            self._check_open()
            existing = self._topics.get(topic)
            if existing is not None:
                if existing.summary.msg_type == definition.msg_type and existing.qos == profile:
                    return
                msg = (
                    f"topic {topic!r} is registered as {existing.summary.msg_type} "
                    f"with {existing.qos}; cannot re-register as {definition.msg_type} "
                    f"with {profile}"
                )
                raise TopicConflictError(msg)
            schema_id = self._schemas.get(definition.msg_type)
            if schema_id is None:
                schema_id = self._sink.add_schema(
                    definition.msg_type, definition.encoding, definition.text.encode("utf-8")
                )
                self._schemas[definition.msg_type] = schema_id
            qos_text = qos_yaml([profile])
            channel_id = self._sink.add_channel(
                topic,
                MESSAGE_ENCODING,
                schema_id,
                {"offered_qos_profiles": qos_text, "topic_type_hash": definition.type_hash},
            )
            try:
                layout: CdrLayout | None = CdrLayout(definition.msg_type, definition.text)
            except CdrLayoutError:
                layout = None  # e.g. wstring fields: bytes are stored as given
            summary = TopicSummary(
                name=topic,
                msg_type=definition.msg_type,
                offered_qos_profiles=qos_text,
                type_description_hash=definition.type_hash,
            )
            self._topics[topic] = _Topic(
                summary=summary, channel_id=channel_id, qos=profile, layout=layout
            )

    def write(self, topic: str, message: Any, timestamp_ns: int) -> None:
        """Serialise an rclpy message (CDR) and append it to ``topic``.

        Args:
            topic: A topic registered with :meth:`add_topic`.
            message: rclpy message instance of the topic's type.
            timestamp_ns: Log/publish time, integer nanoseconds (ROS time: node clock).

        Raises:
            UnknownTopicError, MessageTypeMismatchError, BagClosedError, InvalidArgumentError.
        """
        entry = self._topics.get(topic)
        if entry is None:
            self._check_open()
            msg = f"topic {topic!r} was not added; call add_topic() first"
            raise UnknownTopicError(msg)
        actual = _message_type_name(message)
        if actual != entry.summary.msg_type:
            msg = (
                f"message of type {actual or type(message).__name__} written to {topic!r}, "
                f"which is registered as {entry.summary.msg_type}"
            )
            raise MessageTypeMismatchError(msg)
        from rclpy.serialization import serialize_message  # lazy: rclpy only needed here

        self._write(topic, serialize_message(message), timestamp_ns, strict=False)

    def write_serialized(self, topic: str, data: bytes, timestamp_ns: int) -> None:
        """Append serialised CDR bytes (little endian) to ``topic`` at ``timestamp_ns`` (ns).

        The bytes are stored in canonical form (padding zeroed, trailing bytes removed; see
        :mod:`mrig_sim.recording.cdr`).

        Raises:
            CdrLayoutError: ``data`` is not a CDR message of the topic's type.
            UnknownTopicError, BagClosedError, InvalidArgumentError.
        """
        self._write(topic, data, timestamp_ns, strict=True)

    def _write(self, topic: str, data: bytes, timestamp_ns: int, *, strict: bool) -> None:
        if isinstance(timestamp_ns, bool) or not isinstance(timestamp_ns, int):
            msg = f"timestamp_ns must be an int (nanoseconds), got {timestamp_ns!r}"
            raise InvalidArgumentError(msg)
        if not 0 <= timestamp_ns <= _MAX_TIME:
            msg = f"timestamp_ns {timestamp_ns} is outside [0, 2**64)"
            raise InvalidArgumentError(msg)
        if not isinstance(data, (bytes, bytearray, memoryview)):
            msg = f"data must be bytes, got {type(data).__name__}"
            raise InvalidArgumentError(msg)
        entry = self._topics.get(topic)
        if entry is None:
            self._check_open()
            msg = f"topic {topic!r} was not added; call add_topic() first"
            raise UnknownTopicError(msg)
        payload = bytes(data)
        if entry.layout is not None:
            try:
                payload = entry.layout.canonicalize(payload)
            except CdrLayoutError as exc:
                if strict:
                    raise
                if not entry.warned:
                    entry.warned = True
                    warnings.warn(
                        f"{topic}: storing CDR as produced by rclpy ({exc})",
                        RuntimeWarning,
                        stacklevel=3,
                    )
        with self._lock:
            self._check_open()
            self._sink.add_message(
                entry.channel_id, timestamp_ns, timestamp_ns, payload, entry.next_sequence
            )
            entry.next_sequence += 1
            entry.summary.message_count += 1
            self._count += 1
            self._start = timestamp_ns if self._start is None else min(self._start, timestamp_ns)
            self._end = timestamp_ns if self._end is None else max(self._end, timestamp_ns)

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one ``custom_data`` entry (str -> str) of ``metadata.yaml``.

        The entry is also written to the MCAP at once (metadata record
        ``mrig_sim/custom_data``) so that :func:`recover_bag` restores it after a crash.
        """
        _check_custom(key, value)
        with self._lock:
            self._check_open()
            self._custom[key] = value
            self._sink.add_metadata(CUSTOM_DATA_RECORD, {key: value})

    def flush(self, fsync: bool = False) -> None:
        """Finish the chunk in progress and hand it to the OS (a no-op if it has no messages).

        After ``flush()`` every message written so far survives a SIGKILL of this process;
        with ``fsync=True`` it also survives a power loss. Each flush ends a chunk, so flushing
        very often lowers the compression ratio (flush e.g. once a second, not per message).
        """
        with self._lock:
            self._check_open()
            self._sink.flush(fsync=fsync)

    def close(self) -> None:
        """Finish the MCAP (summary, indexes, footer), fsync it and write ``metadata.yaml``.

        Idempotent. ``metadata.yaml`` is written last and atomically, so its presence means
        the bag is complete.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            info = self._bag_info()
            try:
                self._sink.add_metadata(
                    ROSBAG2_METADATA_RECORD, {"serialized_metadata": serialized_metadata(info)}
                )
                self._sink.finish(fsync=True)
            except BaseException:
                self._sink.abort()
                raise
            write_metadata_atomic(self._path, metadata_yaml(info))

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            msg = f"bag {str(self._path)!r} is closed"
            raise BagClosedError(msg)

    def _bag_info(self) -> dict[str, Any]:
        return bag_info(
            relative_file=self._mcap_path.name,
            topics=[t.summary for t in self._topics.values()],
            start_ns=self._start,
            end_ns=self._end,
            custom_data=self._custom,
        )

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"BagWriter({str(self._path)!r}, {state}, {self._count} messages)"


def _check_custom(key: object, value: object) -> None:
    if not isinstance(key, str) or not key:
        msg = f"custom_data keys must be non-empty str, got {key!r}"
        raise InvalidArgumentError(msg)
    if not isinstance(value, str):
        msg = f"custom_data values must be str, got {value!r} for {key!r}"
        raise InvalidArgumentError(msg)
