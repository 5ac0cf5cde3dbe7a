"""rclpy.timer.Timer and Rate."""

from __future__ import annotations

from rclpy.clock import Clock


class Timer:
    def __init__(self, callback, callback_group, timer_period_ns: int, clock: Clock, *,
                 context=None, autostart: bool = True) -> None:
        self.callback, self.callback_group = callback, callback_group
        self._period_ns, self._clock = timer_period_ns, clock
        self._canceled = not autostart
        self.calls = 0
        self._destroyed = False

    @property
    def handle(self):
        return self

    def destroy(self) -> None:
        self._destroyed = True
        self._canceled = True

    @property
    def clock(self) -> Clock:
        return self._clock

    @property
    def timer_period_ns(self) -> int:
        return self._period_ns

    @timer_period_ns.setter
    def timer_period_ns(self, value: int) -> None:
        self._period_ns = int(value)

    def is_ready(self) -> bool:
        return not self._canceled

    def is_canceled(self) -> bool:
        return self._canceled

    def cancel(self) -> None:
        self._canceled = True

    def reset(self) -> None:
        self._canceled = False

    def time_since_last_call(self) -> int:
        return 0

    def time_until_next_call(self) -> int | None:
        return None if self._canceled else 0


class Rate:
    def __init__(self, timer: Timer, *, context=None) -> None:
        self._timer = timer

    def sleep(self) -> None:
        pass

    def destroy(self) -> None:
        self._timer.destroy()
