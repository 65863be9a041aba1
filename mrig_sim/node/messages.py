"""Messages of the ``mrig_gyro`` node, built by pure functions (no ``rclpy.init``, no node).

The node and the offline batch/bag writer build every published message here, from a
:class:`~mrig_sim.sensor.core.Sample`, the parameter set and a stamp in integer nanoseconds,
so that a bag written offline is bit-compatible with one recorded from the running node.
:data:`TOPICS` lists every topic: name (relative to the node namespace unless it starts with
``/``), ROS type, message class and QoS (as an rclpy profile and as the offered profile a bag
stores).

Topics (names relative to the node namespace unless absolute; copy into the README)
=====================================================================================

| topic | type | QoS | content |
|---|---|---|---|
| `imu` | `sensor_msgs/msg/Imu` | reliable, volatile, system-default history/depth (REP 2003, node/qos.py; qos_overrides) | REP 145 gyro output at `publish_rate` (below) |
| `resonator/orbit` | `geometry_msgs/msg/Vector3Stamped` | reliable, 10 | x = r major semi-axis, y = q quadrature (minor semi-axis), z = E = (r^2 + q^2)/2; r, q in fractions of the gap |
| `resonator/pattern` | `geometry_msgs/msg/Vector3Stamped` | reliable, 10 | x = modal pattern angle theta [rad, unwrapped], y = physical antinode angle theta/n [rad], z = K = r q |
| `resonator/rate` | `geometry_msgs/msg/Vector3Stamped` | reliable, 10 | x = true input rate [rad/s], y = noise-free rate output (instantaneous precession / eta) [rad/s], z = drift = y - x [rad/s] |
| `resonator/amplitudes` | `geometry_msgs/msg/QuaternionStamped` | reliable, 10 | x, y, z, w = slow amplitudes a, m, b, n (C = a cos + m sin, S = b cos + n sin; gap fractions) |
| `resonator/control` | `std_msgs/msg/Float64MultiArray` | reliable, 10 | loop states, group voltages, trims, residual split: `data` in the order of `layout.dim[0].label` (mrig_sim/sensor/control_row.py, README "The resonator/control topic") |
| `/diagnostics` | `diagnostic_msgs/msg/DiagnosticArray` | reliable, 10 | 1 Hz, one status `mrig_gyro: resonator` (OK / WARN / ERROR + key-values) |
| `angular_rate` (in) | per `rate_input.type` | best effort, 5 | true body rate about +z [rad/s] |

All state topics share the Imu's stamp and `frame_id`; they are published at
`resonator_topics_rate` (:class:`RateDecimator`), the Imu every step.

Subscribed: ``angular_rate`` (type from ``rate_input.type``: ``geometry_msgs/msg/Vector3Stamped``
vector.z, ``geometry_msgs/msg/TwistStamped`` twist.angular.z, ``sensor_msgs/msg/Imu``
angular_velocity.z, ``nav_msgs/msg/Odometry`` twist.twist.angular.z; rad/s about +z).

Imu (REP 145 / REP 103)
-----------------------
``header.stamp`` = node clock at the end of the integration step, ``header.frame_id`` =
``frame_id``. ``orientation`` = yaw-only quaternion (0, 0, sin(psi/2), cos(psi/2)) of the
rotation-angle estimate psi since power-on / ``~/reset`` (modal pattern angle change / eta);
``angular_velocity.z`` = the rate output, the change of psi over the output interval divided
by the interval (so sum(rate dt) reproduces psi exactly), x = y = 0. Covariances (row major):
``angular_velocity_covariance`` = diag(u, u, s2) with u = ``imu.unmeasured_axis_variance`` and
s2 = ``imu.angular_velocity_variance`` if > 0 else the model's rate variance (white-noise
density^2 / dt + mean-square model drift); ``orientation_covariance`` = diag(u, u, the model's
yaw variance, which grows with time since reset); ``linear_acceleration`` is not measured:
``linear_acceleration_covariance[0] = -1``. A positive rotation about +z gives positive yaw
and rate. No field is ever NaN or infinite (non-finite model values are replaced by 0, a
non-finite variance by u).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import QuaternionStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterEvent
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from mrig_sim.sensor.control_row import CONTROL_LABEL, CONTROL_NAMES

#: name of the one DiagnosticStatus the node publishes
DIAGNOSTIC_NAME = "mrig_gyro: resonator"
DIAGNOSTIC_HARDWARE_ID = "mrig_sim virtual MEMS rate-integrating gyroscope"
LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
          "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}
LEVEL_ORDER = ("OK", "WARN", "ERROR")


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the node: relative or absolute name, type, class and QoS."""

    key: str                  # short key used by the node ("imu", "orbit", ...)
    name: str                 # topic name (relative to the node namespace unless absolute)
    type_name: str            # package/msg/Type
    msg_class: type
    depth: int = 10
    reliability: str = "reliable"       # reliable | best_effort
    durability: str = "volatile"

    def rclpy_qos(self):
        """The rclpy QoSProfile the node uses (import of rclpy.qos only; no init)."""
        from rclpy.qos import (  # noqa: PLC0415
            DurabilityPolicy,
            HistoryPolicy,
            QoSProfile,
            ReliabilityPolicy,
        )
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.depth,
            reliability=(ReliabilityPolicy.RELIABLE if self.reliability == "reliable"
                         else ReliabilityPolicy.BEST_EFFORT),
            durability=(DurabilityPolicy.VOLATILE if self.durability == "volatile"
                        else DurabilityPolicy.TRANSIENT_LOCAL))

    def bag_qos(self):
        """The offered QoS a bag stores for this topic (:class:`mrig_sim.recording.QosProfile`)."""
        from mrig_sim.recording import QosProfile  # noqa: PLC0415
        return QosProfile(depth=self.depth, reliability=self.reliability,
                          durability=self.durability)


