"""rclpy.context.Context: init once, shutdown once, the global ROS arguments."""

from __future__ import annotations

import os
from typing import Any

from rclpy import _standin
from rclpy._rclpy_pybind11 import RCLError


class Context:
    def __init__(self) -> None:
        self._ok = False
        self._initialized = False
        self.argv: list[str] = []
        self.ros_args: dict[str, Any] = {}
        self._domain_id = 0
        self._callbacks: list = []

    def init(self, args: list[str] | None = None, *, initialize_logging: bool = True,
             domain_id: int | None = None) -> None:
        if self._initialized:
            raise RuntimeError("Context.init() must only be called once")
        import sys

        argv = list(sys.argv if args is None else args)
        try:
            _, self.ros_args = _standin.split_ros_args(argv)
        except _standin.RosArgsError as exc:
            raise RCLError(f"failed to initialize rcl: {exc}") from None
        env = os.environ.get("ROS_DOMAIN_ID", "")
        if domain_id is not None and not (isinstance(domain_id, int) and 0 <= domain_id < 233):
            raise RCLError(f"invalid domain id {domain_id!r}")
        self._domain_id = domain_id if domain_id is not None else int(env or 0)
        self.argv = argv
        self._ok = self._initialized = True

    def ok(self) -> bool:
        return self._ok

    def shutdown(self) -> None:
        if not self._ok:
            raise RCLError("failed to shutdown: rcl_shutdown already called on the given context")
        self._ok = False
        for cb in list(self._callbacks):
            cb()

    def try_shutdown(self) -> None:
        if self._ok:
            self.shutdown()

    def on_shutdown(self, callback) -> None:
        self._callbacks.append(callback)

    def get_domain_id(self) -> int:
        return self._domain_id

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.try_shutdown()


_default: Context | None = None


def get_default_context(*, shutting_down: bool = False) -> Context:
    """The global context; after rclpy.shutdown() the next use gets a fresh one, as in rclpy."""
    global _default
    if _default is None:
        _default = Context()
    context = _default
    if shutting_down:
        _default = None
    return context
