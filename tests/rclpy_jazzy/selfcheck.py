"""Calls real rclpy (Jazzy) refuses (CHECKS) and calls it accepts (ACCEPTED), each made against
the stand-in: prints one JSON object {check: "raised <Exception>: <message>" or "accepted"}."""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

harness.activate()

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rclpy.time import Time  # noqa: E402

from hato import graph  # noqa: E402
from hato.graph import convert  # noqa: E402
from hato.graph import qos as hato_qos  # noqa: E402
from hato.graph.msgs import get_message  # noqa: E402

JointState = get_message("sensor_msgs/msg/JointState")
Pose = get_message("geometry_msgs/msg/Pose")
Header = get_message("std_msgs/msg/Header")
CameraInfo = get_message("sensor_msgs/msg/CameraInfo")


def node(*args: str) -> Node:
    if not rclpy.ok():
        rclpy.init(args=["selfcheck", "--ros-args", *args])
    return Node("selfcheck")


def fresh(*args: str) -> Node:
    if rclpy.ok():
        rclpy.shutdown()
    return node(*args)


def publish(msg, type_=None) -> None:
    pub = node().create_publisher(type_ or type(msg), "/selfcheck", 10)
    pub.publish(msg)


CHECKS = {
    "int override of a double parameter": lambda: fresh("-p", "rate:=30").declare_parameter(
        "rate", 30.0),
    "parameter declared twice": lambda: (lambda n: (n.declare_parameter("a", 1),
                                                    n.declare_parameter("a", 1)))(fresh()),
    "use_sim_time declared by node code": lambda: fresh().declare_parameter("use_sim_time", False),
    "empty list default then string list override": lambda: fresh(
        "-p", "names:=[a, b]").declare_parameter("names", []),
    "numpy integer default": lambda: fresh().declare_parameter("n", np.int64(3)),
    "descriptor that is not a ParameterDescriptor": lambda: fresh().declare_parameter(
        "d", 1.0, {"description": "x"}),
    "undeclared parameter read": lambda: fresh().get_parameter("nope"),
    "hato's own QoSProfile": lambda: node().create_publisher(JointState, "/a", hato_qos.QoSProfile()),
    "QoSProfile without history or depth": lambda: QoSProfile(),
    "QoSProfile positional depth": lambda: QoSProfile(10),
    "a non-message type": lambda: node().create_publisher(dict, "/a", 10),
    "invalid topic name": lambda: node().create_publisher(JointState, "/a b", 10),
    "create_publisher callback_group positional": lambda: node().create_publisher(
        JointState, "/a", 10, None),
    "publish the wrong type": lambda: node().create_publisher(JointState, "/a", 10).publish(Pose()),
    "int in a float field": lambda: publish((lambda p: (setattr(p.position, "x", 1), p)[1])(Pose())),
    "numpy float32 in a float field": lambda: publish(
        (lambda p: (setattr(p.position, "x", np.float32(1.0)), p)[1])(Pose())),
    "float in an int field": lambda: publish((lambda h: (setattr(h.stamp, "sec", 1.5), h)[1])(Header())),
    "unknown message field": lambda: setattr(JointState(), "positions", [0.0]),
    "unknown constructor argument": lambda: JointState(positions=[0.0]),
    "wrong size fixed array": lambda: publish((lambda m: (setattr(m, "k", [0.0] * 8), m)[1])(CameraInfo())),
    "int in a byte field": lambda: publish((lambda m: (setattr(m, "level", 1), m)[1])(
        get_message("diagnostic_msgs/msg/DiagnosticStatus")())),
    "string list holding an int": lambda: publish((lambda m: (setattr(m, "name", [1]), m)[1])(JointState())),
    "ok() with a positional context": lambda: rclpy.ok(None),
    "init twice": lambda: (fresh(), rclpy.init(args=[])),
    "shutdown twice": lambda: (fresh(), rclpy.shutdown(), rclpy.shutdown()),
    "node before init": lambda: (rclpy.ok() and rclpy.shutdown(), Node("early")),
    "logger with an unknown option": lambda: node().get_logger().info("x", throttle=1.0),
    "logger with a non-string message": lambda: node().get_logger().info(3),
    "negative time difference": lambda: Time(seconds=1) - Time(seconds=2),
    "times of two clock types": lambda: Time(seconds=1) - node().get_clock().now(),
    "Duration positional": lambda: Duration(1),
    "sleep_for a float": lambda: node().get_clock().sleep_for(0.1),
    "Time from a float message": lambda: Time.from_msg(1.0),
    "spin_once positional timeout": lambda: rclpy.spin_once(node(), None, 0.1),
    "MultiThreadedExecutor(0)": lambda: graph.executors.MultiThreadedExecutor(num_threads=0),
    "unknown ROS argument": lambda: (rclpy.ok() and rclpy.shutdown(), rclpy.init(
        args=["x", "--ros-args", "--bogus"])),
}

# ... and what it accepts, so that a stand-in refusing everything cannot pass.
ACCEPTED = {
    "double parameter with a double override": lambda: fresh("-p", "rate:=30.0").declare_parameter(
        "rate", 1.0),
    "parameter declared by type": lambda: fresh("-p", "k:=3").declare_parameter(
        "k", Parameter.Type.INTEGER),
    "hato's topic QoS": lambda: node().create_publisher(JointState, "/b", graph.topic_qos(
        "/left_arm/joint_states")),
    "a JointState from hato.graph.convert": lambda: publish(convert.joint_state(
        ["a", "b"], np.array([1.0, 2.0]), stamp=convert.ns_to_stamp(5))),
    "numpy float64 in a float field": lambda: publish(
        (lambda p: (setattr(p.position, "x", np.float64(1.0)), p)[1])(Pose())),
    "a byte constant in a byte field": lambda: publish((lambda m, c: (setattr(m, "level", c.WARN), m)[1])(
        get_message("diagnostic_msgs/msg/DiagnosticStatus")(),
        get_message("diagnostic_msgs/msg/DiagnosticStatus"))),
    "time arithmetic": lambda: Time(seconds=2) - Time(seconds=1) + Time(seconds=1),
    "logger throttled": lambda: node().get_logger().warning("x", throttle_duration_sec=1.0),
    "hato.graph's preset QoS profiles": lambda: [node().create_subscription(
        JointState, "/c", lambda m: None, q) for q in (graph.qos_profile_sensor_data,
                                                       graph.qos_profile_system_default)],
    "hato topic echo's QoS": lambda: node().create_subscription(JointState, "/d", lambda m: None,
                                                                _echo_qos()),
}


def _echo_qos():
    import argparse

    from hato.cli import graph_cmds

    args = argparse.Namespace(qos_depth=5, qos_reliability=None, qos_durability="volatile")
    return graph_cmds._echo_qos("/left_arm/joint_states", args)


def main() -> int:
    results = {}
    for name, check in {**CHECKS, **ACCEPTED}.items():
        try:
            check()
            results[name] = "accepted"
        except Exception as exc:  # noqa: BLE001 - the point is what each raises
            results[name] = f"raised {type(exc).__name__}: {exc}"
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
