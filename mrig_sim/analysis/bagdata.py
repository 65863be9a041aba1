"""Read an mrig_sim bag (node or batch) into arrays, with ``rosbags`` only.

Nothing here uses the writer's internals: the bag is opened with
:class:`rosbags.highlevel.AnyReader` (message definitions from the bag itself), topics are found
by name suffix and type (a node may run in a namespace or be remapped), and ``custom_data``
comes from ``metadata.yaml``.

Expected problems raise :class:`BagError` (a ``ValueError``: the CLI prints one line and exits
with status 2): a missing path, a bag without ``metadata.yaml`` or with a truncated ``.mcap``
(both name the recovery command), a bag without the gyro's topics, a bag recorded by another
tool.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: per-sample topics the analysis needs: key -> (name suffix, type)
SAMPLE_TOPICS = {
    "imu": ("imu", "sensor_msgs/msg/Imu"),
    "orbit": ("resonator/orbit", "geometry_msgs/msg/Vector3Stamped"),
    "pattern": ("resonator/pattern", "geometry_msgs/msg/Vector3Stamped"),
    "rate": ("resonator/rate", "geometry_msgs/msg/Vector3Stamped"),
}
OPTIONAL_TOPICS = {
    "amplitudes": ("resonator/amplitudes", "geometry_msgs/msg/QuaternionStamped"),
    "diagnostics": ("diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    "parameter_events": ("parameter_events", "rcl_interfaces/msg/ParameterEvent"),
    "control": ("resonator/control", "std_msgs/msg/Float64MultiArray"),
}
RECOVER_HINT = "recover it with: python -m mrig_sim.recording {path}"

# rcl_interfaces/msg/ParameterType
_PARAM_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                 5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                 8: "double_array_value", 9: "string_array_value"}
_DIAG_LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


class BagError(ValueError):
    """A bag that cannot be analysed (message says why and what to do)."""


@dataclass
class ParameterEvent:
    """One recorded parameter event (time relative to the first sample)."""

    time: float
    stamp_ns: int
    new: dict[str, object]
    changed: dict[str, object]


@dataclass
class BagData:
    """The samples of one bag as arrays (one row per output sample), times in seconds from the
    first sample; see :func:`read_bag`."""

    path: Path
    custom: dict[str, str]
    source: str                          # simulate | node | unknown
    node_name: str
    topics: dict[str, str]               # name -> type of every topic in the bag
    names: dict[str, str]                # key -> topic name used
    t0_ns: int
    stamps_ns: np.ndarray
    t: np.ndarray
    yaw: np.ndarray                      # Imu orientation yaw, unwrapped [rad]
    rate_out: np.ndarray                 # Imu angular_velocity.z [rad/s]
    rate_var: np.ndarray                 # Imu angular_velocity_covariance[8]
    major: np.ndarray                    # r
    quadrature: np.ndarray               # q
    energy: np.ndarray                   # E
    modal_angle: np.ndarray              # theta [rad]
    physical_angle: np.ndarray           # theta / n [rad]
    momentum: np.ndarray                 # K = r q
    true_rate: np.ndarray                # resonator/rate x [rad/s]
    ideal_rate: np.ndarray               # resonator/rate y
    model_drift: np.ndarray              # resonator/rate z
    parameters: dict[str, object]        # full set at the start (custom_data / first event)
    events: list[ParameterEvent] = field(default_factory=list)
    diagnostics: list[tuple[float, str, str]] = field(default_factory=list)
    diagnostic_values: dict[str, str] = field(default_factory=dict)   # of the last status
    # resonator/control (empty for bags before it existed): "stamp_ns" (log times [ns]) and
    # one column per field, named by the message's own layout label (sensor/control_row.py);
    # its own time base (resonator_topics_rate), so not clipped with the sample arrays
    control: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @property
    def max_jump(self) -> float:
        """The longest clock step [s] the node integrated in full: the ``effective max jump``
        its diagnostics report (max(time.max_jump, 3 publish periods) on sim time, at least
        10 s on the wall clock); ``time.max_jump`` for a bag without that key."""
        for raw in (self.diagnostic_values.get("effective max jump [s]"),
                    self.parameters.get("time.max_jump", 0.1)):
            try:
                return float(raw)
            except (TypeError, ValueError):
                continue
        return 0.1

    def clamped(self) -> np.ndarray:
        """Indices k of sample intervals (t[k-1], t[k]] longer than ``time.max_jump``: on the
        node the model integrated only the last max_jump seconds of them (an overloaded
        machine or a sim-time jump); a batch bag has none."""
        if self.source == "simulate" or len(self.t) < 2:
            return np.zeros(0, dtype=int)
        return np.nonzero(np.diff(self.t) > self.max_jump + 1e-9)[0] + 1

    @property
    def max_interval(self) -> float:
        """Largest sample interval [s] not clamped (the timing uncertainty of a node bag)."""
        if len(self.t) < 2:
            return 0.0
        dt = np.diff(self.t)
        ok = dt[dt <= self.max_jump + 1e-9] if self.source != "simulate" else dt
        return float(np.max(ok)) if len(ok) else float(np.max(dt))


def resolve_bag_path(path: str | Path) -> Path:
    """The bag directory for ``path`` (a directory, or its ``.mcap``); BagError if none."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag {str(p)!r}: no such file or directory")
    if p.is_file():
        if p.suffix == ".mcap" and (p.parent / "metadata.yaml").is_file():
            return p.parent
        if p.suffix == ".mcap":
            raise BagError(f"bag {str(p)!r}: an MCAP file without metadata.yaml beside it "
                           f"(the recording did not finish?); "
                           + RECOVER_HINT.format(path=p.parent))
        raise BagError(f"bag {str(p)!r}: not a rosbag2 bag directory (expected a directory "
                       f"with metadata.yaml and a .mcap)")
    if not (p / "metadata.yaml").is_file():
        if any(p.glob("*.mcap")):
            raise BagError(f"bag {str(p)!r} has no metadata.yaml: the recording did not "
                           f"finish (killed?); " + RECOVER_HINT.format(path=p))
        raise BagError(f"bag {str(p)!r}: not a rosbag2 bag directory (no metadata.yaml, "
                       f"no .mcap)")
    return p


