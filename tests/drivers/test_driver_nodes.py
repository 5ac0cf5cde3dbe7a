"""The driver nodes on the graph runtime, against the fake robot, the simulated hand on a
pseudo-terminal and a stand-in for the RealSense SDK."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest
from fake_ability_hand import SimulatedAbilityHand
from fake_realsense import make_fake_rs
from fake_rtde import FakeRTDEControl, FakeRTDEReceive

from hato import graph, rig, topics
from hato.graph import Node, Parameter, convert, executors
from hato.graph.msgs import get_message

pytestmark = pytest.mark.graph

JointState = get_message("sensor_msgs/msg/JointState")


class Probe(Node):
    """Subscribes to topics and keeps every message; publishes commands on demand."""

    def __init__(self, subscribe: dict[str, str]) -> None:
        super().__init__("probe")
        from hato import graph

        self.got: dict[str, list] = {name: [] for name in subscribe}
        for name, type_name in subscribe.items():
            self.create_subscription(get_message(type_name), name,
                                     lambda m, n=name: self.got[n].append(m),
                                     graph.topic_qos(name))
        self.pubs = {}

    def publisher(self, name: str):
        from hato import graph

        if name not in self.pubs:
            self.pubs[name] = self.create_publisher(JointState, name, graph.topic_qos(name))
        return self.pubs[name]


def spin_until(ex, predicate, timeout=30.0, step=None):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if step is not None:
            step()
        ex.spin_once(timeout_sec=0.01)
        if predicate():
            return True
    return False


def params(**kw):
    return [Parameter(k, value=v) for k, v in kw.items()]


# --- UR5e -----------------------------------------------------------------------------------


def test_ur5e_driver_publishes_state_follows_commands_and_holds_on_silence(graph_context):
    from hato_drivers.ur5e_driver import Ur5eDriver

    q0 = rig.arm_reset_rad("right")
    recv = FakeRTDEReceive(q0)
    recv.qd = np.full(6, 0.01)
    ctrl = FakeRTDEControl(None, recv)
    node = Ur5eDriver(control=ctrl, receive=recv, parameter_overrides=params(side="right"))
    st, pose = topics.arm_joint_states("right"), topics.arm_eef_pose("right")
    probe = Probe({st: "sensor_msgs/msg/JointState", pose: "geometry_msgs/msg/PoseStamped"})
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    try:
        assert {p.topic_name for p in node.publishers} - topics.ROS_NODE_TOPICS == {
            st, pose, topics.DIAGNOSTICS}
        assert spin_until(ex, lambda: len(probe.got[st]) >= 5 and probe.got[pose])
        js = probe.got[st][-1]
        assert list(js.name) == rig.arm_joint_names("right")
        np.testing.assert_allclose(np.asarray(js.position), q0)
        np.testing.assert_allclose(np.asarray(js.velocity), 0.01)
        p = probe.got[pose][-1]
        assert p.header.frame_id == "right_base"
        assert (p.pose.orientation.z, p.pose.orientation.w) == pytest.approx(
            (math.sin(math.pi / 4), math.cos(math.pi / 4)))
        assert p.pose.position.x == pytest.approx(0.3)

        # a command stream at ~100 Hz: the arm follows
        target = q0 + 0.05
        cmd = convert.joint_state(rig.arm_joint_names("right"), target)
        pub = probe.publisher(topics.arm_joint_command("right"))
        last = [0.0]

        def send():
            if time.monotonic() - last[0] > 0.01:
                pub.publish(cmd)
                last[0] = time.monotonic()

        assert spin_until(ex, lambda: np.allclose(recv.q, target, atol=1e-9), step=send)
        assert ctrl.stop_calls == 0
        # a NaN command is refused and does not reach servoJ
        bad = convert.joint_state(rig.arm_joint_names("right"), [math.nan] * 6)
        pub.publish(bad)
        assert spin_until(ex, lambda: node.servo.stats.rejected >= 1)
        # silence: the watchdog stops the arm (its timing is tested on a simulated clock)
        assert spin_until(ex, lambda: ctrl.stop_calls >= 1, timeout=10.0)
        assert node.servo.state.value == "holding"
        with ctrl.lock:
            assert all(np.all(np.isfinite(c[0])) for c in ctrl.servo_calls)
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_ur5e_driver_publishes_a_fault_refuses_commands_until_cleared(graph_context):
    from hato_drivers.diagnostics import ERROR, OK, level_of
    from hato_drivers.ur5e_driver import Ur5eDriver

    q0 = rig.arm_reset_rad("left")
    recv = FakeRTDEReceive(q0)
    ctrl = FakeRTDEControl(None, recv)
    node = Ur5eDriver(control=ctrl, receive=recv, parameter_overrides=params(side="left"))
    probe = Probe({topics.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray"})
    Empty = get_message("std_msgs/msg/Empty")  # noqa: N806
    clear = topics.arm_clear_fault("left")
    clear_pub = probe.create_publisher(Empty, clear, graph.topic_qos(clear))
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    names = rig.arm_joint_names("left")
    pub = probe.publisher(topics.arm_joint_command("left"))
    last = [0.0]

    def send():
        if time.monotonic() - last[0] > 0.01:
            pub.publish(convert.joint_state(names, q0 + 0.01))
            last[0] = time.monotonic()

    def latest_level():
        got = probe.got[topics.DIAGNOSTICS]
        return level_of(got[-1].status[0]) if got else None

    try:
        assert spin_until(ex, lambda: node.servo.state.value == "servoing", step=send, timeout=10)
        recv.q_length = 4  # the robot link starts sending short readings
        assert spin_until(ex, lambda: latest_level() == ERROR, step=send, timeout=10)
        status = probe.got[topics.DIAGNOSTICS][-1].status[0]
        assert "4 values, expected 6" in status.message
        assert node.servo.state.value == "fault" and ctrl.stop_calls >= 1
        node._thread.join(timeout=10.0)  # the loop reports the fault, then ends
        assert not node._thread.is_alive()
        recv.q_length = None
        n_sent = len(ctrl.servo_calls)
        assert spin_until(ex, lambda: node.servo.stats.refused_in_fault >= 3, step=send)
        assert len(ctrl.servo_calls) == n_sent  # nothing reached the robot while in fault
        clear_pub.publish(Empty())
        assert spin_until(ex, lambda: node.servo.state.value == "servoing", step=send,
                          timeout=10)
        assert spin_until(ex, lambda: latest_level() == OK, step=send)
        # commands reach the robot again once the restarted servo loop has run (a loaded
        # machine may schedule it only after the OK status went out)
        assert spin_until(ex, lambda: len(ctrl.servo_calls) > n_sent, step=send, timeout=10)
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_ur5e_driver_move_to_reset_at_startup_and_parameter_errors(graph_context):
    from hato_drivers.ur5e_driver import Ur5eDriver

    recv = FakeRTDEReceive(np.zeros(6))
    ctrl = FakeRTDEControl(None, recv)
    node = Ur5eDriver(control=ctrl, receive=recv,
                      parameter_overrides=params(side="left", move_to_reset=True,
                                                 reset_speed=0.25))
    try:
        q, speed, _ = ctrl.movej_calls[0]
        np.testing.assert_allclose(q, rig.arm_reset_rad("left"))
        assert speed == 0.25
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match="gain"):
        Ur5eDriver(control=ctrl, receive=recv, parameter_overrides=params(gain=5.0))
    with pytest.raises(ValueError, match="side"):
        Ur5eDriver(control=ctrl, receive=recv, parameter_overrides=params(side="up"))


def test_ur5e_driver_main_without_ur_rtde_fails_clearly(graph_domain):
    r = subprocess.run(
        [sys.executable, "-m", "hato_drivers.ur5e_driver", "--ros-args", "-p",
         "robot_ip:=192.0.2.1"],
        capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 2, r.stderr
    try:
        import rtde_control  # noqa: F401
    except ImportError:
        assert "pip install '.[hw]'" in r.stderr
    else:  # pragma: no cover - with ur-rtde installed, the unreachable robot is named
        assert "192.0.2.1" in r.stderr


# --- Ability Hand ---------------------------------------------------------------------------


def test_hand_driver_over_pty_publishes_state_and_touch_and_sends_targets(graph_context):
    from hato_drivers.ability_hand_driver import AbilityHandDriver

    touch = (np.arange(30) * 97 + 250) % 4096
    hand = SimulatedAbilityHand(touch=touch)
    node = AbilityHandDriver(parameter_overrides=params(
        side="left", port=hand.path, rate=100.0, reply_timeout=0.008))
    st, tt = topics.hand_joint_states("left"), topics.hand_touch("left")
    probe = Probe({st: "sensor_msgs/msg/JointState", tt: "hato_msgs/msg/TouchArray"})
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    try:
        assert spin_until(ex, lambda: len(probe.got[st]) >= 3 and len(probe.got[tt]) >= 3)
        # before any command the hand holds the reset pose (fingers at the 5 degree floor)
        np.testing.assert_allclose(hand.commands[-1].deg_hw, [5, 5, 5, 5, 45, -60], atol=0.01)
        ta = probe.got[tt][-1]
        np.testing.assert_array_equal(np.asarray(ta.values), touch)
        assert list(ta.finger_names) == list(rig.FINGERS) and ta.sensors_per_finger == 6

        target_deg = np.array([80.0, 70.0, 60.0, 50.0, 40.0, 100.0])
        pub = probe.publisher(topics.hand_joint_command("left"))
        pub.publish(convert.joint_state(rig.hand_joint_names("left"), np.deg2rad(target_deg)))

        def reached():
            m = probe.got[st][-1]
            return np.allclose(np.rad2deg(np.asarray(m.position)), target_deg, atol=0.01)

        assert spin_until(ex, reached)
        np.testing.assert_allclose(hand.commands[-1].deg_hw, [80, 70, 60, 50, 40, -100],
                                   atol=0.01)
        js = probe.got[st][-1]
        assert list(js.name) == rig.hand_joint_names("left")
        np.testing.assert_allclose(np.asarray(js.effort), [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                                   atol=0.002)

        # corrupted replies: counted, dropped, never published
        stats = node.client.stats
        n_before, good_before = len(probe.got[st]), stats.good
        late_before = stats.dropped["timeout"]
        hand.queue_faults(*["checksum", "short"] * 5)
        assert spin_until(ex, lambda: stats.good >= good_before + 5)
        # the good replies after the faults are published (so the checks below see some)
        assert spin_until(ex, lambda: len(probe.got[st]) > n_before)
        # each corrupted reply is dropped: as what it is, as late when the loaded machine
        # delayed it past reply_timeout, or, when a late short reply and the next one arrive
        # together, as the checksum error their joined bytes make; none counts twice
        checksum, short = stats.dropped["checksum"], stats.dropped["short"]
        late = stats.dropped["timeout"] - late_before
        assert 1 <= checksum + short <= 10, dict(stats.dropped)  # kinds: the client tests
        assert checksum + short + late >= 10, dict(stats.dropped)
        published = len(probe.got[st]) - n_before
        assert published <= node.client.stats.good - good_before
        for m in probe.got[st][n_before:]:
            np.testing.assert_allclose(np.rad2deg(np.asarray(m.position)), target_deg, atol=0.01)
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
        hand.close()


def test_hand_driver_holds_the_measured_position_when_commands_stop(graph_context):
    """The stale-command hold through the node: a command stream that stops makes the driver
    send the hand's measured position (the frame on the wire) after ``command_timeout``, and say
    so on /diagnostics (WARN); a new command is sent again and the status is OK."""
    from hato_drivers.ability_hand import protocol as p
    from hato_drivers.ability_hand_driver import AbilityHandDriver
    from hato_drivers.diagnostics import WARN, level_of

    measured_hw = np.array([30.0, 31.0, 32.0, 33.0, 34.0, -35.0])  # the hand stays here
    hand = SimulatedAbilityHand(follow_commands=False, positions_deg_hw=measured_hw)
    timeout = 0.3
    node = AbilityHandDriver(parameter_overrides=params(
        side="left", port=hand.path, rate=100.0, command_timeout=timeout))
    st = topics.hand_joint_states("left")
    probe = Probe({st: "sensor_msgs/msg/JointState",
                   topics.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray"})
    pub = probe.publisher(topics.hand_joint_command("left"))
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)

    def frame(deg_hato):
        return p.encode_position_command(p.to_hardware_deg(np.asarray(deg_hato, float)))

    def frames_after(t0):
        return [(t, f) for t, f in list(hand.frames) if t >= t0]

    def statuses():
        return [a.status[0] for a in probe.got[topics.DIAGNOSTICS]]

    def command(deg):
        pub.publish(convert.joint_state(rig.hand_joint_names("left"), np.deg2rad(deg)))
        return time.monotonic()

    hold = frame(p.from_hardware_deg(measured_hw))
    first, second = [80.0, 70.0, 60.0, 50.0, 40.0, 100.0], [60.0] * 6
    try:
        assert spin_until(ex, lambda: len(probe.got[st]) >= 3, timeout=10.0)  # hand measured
        # both ways matched: neither the command nor the event's one status is lost to discovery
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1
                          and node.pub_diag.get_subscription_count() >= 1, timeout=10.0)
        t_sent = command(first)
        assert spin_until(ex, lambda: any(f == frame(first) for _, f in frames_after(t_sent)),
                          timeout=10.0)
        # no more commands: after the timeout the measured position goes out, and is reported
        assert spin_until(ex, lambda: any(f == hold for _, f in frames_after(t_sent)),
                          timeout=10.0)
        t_hold = next(t for t, f in frames_after(t_sent) if f == hold)
        assert t_hold - t_sent >= timeout  # not before the timeout
        assert spin_until(ex, lambda: any(level_of(s) == WARN for s in statuses()), timeout=5.0)
        warn = next(s for s in statuses() if level_of(s) == WARN)
        assert "holding the measured position" in warn.message
        values = {kv.key: kv.value for kv in warn.values}
        assert values["holding"] == "True" and values["stale_holds"] == "1"
        assert node.client.holding
        # it keeps holding: every frame after the first hold frame is the hold frame
        n = len(hand.frames)
        assert spin_until(ex, lambda: len(hand.frames) >= n + 5, timeout=5.0)
        held = [f for t, f in frames_after(t_hold)]
        assert held and all(f == hold for f in held)
        # a new command: sent again, the driver reports OK
        n_status = len(statuses())
        t_resume = command(second)
        assert spin_until(ex, lambda: any(f == frame(second) for _, f in frames_after(t_resume)),
                          timeout=10.0)
        assert spin_until(ex, lambda: any(level_of(s) == 0 for s in statuses()[n_status:]),
                          timeout=5.0)
        ok = {kv.key: kv.value for kv in
              next(s for s in statuses()[n_status:] if level_of(s) == 0).values}
        assert ok["holding"] == "False" and ok["stale_holds"] == "1"
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
        hand.close()


def test_hand_driver_rejects_bad_parameters(graph_context):
    from hato_drivers.ability_hand_driver import AbilityHandDriver

    with pytest.raises(ValueError, match="reply_variant"):
        AbilityHandDriver(parameter_overrides=params(port="/dev/null", reply_variant=7))
    with pytest.raises(ValueError, match="reply_timeout"):
        AbilityHandDriver(parameter_overrides=params(port="/dev/null", rate=200.0,
                                                     reply_timeout=0.05))
    with pytest.raises(RuntimeError, match="/dev/no-such-hand"):
        AbilityHandDriver(parameter_overrides=params(port="/dev/no-such-hand"))


# --- RealSense ------------------------------------------------------------------------------


def test_camera_node_publishes_colour_depth_and_info(graph_context):
    from hato_drivers.realsense_camera import RealSenseCameraNode

    rng = np.random.default_rng(1)
    frames = [(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8),
               rng.integers(0, 5000, (480, 640), dtype=np.uint16)) for _ in range(3)]
    rs = make_fake_rs(serials=["123456789012"], frames=list(frames))
    node = RealSenseCameraNode(rs=rs, parameter_overrides=params(
        camera="left_wrist", serial="123456789012", publish_compressed=True))
    c, d, i = (topics.camera_color("left_wrist"), topics.camera_depth("left_wrist"),
               topics.camera_info("left_wrist"))
    cz = topics.camera_color_compressed("left_wrist")
    probe = Probe({c: "sensor_msgs/msg/Image", d: "sensor_msgs/msg/Image",
                   i: "sensor_msgs/msg/CameraInfo"})
    probe.create_subscription(get_message("sensor_msgs/msg/CompressedImage"), cz,
                              lambda m: probe.got.setdefault(cz, []).append(m), 5)
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    try:
        assert spin_until(ex, lambda: len(probe.got[d]) >= 1 and len(probe.got[i]) >= 1
                          and probe.got.get(cz))
        color_msg, depth_msg = probe.got[c][0], probe.got[d][0]
        assert color_msg.encoding == "rgb8" and depth_msg.encoding == "16UC1"
        assert color_msg.header.frame_id == "left_wrist_color_optical_frame"
        np.testing.assert_array_equal(convert.image_to_numpy(color_msg), frames[0][0])
        np.testing.assert_array_equal(convert.image_to_numpy(depth_msg), frames[0][1])
        info = probe.got[i][0]
        assert info.distortion_model == "plumb_bob" and info.width == 640
        np.testing.assert_allclose(np.asarray(info.k), [615, 0, 320.5, 0, 615.5, 239.5, 0, 0, 1])
        assert probe.got[cz][0].format.startswith("rgb8; jpeg")
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_camera_node_without_the_camera_names_its_serial(graph_context):
    from hato_drivers.realsense_camera import RealSenseCameraNode

    with pytest.raises(RuntimeError, match="serial 555000111222 is not connected"):
        RealSenseCameraNode(rs=make_fake_rs(serials=["123"]),
                            parameter_overrides=params(serial="555000111222"))
    with pytest.raises(ValueError, match="camera must be one of"):
        RealSenseCameraNode(rs=make_fake_rs(), parameter_overrides=params(camera="ceiling"))


def test_camera_main_without_the_camera_fails_naming_it(graph_domain):
    r = subprocess.run(
        [sys.executable, "-m", "hato_drivers.realsense_camera", "--ros-args", "-p",
         "serial:='555000111222'"],
        capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 2, r.stderr
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        assert "pip install '.[hw]'" in r.stderr
    else:
        assert "serial 555000111222 is not connected" in r.stderr


def test_hand_driver_as_a_program_serves_touch_to_another_process(graph_context):
    import signal

    touch = np.full(30, 1234)
    hand = SimulatedAbilityHand(touch=touch)
    proc = subprocess.Popen(
        [sys.executable, "-m", "hato_drivers.ability_hand_driver", "--ros-args",
         "-p", "side:=right", "-p", f"port:={hand.path}", "-r", "__node:=right_hand_driver"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    tt = topics.hand_touch("right")
    probe = Probe({tt: "hato_msgs/msg/TouchArray"})
    ex = executors.SingleThreadedExecutor()
    ex.add_node(probe)
    try:
        assert spin_until(ex, lambda: len(probe.got[tt]) >= 5 or proc.poll() is not None,
                          timeout=30.0)
        assert proc.poll() is None, proc.communicate()[1]
        np.testing.assert_array_equal(np.asarray(probe.got[tt][-1].values), touch)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        ex.shutdown()
        probe.destroy_node()
        hand.close()


def test_hand_driver_survives_an_unplugged_adapter_and_reopens_it(graph_context, tmp_path):
    from hato_drivers.ability_hand_driver import AbilityHandDriver

    link = tmp_path / "hato_left_hand"  # a stable name, like the udev link
    hand = SimulatedAbilityHand(touch=np.full(30, 111))
    link.symlink_to(hand.path)
    node = AbilityHandDriver(parameter_overrides=params(port=str(link), rate=100.0))
    tt = topics.hand_touch("left")
    probe = Probe({tt: "hato_msgs/msg/TouchArray"})
    ex = executors.SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(probe)
    second = None
    try:
        assert spin_until(ex, lambda: len(probe.got[tt]) >= 2)
        hand.close()  # the adapter goes away
        assert spin_until(ex, lambda: node.client.stats.dropped["io"] >= 1)
        assert node._link_down_since is not None
        second = SimulatedAbilityHand(touch=np.full(30, 222))  # plugged in again
        link.unlink()
        link.symlink_to(second.path)
        assert spin_until(
            ex, lambda: probe.got[tt] and int(np.asarray(probe.got[tt][-1].values)[0]) == 222)
        assert node._link_down_since is None
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
        hand.close()
        if second is not None:
            second.close()
