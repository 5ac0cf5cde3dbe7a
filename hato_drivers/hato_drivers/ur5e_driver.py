"""ur5e_driver: one UR5e arm over ur_rtde (servoJ at 500 Hz, watchdog, state at >= 100 Hz).

Run: ``python -m hato_drivers.ur5e_driver --ros-args -p side:=left -p robot_ip:=192.168.1.101
-r __node:=left_ur5e_driver``. The servo loop runs in its own thread (``initPeriod/waitPeriod``
keep its timing); commands arrive on the executor and only set the newest target.

Any failure of the servo loop stops the arm (``servoStop``) and latches a fault: it is logged and
published on ``/diagnostics`` (level ERROR), and every command is refused until an empty message
on ``/<side>_arm/clear_fault`` (``hato topic pub /left_arm/clear_fault std_msgs/msg/Empty``) or a
restart of the driver.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from hato import graph, rig, topics
from hato.graph import Node, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato_drivers import diagnostics
from hato_drivers.interfaces import ur5e_topics
from hato_drivers.ur5e.servo import (
    ArmServo,
    ArmState,
    CommandRejected,
    ServoConfig,
    connect_rtde,
    tcp_pose_to_position_quaternion,
)


def _param(node: Node, name: str, default: Any, text: str) -> Any:
    return node.declare_parameter(name, default, ParameterDescriptor(description=text)).value


class Ur5eDriver(Node):
    def __init__(self, *, control: Any = None, receive: Any = None, clock: Any = None,
                 **kwargs: Any) -> None:
        """``control``/``receive`` replace the ur_rtde interfaces (tests); otherwise the driver
        connects to ``robot_ip`` (hardware only)."""
        super().__init__(kwargs.pop("node_name", "ur5e_driver"), **kwargs)
        d = ServoConfig()
        side = _param(self, "side", "left", "which arm: left or right")
        rig.check_side(side)
        self.side = side
        robot_ip = _param(self, "robot_ip", "", "IP address of this arm's controller")
        cfg = ServoConfig(
            frequency_hz=float(_param(self, "frequency", d.frequency_hz,
                                      "servo loop rate (Hz, at most 500)")),
            dt=float(_param(self, "dt", d.dt, "servoJ time: how long each target is valid (s)")),
            lookahead_time=float(_param(self, "lookahead_time", d.lookahead_time,
                                        "servoJ lookahead (s, 0.03..0.2): larger is smoother")),
            gain=float(_param(self, "gain", d.gain, "servoJ proportional gain (100..2000)")),
            watchdog_timeout_s=float(_param(self, "watchdog_timeout", d.watchdog_timeout_s,
                                            "hold (servoStop) after this long without a "
                                            "command (s)")),
            max_joint_velocity=float(_param(self, "max_joint_velocity", d.max_joint_velocity,
                                            "per-joint speed limit of the sent targets (rad/s); "
                                            "may be raised up to the rated pi")),
            max_tracking_error=float(_param(self, "max_tracking_error", d.max_tracking_error,
                                            "targets never lead the measured joints by more "
                                            "than this (rad)")),
            resume_after=int(_param(self, "resume_after", d.resume_after,
                                    "fresh commands in a row needed to start or resume")),
            reset_speed=float(_param(self, "reset_speed", d.reset_speed,
                                     "joint speed of the move to the reset pose (rad/s)")),
        )
        do_reset = bool(_param(self, "move_to_reset", False,
                               "move slowly to the reset pose before accepting commands"))
        state_rate = float(_param(self, "state_rate", 125.0,
                                  "joint state and EEF pose publish rate (Hz)"))
        self.base_frame = _param(self, "base_frame", "", "frame of the EEF pose; default "
                                 "<side>_base") or f"{side}_base"
        if not math.isfinite(state_rate) or state_rate <= 0:
            raise ValueError(f"state_rate must be a positive rate in Hz, got {state_rate}")
        cfg.validate()

        if control is None or receive is None:
            control, receive = connect_rtde(robot_ip, cfg.frequency_hz)  # HARDWARE ONLY
        self.control, self.receive = control, receive
        extra = {"clock": clock} if clock is not None else {}
        self.servo = ArmServo(side, control, receive, cfg, on_event=self._on_event, **extra)
        self._check_tcp_offset()

        self.names = rig.arm_joint_names(side)
        JointState = get_message(topics.spec(topics.arm_joint_states(side)).type)  # noqa: N806
        PoseStamped = get_message(topics.spec(topics.arm_eef_pose(side)).type)  # noqa: N806
        self._pose_type = PoseStamped
        io = ur5e_topics(side)
        self.pub_state = self.create_publisher(
            JointState, io.publishes[0], graph.topic_qos(io.publishes[0]))
        self.pub_pose = self.create_publisher(
            PoseStamped, io.publishes[1], graph.topic_qos(io.publishes[1]))
        self.sub_cmd = self.create_subscription(
            JointState, io.subscribes[0], self.on_command, graph.topic_qos(io.subscribes[0]))
        self.pub_diag = self.create_publisher(
            get_message(topics.spec(topics.DIAGNOSTICS).type), topics.DIAGNOSTICS,
            graph.topic_qos(topics.DIAGNOSTICS))
        clear = topics.arm_clear_fault(side)
        self.sub_clear = self.create_subscription(
            get_message(topics.spec(clear).type), clear, self.on_clear_fault,
            graph.topic_qos(clear))
        self._status_changed = threading.Event()
        if do_reset:
            self.servo.move_to_reset()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._start_servo_thread()
        self.timer = self.create_timer(1.0 / state_rate, self.publish_state)
        self.diag_timer = self.create_timer(1.0, self.publish_diagnostics)
        self._reported = (0, 0)
        self.stats_timer = self.create_timer(5.0, self.report_stats)
        self.get_logger().info(
            f"{side} UR5e driver: servoJ at {cfg.frequency_hz:g} Hz (dt {cfg.dt}, lookahead "
            f"{cfg.lookahead_time}, gain {cfg.gain}), watchdog {cfg.watchdog_timeout_s * 1000:g} "
            f"ms; waiting for a command stream on {io.subscribes[0]}")

    def _check_tcp_offset(self) -> None:
        get = getattr(self.control, "getTCPOffset", None)
        if callable(get):
            offset = np.asarray(get(), dtype=float)
            if offset.shape == (6,) and np.any(np.abs(offset) > 1e-6):
                self.get_logger().warning(
                    f"the controller's TCP offset is {offset.tolist()}: eef_pose will be that TCP, "
                    "not the tool flange (set the TCP to zero for hato)")

    def _start_servo_thread(self) -> None:
        self._thread = threading.Thread(target=self.servo.run, args=(self._stop,),
                                        name=f"{self.side}_ur5e_servo", daemon=True)
        self._thread.start()

    def _on_event(self, kind: str, text: str) -> None:
        """Servo events (from the servo thread): log now, publish from the executor."""
        log = self.get_logger()
        (log.error if kind == "fault" else log.warning if kind == "watchdog" else log.info)(text)
        self._status_changed.set()

    def on_command(self, msg: Any) -> None:
        try:
            self.servo.submit(np.asarray(msg.position, dtype=float), list(msg.name))
        except CommandRejected as e:
            self.get_logger().warning(f"joint command rejected: {e}", throttle_duration_sec=1.0)

    def on_clear_fault(self, _msg: Any) -> None:
        """Leave a latched fault; the servo loop starts again and waits for a fresh stream."""
        if not self.servo.clear_fault():
            self.get_logger().info(f"{self.side} arm: clear_fault received, but no fault is "
                                   "latched")
            return
        if self._thread is not None:
            self._thread.join(timeout=1.0)  # the faulted loop has ended (or ends now)
        if not self._stop.is_set():
            self._start_servo_thread()
        self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        """The arm's state on /diagnostics: ERROR with the reason while a fault is latched."""
        self._status_changed.clear()
        servo, s = self.servo, self.servo.stats
        state = servo.state
        if state == ArmState.FAULT:
            level, text = diagnostics.ERROR, f"fault: {servo.fault_reason}"
        elif state == ArmState.HOLDING:
            level, text = diagnostics.WARN, "holding: no fresh command stream (watchdog)"
        else:
            level, text = diagnostics.OK, state.value
        self.pub_diag.publish(diagnostics.status_array(
            f"{self.get_name()}: {self.side} UR5e", level, text,
            {"state": state.value, "fault": servo.fault_reason or "", "faults": s.faults,
             "refused_in_fault": s.refused_in_fault, "watchdog_stops": s.watchdog_stops,
             "rejected": s.rejected, "overruns": s.overruns},
            hardware_id=f"ur5e_{self.side}", stamp=self.get_clock().now().to_msg()))

    def publish_state(self) -> None:
        if self._status_changed.is_set():
            self.publish_diagnostics()
        try:
            r = self.servo.read()
        except ValueError as e:
            self.get_logger().warning(f"no state published: {e}", throttle_duration_sec=1.0)
            return
        stamp = self.get_clock().now().to_msg()
        self.pub_state.publish(convert.joint_state(self.names, r.q, r.qd, stamp=stamp))
        pos, quat = tcp_pose_to_position_quaternion(r.tcp_pose)
        msg = self._pose_type()
        msg.header.stamp = stamp
        msg.header.frame_id = self.base_frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in pos)
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quat)
        self.pub_pose.publish(msg)

    def report_stats(self) -> None:
        s = self.servo.stats
        if (s.overruns, s.rejected) != self._reported:
            self.get_logger().warning(
                f"{self.side} arm: {s.overruns} late servo periods of {s.cycles}, "
                f"{s.rejected} commands rejected, {s.clipped_to_limits} clipped to joint limits")
            self._reported = (s.overruns, s.rejected)

    def close(self) -> None:
        """Stop the servo thread and the arm; called when the node is shut down."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.servo.hold()
        for obj, name in ((self.control, "stopScript"), (self.control, "disconnect"),
                          (self.receive, "disconnect")):
            fn = getattr(obj, name, None)
            if callable(fn):
                try:
                    fn()
                except Exception as e:  # noqa: BLE001 - shutting down: report and go on
                    self.get_logger().warning(f"{name} failed: {e}")

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return graph.run_node(Ur5eDriver, args)


if __name__ == "__main__":
    raise SystemExit(main())