#: every topic the node publishes (and records), in publication order
TOPICS: dict[str, TopicSpec] = {t.key: t for t in (
    TopicSpec("imu", "imu", "sensor_msgs/msg/Imu", Imu),
    TopicSpec("orbit", "resonator/orbit", "geometry_msgs/msg/Vector3Stamped", Vector3Stamped),
    TopicSpec("pattern", "resonator/pattern", "geometry_msgs/msg/Vector3Stamped",
              Vector3Stamped),
    TopicSpec("rate", "resonator/rate", "geometry_msgs/msg/Vector3Stamped", Vector3Stamped),
    TopicSpec("amplitudes", "resonator/amplitudes", "geometry_msgs/msg/QuaternionStamped",
              QuaternionStamped),
    TopicSpec("control", "resonator/control", "std_msgs/msg/Float64MultiArray",
              Float64MultiArray),
    TopicSpec("diagnostics", "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
              DiagnosticArray),
)}

#: parameter changes in a bag (the node itself publishes them through rclpy)
PARAMETER_EVENTS = TopicSpec("parameter_events", "/parameter_events",
                             "rcl_interfaces/msg/ParameterEvent", ParameterEvent, depth=1000)


@dataclass(frozen=True)
class RateInputType:
    """One accepted type of the ``angular_rate`` topic and how to read z from it."""

    key: str
    spec: TopicSpec

    def rate_of(self, msg) -> float:
        """The z rate [rad/s] of a message of this type."""
        return float(_RATE_FIELDS[self.key](msg))


_RATE_FIELDS = {
    "vector3_stamped": lambda m: m.vector.z,
    "twist_stamped": lambda m: m.twist.angular.z,
    "imu": lambda m: m.angular_velocity.z,
    "odometry": lambda m: m.twist.twist.angular.z,
}

#: ``rate_input.type`` -> input topic (best effort, depth 5: accepts any publisher QoS)
RATE_INPUT_TYPES: dict[str, RateInputType] = {
    key: RateInputType(key, TopicSpec("angular_rate", "angular_rate", type_name, cls, depth=5,
                                      reliability="best_effort"))
    for key, type_name, cls in (
        ("vector3_stamped", "geometry_msgs/msg/Vector3Stamped", Vector3Stamped),
        ("twist_stamped", "geometry_msgs/msg/TwistStamped", TwistStamped),
        ("imu", "sensor_msgs/msg/Imu", Imu),
        ("odometry", "nav_msgs/msg/Odometry", Odometry),
    )
}


# -- helpers ---------------------------------------------------------------------------------
def stamp(t_ns: int) -> Time:
    """builtin_interfaces/Time of integer nanoseconds (>= 0)."""
    t_ns = max(0, int(t_ns))
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def finite(value: float, fallback: float = 0.0) -> float:
    """``value`` as a float if finite, else ``fallback``."""
    value = float(value)
    return value if _isfinite(value) else fallback


_isfinite = math.isfinite


