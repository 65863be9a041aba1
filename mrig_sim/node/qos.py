"""QoS of the node's sensor output and rate input (REP 2003) and their ``qos_overrides``.

REP 2003 ("Sensor Data and Map QoS Settings", https://ros.org/reps/rep-2003.html) asks a
sensor driver to publish its data with the ROS API's ``SystemDefaultsQoS`` (reliable,
volatile) and the consumers to subscribe with ``SensorDataQoS`` (best effort): a best-effort
subscriber matches a reliable publisher, the reverse does not. :func:`imu_qos` is that
profile with reliability and durability stated explicitly (``reliable``, ``volatile``) and
history and depth left to the middleware (``system_default``, depth 0 =
``RMW_QOS_POLICY_DEPTH_SYSTEM_DEFAULT``: the middleware's own default). Stating the two
matching policies matters: the literal ``qos_profile_system_default`` is offered by Fast DDS
as *transient_local* (seen in the graph here), which would latch a 200 Hz stream.

The ``angular_rate`` subscription is a consumer: it keeps the sensor-data profile of its
:class:`~mrig_sim.node.messages.TopicSpec` (best effort, keep_last 5), which matches reliable
and best-effort publishers.

Both entities are created with :func:`overriding_options` (rclpy
``QoSOverridingOptions.with_default_policies()``): rclpy declares the read-only parameters
``qos_overrides.<resolved topic>.publisher.{history,depth,reliability}`` (``subscription``
for the input) and applies a value given at start-up (params file or ``-p``). The topic is
the *resolved* name: ``/imu`` for the node in the root namespace, ``/robot1/imu`` with
``-r __ns:=/robot1`` (and the remapped name when remapped).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from mrig_sim.params import ParameterError

#: policies declared by QoSOverridingOptions.with_default_policies() and their allowed values
#: (rclpy upper-cases a value and looks it up in its HistoryPolicy / ReliabilityPolicy enums)
POLICY_VALUES: dict[str, tuple[str, ...] | None] = {
    "history": ("keep_last", "keep_all", "system_default"),
    "depth": None,          # a non-negative integer
    "reliability": ("reliable", "best_effort", "system_default", "best_available"),
}


def imu_qos():
    """The Imu publisher's profile (REP 2003 sensor driver; see the module docstring)."""
    from rclpy.qos import (  # noqa: PLC0415
        DurabilityPolicy,
        HistoryPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )
    return QoSProfile(history=HistoryPolicy.SYSTEM_DEFAULT, depth=0,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def overriding_options():
    """``QoSOverridingOptions`` for history, depth and reliability (rclpy's defaults)."""
    from rclpy.qos_overriding_options import QoSOverridingOptions  # noqa: PLC0415
    return QoSOverridingOptions.with_default_policies()


def override_name(resolved_topic: str, entity: str, policy: str) -> str:
    """Parameter name rclpy declares, e.g. ``qos_overrides./imu.publisher.reliability``."""
    return f"qos_overrides.{resolved_topic}.{entity}.{policy}"


def override_names(imu_topic: str, input_topic: str) -> list[str]:
    """Every ``qos_overrides.*`` parameter the node declares, for the resolved topic names."""
    return [override_name(topic, entity, policy)
            for topic, entity in ((imu_topic, "publisher"), (input_topic, "subscription"))
            for policy in POLICY_VALUES]


def check_overrides(values: Mapping[str, object], known: Iterable[str]) -> list[str]:
    """Validate the ``qos_overrides.*`` start-up values (name -> value) before rclpy applies
    them: raise :class:`ParameterError` (one line naming the parameter and the allowed values)
    for a bad value of a known name; return the names the node does not declare (a topic
    name that is not the resolved one, an undeclared policy), which rclpy ignores."""
    known = set(known)
    unknown = []
    for name, value in values.items():
        if not name.startswith("qos_overrides."):
            continue
        if name not in known:
            unknown.append(name)
            continue
        policy = name.rsplit(".", 1)[1]
        allowed = POLICY_VALUES[policy]
        if allowed is None:
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ParameterError(f"{name}: expected a non-negative integer (queue depth), "
                                     f"got {value!r}")
        elif not isinstance(value, str) or value.lower() not in allowed:
            raise ParameterError(f"{name}: {value!r} is not allowed; expected one of "
                                 + ", ".join(allowed))
    return sorted(unknown)


def check_node_overrides(node, overrides: Mapping[str, object]) -> list[str]:
    """:func:`check_overrides` for the node's start-up overrides (name -> rclpy Parameter),
    with the names it declares for its resolved ``imu`` and ``angular_rate`` topics; returns
    one warning per ignored name."""
    known = override_names(node.resolve_topic_name("imu"),
                           node.resolve_topic_name("angular_rate"))
    values = {name: getattr(p, "value", p) for name, p in overrides.items()}
    return [f"ignoring {name!r}: the node's QoS overrides are {', '.join(known)}"
            for name in check_overrides(values, known)]


__all__ = ["POLICY_VALUES", "check_node_overrides", "check_overrides", "imu_qos",
           "override_name", "override_names", "overriding_options"]
