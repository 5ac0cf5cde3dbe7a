"""rclpy.executors. spin() runs its nodes' timers on their periods for HATO_STANDIN_SPIN_S
seconds of wall time (every timer at least HATO_STANDIN_TIMER_CALLS times; no messages arrive here), then ends as rclpy
does when the context is shut down from outside: with ExternalShutdownException."""

from __future__ import annotations

import time

from rclpy import _standin
from rclpy.context import Context, get_default_context


class ExternalShutdownException(Exception):
    """The context was shut down while spinning (a signal, another thread)."""


class ShutdownException(Exception):
    pass


class TimeoutException(Exception):
    pass


class Executor:
    def __init__(self, *, context: Context | None = None) -> None:
        self._context = context or get_default_context()
        self._nodes: list = []
        self._is_shutdown = False

    @property
    def context(self) -> Context:
        return self._context

    def add_node(self, node) -> bool:
        if node in self._nodes:
            return False
        self._nodes.append(node)
        node.executor = self
        return True

    def remove_node(self, node) -> None:
        if node in self._nodes:
            self._nodes.remove(node)

    def get_nodes(self) -> list:
        return list(self._nodes)

    def wake(self) -> None:
        pass

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self._is_shutdown = True
        self._nodes = []
        return True

    def create_task(self, callback, *args, **kwargs):
        raise NotImplementedError("the rclpy stand-in runs no tasks")

    def _timers(self) -> list:
        return [t for n in self._nodes for t in n.timers if not t.is_canceled()]

    def _deliver(self) -> bool:
        from rclpy.serialization import deserialize_message

        delivered = False
        for sub in [s for n in self._nodes for s in n.subscriptions]:
            for data in sub.take_all():
                sub.received += 1
                sub.callback(data if sub.raw else deserialize_message(data, sub.msg_type))
                delivered = True
        return delivered

    def _fire_due(self, now: float) -> bool:
        fired = self._deliver()
        for timer in sorted(self._timers(), key=lambda t: t.timer_period_ns):
            due = self._due.setdefault(id(timer), self._start + timer.timer_period_ns / 1e9)
            if due <= now and not timer.is_canceled():
                self._due[id(timer)] = max(due + timer.timer_period_ns / 1e9, now)
                timer.calls += 1
                timer.callback()
                fired = True
        return fired

    def spin_once(self, timeout_sec: float | None = None) -> None:
        if self._is_shutdown:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()
        now = time.monotonic()
        if not hasattr(self, "_start"):
            self._start, self._due = now, {}
        if now - self._start >= _standin.SPIN_S:
            for timer in self._timers():  # every callback runs at least MIN_TIMER_CALLS times
                while timer.calls < _standin.MIN_TIMER_CALLS and not timer.is_canceled():
                    timer.calls += 1
                    timer.callback()
            raise ExternalShutdownException()
        if not self._fire_due(now):
            waits = [self._due.get(id(t), now) - now for t in self._timers()]
            limit = 0.01 if timeout_sec is None or timeout_sec < 0 else min(timeout_sec, 0.01)
            time.sleep(max(0.0, min(waits + [limit])))

    def spin(self) -> None:
        while True:
            self.spin_once()

    def spin_until_future_complete(self, future, timeout_sec: float | None = None) -> None:
        while not future.done():
            self.spin_once(timeout_sec)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.shutdown()


class SingleThreadedExecutor(Executor):
    def __init__(self, *, context: Context | None = None) -> None:
        super().__init__(context=context)


class MultiThreadedExecutor(Executor):
    def __init__(self, num_threads: int | None = None, *, context: Context | None = None) -> None:
        if num_threads is not None and (not isinstance(num_threads, int) or num_threads <= 0):
            raise ValueError("num_threads must be a positive integer")
        super().__init__(context=context)
