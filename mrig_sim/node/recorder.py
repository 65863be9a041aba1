"""The node's rosbag2 (MCAP) recording: blocks of steps written by a thread, never in the way
of publication.

What a bag from the node holds:

* every message the node publishes (``imu``, ``resonator/*`` at ``resonator_topics_rate``,
  ``/diagnostics``) with its header stamp as log time, on the fully qualified (namespaced,
  remapped) topic names;
* the input rate messages as received (topic ``angular_rate``, the configured type; log time =
  arrival on the node clock), including dropped ones;
* ``/parameter_events`` (``rcl_interfaces/msg/ParameterEvent``): one event with every
  parameter as ``new_parameters`` when the bag opens, then one per accepted change;
* ``custom_data``: ``parameters`` (JSON of the full parameter set at the start), ``seed``,
  ``package_version``, ``mrig_sim_source`` = ``node``, ``node_name``.

How: the step only appends the float rows of its messages to a :class:`StepBlock` (the same
values the published messages carry, :func:`~mrig_sim.node.messages.imu_row`,
:func:`~mrig_sim.node.messages.state_rows`). A full block (:data:`BLOCK_STEPS` steps, or at a
flush, or when ``frame_id`` changes) goes into a bounded queue without waiting; a writer thread
turns it into CDR payloads with numpy (:mod:`mrig_sim.recording.payloads`) and writes them.
If the queue is full (the disk stalls) the block is dropped and counted, publication goes on.

The bag is flushed once a second (each flush ends an MCAP chunk), so a SIGKILL loses at most
the last second; ``python -m mrig_sim.recording BAG_DIR`` recovers the rest. When the disk
fills up the bag is closed with every chunk that fits, further messages are counted as
dropped, and :meth:`NodeRecorder.health` reports ERROR.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

import mrig_sim
from mrig_sim.recording import BagWriter, DiskFullError, RecordingError, StampedLayout

from .messages import PARAMETER_EVENTS, TOPICS, TopicSpec, parameter_event_message
from .parameters import parameters_json

#: steps per block handed to the writer thread
BLOCK_STEPS = 100
#: blocks (and single messages) the queue holds before it drops
QUEUE_ITEMS = 200


def default_bag_path(now: float | None = None) -> Path:
    """``mrig_gyro_<YYYYmmdd_HHMMSS>`` in the working directory."""
    return Path(time.strftime("mrig_gyro_%Y%m%d_%H%M%S", time.localtime(now)))


class StepBlock:
    """Float rows of per-step messages of one ``frame_id``, per topic key, with their stamps."""

    def __init__(self, frame_id: str) -> None:
        self.frame_id = frame_id
        self.stamps: dict[str, list[int]] = {}
        self.rows: dict[str, list[tuple[float, ...]]] = {}
        self.steps = 0

    def add(self, key: str, t_ns: int, row: tuple[float, ...]) -> None:
        self.stamps.setdefault(key, []).append(t_ns)
        self.rows.setdefault(key, []).append(row)

    @property
    def messages(self) -> int:
        return sum(len(v) for v in self.stamps.values())

    def payloads(self, types: Mapping[str, str], layouts: dict[tuple[str, str], StampedLayout]):
        """(key, CDR payloads (n, size) uint8, stamps (n,) int64) per topic key, in the order
        the keys were first added; ``types`` maps a key to its type."""
        for key, stamps in self.stamps.items():
            msg_type = types[key]
            layout = layouts.get((msg_type, self.frame_id))
            if layout is None:
                layout = layouts[(msg_type, self.frame_id)] = StampedLayout.of(msg_type,
                                                                             self.frame_id)
            t_ns = np.asarray(stamps, dtype=np.int64)
            yield key, layout.build_block(t_ns, np.asarray(self.rows[key],
                                                           dtype=np.float64)), t_ns


class NodeRecorder:
    """One open bag of the node (create with :meth:`open`); see the module docstring."""

    def __init__(self, writer: BagWriter, topic_names: Mapping[str, str], node_name: str) -> None:
        self.writer = writer
        self.names = dict(topic_names)
        self.node_name = node_name
        self.input_topic: str | None = None
        self.counts: dict[str, int] = {}
        self._dropped_queue = 0               # queue full (counted by the node's thread)
        self._dropped_writer = 0              # disk full (counted by the writer thread)
        self.error = ""                       # why the bag stopped early (disk full, failure)
        self._types = {key: spec.type_name for key, spec in TOPICS.items()}
        self._layouts: dict[tuple[str, str], StampedLayout] = {}
        self._block: StepBlock | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_ITEMS)
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mrig_gyro bag writer",
                                        daemon=True)
        self._thread.start()

    @classmethod
    def open(cls, path: str, params: Mapping[str, object], topic_names: Mapping[str, str],
             node_name: str, t_ns: int, extra_custom: Mapping[str, str] | None = None
             ) -> NodeRecorder:
        """Create the bag (``path`` '' -> default name; an existing directory -> ``_1``,
        ``_2``...). Raises RecordingError naming ``recording.path`` when it cannot."""
        target = Path(path) if path else default_bag_path()
        if (target.exists() or target.is_symlink()) and not target.is_dir():
            msg = (f"recording.path: {str(target)!r} exists and is not a directory; give a "
                   f"directory path for the bag")
            raise RecordingError(msg)
        custom = {
            "parameters": parameters_json(params),
            "seed": str(params["seed"]),
            "package_version": mrig_sim.__version__,
            "mrig_sim_source": "node",
            "node_name": node_name,
        }
        custom.update(extra_custom or {})
        try:
            writer = BagWriter.create_unique(target, custom_data=custom)
        except (RecordingError, OSError) as exc:
            msg = f"recording.path: cannot create the bag at {str(target)!r}: {exc}"
            raise RecordingError(msg) from exc
        rec = cls(writer, topic_names, node_name)
        for key, spec in TOPICS.items():
            writer.add_topic(rec.names[key], spec.type_name, spec.bag_qos())
        writer.add_topic(PARAMETER_EVENTS.name, PARAMETER_EVENTS.type_name,
                         PARAMETER_EVENTS.bag_qos())
        rec.write_parameter_event(t_ns, new=dict(params))
        return rec

    @property
    def path(self) -> Path:
        return self.writer.path

    @property
    def dropped(self) -> int:
        """Messages that are not in the bag (writer queue full, or the disk full)."""
        return self._dropped_queue + self._dropped_writer

    # -- called from the node's callbacks (never blocks) -------------------------------------
    def set_input(self, topic: str, spec: TopicSpec) -> None:
        """Register the input topic (once; its type cannot change within a bag)."""
        self._put(("topic", topic, spec), 0)
        self.input_topic = topic

    def record_step(self, t_ns: int, frame_id: str, imu: tuple[float, ...],
                    state: Mapping[str, tuple[float, ...]] | None) -> None:
        """One step: the Imu row and (when due) the ``resonator/*`` rows, stamped ``t_ns``."""
        block = self._block
        if block is not None and block.frame_id != frame_id:
            self._submit()
            block = None
        if block is None:
            block = self._block = StepBlock(frame_id)
        block.add("imu", t_ns, imu)
        if state is not None:
            for key, row in state.items():
                block.add(key, t_ns, row)
        block.steps += 1
        if block.steps >= BLOCK_STEPS:
            self._submit()

    def write(self, key: str, msg, t_ns: int) -> None:
        """A message object of topic ``key`` (e.g. ``diagnostics``)."""
        self._submit()
        self._put(("msg", self.names[key], msg, t_ns, key), 1)

    def write_input(self, msg, t_ns: int) -> None:
        if self.input_topic is not None:
            self._put(("msg", self.input_topic, msg, t_ns, None), 1)

    def write_parameter_event(self, t_ns: int, changed: Mapping[str, object] | None = None,
                              new: Mapping[str, object] | None = None) -> None:
        self._submit()
        msg = parameter_event_message(self.node_name, t_ns, changed, new)
        self._put(("msg", PARAMETER_EVENTS.name, msg, t_ns, None), 1)

    def flush(self) -> None:
        """Hand the steps so far to the writer and end a chunk there."""
        self._submit()
        self._put(("flush",), 0)

    def health(self) -> tuple[str, str]:
        """(level, message): ERROR when the bag stopped early, WARN after drops, else OK."""
        if self.error:
            return "ERROR", f"recording stopped: {self.error}"
        if self.dropped:
            return "WARN", f"recording dropped {self.dropped} messages (writer queue full)"
        return "OK", ""

    def close(self, timeout: float = 30.0) -> None:
        """Write everything queued, close the bag (complete on disk), stop the thread."""
        if self._closed:
            return
        self._submit()
        self._closed = True
        self._queue.put(("close",))           # blocks only while the queue is full
        self._thread.join(timeout)

    # -- internals ---------------------------------------------------------------------------
    def _submit(self) -> None:
        block, self._block = self._block, None
        if block is not None and block.steps:
            self._put(("block", block), block.messages)

    def _put(self, item, messages: int) -> None:
        if self._closed:
            self._dropped_queue += messages
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self._dropped_queue += messages

    def _run(self) -> None:
        writer = self.writer
        while True:
            item = self._queue.get()
            kind = item[0]
            if kind == "close":
                try:
                    writer.close()
                except (RecordingError, OSError) as exc:
                    self.error = self.error or f"closing the bag failed: {exc}"
                return
            if writer.closed:                 # the disk filled up: count, do not write
                if kind == "block":
                    self._dropped_writer += item[1].messages
                elif kind == "msg":
                    self._dropped_writer += 1
                continue
            try:
                self._handle(item)
            except DiskFullError as exc:
                self.error = str(exc)
                self._dropped_writer += writer.dropped
            except (RecordingError, OSError) as exc:
                self.error = f"bag write failed: {exc}"
                try:
                    writer.close()
                except (RecordingError, OSError):
                    pass

    def _handle(self, item) -> None:
        writer = self.writer
        kind = item[0]
        if kind == "block":
            block = item[1]
            for key, payloads, stamps in block.payloads(self._types, self._layouts):
                writer.write_block(self.names[key], payloads, stamps)
                self.counts[key] = self.counts.get(key, 0) + len(payloads)
        elif kind == "msg":
            _, topic, msg, t_ns, key = item
            writer.write(topic, msg, t_ns)
            if key is not None:
                self.counts[key] = self.counts.get(key, 0) + 1
        elif kind == "topic":
            _, topic, spec = item
            writer.add_topic(topic, spec.type_name, spec.bag_qos())
        elif kind == "flush":
            writer.flush()
