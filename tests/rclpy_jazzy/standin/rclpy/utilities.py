"""rclpy.utilities: remove_ros_args, ok, shutdown, the default context."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from rclpy import _standin
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context, get_default_context  # noqa: F401 - rclpy exports it here


def remove_ros_args(args: Sequence[str] | None = None) -> list[str]:
    try:
        return _standin.split_ros_args(list(sys.argv if args is None else args))[0]
    except _standin.RosArgsError as exc:
        raise RCLError(str(exc)) from None


def ok(*, context: Context | None = None) -> bool:
    return (context or get_default_context()).ok()


def shutdown(*, context: Context | None = None) -> None:
    (context or get_default_context(shutting_down=True)).shutdown()


def try_shutdown(*, context: Context | None = None) -> None:
    (context or get_default_context(shutting_down=True)).try_shutdown()


def get_rmw_implementation_identifier() -> str:
    return "rmw_cyclonedds_cpp"


def timeout_sec_to_nsec(timeout_sec: float | None) -> int:
    if timeout_sec is None or timeout_sec < 0:
        return -1
    return int(float(timeout_sec) * 1e9)
