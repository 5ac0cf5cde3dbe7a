"""The sim bridge on the graph: the drivers' topics, commands answered by joint states, reset."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hato import rig, topics
from hato.graph import Node, Parameter, convert, executors
from hato.graph.msgs import get_message

pytestmark = pytest.mark.graph

JointState = get_message("sensor_msgs/msg/JointState")


class Probe(Node):
    def __init__(self, subscribe: list[str]) -> None:
        super().__init__("sim_probe")
        from hato import graph

        self.got: dict[str, list] = {n: [] for n in subscribe}
        for n in subscribe:
            self.create_subscription(get_message(topics.spec(n).type), n,
                                     lambda m, n=n: self.got[n].append(m), graph.topic_qos(n))
        self.pubs = {}
        for n in [t.name for t in topics.RIG_COMMAND_TOPICS] + [topics.SIM_RESET]:
            self.pubs[n] = self.create_publisher(get_message(topics.spec(n).type), n,
                                                 graph.topic_qos(n))


def spin_until(ex, predicate, timeout=10.0, step=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if step is not None:
            step()
        ex.spin_once(timeout_sec=0.005)
        if predicate():
            return True
    return False


def test_bridge_speaks_the_driver_topics_and_follows_commands(graph_context):
    from hato_sim.sim_bridge import SimBridge

    node = SimBridge(parameter_overrides=[
        Parameter("task", value="block_stacking"), Parameter("seed", value=3),
        Parameter("real_time", value=False), Parameter("camera_height", value=48),
        Parameter("camera_width", value=64), Parameter("camera_hz", value=10.0)])
    watch = [topics.arm_joint_states("left"), topics.hand_joint_states("right"),
             topics.hand_touch("left"), topics.camera_depth("head"), topics.camera_info("head"),
             topics.SIM_TASK_STATUS, topics.SIM_OBJECTS, topics.CLOCK,
             topics.arm_eef_pose("left")]
    probe = Probe(watch)
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    try:
        extra = {topics.CLOCK, topics.SIM_TASK_STATUS, topics.SIM_OBJECTS}
        assert {p.topic_name for p in node.publishers} - topics.ROS_NODE_TOPICS == {t.name for t in
                                                            topics.RIG_STATE_TOPICS} | extra
        assert {s.topic_name for s in node.subscriptions} >= {t.name for t in
                                                               topics.RIG_COMMAND_TOPICS}
        assert spin_until(ex, lambda: all(probe.got[n] for n in watch)), \
            [n for n in watch if not probe.got[n]]

        q0 = rig.arm_reset_rad("left")
        target = q0 + np.array([0.2, -0.15, 0.1, 0.0, 0.0, 0.3])
        hand_deg = np.array([80.0, 80.0, 80.0, 80.0, 30.0, 60.0])
        arm_pub = probe.pubs[topics.arm_joint_command("left")]
        hand_pub = probe.pubs[topics.hand_joint_command("right")]

        def command():
            arm_pub.publish(convert.joint_state(rig.arm_joint_names("left"), target))
            hand_pub.publish(convert.joint_state(rig.hand_joint_names("right"),
                                                 np.deg2rad(hand_deg)))

        def reached():
            js = probe.got[topics.arm_joint_states("left")]
            hs = probe.got[topics.hand_joint_states("right")]
            return (js and np.abs(convert.joint_positions(js[-1], rig.arm_joint_names("left"))
                                  - target).max() < 5e-3
                    and hs and np.abs(np.rad2deg(np.asarray(hs[-1].position)) - hand_deg).max()
                    < 3.0)

        assert spin_until(ex, reached, timeout=20.0, step=command)
        js = probe.got[topics.arm_joint_states("left")][-1]
        assert list(js.name) == rig.arm_joint_names("left")
        stamp = convert.stamp_to_ns(js.header.stamp)
        assert spin_until(ex, lambda: any(convert.stamp_to_ns(m.header.stamp) == stamp
                                           for m in probe.got[topics.arm_eef_pose("left")]))
        eef = next(m for m in probe.got[topics.arm_eef_pose("left")]
                   if convert.stamp_to_ns(m.header.stamp) == stamp)
        assert eef.header.frame_id == "left_base"
        from hato.robot.model import arm_model

        np.testing.assert_allclose(convert.pose_to_matrix(eef),
                                   arm_model("left").fk(np.asarray(js.position)), atol=1e-6)
        touch = probe.got[topics.hand_touch("left")][-1]
        assert len(touch.values) == rig.TOUCH_PER_HAND and list(touch.finger_names) == list(
            rig.FINGERS)
        depth = convert.image_to_numpy(probe.got[topics.camera_depth("head")][-1])
        assert depth.shape == (48, 64) and depth.dtype == np.uint16 and depth.max() > 500
        tf = probe.got[topics.SIM_OBJECTS][-1]
        assert {t.child_frame_id for t in tf.transforms} == {"red_block", "blue_block",
                                                             "yellow_block"}
        # stamps and /clock are simulated time, which runs faster than the wall clock here
        clocks = probe.got[topics.CLOCK]
        assert convert.stamp_to_ns(clocks[-1].clock) > convert.stamp_to_ns(clocks[0].clock)

        # a malformed command is refused and the arm keeps its place
        bad = convert.joint_state(["nonsense"] * 6, np.zeros(6))
        arm_pub.publish(bad)
        n0 = len(probe.got[topics.arm_joint_states("left")])
        assert spin_until(ex, lambda: len(probe.got[topics.arm_joint_states("left")]) > n0 + 30)
        last = probe.got[topics.arm_joint_states("left")][-1]
        np.testing.assert_allclose(np.asarray(last.position), target, atol=5e-3)

        # reset to a new seed: the episode counter moves on, the arm is back at its reset pose
        episode = probe.got[topics.SIM_TASK_STATUS][-1].episode
        reset = get_message("hato_msgs/msg/SimReset")()
        reset.task, reset.seed, reset.init = "", 11, ""
        probe.pubs[topics.SIM_RESET].publish(reset)
        assert spin_until(ex, lambda: probe.got[topics.SIM_TASK_STATUS][-1].episode > episode)
        st = probe.got[topics.SIM_TASK_STATUS][-1]
        assert st.seed == 11 and st.task == "block_stacking"
        n0 = len(probe.got[topics.arm_joint_states("left")])
        assert spin_until(ex, lambda: len(probe.got[topics.arm_joint_states("left")]) > n0 + 5)
        last = probe.got[topics.arm_joint_states("left")][-1]
        np.testing.assert_allclose(np.asarray(last.position), q0, atol=5e-3)
    finally:
        ex.shutdown()
        node.close()
        node.destroy_node()
        probe.destroy_node()


def test_bridge_arm_holds_when_commands_stop(graph_context):
    from hato_sim.sim_bridge import SimBridge

    node = SimBridge(parameter_overrides=[
        Parameter("real_time", value=False), Parameter("cameras", value=False),
        Parameter("command_timeout", value=0.05)])
    try:
        sim = node.sim
        q0 = sim.arm_q("right")
        far = q0 + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
        node._arm_callback("right")(convert.joint_state(rig.arm_joint_names("right"), far))
        for _ in range(40):  # 0.4 s simulated, the command is never repeated
            node.tick()
        moved = sim.arm_q("right")[0] - q0[0]
        assert 0.05 < moved < 0.5  # it started moving (rate-limited) and then stopped
        for _ in range(40):
            node.tick()
        assert abs(sim.arm_q("right")[0] - q0[0] - moved) < 0.02
    finally:
        node.close()
        node.destroy_node()


def test_bridge_logs_and_counts_refused_commands_per_reason(graph_context, capfd):
    from hato_sim.sim_bridge import SimBridge

    node = SimBridge(parameter_overrides=[
        Parameter("real_time", value=False), Parameter("cameras", value=False)])
    try:
        arm, hand = rig.arm_joint_names("left"), rig.hand_joint_names("right")
        node._arm_callback("left")(convert.joint_state(arm, [np.nan] * 6))
        # another command and reason straight after: not swallowed by the first one's throttle
        node._hand_callback("right")(convert.joint_state(hand[:5], np.zeros(5)))
        node._arm_callback("left")(convert.joint_state([], np.zeros(4)))
        for _ in range(5):  # repeats of one reason within the period: counted, logged once
            node._arm_callback("left")(convert.joint_state(arm, [np.inf] * 6))
        assert node.refused == {("left arm", "non-finite position"): 6,
                                ("right hand", "missing joint"): 1,
                                ("left arm", "wrong number of positions"): 1}
        err = capfd.readouterr().err  # rclpy logs from C, below sys.stderr
        assert err.count("left arm command rejected, non-finite position") == 1
        assert err.count("right hand command rejected, missing joint") == 1
        assert err.count("left arm command rejected, wrong number of positions") == 1
        assert node.commands_received["left"] == 0
    finally:
        node.close()
        node.destroy_node()


def test_bridge_rejects_bad_parameters(graph_context):
    from hato_sim.sim_bridge import SimBridge

    with pytest.raises(ValueError, match="unknown task"):
        SimBridge(parameter_overrides=[Parameter("task", value="juggling")])
    with pytest.raises(ValueError, match="unknown cameras"):
        SimBridge(parameter_overrides=[Parameter("camera_names", value=["nose"])])
    with pytest.raises(ValueError, match="state_hz"):
        SimBridge(parameter_overrides=[Parameter("state_hz", value=-1.0)])


def test_pre_serialised_state_messages_equal_ordinary_serialisation():
    from hato.graph import msgs
    from hato_sim import fastmsg

    names = rig.arm_joint_names("left")
    t = fastmsg.joint_state_template(names, with_velocity=True)
    t.set_stamp(12, 345678901)
    t["position"] = np.arange(6) * 0.1
    t["velocity"] = -np.arange(6) * 0.2
    m = convert.joint_state(names, np.arange(6) * 0.1, -np.arange(6) * 0.2,
                            stamp=convert.ns_to_stamp(12_345_678_901))
    assert t.bytes() == msgs.serialize(m, "sensor_msgs/msg/JointState")

    tt = fastmsg.touch_template(list(rig.FINGERS), rig.TOUCH_PER_FINGER)
    tt.set_stamp(1, 2)
    tt["values"] = np.arange(30, dtype=np.uint16) * 100
    back = msgs.deserialize(tt.bytes(), "hato_msgs/msg/TouchArray")
    assert list(back.values) == list(range(0, 3000, 100))
    assert list(back.finger_names) == list(rig.FINGERS) and back.header.stamp.nanosec == 2

    T = np.eye(4)
    T[:3, 3] = [0.1, -0.2, 0.3]
    tp = fastmsg.pose_stamped_template("right_base")
    tp.set_stamp(3, 4)
    for k, f in enumerate("xyz"):
        tp[f"pose.position.{f}"] = T[k, 3]
    for f, v in zip("xyzw", convert.matrix_to_quat(T[:3, :3]), strict=True):
        tp[f"pose.orientation.{f}"] = v
    assert tp.bytes() == msgs.serialize(convert.pose_stamped(T, "right_base",
                                                             convert.ns_to_stamp(3_000_000_004)),
                                        "geometry_msgs/msg/PoseStamped")


def test_bridge_in_real_time_mode_does_not_run_ahead_of_the_wall_clock(graph_context):
    from hato_sim.sim_bridge import SimBridge

    node = SimBridge(parameter_overrides=[Parameter("cameras", value=False)])
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    try:
        t_sim0, t_wall0 = node.sim.sim_time, time.monotonic()
        spin_until(ex, lambda: False, timeout=1.0)
        advanced = node.sim.sim_time - t_sim0
        wall = time.monotonic() - t_wall0
        assert 0.2 < advanced <= wall + 0.02
    finally:
        ex.shutdown()
        node.close()
        node.destroy_node()
