"""Offered QoS profiles of bag topics (rosbag2 Jazzy, metadata version 9 names).

rosbag2 stores the offered QoS of every topic in the MCAP channel metadata and in
``metadata.yaml``; rosbags' Writer serialises both from the ``rosbags.interfaces.Qos`` that
:meth:`QosProfile.to_rosbags` gives.

Durations are ``(sec, nsec)`` pairs; ``(9223372036, 854775807)`` is ``RMW_DURATION_INFINITE``,
which is what a Jazzy publisher with default deadline/lifespan/lease duration reports.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from .errors import InvalidArgumentError

#: ``RMW_DURATION_INFINITE`` as (sec, nsec).
DURATION_INFINITE: tuple[int, int] = (9223372036, 854775807)

_HISTORY = ("keep_last", "keep_all", "system_default", "unknown")
_RELIABILITY = ("reliable", "best_effort", "system_default", "best_available", "unknown")
_DURABILITY = ("volatile", "transient_local", "system_default", "best_available", "unknown")
_LIVELINESS = ("automatic", "manual_by_topic", "system_default", "best_available", "unknown")


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile (rmw names, lower case, as in rosbag2 version 9 metadata).

    Attributes:
        history: ``keep_last`` or ``keep_all``.
        depth: History depth (messages); used with ``keep_last``.
        reliability: ``reliable`` or ``best_effort``.
        durability: ``volatile`` or ``transient_local``.
        deadline: (sec, nsec); infinite by default.
        lifespan: (sec, nsec); infinite by default.
        liveliness: ``automatic`` or ``manual_by_topic``.
        liveliness_lease_duration: (sec, nsec); infinite by default.
        avoid_ros_namespace_conventions: rmw flag, normally False.
    """

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = DURATION_INFINITE
    lifespan: tuple[int, int] = DURATION_INFINITE
    liveliness: str = "automatic"
    liveliness_lease_duration: tuple[int, int] = DURATION_INFINITE
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (
            ("history", _HISTORY),
            ("reliability", _RELIABILITY),
            ("durability", _DURABILITY),
            ("liveliness", _LIVELINESS),
        ):
            if getattr(self, name) not in allowed:
                msg = f"QoS {name} {getattr(self, name)!r} is not one of {allowed}"
                raise InvalidArgumentError(msg)
        if not isinstance(self.depth, int) or self.depth < 0:
            msg = f"QoS depth must be a non-negative int, got {self.depth!r}"
            raise InvalidArgumentError(msg)

    def as_dict(self) -> dict[str, Any]:
        """The profile as the mapping rosbag2 writes (key order as rosbag2)."""

        def dur(value: tuple[int, int]) -> dict[str, int]:
            return {"sec": int(value[0]), "nsec": int(value[1])}

        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dur(self.deadline),
            "lifespan": dur(self.lifespan),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": dur(self.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }


    def to_rosbags(self) -> Qos:
        """The same profile as ``rosbags.interfaces.Qos`` (what rosbags' Writer stores)."""
        return Qos(QosHistory[self.history.upper()], self.depth,
                   QosReliability[self.reliability.upper()],
                   QosDurability[self.durability.upper()], QosTime(*self.deadline),
                   QosTime(*self.lifespan), QosLiveliness[self.liveliness.upper()],
                   QosTime(*self.liveliness_lease_duration),
                   self.avoid_ros_namespace_conventions)

    @classmethod
    def from_rosbags(cls, qos: Qos) -> QosProfile:
        """The profile of a ``rosbags.interfaces.Qos`` (e.g. parsed from a bag)."""
        return cls(history=qos.history.name.lower(), depth=int(qos.depth),
                   reliability=qos.reliability.name.lower(),
                   durability=qos.durability.name.lower(), deadline=tuple(qos.deadline),
                   lifespan=tuple(qos.lifespan), liveliness=qos.liveliness.name.lower(),
                   liveliness_lease_duration=tuple(qos.liveliness_lease_duration),
                   avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


#: Named profiles accepted by ``BagWriter.add_topic(..., qos=NAME)``.
#: ``reliable``: rclpy's default publisher QoS (reliable, volatile, keep_last 10).
#: ``transient_local``: latched topics such as /tf_static (reliable, transient_local, keep_last 1,
#: as tf2_ros' StaticTransformBroadcaster offers).
#: ``best_effort``: the sensor-data profile (best_effort, volatile, keep_last 5).
QOS_PRESETS: dict[str, QosProfile] = {
    "reliable": QosProfile(),
    "transient_local": QosProfile(depth=1, durability="transient_local"),
    "best_effort": QosProfile(depth=5, reliability="best_effort"),
}


def resolve_qos(qos: str | QosProfile) -> QosProfile:
    """Return the profile for a preset name or a :class:`QosProfile`."""
    if isinstance(qos, QosProfile):
        return qos
    try:
        return QOS_PRESETS[qos]
    except (KeyError, TypeError):
        msg = f"unknown QoS preset {qos!r}; use one of {sorted(QOS_PRESETS)} or a QosProfile"
        raise InvalidArgumentError(msg) from None

