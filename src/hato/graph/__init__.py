"""The graph runtime: an rclpy-shaped API that is rclpy itself on a ROS 2 machine and runs on
Eclipse Cyclone DDS (wire-compatible with rmw_cyclonedds_cpp) everywhere else.

Node code imports only from here::

    from hato import graph
    from hato.graph import Node, ParameterDescriptor
    from hato.graph.msgs import get_message

``HATO_GRAPH_BACKEND`` (auto | rclpy | cyclonedds) picks the backend; see hato.graph.backend.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

from hato.graph import backend, qos
from hato.graph.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
    qos_profile_system_default,
)
from hato.stop_signals import (
    Interrupted,
    Terminated,
    install_stop_handlers,
    stop_signals_held,
)

if backend.name() == "rclpy":  # pragma: no cover - needs a ROS 2 install
    import rclpy as _rclpy
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy import executors
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import (  # noqa: F811 - rclpy's own, which its create_* calls accept
        DurabilityPolicy,
        HistoryPolicy,
        QoSProfile,
        ReliabilityPolicy,
        qos_profile_sensor_data,
        qos_profile_system_default,
    )

    init = _rclpy.init
    shutdown = _rclpy.shutdown
    ok = _rclpy.ok
    spin = _rclpy.spin
    spin_once = _rclpy.spin_once
    try_shutdown = _rclpy.try_shutdown
    remove_ros_args = _rclpy.utilities.remove_ros_args
else:
    from hato.graph import executors
    from hato.graph.args import remove_ros_args
    from hato.graph.context import default_context as _ctx
    from hato.graph.node import Node
    from hato.graph.params import Parameter, ParameterDescriptor

    _global_executor: Any = None

    def init(args: list[str] | None = None, *, context: Any = None,
             domain_id: int | None = None) -> None:
        """Start the runtime: parse global ``--ros-args`` and pick the DDS domain."""
        (context or _ctx).init(args, domain_id)

    def ok(context: Any = None) -> bool:
        return (context or _ctx).ok()

    def shutdown(context: Any = None) -> None:
        global _global_executor
        if _global_executor is not None:
            _global_executor.shutdown()
            _global_executor = None
        (context or _ctx).shutdown()

    def try_shutdown(context: Any = None) -> None:
        shutdown(context)

    def _default_executor() -> Any:
        global _global_executor
        if _global_executor is None:
            _global_executor = executors.SingleThreadedExecutor()
        return _global_executor

    def spin(node: Node, executor: Any = None) -> None:
        ex = executor or _default_executor()
        ex.add_node(node)
        try:
            ex.spin()
        except executors.ExternalShutdownException:
            pass
        finally:
            if node.executor is ex:
                ex.remove_node(node)

    def spin_once(node: Node, *, executor: Any = None, timeout_sec: float | None = None) -> None:
        ex = executor or _default_executor()
        ex.add_node(node)
        try:
            ex.spin_once(timeout_sec)
        finally:
            if node.executor is ex:
                ex.remove_node(node)


def topic_qos(topic_name: str) -> Any:
    """The QoS profile the topic table gives ``topic_name``, for the active backend."""
    from hato import topics

    return qos.profile(topics.spec(topic_name).qos)


def spin_until(executor: Any, predicate: Any, timeout_sec: float) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or the timeout passes (either backend)."""
    import time

    deadline = time.monotonic() + timeout_sec
    while not predicate():
        left = deadline - time.monotonic()
        if left <= 0 or not ok():
            return bool(predicate())
        executor.spin_once(timeout_sec=min(left, 0.05))
    return True


def _warn_cleaning_up() -> None:
    print("[WARN] shutting down already: finishing cleanup (SIGKILL aborts it)",
          file=sys.stderr, flush=True)


def _finish_quietly_on_sigterm() -> None:
    """While a node cleans up (a recorder finishing its bag), a further SIGTERM (a supervisor's,
    a process group's) must not cut it short: it is reported and ignored. Ctrl-C still aborts."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGTERM, lambda _signum, _frame: _warn_cleaning_up())


def run_node(node_factory: Any, args: list[str] | None = None, *,
             multithreaded: bool = False) -> int:
    """Run one node as a program: init, spin until Ctrl-C or SIGTERM, clean up.

    Exit status: 0 after a SIGTERM or Ctrl-C at any moment (before, during or after the node's
    construction: whatever exists is closed and destroyed; ``hato up`` starts nodes through
    :mod:`hato.node_program` with both signals held, so even one sent while the interpreter
    starts or imports ends in a status 0). A node whose construction fails (a wrong parameter,
    a missing device) or a malformed command line prints one clear line and exits with status 2
    instead of a traceback.
    """
    argv = list(sys.argv if args is None else args)
    name = getattr(node_factory, "__name__", "node")
    node = ex = None
    status = 0
    main = threading.current_thread() is threading.main_thread()
    try:
        if main:
            install_stop_handlers(on_repeated_term=_warn_cleaning_up, node=True)
        try:
            init(args=argv)
        except ValueError as exc:  # malformed --ros-args, a bad ROS_DOMAIN_ID
            print(f"[FATAL] {name}: {exc}", file=sys.stderr, flush=True)
            status = 2
        if main:  # again: rclpy's init installs handlers of its own
            install_stop_handlers(on_repeated_term=_warn_cleaning_up, node=True)
        if status == 0:
            try:
                node = node_factory()
            except Exception as exc:  # noqa: BLE001 - the message is the interface here
                print(f"[FATAL] {name}: {exc}", file=sys.stderr, flush=True)
                status = 2
        if node is not None:
            ex = (executors.MultiThreadedExecutor() if multithreaded
                  else executors.SingleThreadedExecutor())
            ex.add_node(node)
            _spin_until_stopped(ex)
    except (KeyboardInterrupt, executors.ExternalShutdownException):
        pass  # a stop: the cleanup below runs whenever it came
    finally:
        try:
            _finish_quietly_on_sigterm()
        except Terminated:  # the first SIGTERM arrived on the way here: it is being obeyed
            _finish_quietly_on_sigterm()
        _clean_up(ex, node)
    if status:
        raise SystemExit(status)
    return status


SIGNAL_POLL_S = 0.1


def _spin_until_stopped(ex: Any) -> None:
    """rclpy waits for work in C, where a Python signal handler (the SIGTERM and Ctrl-C handling
    above) cannot run until the wait returns: it spins in waits of at most SIGNAL_POLL_S."""
    if backend.name() != "rclpy":
        ex.spin()
        return
    while ok():
        ex.spin_once(timeout_sec=SIGNAL_POLL_S)


def _clean_up(ex: Any, node: Any) -> None:
    if ex is not None:
        ex.shutdown()
    if node is not None:
        close = getattr(node, "close", None)
        if callable(close):
            close()
        node.destroy_node()
    if ok():
        shutdown()


__all__ = [
    "DurabilityPolicy", "HistoryPolicy", "Node", "Parameter", "ParameterDescriptor", "QoSProfile",
    "ReliabilityPolicy", "backend", "executors", "init", "ok", "qos", "qos_profile_sensor_data",
    "qos_profile_system_default", "remove_ros_args", "run_node", "shutdown", "spin", "spin_once",
    "spin_until", "stop_signals_held", "topic_qos", "try_shutdown", "Interrupted", "Terminated",
]