def _open(path: Path):
    from rosbags.highlevel import AnyReader  # noqa: PLC0415

    reader = AnyReader([path])
    try:
        reader.open()
    except Exception as exc:  # noqa: BLE001  (rosbags raises several kinds)
        text = " ".join(str(a) for a in getattr(exc, "args", ())) or type(exc).__name__
        truncated = any(w in text.lower() for w in ("magic", "truncat", "footer", "eof",
                                                     "unexpected end", "crc"))
        hint = ("the .mcap looks truncated (the recorder was killed?); " if truncated
                else "")
        raise BagError(f"bag {str(path)!r}: cannot read it ({text}); {hint}"
                       + RECOVER_HINT.format(path=path)) from None
    return reader


def _custom_data(reader) -> dict[str, str]:
    for sub in getattr(reader, "readers", []):
        meta = getattr(getattr(sub, "storage", None), "metadata", None)
        custom = getattr(meta, "custom", None)
        if custom:
            return dict(custom)
        custom = getattr(sub, "custom_data", None)
        if custom:
            return dict(custom)
    return {}


def namespace_of(node_name: str) -> str:
    """``/ns/mrig_gyro`` -> ``/ns``; ``/mrig_gyro`` -> ``/``."""
    ns = node_name.rsplit("/", 1)[0]
    return ns or "/"


