"""quest_reader node: both Quest controllers' poses and inputs, from one of three sources.

- ``oculus``: the oculus_reader app through ``adb logcat`` (HARDWARE PATH: needs adb and a
  headset; USB or ``adb_device:=ip:port``). Frames arrive on a reader thread and are published
  from a fast timer; malformed lines are counted and skipped, a lost device is retried.
- ``scripted``: a scripted operator for a sim task. It watches the privileged sim state
  (/sim/objects, arm and hand states) and moves virtual controllers the way a person would;
  everything downstream is the same path as real teleop. With ``lockstep:=true`` (the sim
  bridge's lockstep clock) it answers every sim tick instead of running a timer: once it holds
  the tick's state and objects it steps the operator and publishes a frame stamped with the tick.
- ``replay``: the controller stream of a recorded bag, at its recorded timing.

Publishes topics.quest_pose(side) (PoseStamped, headset frame) and topics.quest_input(side).
"""

from __future__ import annotations

import math
import threading
from collections import deque

import numpy as np

from hato import graph, lockstep, rig, topics
from hato.graph import Node, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato.robot import ability_hand
from hato_teleop.messages import controller_input_msg, controller_pose_msg
from hato_teleop.oculus import AdbSource, QuestFrame

PoseStamped = get_message("geometry_msgs/msg/PoseStamped")
ControllerInput = get_message("hato_msgs/msg/ControllerInput")
JointState = get_message("sensor_msgs/msg/JointState")
TFMessage = get_message("tf2_msgs/msg/TFMessage")
TaskStatus = get_message("hato_msgs/msg/TaskStatus")

SOURCES = ("oculus", "scripted", "replay")


