"""rclpy.clock: Clock, ROSClock (sim time through set_ros_time_override)."""

from __future__ import annotations

import time as _time

from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.time import Time

__all__ = ["Clock", "ClockType", "ROSClock"]


class Clock:
    def __init__(self, *, clock_type: ClockType = ClockType.SYSTEM_TIME) -> None:
        if not isinstance(clock_type, ClockType):
            raise TypeError("Clock type must be a ClockType enum")
        self._clock_type = clock_type

    @property
    def clock_type(self) -> ClockType:
        return self._clock_type

    def __repr__(self) -> str:
        return f"Clock(clock_type={self._clock_type.name})"

    def now(self) -> Time:
        ns = _time.monotonic_ns() if self._clock_type == ClockType.STEADY_TIME else _time.time_ns()
        return Time(nanoseconds=ns, clock_type=self._clock_type)

    def sleep_for(self, rel_time: Duration, context=None) -> bool:
        if not isinstance(rel_time, Duration):
            raise TypeError("rel_time must be a Duration")
        return self.sleep_until(self.now() + rel_time, context)

    def sleep_until(self, until: Time, context=None) -> bool:
        if not isinstance(until, Time):
            raise TypeError("until must be a Time")
        if until.clock_type != self._clock_type:
            raise ValueError("until's clock type does not match this clock's type")
        left = (until.nanoseconds - self.now().nanoseconds) / 1e9
        if left > 0:
            _time.sleep(min(left, 0.01))  # the stand-in does not wait for real
        return True


class ROSClock(Clock):
    def __init__(self) -> None:
        super().__init__(clock_type=ClockType.ROS_TIME)
        self._active = False
        self._override = 0

    @property
    def ros_time_is_active(self) -> bool:
        return self._active

    def _set_ros_time_is_active(self, enabled: bool) -> None:
        self._active = bool(enabled)

    def set_ros_time_override(self, time: Time) -> None:
        if not isinstance(time, Time):
            raise TypeError("Time must be specified as rclpy.time.Time")
        self._override = time.nanoseconds

    def now(self) -> Time:
        if self._active:
            return Time(nanoseconds=self._override, clock_type=ClockType.ROS_TIME)
        return Time(nanoseconds=_time.time_ns(), clock_type=ClockType.ROS_TIME)