def find_topic(topics: dict[str, str], suffix: str, msgtype: str,
               namespace: str | None = None) -> str | None:
    """The topic named ``.../suffix`` of type ``msgtype`` (prefer ``namespace``); None if
    absent; BagError when several match and none is in ``namespace``."""
    cands = [n for n, t in topics.items()
             if t == msgtype and (n == "/" + suffix or n.endswith("/" + suffix))]
    if not cands:
        return None
    if len(cands) == 1:
        return cands[0]
    if namespace is not None:
        want = namespace.rstrip("/") + "/" + suffix
        if want in cands:
            return want
    raise BagError(f"several {suffix} topics of type {msgtype}: {', '.join(sorted(cands))}; "
                   f"record one gyro per bag")


def parameter_value(value) -> object:
    """Python value of an rcl_interfaces/ParameterValue (rosbags message)."""
    attr = _PARAM_FIELDS.get(int(value.type))
    if attr is None:
        return None
    v = getattr(value, attr)
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.integer, np.floating, np.bool_)):
        return v.item()
    return v


def _yaw(msg) -> float:
    o = msg.orientation
    return 2.0 * math.atan2(o.z, o.w)


def _collect(reader, names: dict[str, str], node_name: str | None):
    by_topic = {v: k for k, v in names.items()}
    conns = [c for c in reader.connections if c.topic in by_topic]
    rows: dict[str, list] = {k: [] for k in names}
    for conn, ts, raw in reader.messages(connections=conns):
        key = by_topic[conn.topic]
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # noqa: BLE001
            raise BagError(f"bag: a {conn.topic} message cannot be decoded ({exc})") from None
        if key == "imu":
            rows[key].append((ts, _yaw(msg), msg.angular_velocity.z,
                              float(msg.angular_velocity_covariance[8])))
        elif key in ("orbit", "pattern", "rate"):
            v = msg.vector
            rows[key].append((ts, v.x, v.y, v.z))
        elif key == "control":
            dims = msg.layout.dim
            rows[key].append((ts, dims[0].label if len(dims) else "",
                              np.asarray(msg.data, dtype=float)))
        elif key == "parameter_events":
            if node_name and msg.node and msg.node != node_name:
                continue
            rows[key].append((ts, {p.name: parameter_value(p.value) for p in msg.new_parameters},
                              {p.name: parameter_value(p.value)
                               for p in msg.changed_parameters}))
        elif key == "diagnostics":
            for st in msg.status:
                if st.name.startswith("mrig_gyro"):
                    rows[key].append((ts, _DIAG_LEVELS.get(int(st.level), str(st.level)),
                                      st.message, {kv.key: kv.value for kv in st.values}))
    return rows


