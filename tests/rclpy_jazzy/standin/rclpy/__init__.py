"""A stand-in for rclpy (ROS 2 Jazzy) with its public signatures, for running hato's node code
where no ROS 2 install exists. Nothing goes on a wire: publishers serialize each message (so a
message that real rclpy could not convert fails here), timers fire a bounded number of times when
an executor spins, and every node is recorded (rclpy._standin.NODES).

Written from rclpy's documented API (keyword-only arguments where rclpy has them, its exceptions,
its parameter typing rules); it checks what real rclpy would refuse and implements no middleware.
"""

from __future__ import annotations

from typing import Any

from rclpy import executors, utilities
from rclpy.context import Context, get_default_context
from rclpy.node import Node

__all__ = ["Context", "Node", "create_node", "executors", "get_global_executor", "init", "ok",
           "shutdown", "spin", "spin_once", "spin_until_future_complete", "try_shutdown",
           "utilities"]

_global_executor = None


def init(*, args: list[str] | None = None, context: Context | None = None,
         domain_id: int | None = None, signal_handler_options: Any = None) -> None:
    (context or get_default_context()).init(args, domain_id=domain_id)


def get_global_executor() -> executors.Executor:
    global _global_executor
    if _global_executor is None:
        _global_executor = executors.SingleThreadedExecutor()
    return _global_executor


def shutdown(*, context: Context | None = None, uninstall_handlers: bool | None = None) -> None:
    global _global_executor
    if _global_executor is not None:
        _global_executor.shutdown()
        _global_executor = None
    (context or get_default_context(shutting_down=True)).shutdown()


def try_shutdown(*, context: Context | None = None,
                 uninstall_handlers: bool | None = None) -> None:
    (context or get_default_context(shutting_down=True)).try_shutdown()


def ok(*, context: Context | None = None) -> bool:
    return (context or get_default_context()).ok()


def create_node(node_name: str, *, context: Context | None = None,
                cli_args: list[str] | None = None, namespace: str | None = None,
                use_global_arguments: bool = True, enable_rosout: bool = True,
                start_parameter_services: bool = True, parameter_overrides: list | None = None,
                allow_undeclared_parameters: bool = False,
                automatically_declare_parameters_from_overrides: bool = False,
                enable_logger_service: bool = False) -> Node:
    return Node(node_name, context=context, cli_args=cli_args, namespace=namespace,
                use_global_arguments=use_global_arguments, enable_rosout=enable_rosout,
                start_parameter_services=start_parameter_services,
                parameter_overrides=parameter_overrides,
                allow_undeclared_parameters=allow_undeclared_parameters,
                automatically_declare_parameters_from_overrides=(
                    automatically_declare_parameters_from_overrides),
                enable_logger_service=enable_logger_service)


def spin_once(node: Node, *, executor: executors.Executor | None = None,
              timeout_sec: float | None = None) -> None:
    ex = executor or get_global_executor()
    try:
        ex.add_node(node)
        ex.spin_once(timeout_sec=timeout_sec)
    finally:
        ex.remove_node(node)


def spin(node: Node, executor: executors.Executor | None = None) -> None:
    ex = executor or get_global_executor()
    try:
        ex.add_node(node)
        ex.spin()
    finally:
        ex.remove_node(node)


def spin_until_future_complete(node: Node, future: Any, executor: executors.Executor | None = None,
                               timeout_sec: float | None = None) -> None:
    ex = executor or get_global_executor()
    try:
        ex.add_node(node)
        ex.spin_until_future_complete(future, timeout_sec=timeout_sec)
    finally:
        ex.remove_node(node)
