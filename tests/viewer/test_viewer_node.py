"""The viewer node in a real graph: best-effort subscriptions, messages drawn, missing topics
left empty, bad messages counted, a taken port refused with its number."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from hato import rig, topics

pytestmark = [pytest.mark.graph]


def _spin_until(ex, cond, timeout: float) -> bool:
    from hato import graph

    return graph.spin_until(ex, cond, timeout)


def test_subscribes_best_effort_and_draws(graph_context, tmp_path):
    from hato import graph
    from hato.graph import convert
    from hato.graph.msgs import get_message
    from hato.graph.qos import DurabilityPolicy, ReliabilityPolicy
    from hato.viewer.viewer_node import ViewerNode

    pub_node = graph.Node("viewer_test_publisher")
    task_pub = pub_node.create_publisher(get_message("hato_msgs/msg/TaskStatus"),
                                         topics.SIM_TASK_STATUS,
                                         graph.topic_qos(topics.SIM_TASK_STATUS))
    task = get_message("hato_msgs/msg/TaskStatus")()
    task.task, task.seed, task.pickup = "block_stacking", 4, True
    viewer = ViewerNode(cli_args=["--ros-args", "-p", f"save_path:={tmp_path / 'live.rrd'}",
                                  "-p", "state_rate_hz:=50.0"])
    ex = graph.executors.SingleThreadedExecutor()
    try:
        ex.add_node(pub_node)
        ex.add_node(viewer)
        assert viewer.url == ""
        subs = {s.topic_name: s for s in viewer.subscriptions}
        assert topics.camera_color("head") in subs and topics.POLICY_ACTION_CHUNK in subs
        for s in subs.values():
            assert s.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT, s.topic_name
            assert s.qos_profile.depth == 1
            assert s.qos_profile.durability == DurabilityPolicy.VOLATILE
        js_topic = topics.arm_joint_states("left")
        js_pub = pub_node.create_publisher(get_message("sensor_msgs/msg/JointState"), js_topic,
                                           graph.topic_qos(js_topic))
        assert _spin_until(ex, lambda: js_pub.get_subscription_count() > 0, 20)
        # The reliable publisher matches the best-effort reader and never waits for it.
        assert subs[js_topic].get_publisher_count() == 1

        def publish_and_check() -> bool:
            js_pub.publish(convert.joint_state(rig.arm_joint_names("left"), [0.5] * 6))
            return viewer.logger_rr.logged.get(js_topic, 0) > 0
        assert _spin_until(ex, publish_and_check, 20), "joint states were not drawn"
        def publish_task() -> bool:  # republished periodically, as the sim does
            task_pub.publish(task)
            return viewer.logger_rr.logged.get(topics.SIM_TASK_STATUS, 0) > 0
        assert _spin_until(ex, publish_task, 20), "the task status was not drawn"
        assert viewer.logger_rr._task["task"] == "block_stacking"
        # Topics nobody publishes stay empty, without errors.
        assert viewer.logger_rr.logged.get(topics.camera_color("head")) is None
        assert viewer.errors == {}

        # A malformed message is counted and named, not fatal.
        bad_pub = pub_node.create_publisher(get_message("sensor_msgs/msg/JointState"),
                                            topics.arm_joint_states("right"),
                                            graph.topic_qos(topics.arm_joint_states("right")))
        assert _spin_until(ex, lambda: bad_pub.get_subscription_count() > 0, 20)
        bad = convert.joint_state(rig.arm_joint_names("right"), [0.1] * 6)
        bad.position = np.zeros(2)  # fewer positions than names

        def publish_bad() -> bool:
            bad_pub.publish(bad)
            return viewer.errors.get(topics.arm_joint_states("right"), 0) > 0
        assert _spin_until(ex, publish_bad, 20)
    finally:
        ex.shutdown()
        viewer.close()
        viewer.destroy_node()
        pub_node.destroy_node()
    assert (tmp_path / "live.rrd").stat().st_size > 0


def test_port_in_use_is_named(graph_domain):
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        s.listen(1)
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "hato.cli.main", "view", "--port", str(port),
                            "--grpc-port", str(port + 1 if port < 65535 else port - 1)],
                           capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert f"port {port}" in r.stderr and "in use" in r.stderr


def test_bad_rate_is_named(graph_domain):
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-m", "hato.viewer.viewer_node", "--ros-args",
                        "-p", "image_rate_hz:=0.0", "-p", "web_port:=1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "image_rate_hz" in r.stderr
    assert time.monotonic() - t0 < 60
