"""rclpy.serialization: CDR bytes of a message (through rosbags, as rmw_cyclonedds_cpp writes)."""

from __future__ import annotations

from typing import Any

import rosidl_messages


def _check(msg_type: Any) -> str:
    name = getattr(msg_type, "_type_name", None)
    if name is None or not isinstance(msg_type, rosidl_messages._Metaclass):
        raise TypeError(f"{msg_type!r} is not a ROS 2 message type")
    return name


def serialize_message(message: Any) -> bytes:
    name = _check(type(message))
    rosidl_messages.validate(message)
    return bytes(rosidl_messages.typestore().serialize_cdr(rosidl_messages.to_rosbags(message),
                                                           name))


def deserialize_message(serialized_message: bytes, message_type: Any) -> Any:
    name = _check(message_type)
    if not isinstance(serialized_message, bytes):
        raise TypeError("serialized_message must be bytes")
    obj = rosidl_messages.typestore().deserialize_cdr(serialized_message, name)
    return rosidl_messages.from_rosbags(obj, name)