class QuestReader(Node):
    def __init__(self, **kwargs):
        super().__init__("quest_reader", **kwargs)
        d = ParameterDescriptor
        self.source = self.declare_parameter("source", "oculus", d(
            description="oculus | scripted | replay")).value
        if self.source not in SOURCES:
            raise ValueError(f"parameter source must be one of {SOURCES}, got {self.source!r}")
        rate = float(self.declare_parameter("rate_hz", 72.0, d(
            description="publish rate of the scripted and replay sources (the Quest streams "
                        "at 72 Hz); the oculus source polls at 4x this")).value)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"parameter rate_hz must be positive, got {rate}")
        self.published = 0
        self.pubs = {}
        for s in rig.SIDES:
            pn, inn = topics.quest_pose(s), topics.quest_input(s)
            self.pubs[s] = (self.create_publisher(PoseStamped, pn, graph.topic_qos(pn)),
                            self.create_publisher(ControllerInput, inn, graph.topic_qos(inn)))
        if self.source == "oculus":
            self._init_oculus(rate)
        elif self.source == "scripted":
            self._init_scripted(rate)
        else:
            self._init_replay(rate)

    # --- publishing ------------------------------------------------------------------------
    def publish_frame(self, frame: QuestFrame) -> None:
        stamp = convert.ns_to_stamp(frame.stamp_ns) if frame.stamp_ns else \
            self.get_clock().now().to_msg()
        for side, c in frame.controllers.items():
            pose_pub, input_pub = self.pubs[side]
            # Input first: a controller reacting to the pose sees the matching trigger.
            input_pub.publish(controller_input_msg(c, stamp))
            pose_pub.publish(controller_pose_msg(c, stamp))
        self.published += 1

    # --- oculus (hardware) -----------------------------------------------------------------
    def _init_oculus(self, rate: float) -> None:
        d = ParameterDescriptor
        device = self.declare_parameter("adb_device", "", d(
            description="adb serial or ip:port of the headset; empty = the only device")).value
        adb = self.declare_parameter("adb_path", "adb", d(description="adb executable")).value
        retry = float(self.declare_parameter("retry_s", 1.0, d(
            description="wait before reconnecting a lost headset (s)")).value)
        self._frames: deque[QuestFrame] = deque(maxlen=8)
        self._lock = threading.Lock()
        self.adb = AdbSource(self._on_frame, device=device, adb=adb, retry_s=retry,
                             on_status=lambda m: self.get_logger().warn(m),
                             clock_ns=lambda: self.get_clock().now().nanoseconds)
        self.adb.start()
        self.create_timer(1.0 / (4.0 * rate), self._drain)
        self._reported_malformed = 0

    def _on_frame(self, frame: QuestFrame) -> None:
        with self._lock:
            self._frames.append(frame)

    def _drain(self) -> None:
        with self._lock:
            frames = list(self._frames)
            self._frames.clear()
        for f in frames:
            self.publish_frame(f)
        bad = self.adb.parser.stats.malformed
        if bad >= 2 * self._reported_malformed + 1:  # a log line at 1, 2, 4, 8... bad lines
            self.get_logger().warn(f"{bad} malformed Quest lines skipped (last: "
                                   f"{self.adb.parser.stats.last_error})")
            self._reported_malformed = bad

    # --- scripted (sim) --------------------------------------------------------------------
    def _init_scripted(self, rate: float) -> None:
        from hato_teleop.scripted import OperatorObservation, make_operator

        d = ParameterDescriptor
        task = self.declare_parameter("task", "slippery_handover", d(
            description="sim task the scripted operator performs")).value
        seed = int(self.declare_parameter("seed", 0, d(
            description="seed of the operator's variation (timing, path)")).value)
        self.lockstep = bool(self.declare_parameter("lockstep", False, d(
            description="answer each tick of the sim bridge's lockstep clock instead of "
                        "publishing on a timer")).value)
        thumb = str(self.declare_parameter("thumb", ability_hand.RIG_THUMB, d(
            description="the sim hands' thumb model, which the operator's grasps are tuned "
                        f"for: {' | '.join(ability_hand.THUMB_MODELS)}")).value)
        self.operator = make_operator(task, seed, thumb=thumb)
        self.obs = OperatorObservation()
        self.period = 1.0 / rate
        self._episode = None
        self._phase = ""
        self._last_frame: QuestFrame | None = None
        self._pending: int | None = None  # lockstep: a tick that came before the task status
        keys = [topics.SIM_OBJECTS] + [t(s) for s in rig.SIDES for t in (
            topics.arm_eef_pose, topics.arm_joint_states, topics.hand_joint_states)]
        self.gate = lockstep.TickGate(keys, self._lockstep_tick, self._lockstep_repeat)
        q = graph.topic_qos
        self.create_subscription(TFMessage, topics.SIM_OBJECTS, self._on_objects,
                                 q(topics.SIM_OBJECTS))
        self.create_subscription(TaskStatus, topics.SIM_TASK_STATUS, self._on_status,
                                 q(topics.SIM_TASK_STATUS))
        for s in rig.SIDES:
            self.create_subscription(PoseStamped, topics.arm_eef_pose(s),
                                     lambda m, s=s: self._on_eef(s, m), q(topics.arm_eef_pose(s)))
            self.create_subscription(JointState, topics.arm_joint_states(s),
                                     lambda m, s=s: self._on_arm(s, m),
                                     q(topics.arm_joint_states(s)))
            self.create_subscription(JointState, topics.hand_joint_states(s),
                                     lambda m, s=s: self._on_hand(s, m),
                                     q(topics.hand_joint_states(s)))
        if not self.lockstep:
            self.create_timer(self.period, self._scripted_tick)
        self.get_logger().info(f"scripted operator for {task}, seed {seed}, {thumb} thumb"
                               f"{', lockstep' if self.lockstep else ''}")

    def _on_objects(self, msg) -> None:
        for tr in msg.transforms:
            t = np.eye(4)
            t[:3, :3] = convert.quat_to_matrix(tr.transform.rotation)
            v = tr.transform.translation
            t[:3, 3] = [v.x, v.y, v.z]
            self.obs.objects[tr.child_frame_id] = t
        self._fed(topics.SIM_OBJECTS, msg.transforms[0] if msg.transforms else None)

    def _fed(self, key: str, msg) -> None:
        if self.lockstep and msg is not None:
            self.gate.feed(key, lockstep.stamp_ns(msg))

    def _on_status(self, msg) -> None:
        self.obs.task = msg.task
        self.obs.success = bool(msg.success)
        key = (msg.task, int(msg.seed), int(msg.episode))
        if key != self._episode:
            self._episode = key
            try:  # a new episode: start the task again (its seed varies the operator too)
                self.operator.reset(msg.task, int(msg.seed))
            except ValueError as e:
                self.get_logger().error(f"scripted operator cannot do this episode: {e}")
        if self._pending is not None:
            t, self._pending = self._pending, None
            self._lockstep_tick(t)

    def _on_eef(self, side: str, msg) -> None:
        self.obs.eef[side] = convert.pose_to_matrix(msg)
        self._fed(topics.arm_eef_pose(side), msg)

    def _on_arm(self, side: str, msg) -> None:
        self.obs.arm_q[side] = convert.joint_positions(msg, rig.arm_joint_names(side))
        self._fed(topics.arm_joint_states(side), msg)

    def _on_hand(self, side: str, msg) -> None:
        self.obs.hand_q[side] = convert.joint_positions(msg, rig.hand_joint_names(side))
        self._fed(topics.hand_joint_states(side), msg)

    def _lockstep_tick(self, t_ns: int) -> None:
        """Every input of the tick is in: step the operator on it, answer with a frame."""
        if self._episode is None:  # the episode starts with its status: answer once it is in
            self._pending = t_ns
            return
        self.obs.t = t_ns * 1e-9
        if self.obs.ready():
            frame = self.operator.step(self.obs)
            self._log_phase()
        else:
            frame = self.operator.frame()
        frame.stamp_ns = t_ns
        self._last_frame = frame
        self.publish_frame(frame)

    def _lockstep_repeat(self, t_ns: int) -> None:
        if self._last_frame is not None:
            self.publish_frame(self._last_frame)

    def _scripted_tick(self) -> None:
        now = self.get_clock().now()
        self.obs.t = now.nanoseconds * 1e-9
        if not self.obs.ready():
            return
        frame = self.operator.step(self.obs)
        self._log_phase()
        frame.stamp_ns = now.nanoseconds
        self.publish_frame(frame)

    def _log_phase(self) -> None:
        """One line per phase the operator enters (on either clock): where the hands and objects
        were, what a failed episode's log is read for."""
        if self.operator.phase == self._phase:
            return
        self._phase = self.operator.phase
        g = {s: np.round(self.obs.grasp_world(s)[:3, 3], 3).tolist() for s in rig.SIDES}
        obj = {k: np.round(v[:3, 3], 3).tolist() for k, v in self.obs.objects.items()}
        self.get_logger().info(f"t={self.obs.t:.2f} phase {self._phase}; hands {g}; "
                               f"objects {obj}; thumb "
                               f"{np.round(np.rad2deg(self.obs.hand_q['right'][4:]), 1)}")

    # --- replay ----------------------------------------------------------------------------
    def _init_replay(self, rate: float) -> None:
        from hato_teleop.replay import load_controller_stream

        d = ParameterDescriptor
        bag = self.declare_parameter("bag", "", d(description="rosbag2 folder to replay")).value
        self.loop = bool(self.declare_parameter("loop", False, d(
            description="start again at the end")).value)
        if not bag:
            raise ValueError("source replay needs the parameter bag (a rosbag2 folder)")
        self.samples = load_controller_stream(bag)
        self.i = 0
        self.t0: int | None = None
        self.last = {s: None for s in rig.SIDES}
        self.create_timer(1.0 / rate, self._replay_tick)
        self.get_logger().info(f"replaying {len(self.samples)} controller messages from {bag}")

    def _replay_tick(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.t0 is None:
            self.t0 = now
        stamp = self.get_clock().now().to_msg()
        while self.i < len(self.samples) and self.samples[self.i].t_ns <= now - self.t0:
            s = self.samples[self.i]
            pose_pub, input_pub = self.pubs[s.side]
            if s.pose is not None:
                pose_pub.publish(convert.pose_stamped(s.pose, "quest", stamp))
            elif s.state is not None:
                input_pub.publish(controller_input_msg(s.state, stamp))
            self.i += 1
        if self.i >= len(self.samples) and self.loop:
            self.i, self.t0 = 0, None

    def close(self) -> None:
        if self.source == "oculus":
            self.adb.stop()


def main(args=None):
    graph.run_node(QuestReader, args)


if __name__ == "__main__":
    main()
