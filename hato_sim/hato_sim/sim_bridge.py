"""sim_bridge: the simulated rig on the hardware drivers' topics.

Run: ``python -m hato_sim.sim_bridge --ros-args -p task:=block_stacking -p clock:=fast``.
Subscribes to exactly the arm and hand command topics the UR5e and Ability Hand drivers take,
publishes exactly their state topics (arm and hand joint states, EEF poses, touch, camera images
and CameraInfo), plus /clock, /sim/task_status and /sim/objects; /sim/reset starts a new episode.
Every stamp and /clock is simulated time. Physics runs at physics_hz under one of three clocks:

- ``real_time``: locked to the wall clock.
- ``fast``: as fast as it can go; nodes follow /clock (use_sim_time).
- ``lockstep``: one control tick (1 / state_hz) at a time, and a tick only once every controller
  has answered the previous one. The bridge publishes /clock, /sim/task_status, the rig state
  and /sim/objects stamped with the tick's time ``t``, then waits. A participant answers tick ``t`` by publishing
  on its command topic (each of ``lockstep_topics``, by default the four arm and hand
  joint_command topics) a message with ``header.stamp == t``, computed from the inputs stamped
  ``t``; with nothing to command it sends an empty JointState (no names) stamped ``t``. Commands
  stamped before the current tick are ignored. Nobody answering for ``lockstep_resend`` seconds
  makes the bridge publish the tick again (a participant re-sends its answer), with a warning
  naming the silent topics. hato.lockstep.TickGate does a participant's bookkeeping; the teleop
  nodes take ``lockstep:=true``. The same seed then gives the same episode on any machine, and
  controller delay does not grow with the real-time factor.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hato import graph, lockstep, rig, topics
from hato.graph import Node, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato.robot import ability_hand
from hato_sim import fastmsg
from hato_sim.sim import Sim, SimulationDiverged
from hato_sim.tasks import TASKS

# In real-time mode one timer tick advances physics to the wall clock; it never catches up more
# than this much at once (a stall just lets simulated time fall behind).
MAX_CATCHUP_S = 0.05
TICK_S = 0.002  # real time: how often the loop looks at the wall clock
FAST_TICK_S = 1e-4  # as fast as possible: the loop runs back to back, commands in between
CLOCKS = ("real_time", "fast", "lockstep")


def _param(node: Node, name: str, default: Any, text: str) -> Any:
    return node.declare_parameter(name, default, ParameterDescriptor(description=text)).value


REFUSAL_LOG_PERIOD_S = 1.0  # each (command, reason) is logged at most this often


def refusal_reason(error: Exception, q: np.ndarray | None) -> str:
    """A short, stable name for why a command was refused (the key refusals are counted by)."""
    if isinstance(error, KeyError):
        return "missing joint"
    if q is not None and not np.all(np.isfinite(q)):
        return "non-finite position"
    text = str(error)
    if "positions" in text or "values" in text:
        return "wrong number of positions"
    return "invalid"


def camera_frame_id(camera: str) -> str:
    return f"{camera}_color_optical_frame"


class SimBridge(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_bridge", **kwargs)
        task = str(_param(self, "task", "block_stacking", f"task: one of {sorted(TASKS)}"))
        seed = int(_param(self, "seed", 0, "seed of the first episode's initial state"))
        init = str(_param(self, "init", "default", "initialisation: default or rare"))
        real_time = bool(_param(self, "real_time", True,
                                "lock simulated time to the wall clock; false runs as fast as "
                                "possible (follow /clock with use_sim_time); see clock"))
        clock = str(_param(self, "clock", "", f"one of {CLOCKS}; empty: real_time or fast as "
                                              "the real_time parameter says"))
        self.clock = clock or ("real_time" if real_time else "fast")
        if self.clock not in CLOCKS:
            raise ValueError(f"parameter clock must be one of {CLOCKS}, got {clock!r}")
        self.real_time = self.clock == "real_time"
        self.lockstep = self.clock == "lockstep"
        command_topics = [t.name for t in topics.RIG_COMMAND_TOPICS]
        self.lockstep_topics = list(_param(
            self, "lockstep_topics", command_topics,
            "lockstep: the command topics that must answer each tick"))
        self.lockstep_resend = float(_param(
            self, "lockstep_resend", 1.0,
            "lockstep: wall seconds without every answer before the tick is published again"))
        bad = [t for t in self.lockstep_topics if t not in command_topics]
        if bad or not self.lockstep_topics:
            raise ValueError(f"parameter lockstep_topics must be a non-empty subset of "
                             f"{command_topics}, got {self.lockstep_topics}")
        physics_hz = float(_param(self, "physics_hz", 500.0, "physics rate (Hz)"))
        thumb = str(_param(self, "thumb", ability_hand.RIG_THUMB,
                           f"the hands' thumb model: {' | '.join(ability_hand.THUMB_MODELS)} "
                           "(psyonic: the real hand's chain, needed to hold the wine bottle)"))
        self.state_hz = float(_param(self, "state_hz", 100.0, "joint state/touch/pose rate (Hz)"))
        self.camera_hz = float(_param(self, "camera_hz", 10.0, "camera frame rate (Hz)"))
        self.objects_hz = float(_param(self, "objects_hz", 30.0, "/sim/objects rate (Hz)"))
        h = int(_param(self, "camera_height", rig.CAMERA_HEIGHT, "camera image height (px)"))
        w = int(_param(self, "camera_width", rig.CAMERA_WIDTH, "camera image width (px)"))
        enable = bool(_param(self, "cameras", True, "render and publish the cameras at all"))
        cams = list(_param(self, "camera_names", list(rig.CAMERAS),
                           f"which cameras to render, of {list(rig.CAMERAS)}"))
        self.publish_depth = bool(_param(self, "publish_depth", True, "publish depth images"))
        self.command_timeout = float(_param(
            self, "command_timeout", 0.1,
            "seconds (simulated) without an arm command before the arm holds where it is"))
        for name, v in (("state_hz", self.state_hz), ("camera_hz", self.camera_hz),
                        ("objects_hz", self.objects_hz), ("command_timeout",
                                                          self.command_timeout),
                        ("lockstep_resend", self.lockstep_resend)):
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"parameter {name} must be positive, got {v}")
        if self.state_hz > physics_hz or self.camera_hz > physics_hz:
            raise ValueError("state_hz and camera_hz cannot exceed physics_hz")
        unknown = [c for c in cams if c not in rig.CAMERAS]
        if unknown:
            raise ValueError(f"unknown cameras {unknown}; the rig has {list(rig.CAMERAS)}")
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; known tasks: {sorted(TASKS)}")
        self.cameras = [c for c in rig.CAMERAS if c in cams] if enable else []

        self.sim = Sim(task, seed, init, camera_height=h, camera_width=w, physics_hz=physics_hz,
                       thumb=thumb)
        self.dt = self.sim.timestep

        # --- publishers: exactly the rig's state rows, plus the sim's own topics ---------------
        self.pubs: dict[str, Any] = {}
        for spec in topics.RIG_STATE_TOPICS:
            self.pubs[spec.name] = self.create_publisher(get_message(spec.type), spec.name,
                                                         graph.topic_qos(spec.name))
        for name in (topics.CLOCK, topics.SIM_TASK_STATUS, topics.SIM_OBJECTS):
            self.pubs[name] = self.create_publisher(get_message(topics.spec(name).type), name,
                                                    graph.topic_qos(name))
        self._types = {n: get_message(topics.spec(n).type) for n in self.pubs}
        self._tpl = self._state_templates()
        # --- subscriptions: exactly the rig's command rows ----------------------------------
        self.last_arm_cmd: dict[str, float | None] = {s: None for s in rig.SIDES}
        self.commands_received = {s: 0 for s in rig.SIDES}
        self.refused: dict[tuple[str, str], int] = {}  # (command, reason) -> count
        self._refusal_logged: dict[tuple[str, str], tuple[float, int]] = {}
        for spec in topics.RIG_COMMAND_TOPICS:
            side = spec.name.strip("/").split("_")[0]
            cb = (self._arm_callback(side) if spec.name == topics.arm_joint_command(side)
                  else self._hand_callback(side))
            self.create_subscription(get_message(spec.type), spec.name, cb,
                                     graph.topic_qos(spec.name))
        self.create_subscription(get_message(topics.spec(topics.SIM_RESET).type), topics.SIM_RESET,
                                 self.on_reset, graph.topic_qos(topics.SIM_RESET))

        self._next_state = self._next_cam = self._next_obj = self._next_status = 0.0
        self._wall0 = time.monotonic()
        self._sim0 = self.sim.sim_time
        self._last_status: tuple | None = None
        # lockstep: the tick being answered (ns) and the stamp each command topic last answered
        self._tick_ns = -1
        self._answered: dict[str, int] = {}
        self._tick_wall = time.monotonic()
        self.ticks = 0
        self.timer = self.create_timer(TICK_S if self.real_time else FAST_TICK_S, self.tick)
        self.get_logger().info(
            f"sim {task} seed {seed} ({init}), {thumb} thumb, physics {physics_hz:g} Hz, state "
            f"{self.state_hz:g} Hz, cameras {self.cameras or 'off'} at {self.camera_hz:g} Hz "
            f"{w}x{h}, clock {self.clock}")

    # --- commands ------------------------------------------------------------------------------
    def _arm_callback(self, side: str):
        names = rig.arm_joint_names(side)

        topic = topics.arm_joint_command(side)

        def on_arm(msg: Any) -> None:
            if not self._accept(topic, msg):
                return
            q = None
            try:
                q = convert.joint_positions(msg, names)
                self.sim.set_arm_targets(side, q)
            except (KeyError, ValueError) as e:
                self._refuse(f"{side} arm", e, q)
                return
            self.last_arm_cmd[side] = self.sim.sim_time
            self.commands_received[side] += 1

        return on_arm

    def _hand_callback(self, side: str):
        names = rig.hand_joint_names(side)

        topic = topics.hand_joint_command(side)

        def on_hand(msg: Any) -> None:
            if not self._accept(topic, msg):
                return
            q = None
            try:
                q = convert.joint_positions(msg, names)
                self.sim.set_hand_targets(side, q)
            except (KeyError, ValueError) as e:
                self._refuse(f"{side} hand", e, q)

        return on_hand

    def _accept(self, topic: str, msg: Any) -> bool:
        """Whether to apply a command; in lockstep it also counts as the topic's answer."""
        if not self.lockstep:
            return True
        t = lockstep.stamp_ns(msg)
        if t < self._tick_ns or self._answered.get(topic) == t:
            return False  # an answer to a tick already done, or a second copy (a re-send)
        self._answered[topic] = t
        return len(msg.name) > 0  # an empty message answers with nothing to command
    def _refuse(self, command: str, error: Exception, q: np.ndarray | None) -> None:
        """Count a refused command by its reason and log it: each (command, reason) at most once
        per REFUSAL_LOG_PERIOD_S, with how many of that kind were refused since the last line."""
        key = (command, refusal_reason(error, q))
        self.refused[key] = n = self.refused.get(key, 0) + 1
        now = time.monotonic()
        last_t, last_n = self._refusal_logged.get(key, (-np.inf, 0))
        if now - last_t < REFUSAL_LOG_PERIOD_S:
            return
        self._refusal_logged[key] = (now, n)
        since = f" ({n - last_n} since the last report, {n} in all)" if last_n else ""
        self.get_logger().warning(f"{command} command rejected, {key[1]}: {error}{since}")

    def on_reset(self, msg: Any) -> None:
        task = msg.task or self.sim.task.name
        init = msg.init or self.sim.init
        seed = None if int(msg.seed) < 0 else int(msg.seed)
        self._reset_to(task, seed, init)

    def _reset_to(self, task: str, seed: int | None, init: str) -> None:
        try:
            self.sim.reset(task, seed, init)
        except ValueError as e:
            self.get_logger().error(f"reset rejected: {e}")
            return
        self.last_arm_cmd = {s: None for s in rig.SIDES}
        self._next_state = self._next_cam = self._next_obj = self._next_status = 0.0
        self._wall0, self._sim0 = time.monotonic(), self.sim.sim_time
        self._last_status = None
        self.get_logger().info(f"reset: {self.sim.task.name} seed {self.sim.seed} "
                               f"({self.sim.init}), episode {self.sim.episode}")
        if self.lockstep:
            self._start_tick()  # the tick carries the status first
        else:
            self._publish_status(force=True)  # first: the operator learns of the new episode
            self._publish_state()

    # --- the loop ------------------------------------------------------------------------------
    def tick(self) -> None:
        try:
            self._tick()
        except SimulationDiverged as e:  # the episode is lost, not the rig: start it again
            self.get_logger().error(f"{e}; resetting to seed {self.sim.seed}")
            self._reset_to(self.sim.task.name, self.sim.seed, self.sim.init)

    def _tick(self) -> None:
        if self.lockstep:
            self._lockstep_tick()
            return
        if self.real_time:
            target = self._sim0 + (time.monotonic() - self._wall0)
            behind = target - self.sim.sim_time
            if behind > MAX_CATCHUP_S:  # we stalled: slip instead of racing to catch up
                self._wall0 += behind - MAX_CATCHUP_S
                behind = MAX_CATCHUP_S
            n = int(behind / self.dt)
        else:
            n = max(1, int(round(1.0 / (self.state_hz * self.dt))))
        self._advance(n)

    def _advance(self, n: int) -> None:
        """Step physics ``n`` steps, publishing what falls due on the way."""
        if n <= 0:
            return
        while n > 0:
            t = self.sim.sim_time
            nxt = min(np.inf if self.lockstep else self._next_state,
                      self._next_cam if self.cameras else np.inf)
            k = n if nxt == np.inf else min(n, max(1, int(np.ceil((nxt - t) / self.dt - 1e-9))))
            self._watchdog()
            self.sim.step(k)
            n -= k
            self._events()

    # --- lockstep -----------------------------------------------------------------------------
    def _start_tick(self) -> None:
        """Publish the current state as the tick to answer and wait for the answers."""
        self._tick_ns = int(round(self.sim.sim_time * 1e9))
        self._tick_wall = time.monotonic()
        self._publish_tick()

    def _publish_tick(self, again: bool = False) -> None:
        """The tick's inputs, all stamped alike: the task status, the rig state and the object
        poses. The status goes with every tick: a participant that waits for it (the policy
        node) knows of a reset before it answers the reset's first tick."""
        self._publish_status(force=True)
        self._publish_state()
        self._publish_objects()

    def _lockstep_tick(self) -> None:
        if self._tick_ns < 0:  # the first tick: the state as it is now
            self._start_tick()
            return
        silent = [t for t in self.lockstep_topics if self._answered.get(t, -1) < self._tick_ns]
        if silent:
            waited = time.monotonic() - self._tick_wall
            if waited >= self.lockstep_resend:
                self.get_logger().warning(
                    f"lockstep: no answer to tick {self._tick_ns * 1e-9:.3f} s on {silent} for "
                    f"{waited:.1f} s; publishing it again", throttle_duration_sec=5.0)
                self._tick_wall = time.monotonic()
                self._publish_tick(again=True)
            return
        self._advance(max(1, int(round(1.0 / (self.state_hz * self.dt)))))
        self.ticks += 1
        self._start_tick()

    def _watchdog(self) -> None:
        now = self.sim.sim_time
        for s in rig.SIDES:
            last = self.last_arm_cmd[s]
            if last is not None and now - last > self.command_timeout:
                self.sim.hold_arm(s)
                self.last_arm_cmd[s] = None
                self.get_logger().warning(
                    f"{s} arm commands stale for {self.command_timeout:g} s: holding position",
                    throttle_duration_sec=5.0)

    def _events(self) -> None:
        t = self.sim.sim_time
        if not self.lockstep and t + 1e-9 >= self._next_state:  # lockstep: once per tick
            self._next_state = t + 1.0 / self.state_hz
            self._publish_state()
        if self.cameras and t + 1e-9 >= self._next_cam:
            self._next_cam = t + 1.0 / self.camera_hz
            self._publish_cameras()
        if not self.lockstep and t + 1e-9 >= self._next_obj:  # lockstep: once per tick
            self._next_obj = t + 1.0 / self.objects_hz
            self._publish_objects()
        if self.lockstep:
            return  # the status goes with each tick
        if t + 1e-9 >= self._next_status:
            self._next_status = t + 0.5
            self._publish_status(force=True)
        else:
            self._publish_status()

    # --- publishing ---------------------------------------------------------------------------
    def _stamp(self) -> Any:
        return convert.ns_to_stamp(int(round(self.sim.sim_time * 1e9)))

    def _state_templates(self) -> dict[str, fastmsg.CdrTemplate]:
        """Pre-serialised state messages (filling in numbers is much cheaper than building and
        serialising nine messages per tick)."""
        out = {topics.CLOCK: fastmsg.clock_template()}
        for s in rig.SIDES:
            out[topics.arm_joint_states(s)] = fastmsg.joint_state_template(
                rig.arm_joint_names(s), with_velocity=True)
            out[topics.arm_eef_pose(s)] = fastmsg.pose_stamped_template(f"{s}_base")
            out[topics.hand_joint_states(s)] = fastmsg.joint_state_template(
                rig.hand_joint_names(s), with_velocity=True)
            out[topics.hand_touch(s)] = fastmsg.touch_template(list(rig.FINGERS),
                                                               rig.TOUCH_PER_FINGER)
        return out

    def _publish_state(self) -> None:
        sec, nsec = divmod(int(round(self.sim.sim_time * 1e9)), 1_000_000_000)
        tpl, pubs, sim = self._tpl, self.pubs, self.sim
        clock = tpl[topics.CLOCK]
        clock.set_stamp(sec, nsec, "clock")
        pubs[topics.CLOCK].publish(clock.bytes())
        for s in rig.SIDES:
            t = tpl[topics.arm_joint_states(s)]
            t.set_stamp(sec, nsec)
            t["position"] = sim.arm_q(s)
            t["velocity"] = sim.arm_qd(s)
            pubs[topics.arm_joint_states(s)].publish(t.bytes())
            t = tpl[topics.arm_eef_pose(s)]
            t.set_stamp(sec, nsec)
            T = sim.eef_pose(s)
            for k, f in enumerate("xyz"):
                t[f"pose.position.{f}"] = T[k, 3]
            for f, v in zip("xyzw", convert.matrix_to_quat(T[:3, :3]), strict=True):
                t[f"pose.orientation.{f}"] = v
            pubs[topics.arm_eef_pose(s)].publish(t.bytes())
            t = tpl[topics.hand_joint_states(s)]
            t.set_stamp(sec, nsec)
            t["position"] = sim.hand_q(s)
            t["velocity"] = sim.hand_qd(s)
            pubs[topics.hand_joint_states(s)].publish(t.bytes())
            t = tpl[topics.hand_touch(s)]
            t.set_stamp(sec, nsec)
            t["values"] = sim.touch(s)
            pubs[topics.hand_touch(s)].publish(t.bytes())

    def _publish_cameras(self) -> None:
        stamp = self._stamp()
        for cam in self.cameras:
            rgb, depth = self.sim.render(cam, depth=self.publish_depth)
            fid = camera_frame_id(cam)
            self.pubs[topics.camera_color(cam)].publish(
                convert.numpy_to_image(rgb, "rgb8", stamp, fid))
            if depth is not None:
                self.pubs[topics.camera_depth(cam)].publish(
                    convert.numpy_to_image(depth, "16UC1", stamp, fid))
            info = self._types[topics.camera_info(cam)]()
            info.header.stamp = stamp
            info.header.frame_id = fid
            h, w = rgb.shape[:2]
            K = self.sim.camera_intrinsics(cam, h, w)
            info.height, info.width = h, w
            info.distortion_model = "plumb_bob"
            info.d = [0.0] * 5
            info.k = [float(v) for v in K.ravel()]
            info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
            info.p = [float(K[0, 0]), 0.0, float(K[0, 2]), 0.0, 0.0, float(K[1, 1]),
                      float(K[1, 2]), 0.0, 0.0, 0.0, 1.0, 0.0]
            self.pubs[topics.camera_info(cam)].publish(info)

    def _publish_objects(self) -> None:
        TFMessage = self._types[topics.SIM_OBJECTS]  # noqa: N806
        Transform = get_message("geometry_msgs/msg/TransformStamped")  # noqa: N806
        stamp = self._stamp()
        msg = TFMessage()
        out = []
        for name, (p, q) in self.sim.object_poses().items():
            tf = Transform()
            tf.header.stamp = stamp
            tf.header.frame_id = "world"
            tf.child_frame_id = name
            tf.transform.translation.x, tf.transform.translation.y, tf.transform.translation.z = (
                float(v) for v in p)
            r = tf.transform.rotation
            r.w, r.x, r.y, r.z = (float(v) for v in q)
            out.append(tf)
        msg.transforms = out
        self.pubs[topics.SIM_OBJECTS].publish(msg)

    def _publish_status(self, force: bool = False) -> None:
        sim = self.sim
        key = (sim.episode, sim.pickup, sim.success)
        if not force and key == self._last_status:
            return
        self._last_status = key
        msg = self._types[topics.SIM_TASK_STATUS]()
        msg.header.stamp = self._stamp()
        msg.task = sim.task.name
        msg.seed = int(sim.seed)
        msg.init = sim.init
        msg.episode = int(sim.episode)
        msg.pickup = bool(sim.pickup)
        msg.success = bool(sim.success)
        msg.elapsed = float(sim.time)
        self.pubs[topics.SIM_TASK_STATUS].publish(msg)

    def close(self) -> None:
        self.sim.close()


def main(args: list[str] | None = None) -> int:
    return graph.run_node(SimBridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