def _aligned(rows: dict[str, list]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Join the per-sample topics on their log time (normally one-to-one)."""
    arrays = {k: np.array(rows[k], dtype=float).reshape(-1, 4) for k in SAMPLE_TOPICS}
    stamps = {k: np.array([r[0] for r in rows[k]], dtype=np.int64) for k in SAMPLE_TOPICS}
    common = stamps["imu"]
    for k in ("orbit", "pattern", "rate"):
        common = np.intersect1d(common, stamps[k])
    out = {}
    for k in SAMPLE_TOPICS:
        s = stamps[k]
        if len(s) == len(common) and np.array_equal(s, common):
            out[k] = arrays[k]
        else:
            _, first = np.unique(s, return_index=True)
            idx = first[np.searchsorted(s[first], common)]
            out[k] = arrays[k][idx]
    return common, out


def read_bag(path: str | Path, overrides: dict[str, object] | None = None) -> BagData:
    """Read the bag at ``path`` (see the module docstring); ``overrides`` replace recorded
    parameter values (or supply them for a bag recorded without mrig_sim's custom_data)."""
    bag_dir = resolve_bag_path(path)
    reader = _open(bag_dir)
    try:
        custom = _custom_data(reader)
        topics = {c.topic: c.msgtype for c in reader.connections}
        node_name = custom.get("node_name") or None
        ns = namespace_of(node_name) if node_name else None
        names: dict[str, str] = {}
        missing = []
        for key, (suffix, msgtype) in SAMPLE_TOPICS.items():
            name = find_topic(topics, suffix, msgtype, ns)
            if name is None:
                missing.append(f"{suffix} ({msgtype})")
            else:
                names[key] = name
        if missing:
            listing = ", ".join(f"{n} ({t})" for n, t in sorted(topics.items())) or "none"
            origin = ("" if custom.get("mrig_sim_source") else
                      " It was not recorded by mrig_sim (no mrig_sim_source in custom_data):"
                      " record with the node (recording.enabled) or mrig-sim simulate --out.")
            raise BagError(f"bag {str(bag_dir)!r} lacks the gyro topics {', '.join(missing)}; "
                           f"it has: {listing}.{origin}")
        for key, (suffix, msgtype) in OPTIONAL_TOPICS.items():
            name = find_topic(topics, suffix, msgtype, ns)
            if name is not None:
                names[key] = name
        rows = _collect(reader, names, node_name)
    finally:
        reader.close()

    stamps, arr = _aligned(rows)
    if len(stamps) < 2:
        raise BagError(f"bag {str(bag_dir)!r} holds {len(stamps)} complete gyro samples; "
                       f"need at least 2")
    t0 = int(stamps[0])
    t = (stamps - t0) / 1e9
    params = _initial_parameters(custom, rows.get("parameter_events", []), bag_dir)
    if overrides:
        params.update(overrides)
    events = [ParameterEvent((ts - t0) / 1e9, int(ts), new, changed)
              for ts, new, changed in rows.get("parameter_events", [])]
    imu, orbit, pattern, rate = arr["imu"], arr["orbit"], arr["pattern"], arr["rate"]
    return BagData(
        path=bag_dir, custom=custom, source=custom.get("mrig_sim_source", "unknown"),
        node_name=node_name or "", topics=topics, names=names, t0_ns=t0, stamps_ns=stamps, t=t,
        yaw=np.unwrap(imu[:, 1]), rate_out=imu[:, 2], rate_var=imu[:, 3],
        major=orbit[:, 1], quadrature=orbit[:, 2], energy=orbit[:, 3],
        modal_angle=pattern[:, 1], physical_angle=pattern[:, 2], momentum=pattern[:, 3],
        true_rate=rate[:, 1], ideal_rate=rate[:, 2], model_drift=rate[:, 3],
        parameters=params, events=events,
        diagnostics=[((ts - t0) / 1e9, lvl, text) for ts, lvl, text, _
                     in rows.get("diagnostics", [])],
        diagnostic_values=rows["diagnostics"][-1][3] if rows.get("diagnostics") else {},
        **_control_columns(rows.get("control", [])))


def _control_columns(rows: list) -> dict:
    """``control`` of :class:`BagData` from the ``resonator/control`` rows (those whose label
    and length agree with the first one)."""
    if not rows:
        return {}
    label, size = rows[0][1], len(rows[0][2])
    names = label.split(",") if label else [f"data[{i}]" for i in range(size)]
    keep = [r for r in rows if r[1] == label and len(r[2]) == size == len(names)]
    if not keep:
        return {}
    table = np.array([r[2] for r in keep], dtype=float)
    columns = {n: table[:, i] for i, n in enumerate(names)}
    return {"control": {"stamp_ns": np.array([r[0] for r in keep], dtype=np.int64), **columns}}


def _initial_parameters(custom: dict[str, str], events: Iterable, bag_dir: Path
                        ) -> dict[str, object]:
    text = custom.get("parameters")
    if text:
        try:
            values = json.loads(text)
        except json.JSONDecodeError as exc:
            raise BagError(f"bag {str(bag_dir)!r}: custom_data 'parameters' is not JSON "
                           f"({exc})") from None
        if isinstance(values, dict):
            return dict(values)
    for _, new, _changed in events:
        if new:
            return dict(new)
    return {}
