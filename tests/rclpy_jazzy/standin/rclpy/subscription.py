"""rclpy.subscription.Subscription."""

from __future__ import annotations

from collections import deque
from typing import Any

from rclpy import _standin
from rclpy.qos import HistoryPolicy


class Subscription:
    def __init__(self, node, msg_type: Any, topic: str, callback, callback_group, qos_profile,
                 raw: bool) -> None:
        self._node, self.msg_type, self._topic = node, msg_type, topic
        self._callback, self.callback_group = callback, callback_group
        self.qos_profile, self.raw = qos_profile, raw
        self._destroyed = False
        keep_all = qos_profile.history == HistoryPolicy.KEEP_ALL
        self._queue: deque = deque(maxlen=None if keep_all else max(1, qos_profile.depth))
        self.received = 0
        _standin.SUBSCRIPTIONS.append(self)

    def enqueue(self, data: bytes) -> None:
        self._queue.append(data)

    def take_all(self) -> list[bytes]:
        items = list(self._queue)
        self._queue.clear()
        return items

    def get_publisher_count(self) -> int:
        return sum(1 for n in _standin.NODES if not n._destroyed
                   for p in n.publishers if p.topic_name == self._topic)

    @property
    def handle(self):
        return self

    def destroy(self) -> None:
        self._destroyed = True
        if self in _standin.SUBSCRIPTIONS:
            _standin.SUBSCRIPTIONS.remove(self)

    @property
    def topic_name(self) -> str:
        return self._topic

    @property
    def callback(self):
        return self._callback

    @callback.setter
    def callback(self, value) -> None:
        self._callback = value
