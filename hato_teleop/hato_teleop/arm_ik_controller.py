"""arm_ik_controller node: Quest controller pose -> UR5e joint targets for one arm.

Wiring only; the work is :class:`hato_teleop.arm_control.ArmTeleop`. A command is computed as
soon as a controller pose arrives (so the arm reacts within a millisecond of the sample), and a
timer at ``rate_hz`` re-sends the held command whenever no sample came in a period, so drivers
always see a steady stream. Nothing is sent without a fresh measurement of the arm (watchdog).
With ``lockstep:=true`` (the sim bridge's lockstep clock) it answers every sim tick instead: once
it holds the tick's joint state and controller pose and input it publishes one command stamped
with the tick (an empty JointState when it has nothing to command).
"""

from __future__ import annotations

import math

import numpy as np

from hato import graph, lockstep, rig, topics
from hato.graph import Node, Parameter, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato_teleop.arm_control import MODES, ArmTeleop
from hato_teleop.ik import ArmIK
from hato_teleop.mapping import DEFAULT_QUEST_ROTATION
from hato_teleop.messages import read_input
from hato_teleop.safety_box import BOX_MODES, SafetyBox

JointState = get_message("sensor_msgs/msg/JointState")
PoseStamped = get_message("geometry_msgs/msg/PoseStamped")
ControllerInput = get_message("hato_msgs/msg/ControllerInput")


