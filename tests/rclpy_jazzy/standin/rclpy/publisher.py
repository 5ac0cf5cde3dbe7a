"""rclpy.publisher.Publisher: publish() takes an instance of its type (or bytes) and serializes it."""

from __future__ import annotations

from typing import Any

from rclpy import _standin
from rclpy.serialization import serialize_message


class Publisher:
    def __init__(self, node, msg_type: Any, topic: str, qos_profile, callback_group) -> None:
        self._node, self.msg_type, self._topic = node, msg_type, topic
        self.qos_profile, self.callback_group = qos_profile, callback_group
        self.published = 0
        self._destroyed = False

    def publish(self, msg: Any) -> None:
        if self._destroyed:
            raise RuntimeError(f"publisher of {self._topic} is destroyed")
        if isinstance(msg, self.msg_type):
            data = serialize_message(msg)  # rclpy's C conversion: every field must fit
        elif isinstance(msg, bytes):
            data = msg
        else:
            raise TypeError(f"Expected {self.msg_type}, got {type(msg)}")
        self.published += 1
        _standin.deliver(self, data)

    def get_subscription_count(self) -> int:
        return sum(1 for s in _standin.SUBSCRIPTIONS if s.topic_name == self._topic)

    @property
    def topic_name(self) -> str:
        return self._topic

    @property
    def handle(self):
        return self

    def destroy(self) -> None:
        self._destroyed = True

    def assert_liveliness(self) -> None:
        pass

    def wait_for_all_acked(self, timeout=None) -> bool:
        return True
