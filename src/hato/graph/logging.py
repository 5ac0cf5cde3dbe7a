"""Node loggers with rclpy's methods and ROS 2's console format."""

from __future__ import annotations

import sys
import threading
import time

LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "ERROR": 40, "FATAL": 50}
_default_level = LEVELS["INFO"]
_lock = threading.Lock()


def set_default_level(level: str) -> None:
    global _default_level
    _default_level = parse_level(level)


def parse_level(level: str) -> int:
    key = str(level).strip().upper()
    key = "WARN" if key == "WARNING" else key
    if key not in LEVELS:
        raise ValueError(f"unknown log level {level!r}; use one of {', '.join(LEVELS).lower()}")
    return LEVELS[key]


class Logger:
    def __init__(self, name: str, level: int | None = None) -> None:
        self.name = name
        self._level = level
        self._last: dict[tuple, float] = {}

    def get_child(self, suffix: str) -> Logger:
        return Logger(f"{self.name}.{suffix}", self._level)

    def set_level(self, level: str | int) -> None:
        self._level = level if isinstance(level, int) else parse_level(level)

    def get_effective_level(self) -> int:
        return self._level if self._level is not None else _default_level

    def is_enabled_for(self, level: int) -> bool:
        return level >= self.get_effective_level()

    def log(self, message: str, level: int, *, throttle_duration_sec: float | None = None,
            once: bool = False, skip_first: bool = False) -> bool:
        """Print one line. ``once``, ``throttle_duration_sec`` and ``skip_first`` act per call
        site (the file and line that called the logger), as in rclpy: two different warnings
        never silence each other."""
        if level < self.get_effective_level():
            return False
        key = _call_site() if (once or throttle_duration_sec or skip_first) else None
        if key is not None:
            now = time.monotonic()
            last = self._last.get(key)
            if once and last is not None:
                return False
            if throttle_duration_sec and last is not None and now - last < throttle_duration_sec:
                return False
            self._last[key] = now
            if skip_first and last is None:
                return False
        name = next(k for k, v in LEVELS.items() if v == level)
        with _lock:
            print(f"[{name}] [{time.time():.9f}] [{self.name}]: {message}", file=sys.stderr,
                  flush=True)
        return True

    def debug(self, message: str, **kw) -> bool:
        return self.log(message, LEVELS["DEBUG"], **kw)

    def info(self, message: str, **kw) -> bool:
        return self.log(message, LEVELS["INFO"], **kw)

    def warning(self, message: str, **kw) -> bool:
        return self.log(message, LEVELS["WARN"], **kw)

    warn = warning

    def error(self, message: str, **kw) -> bool:
        return self.log(message, LEVELS["ERROR"], **kw)

    def fatal(self, message: str, **kw) -> bool:
        return self.log(message, LEVELS["FATAL"], **kw)


def _call_site() -> tuple[str, int]:
    """File and line of the first frame outside this module (the logger's caller)."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_code.co_filename == __file__:
        frame = frame.f_back
    return ("?", 0) if frame is None else (frame.f_code.co_filename, frame.f_lineno)


def get_logger(name: str) -> Logger:
    return Logger(name)
