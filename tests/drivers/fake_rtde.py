"""A fake UR5e behind ur_rtde-shaped control and receive interfaces, on a simulated clock.

``waitPeriod`` advances the clock by one servo period (so tests run as fast as the CPU allows);
the robot tracks each servoJ target exactly, or with a lag when ``track`` is below 1.
"""

from __future__ import annotations

import threading
import time

import numpy as np


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class FakeRTDEReceive:
    """``fail["getActualQ"] = exc`` makes that call raise; ``q_length`` truncates the reading."""

    def __init__(self, q0) -> None:
        self.q = np.asarray(q0, dtype=float).copy()
        self.qd = np.zeros(6)
        self.tcp_pose = np.array([0.3, -0.1, 0.4, 0.0, 0.0, np.pi / 2])
        self.fail: dict[str, BaseException] = {}
        self.q_length: int | None = None

    def getActualQ(self):  # noqa: N802 (ur_rtde's names)
        if "getActualQ" in self.fail:
            raise self.fail["getActualQ"]
        return self.q.tolist()[: self.q_length]

    def getActualQd(self):  # noqa: N802
        return self.qd.tolist()

    def getActualTCPPose(self):  # noqa: N802
        return self.tcp_pose.tolist()


class FakeRTDEControl:
    """``clock=None`` runs in real time (for node tests): waitPeriod sleeps out the period."""

    def __init__(self, clock: FakeClock | None, receive: FakeRTDEReceive, period: float = 0.002,
                 track: float = 1.0) -> None:
        self.clock = clock
        self.lock = threading.Lock()
        self.receive = receive
        self.period = period
        self.track = track
        self.servo_calls: list[tuple] = []
        self.stop_calls = 0
        self.movej_calls: list[tuple] = []
        self.refuse_servo = False
        self.fail: dict[str, BaseException] = {}  # method name -> exception it raises

    def _maybe_fail(self, name: str) -> None:
        if name in self.fail:
            raise self.fail[name]

    def initPeriod(self):  # noqa: N802
        self._maybe_fail("initPeriod")
        return time.monotonic() if self.clock is None else self.clock()

    def waitPeriod(self, t_start):  # noqa: N802
        self._maybe_fail("waitPeriod")
        if self.clock is None:
            time.sleep(max(0.0, t_start + self.period - time.monotonic()))
        else:
            self.clock.t = max(self.clock.t, t_start + self.period)

    def servoJ(self, q, speed, acceleration, time, lookahead_time, gain):  # noqa: N802
        self._maybe_fail("servoJ")
        if self.refuse_servo:
            return False
        with self.lock:
            self.servo_calls.append((list(q), speed, acceleration, time, lookahead_time, gain))
        q = np.asarray(q, dtype=float)
        self.receive.q = self.receive.q + self.track * (q - self.receive.q)
        return True

    def servoStop(self, a: float = 10.0):  # noqa: N802
        with self.lock:
            self.stop_calls += 1
        return True

    def moveJ(self, q, speed=1.05, acceleration=1.4, asynchronous=False):  # noqa: N802
        self.movej_calls.append((list(q), speed, acceleration))
        self.receive.q = np.asarray(q, dtype=float).copy()
        return True