def _variance(value: float, fallback: float) -> float:
    value = float(value)
    return value if (math.isfinite(value) and value > 0.0) else fallback


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` [rad] about +z."""
    half = 0.5 * finite(yaw)
    return 0.0, 0.0, math.sin(half), math.cos(half)


def _set_header(msg, t_ns: int, frame_id: str):
    t_ns = max(0, int(t_ns))
    st = msg.header.stamp
    st.sec, st.nanosec = divmod(t_ns, 1_000_000_000)
    if msg.header.frame_id != frame_id:
        msg.header.frame_id = frame_id
    return msg


def _set_vector3(msg, t_ns: int, frame_id: str, x: float, y: float, z: float):
    _set_header(msg, t_ns, frame_id)
    v = msg.vector
    v.x, v.y, v.z = finite(x), finite(y), finite(z)
    return msg


# -- published messages ----------------------------------------------------------------------
# Each ``fill_*`` function writes every variable field of an existing message in place (the
# node reuses one message per topic: constructing rclpy messages costs ~10x more than filling
# them); the ``*_message`` functions fill a new one. Both give the same field values, hence
# byte-identical CDR.
def _imu_scalars(sample, unmeasured: float, override: float) -> tuple[float, float, float, float]:
    """(yaw, z rate, yaw variance, z rate variance) of the Imu of ``sample``."""
    reading = sample.reading
    rate_var = override if override > 0.0 else _variance(sample.rate_variance, unmeasured)
    angle_var = _variance(sample.angle_variance, unmeasured)
    return finite(reading.estimated_angle), finite(reading.estimated_rate), angle_var, rate_var


def imu_row(sample, unmeasured: float, override: float) -> tuple[float, ...]:
    """The 37 float64 fields of the Imu of ``sample`` in CDR order
    (:data:`mrig_sim.recording.payloads.FLOAT_FIELDS`); the same values as :func:`fill_imu`."""
    yaw, rate, angle_var, rate_var = _imu_scalars(sample, unmeasured, override)
    u = unmeasured
    return (*yaw_quaternion(yaw), u, 0.0, 0.0, 0.0, u, 0.0, 0.0, 0.0, angle_var,
            0.0, 0.0, rate, u, 0.0, 0.0, 0.0, u, 0.0, 0.0, 0.0, rate_var,
            0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def state_rows(sample, state: Iterable[float]) -> dict[str, tuple[float, ...]]:
    """The float fields of the four ``resonator/*`` messages, keyed like :data:`TOPICS`
    (the same values as the ``fill_*`` functions)."""
    r = sample.reading
    return {
        "orbit": (finite(r.major), finite(r.quadrature), finite(r.energy)),
        "pattern": (finite(r.modal_angle), finite(r.physical_angle), finite(r.momentum)),
        "rate": (finite(sample.true_rate), finite(sample.ideal_rate), finite(sample.drift)),
        "amplitudes": tuple(finite(v) for v in state),
    }


def fill_imu(msg: Imu, sample, params: Mapping[str, object], t_ns: int) -> Imu:
    """The REP 145 Imu of ``sample`` (see the module docstring for every field)."""
    unmeasured = float(params["imu.unmeasured_axis_variance"])
    override = float(params["imu.angular_velocity_variance"])
    yaw, rate, angle_var, rate_var = _imu_scalars(sample, unmeasured, override)
    _set_header(msg, t_ns, str(params["frame_id"]))
    o = msg.orientation
    o.x, o.y, o.z, o.w = yaw_quaternion(yaw)
    oc = msg.orientation_covariance
    oc[0], oc[4], oc[8] = unmeasured, unmeasured, angle_var
    av = msg.angular_velocity
    av.x, av.y, av.z = 0.0, 0.0, rate
    ac = msg.angular_velocity_covariance
    ac[0], ac[4], ac[8] = unmeasured, unmeasured, rate_var
    msg.linear_acceleration_covariance[0] = -1.0
    return msg


def fill_orbit(msg: Vector3Stamped, sample, frame_id: str, t_ns: int) -> Vector3Stamped:
    """``resonator/orbit``: (r, q, E)."""
    r = sample.reading
    return _set_vector3(msg, t_ns, frame_id, r.major, r.quadrature, r.energy)


def fill_pattern(msg: Vector3Stamped, sample, frame_id: str, t_ns: int) -> Vector3Stamped:
    """``resonator/pattern``: (theta, theta / n, K = r q)."""
    r = sample.reading
    return _set_vector3(msg, t_ns, frame_id, r.modal_angle, r.physical_angle, r.momentum)


def fill_rate(msg: Vector3Stamped, sample, frame_id: str, t_ns: int) -> Vector3Stamped:
    """``resonator/rate``: (true rate, noise-free rate output, drift)."""
    return _set_vector3(msg, t_ns, frame_id, sample.true_rate, sample.ideal_rate, sample.drift)


def fill_amplitudes(msg: QuaternionStamped, state: Iterable[float], frame_id: str,
                    t_ns: int) -> QuaternionStamped:
    """``resonator/amplitudes``: slow amplitudes (a, m, b, n) as (x, y, z, w)."""
    a, m, b, n = (finite(v) for v in state)
    _set_header(msg, t_ns, frame_id)
    q = msg.quaternion
    q.x, q.y, q.z, q.w = a, m, b, n
    return msg


def fill_control(msg: Float64MultiArray, row: Iterable[float]) -> Float64MultiArray:
    """``resonator/control``: ``data`` = :func:`~mrig_sim.sensor.control_row.control_row`,
    one layout dimension labelled with the field names (no header: the topic is published in
    the same step as the stamped ``resonator/*`` messages, and a bag's log time is that stamp)."""
    if not msg.layout.dim:
        size = len(CONTROL_NAMES)
        msg.layout.dim = [MultiArrayDimension(label=CONTROL_LABEL, size=size, stride=size)]
        msg.layout.data_offset = 0
    msg.data = [finite(v) for v in row]
    return msg


def control_message(row: Iterable[float]) -> Float64MultiArray:
    return fill_control(Float64MultiArray(), row)


def imu_message(sample, params: Mapping[str, object], t_ns: int) -> Imu:
    return fill_imu(Imu(), sample, params, t_ns)


def orbit_message(sample, frame_id: str, t_ns: int) -> Vector3Stamped:
    return fill_orbit(Vector3Stamped(), sample, frame_id, t_ns)


def pattern_message(sample, frame_id: str, t_ns: int) -> Vector3Stamped:
    return fill_pattern(Vector3Stamped(), sample, frame_id, t_ns)


def rate_message(sample, frame_id: str, t_ns: int) -> Vector3Stamped:
    return fill_rate(Vector3Stamped(), sample, frame_id, t_ns)


def amplitudes_message(state: Iterable[float], frame_id: str, t_ns: int) -> QuaternionStamped:
    return fill_amplitudes(QuaternionStamped(), state, frame_id, t_ns)


class SampleMessages:
    """One reusable message per per-step topic (keys of :data:`TOPICS` but ``diagnostics``).

    :meth:`fill` rewrites them in place and returns the dict; publish or serialise them before
    the next call. The messages equal those of :func:`sample_messages` field by field (the
    same ``fill_*`` functions; the parameter lookups are cached per parameter set).
    """

    def __init__(self) -> None:
        self.messages = {"imu": Imu(), "orbit": Vector3Stamped(), "pattern": Vector3Stamped(),
                         "rate": Vector3Stamped(), "amplitudes": QuaternionStamped(),
                         "control": Float64MultiArray()}
        self._params = None
        self._imu_params: dict[str, object] = {}
        self._frame_id = ""

    def fill(self, sample, state: Iterable[float], params: Mapping[str, object],
             t_ns: int, resonator: bool = True,
             control: Iterable[float] | None = None) -> dict[str, object]:
        """Fill the messages of one step; ``resonator=False``: the Imu only (the
        ``resonator/*`` topics are not due, :class:`RateDecimator`); ``control``: the row of
        ``resonator/control`` (None: that message is left out)."""
        m = self.messages
        if params is not self._params:
            self._params = params
            self._frame_id = str(params["frame_id"])
            self._imu_params = {k: params[k] for k in _IMU_PARAMS}
        frame_id = self._frame_id
        fill_imu(m["imu"], sample, self._imu_params, t_ns)
        if not resonator:
            return {"imu": m["imu"]}
        fill_orbit(m["orbit"], sample, frame_id, t_ns)
        fill_pattern(m["pattern"], sample, frame_id, t_ns)
        fill_rate(m["rate"], sample, frame_id, t_ns)
        fill_amplitudes(m["amplitudes"], state, frame_id, t_ns)
        if control is None:
            return {k: v for k, v in m.items() if k != "control"}
        fill_control(m["control"], control)
        return m


_IMU_PARAMS = ("frame_id", "imu.unmeasured_axis_variance", "imu.angular_velocity_variance")

#: the per-step topics besides the Imu, published at ``resonator_topics_rate``
RESONATOR_KEYS = ("orbit", "pattern", "rate", "amplitudes", "control")


class RateDecimator:
    """Which steps publish the ``resonator/*`` topics: the first step at or after each multiple
    of ``1 / resonator_topics_rate`` (on the stamp clock); every step when that rate is at least
    ``publish_rate``. The node and the batch bag use the same rule."""

    def __init__(self, rate_hz: float, publish_rate_hz: float) -> None:
        self.set_rates(rate_hz, publish_rate_hz)

    def set_rates(self, rate_hz: float, publish_rate_hz: float) -> None:
        self.rate = float(rate_hz)
        self.every_step = self.rate >= float(publish_rate_hz)
        self._last: int | None = None

    def due(self, t_ns: int) -> bool:
        """True if the step stamped ``t_ns`` publishes the resonator topics."""
        if self.every_step:
            return True
        # 1e-6 of a period absorbs the rounding of stamps on an exact grid
        index = math.floor(t_ns * 1e-9 * self.rate + 1e-6)
        if index == self._last:
            return False
        self._last = index
        return True


def sample_messages(sample, state: Iterable[float], params: Mapping[str, object],
                    t_ns: int, control: Iterable[float] | None = None) -> dict[str, object]:
    """Every per-step message (new objects), keyed like :data:`TOPICS` (all but diagnostics;
    ``resonator/control`` only with its ``control`` row)."""
    return SampleMessages().fill(sample, state, params, t_ns, control=control)


def worst_level(*levels: str) -> str:
    """The most severe of OK / WARN / ERROR."""
    return max(levels, key=LEVEL_ORDER.index) if levels else "OK"


def format_value(value: object) -> str:
    """KeyValue text: floats with 9 significant digits, bools as true/false."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.9g}"
    return str(value)


def resonator_values(sample, params: Mapping[str, object], model) -> list[tuple[str, object]]:
    """Key-values of the resonator state and its configuration (for DiagnosticStatus)."""
    r = sample.reading
    coeffs = model.coefficients
    f0 = coeffs.omega / (2.0 * math.pi)
    return [
        ("status", sample.status),
        ("data valid", bool(getattr(sample, "valid", True))),
        ("validity", str(getattr(sample, "validity", "ok"))),
        ("amplitude r [gap]", finite(r.major)),
        ("quadrature q [gap]", finite(r.quadrature)),
        ("energy E", finite(r.energy)),
        ("contact amplitude [gap]", finite(r.contact_amplitude)),
        ("estimated angle [rad]", finite(r.estimated_angle)),
        ("modal angle [rad]", finite(r.modal_angle)),
        ("true rate [rad/s]", finite(sample.true_rate)),
        ("drift [rad/s]", finite(sample.drift)),
        ("dc voltage W [V]", float(params["excitation.dc_voltage"])),
        ("ac voltage dW [V]", float(params["excitation.ac_voltage"])),
        ("detuning sigma1", float(coeffs.detuning)),
        ("detuning mode", str(params["excitation.detuning_mode"])),
        ("natural frequency [Hz]", float(f0)),
        ("pump frequency [Hz]", float((2.0 + coeffs.detuning) * f0)),
        ("eta", float(coeffs.eta)),
        ("rest growth rate [1/s]", finite(model.rest_growth_rate)),
        ("quality factor", float(params["resonator.quality_factor"])),
        ("outer radius [m]", float(params["geometry.outer_radius"])),
        ("inner radius [m]", float(params["geometry.inner_radius"])),
    ]


def diagnostics_message(t_ns: int, level: str, message: str,
                        values: Iterable[tuple[str, object]],
                        name: str = DIAGNOSTIC_NAME,
                        hardware_id: str = DIAGNOSTIC_HARDWARE_ID) -> DiagnosticArray:
    """A DiagnosticArray with one status (``level`` one of OK / WARN / ERROR)."""
    status = DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=format_value(v)) for k, v in values])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = stamp(t_ns)
    return msg


def parameter_event_message(node_name: str, t_ns: int,
                            changed: Mapping[str, object] | None = None,
                            new: Mapping[str, object] | None = None) -> ParameterEvent:
    """rcl_interfaces/ParameterEvent for ``node_name`` (fully qualified, e.g. ``/mrig_gyro``)."""
    from rclpy.parameter import Parameter  # noqa: PLC0415  (pure conversion, no init)

    def msgs(values):
        return [Parameter(k, value=v).to_parameter_msg() for k, v in (values or {}).items()]

    return ParameterEvent(stamp=stamp(t_ns), node=node_name, new_parameters=msgs(new),
                          changed_parameters=msgs(changed))
