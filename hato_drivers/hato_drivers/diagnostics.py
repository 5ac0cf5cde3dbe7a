"""Driver health as standard ``diagnostic_msgs/DiagnosticArray`` messages on ``/diagnostics``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hato.graph.msgs import get_message

OK, WARN, ERROR = 0, 1, 2  # DiagnosticStatus levels


def status_array(name: str, level: int, message: str, values: Mapping[str, Any],
                 hardware_id: str = "", stamp: Any = None) -> Any:
    """One DiagnosticArray holding one status (``values`` become its key/value pairs)."""
    array = get_message("diagnostic_msgs/msg/DiagnosticArray")()
    status = get_message("diagnostic_msgs/msg/DiagnosticStatus")()
    pair = get_message("diagnostic_msgs/msg/KeyValue")
    # ``level`` is a ROS ``byte``: bytes under rclpy, an int in hato's own message classes
    status.level = bytes([level]) if isinstance(status.level, bytes) else level
    status.name, status.message, status.hardware_id = name, message, hardware_id
    kvs = []
    for k, v in values.items():
        kv = pair()
        kv.key, kv.value = str(k), str(v)
        kvs.append(kv)
    status.values = kvs
    if stamp is not None:
        array.header.stamp = stamp
    array.status = [status]
    return array


def level_of(status: Any) -> int:
    level = status.level
    return level[0] if isinstance(level, bytes) else int(level)
