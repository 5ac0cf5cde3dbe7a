"""ROS time: Time, Duration and a clock that follows /clock when ``use_sim_time`` is set."""

from __future__ import annotations

import threading
import time as _time
from dataclasses import dataclass

from hato.graph.msgs import get_message


@dataclass(frozen=True, order=True)
class Duration:
    nanoseconds: int = 0

    def __init__(self, *, seconds: float = 0, nanoseconds: int = 0) -> None:
        object.__setattr__(self, "nanoseconds", int(round(seconds * 1e9)) + int(nanoseconds))

    def to_msg(self):
        msg = get_message("builtin_interfaces/msg/Duration")()
        msg.sec, msg.nanosec = divmod(self.nanoseconds, 1_000_000_000)
        return msg

    def __add__(self, other: Duration) -> Duration:
        return Duration(nanoseconds=self.nanoseconds + other.nanoseconds)


@dataclass(frozen=True, order=True)
class Time:
    nanoseconds: int = 0

    def __init__(self, *, seconds: float = 0, nanoseconds: int = 0, clock_type: str = "ros") -> None:
        object.__setattr__(self, "nanoseconds", int(round(seconds * 1e9)) + int(nanoseconds))

    def seconds_nanoseconds(self) -> tuple[int, int]:
        return divmod(self.nanoseconds, 1_000_000_000)

    def to_msg(self):
        msg = get_message("builtin_interfaces/msg/Time")()
        msg.sec, msg.nanosec = self.seconds_nanoseconds()
        return msg

    @classmethod
    def from_msg(cls, msg) -> Time:
        return cls(nanoseconds=int(msg.sec) * 1_000_000_000 + int(msg.nanosec))

    def __sub__(self, other):
        if isinstance(other, Time):
            return Duration(nanoseconds=self.nanoseconds - other.nanoseconds)
        return Time(nanoseconds=self.nanoseconds - other.nanoseconds)

    def __add__(self, other: Duration) -> Time:
        return Time(nanoseconds=self.nanoseconds + other.nanoseconds)


class Clock:
    """System time, or simulated time from /clock (0 until the first /clock message, as in ROS)."""

    def __init__(self) -> None:
        self._sim = False
        self._sim_ns = 0
        self._cond = threading.Condition()

    @property
    def ros_time_is_active(self) -> bool:
        return self._sim

    def set_sim_time(self, active: bool) -> None:
        self._sim = bool(active)

    def set_sim_ns(self, ns: int) -> None:
        with self._cond:
            self._sim_ns = ns
            self._cond.notify_all()

    def now_ns(self) -> int:
        return self._sim_ns if self._sim else _time.time_ns()

    def now(self) -> Time:
        return Time(nanoseconds=self.now_ns())

    def sleep_for(self, duration: Duration | float) -> None:
        ns = duration.nanoseconds if isinstance(duration, Duration) else int(duration * 1e9)
        deadline = self.now_ns() + ns
        if not self._sim:
            _time.sleep(max(0.0, ns / 1e9))
            return
        with self._cond:
            while self._sim and self._sim_ns < deadline:
                self._cond.wait(0.1)
