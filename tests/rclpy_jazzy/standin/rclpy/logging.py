"""rclpy.logging: RcutilsLogger with rclpy's filters (throttle, skip_first, once)."""

from __future__ import annotations

import sys
import time
from enum import IntEnum


class LoggingSeverity(IntEnum):
    UNSET = 0
    DEBUG = 10
    INFO = 20
    WARN = 30
    ERROR = 40
    FATAL = 50


_FILTER_PARAMS = {"throttle": {"throttle_duration_sec": None, "throttle_time_source_type": "clock"},
                  "skip_first": {"skip_first": False}, "once": {"once": False}}
_ALL = [p for params in _FILTER_PARAMS.values() for p in params]
COUNTS: dict[str, int] = {}  # severity name -> messages logged


class RcutilsLogger:
    def __init__(self, name: str = "") -> None:
        self.name = name
        self._contexts: dict = {}

    def get_child(self, name: str) -> RcutilsLogger:
        if not name:
            raise ValueError("Child logger name must not be empty.")
        return RcutilsLogger(f"{self.name}.{name}" if self.name else name)

    def set_level(self, level) -> None:
        self.level = LoggingSeverity(level)

    def get_effective_level(self) -> LoggingSeverity:
        return getattr(self, "level", LoggingSeverity.INFO)

    def is_enabled_for(self, severity) -> bool:
        return LoggingSeverity(severity) >= self.get_effective_level()

    def log(self, message, severity, **kwargs) -> bool:
        for kwarg in kwargs:
            if kwarg not in _ALL:
                raise TypeError(f'parameter "{kwarg}" is not one of the recognized logging '
                                f'options "{_ALL}"')
        if kwargs.get("skip_first") is not None and not isinstance(kwargs["skip_first"], bool):
            raise TypeError("skip_first must be a bool")
        if "throttle_duration_sec" in kwargs and not isinstance(kwargs["throttle_duration_sec"],
                                                                 int | float):
            raise TypeError("throttle_duration_sec must be a number")
        if not isinstance(message, str):
            raise TypeError(f"log message must be a str, got {type(message).__name__}")
        severity = LoggingSeverity(severity)
        caller = sys._getframe(2)
        key = (caller.f_code.co_filename, caller.f_lineno)  # rclpy throttles per call site
        ctx = self._contexts.setdefault(key, {"count": 0, "last": None})
        ctx["count"] += 1
        if kwargs.get("once") and ctx["count"] > 1:
            return False
        if kwargs.get("skip_first") and ctx["count"] == 1:
            return False
        period = kwargs.get("throttle_duration_sec")
        now = time.monotonic()
        if period and ctx["last"] is not None and now - ctx["last"] < period:
            return False
        ctx["last"] = now
        if not self.is_enabled_for(severity):
            return False
        COUNTS[severity.name] = COUNTS.get(severity.name, 0) + 1
        print(f"[{severity.name}] [{time.time():.6f}] [{self.name}]: {message}", file=sys.stderr)
        return True

    def debug(self, message, **kwargs) -> bool:
        return self.log(message, LoggingSeverity.DEBUG, **kwargs)

    def info(self, message, **kwargs) -> bool:
        return self.log(message, LoggingSeverity.INFO, **kwargs)

    def warning(self, message, **kwargs) -> bool:
        return self.log(message, LoggingSeverity.WARN, **kwargs)

    def warn(self, message, **kwargs) -> bool:
        return self.log(message, LoggingSeverity.WARN, **kwargs)

    def error(self, message, **kwargs) -> bool:
        return self.log(message, LoggingSeverity.ERROR, **kwargs)

    def fatal(self, message, **kwargs) -> bool:
        return self.log(message, LoggingSeverity.FATAL, **kwargs)


def get_logger(name: str) -> RcutilsLogger:
    if not name:
        raise ValueError("Logger name must not be empty.")
    return RcutilsLogger(name)