class ArmIKController(Node):
    def __init__(self, **kwargs):
        super().__init__("arm_ik_controller", **kwargs)
        d = ParameterDescriptor
        side = self.declare_parameter("side", "left", d(description="which arm: left | right")
                                      ).value
        rig.check_side(side)
        mode = self.declare_parameter("mode", "ik", d(
            description="ik: full IK here | delta: one Jacobian step per sample | eef: publish "
                        "the target pose for onboard IK")).value
        if mode not in MODES:
            raise ValueError(f"parameter mode must be one of {MODES}, got {mode!r}")
        rate = float(self.declare_parameter("rate_hz", 100.0, d(
            description="control rate: commands are re-sent at least this often")).value)
        scale = float(self.declare_parameter("translation_scale", 2.0, d(
            description="EEF metres per controller metre")).value)
        qrot = list(self.declare_parameter("quest_rotation", DEFAULT_QUEST_ROTATION.reshape(-1)
                                           .tolist(), d(description="Quest->world rotation, 9 "
                                                        "values row-major")).value)
        yaw = float(self.declare_parameter("base_yaw", float(rig.ARM_BASE_YAW[side]), d(
            description="yaw of this arm's base in the world frame (rad)")).value)
        vmax = float(self.declare_parameter("max_joint_velocity", 1.5, d(
            description="per-joint command speed limit (rad/s)")).value)
        max_dev = float(self.declare_parameter("max_deviation", 0.5, d(
            description="largest command distance from the measured joints (rad)")).value)
        pos_tol = float(self.declare_parameter("pos_tol", 1e-4, d(description="IK m")).value)
        rot_tol = float(self.declare_parameter("rot_tol", 1e-3, d(description="IK rad")).value)
        iters = int(self.declare_parameter("max_iters", 30, d(description="IK cap")).value)
        self.state_timeout = float(self.declare_parameter("state_timeout", 0.5, d(
            description="no joint state for this long (s) -> stop commanding")).value)
        self.input_timeout = float(self.declare_parameter("input_timeout", 0.25, d(
            description="no controller sample for this long (s) -> hold")).value)
        self.lockstep = bool(self.declare_parameter("lockstep", False, d(
            description="answer each tick of the sim bridge's lockstep clock (one command "
                        "stamped with the tick) instead of commanding on samples and a timer"
                        )).value)
        if self.lockstep and mode == "eef":
            raise ValueError("parameter lockstep needs mode ik or delta (joint commands answer "
                             "the sim's ticks)")
        box_values = list(self.declare_parameter("safety_box", Parameter.Type.DOUBLE_ARRAY, d(
            description="optional tool position bounds in this arm's base frame: [x_min, y_min, "
                        "z_min, x_max, y_max, z_max] (m); unset = no box")).value or [])
        box_mode = str(self.declare_parameter("safety_box_mode", "clip", d(
            description=f"a target outside the box is: {' | '.join(BOX_MODES)}")).value)
        box = SafetyBox.from_parameter(box_values, box_mode)
        if len(qrot) != 9:
            raise ValueError(f"parameter quest_rotation needs 9 values, got {len(qrot)}")
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"parameter rate_hz must be positive, got {rate}")
        self.side, self.mode, self.period = side, mode, 1.0 / rate
        self.core = ArmTeleop(side, mode, scale, np.array(qrot), yaw, vmax, max_dev, rate,
                              ik=ArmIK(side, pos_tol, rot_tol, iters), safety_box=box)
        self.names = rig.arm_joint_names(side)
        self.q_meas: np.ndarray | None = None
        self.t_state = -math.inf
        self.pose: np.ndarray | None = None
        self.t_pose = -math.inf
        self.trigger = 0.0
        self.t_cmd = -math.inf
        self.fresh = False
        self._warned = ""
        if mode == "eef":
            name = topics.arm_eef_command(side)
            self.pub_eef = self.create_publisher(PoseStamped, name, graph.topic_qos(name))
        else:
            name = topics.arm_joint_command(side)
            self.pub = self.create_publisher(JointState, name, graph.topic_qos(name))
        inputs = ((topics.arm_joint_states(side), JointState, self.on_state),
                  (topics.quest_pose(side), PoseStamped, self.on_pose),
                  (topics.quest_input(side), ControllerInput, self.on_input))
        self.gate = lockstep.TickGate([t for t, _, _ in inputs], self._lockstep_tick,
                                      self._lockstep_repeat)
        self._answer = None
        for topic, typ, cb in inputs:
            self.create_subscription(typ, topic, self._fed(topic, cb), graph.topic_qos(topic))
        if not self.lockstep:
            self.create_timer(self.period, self.tick)
        self.get_logger().info(
            f"{side} arm, mode {mode}, {rate:.0f} Hz, scale {scale}, safety box "
            + (f"{box.lower.tolist()}..{box.upper.tolist()} m ({box.mode})" if box else "off"))
        self._box_reported = (0, 0)
        self.create_timer(5.0, self.report_box)

    def report_box(self) -> None:
        c = self.core.counters
        now = (c.box_clipped, c.box_refused)
        if now != self._box_reported:
            self.get_logger().warning(
                f"{self.side} arm safety box: {c.box_clipped} targets clipped, {c.box_refused} "
                "refused so far")
            self._box_reported = now

    def _fed(self, topic: str, callback):
        def on_msg(msg) -> None:
            callback(msg)
            if self.lockstep:
                self.gate.feed(topic, lockstep.stamp_ns(msg))
        return on_msg

    def _lockstep_tick(self, t_ns: int) -> None:
        stamp = convert.ns_to_stamp(t_ns)
        self.t_state = self.t_pose = t_ns * 1e-9  # the tick's inputs are fresh by definition
        if not self.control(t_ns * 1e-9, stamp):
            self._answer = convert.joint_state([], [], stamp=stamp)
            self.pub.publish(self._answer)

    def _lockstep_repeat(self, t_ns: int) -> None:
        if self._answer is not None:
            self.pub.publish(self._answer)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn_once(self, text: str) -> None:
        if text != self._warned:
            self.get_logger().warn(text)
            self._warned = text

    def on_state(self, msg) -> None:
        try:
            q = convert.joint_positions(msg, self.names)
        except (KeyError, ValueError) as e:
            self._warn_once(f"bad joint state: {e}")
            return
        if not np.all(np.isfinite(q)):
            self._warn_once("joint state with non-finite positions ignored")
            return
        self.q_meas, self.t_state = q, self._now()

    def on_input(self, msg) -> None:
        try:
            self.trigger = read_input(msg)[0]
        except ValueError as e:
            self.core.counters.rejected_inputs += 1
            self._warn_once(str(e))
            self.trigger = 0.0  # a broken input disengages: the arm holds

    def on_pose(self, msg) -> None:
        try:
            self.pose = convert.pose_to_matrix(msg)
        except ValueError as e:
            self.core.counters.rejected_inputs += 1
            self._warn_once(f"controller pose rejected: {e}")
            return
        self.t_pose = self._now()
        if not self.lockstep:
            self.control(self.t_pose)

    def tick(self) -> None:
        now = self._now()
        if now - self.t_cmd >= 0.9 * self.period:
            self.control(now)

    def control(self, now: float, stamp=None) -> bool:
        """Compute and publish one command; False when there was nothing to send."""
        if self.q_meas is None or now - self.t_state > self.state_timeout:
            self._warn_once(f"no {self.side} arm joint state: not commanding")
            return False
        pose = self.pose if now - self.t_pose <= self.input_timeout else None
        trig = self.trigger if pose is not None else 0.0
        # The step's velocity limit uses the real time since the last command.
        self.core.dt = min(max(now - self.t_cmd, 1e-3), self.period)
        r = self.core.step(pose, trig, self.q_meas)
        stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
        sent = False
        if self.mode == "eef":
            if r.eef_target is not None:
                self.pub_eef.publish(convert.pose_stamped(r.eef_target, f"{self.side}_base",
                                                          stamp))
                sent = True
        elif r.q_command is not None:
            self._answer = convert.joint_state(self.names, r.q_command, stamp=stamp)
            self.pub.publish(self._answer)
            sent = True
        self.t_cmd = now
        return sent


def main(args=None):
    graph.run_node(ArmIKController, args)


if __name__ == "__main__":
    main()
