"""QoS profiles with rclpy's names and enum values, and the topic table's named profiles."""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

from hato.graph import backend


class HistoryPolicy(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    KEEP_LAST = 1
    KEEP_ALL = 2


class ReliabilityPolicy(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    RELIABLE = 1
    BEST_EFFORT = 2


class DurabilityPolicy(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    TRANSIENT_LOCAL = 1
    VOLATILE = 2


@dataclass(frozen=True)
class QoSProfile:
    """The subset of ROS 2 QoS that matters for matching and delivery."""

    depth: int = 10
    history: HistoryPolicy = HistoryPolicy.KEEP_LAST
    reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE
    durability: DurabilityPolicy = DurabilityPolicy.VOLATILE

    def __post_init__(self) -> None:
        if not isinstance(self.depth, int) or self.depth < 0:
            raise ValueError(f"QoS depth must be a non-negative integer, got {self.depth!r}")
        object.__setattr__(self, "history", HistoryPolicy(self.history))
        object.__setattr__(self, "reliability", ReliabilityPolicy(self.reliability))
        object.__setattr__(self, "durability", DurabilityPolicy(self.durability))
        if self.history == HistoryPolicy.KEEP_LAST and self.depth == 0:
            raise ValueError("QoS KEEP_LAST needs a depth of at least 1")


qos_profile_system_default = QoSProfile()
qos_profile_sensor_data = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
qos_profile_parameter_events = QoSProfile(depth=1000)
qos_profile_clock_subscription = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

# Named profiles used by the topic table (hato.topics).
PROFILES: dict[str, QoSProfile] = {
    "state": QoSProfile(depth=10),
    "sensor": QoSProfile(depth=5),
    "latched": QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    "clock": QoSProfile(depth=10),
    "sensor_data": qos_profile_sensor_data,
    "default": qos_profile_system_default,
}


def as_profile(qos: QoSProfile | int) -> QoSProfile:
    """rclpy accepts a depth in place of a profile; so do we."""
    if isinstance(qos, QoSProfile):
        return qos
    if isinstance(qos, bool) or not isinstance(qos, int):
        raise TypeError(f"qos must be a QoSProfile or an int depth, got {qos!r}")
    return QoSProfile(depth=qos)


def profile(name: str):
    """A named profile, as the active backend's QoSProfile."""
    try:
        p = PROFILES[name]
    except KeyError:
        raise KeyError(f"unknown QoS profile {name!r}; known: {', '.join(PROFILES)}") from None
    return to_backend(p)


def to_backend(p: QoSProfile):
    if backend.name() != "rclpy":
        return p
    from rclpy import qos as rq

    return rq.QoSProfile(
        depth=p.depth,
        history=rq.HistoryPolicy(int(p.history)),
        reliability=rq.ReliabilityPolicy(int(p.reliability)),
        durability=rq.DurabilityPolicy(int(p.durability)),
    )


def with_depth(p: QoSProfile, depth: int) -> QoSProfile:
    return replace(p, depth=depth)
