"""policy_node: the robot side of a deployed policy.

    python -m hato_policy.policy_node                                          # asynchronous
    python -m hato_policy.policy_node --ros-args -p mode:=sync -p checkpoint:=DIR  # debugging

At ``rate_hz`` (10, the paper's) it takes the newest rig readings (the recorder's topics), picks
the step's action from the chunks received (:class:`hato_policy.control.PolicyController`:
temporal ensemble, hold before the first chunk and on a stale server, output guards), publishes
it on /policy/action, and then publishes the step's observation (images resized to the
checkpoint's size; with ``aggregate:=inpaint`` also the actions already committed for the steps
the server's inference will take). With ``<side>_safety_box`` set, that arm's tool stays inside
the box (``safety_box_mode``: clip | refuse, as the IK controller's), counted on /policy/status
and logged. Joint targets go to the arms and hands at ``command_rate_hz``,
interpolated between successive steps, so the drivers' and the sim's watchdogs always see a live
stream. In ``mode:=sync`` the model runs here, once per step, and no server is needed.
The observation spec comes from the server's latched status (async) or the checkpoint (sync),
and so does ``aggregate:=auto``'s mode (inpaint for a prefix-trained checkpoint, else mean).
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any

import numpy as np
from hato_teleop.safety_box import BOX_MODES, SafetyBox

from hato import graph, lockstep, rig, topics
from hato.graph import Node, Parameter, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato_policy import observation as ob
from hato_policy.control import EXECUTING, REPEATING, LockstepDelay, PolicyController
from hato_policy.ensemble import AUTO, DEFAULT_BLEND_STEPS, MODES, execution_mode
from hato_policy.inference_server import status_msg, status_values
from hato_policy.safety import Limits
from hato_policy.serving import load_runner

JointState = get_message("sensor_msgs/msg/JointState")
PoseStamped = get_message("geometry_msgs/msg/PoseStamped")
TouchArray = get_message("hato_msgs/msg/TouchArray")
Image = get_message("sensor_msgs/msg/Image")
ActionChunk = get_message("hato_msgs/msg/ActionChunk")
Float64MultiArray = get_message("std_msgs/msg/Float64MultiArray")
DiagnosticStatus = get_message("diagnostic_msgs/msg/DiagnosticStatus")
TaskStatus = get_message("hato_msgs/msg/TaskStatus")
SLICES = rig.action_slices()
# The rig state a lockstep tick consists of (every one stamped with the tick).
STATE_TOPICS = [f(s) for s in rig.SIDES for f in (topics.arm_joint_states, topics.arm_eef_pose,
                                                   topics.hand_joint_states, topics.hand_touch)]


def _since(items: dict[str, tuple], start: float | None) -> dict[str, tuple]:
    """The (time, ...) entries from ``start`` on; none when ``start`` is None."""
    return {} if start is None else {k: v for k, v in items.items() if v[0] >= start}


class PolicyNode(Node):
    def __init__(self, runner: Any = None, **kwargs: Any) -> None:
        super().__init__("policy_node", **kwargs)
        p = self._param
        self.mode = p("mode", "async", "async: a separate inference server | sync: the model "
                      "runs in this node, once per step (debugging)")
        self.aggregate = aggregate = p(
            "aggregate", AUTO, f"temporal ensemble: one of {list(MODES)}, or {AUTO}: the "
            "checkpoint's (inpaint for a policy trained with a committed prefix, else mean)")
        checkpoint = p("checkpoint", "", "checkpoint directory (sync mode)")
        device = p("device", "auto", "torch device in sync mode")
        threads = int(p("threads", 0, "torch CPU threads in sync mode (0: half the cores)"))
        self.rate_hz = float(p("rate_hz", rig.CONTROL_RATE_HZ, "control rate (Hz)"))
        command_hz = float(p("command_rate_hz", 50.0, "joint target rate to the rig (Hz)"))
        server_timeout = float(p("server_timeout", 1.0, "no chunk for this long (s): the "
                                 "server is stale and the rig holds"))
        self.max_obs_age = float(p("max_obs_age", ob.DEFAULT_MAX_AGE_S, "readings older than "
                                   "this (s) do not make an observation"))
        self.state_timeout = float(p("state_timeout", 0.5, "no joint state for this long (s):"
                                     " stop commanding"))
        exp_k = float(p("exp_k", 0.01, "exp aggregation: weight exp(-k * i), i = 0 oldest"))
        open_loop = int(p("open_loop_steps", 8, "open_loop: steps executed per chunk"))
        extra = int(p("inpaint_extra_steps", 1, "inpaint: prefix = latency in steps + this"))
        blend = int(p("blend_steps", DEFAULT_BLEND_STEPS, "a chunk's jump from the plan being "
                      "executed is taken out and given back linearly over this many control "
                      "steps, so a late chunk does not jerk the rig (0: off)"))
        self.lockstep = bool(p("lockstep", False, "answer every tick of the sim bridge's "
                               "lockstep clock (use with use_sim_time)"))
        latency = int(p("lockstep_latency_steps", 1, "lockstep: a chunk is used this many "
                        "control steps after its observation (the modelled inference time; "
                        "one observation in flight, as on the real clock); the tick waits "
                        "for it"))
        samples = self.declare_parameter(
            "lockstep_latency_samples", Parameter.Type.INTEGER_ARRAY, ParameterDescriptor(
                description="lockstep: instead of lockstep_latency_steps, each chunk's delay "
                "(steps) drawn from these, by the episode's seed and the step (a measured "
                "distribution of round trips; empty: the fixed delay)")).value
        limits = Limits(float(p("max_joint_velocity", 1.5, "arm command speed limit (rad/s)")),
                        float(p("max_deviation", 0.5, "largest arm command distance from the "
                                "measured joints (rad)")),
                        float(p("hand_max_rate", 3.0, "hand command speed limit (0..1 per s)")))
        boxes = self._safety_boxes()
        if self.mode not in ("async", "sync"):
            raise ValueError(f"parameter mode must be async or sync, got {self.mode!r}")
        if aggregate != AUTO and aggregate not in MODES:
            raise ValueError(f"parameter aggregate must be {AUTO} or one of {MODES}, got "
                             f"{aggregate!r}")
        try:
            self.delay = LockstepDelay(latency, tuple(int(d) for d in samples or ()))
        except ValueError as e:
            raise ValueError(f"parameter lockstep_latency_steps/_samples: {e}") from e
        if not self.lockstep and (latency != 1 or samples):
            raise ValueError("lockstep_latency_steps and lockstep_latency_samples model a "
                             "delay on the lockstep clock only (set lockstep:=true)")
        for name, v in (("rate_hz", self.rate_hz), ("command_rate_hz", command_hz)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"parameter {name} must be positive, got {v}")
        self.runner = runner
        if self.mode == "sync" and self.runner is None:
            self.runner = load_runner(checkpoint, device, threads)
        self.spec: ob.ObservationSpec | None = None
        horizon, prefix_steps = 16, 0  # async: until the server says its checkpoint's
        if self.runner is not None:
            self.spec, horizon = ob.ObservationSpec.of(self.runner), int(self.runner.horizon)
            prefix_steps = int(getattr(self.runner, "prefix_steps", 0))
        self.core = PolicyController(execution_mode(aggregate, prefix_steps), horizon,
                                     self.rate_hz, limits, server_timeout,
                                     exp_k, min(open_loop, horizon), extra, boxes, blend)
        self.readings = ob.RigReadings()
        self._images: dict[str, tuple[float, Any]] = {}  # raw image messages, decoded on use
        self._raw: dict[str, tuple[float, Any, Any, str]] = {}  # newest state messages
        self._converted: dict[str, Any] = {}  # key -> the message last converted
        self.episode: int | None = None
        self.state = "starting"
        self._warned = ""
        self._cmd_prev: np.ndarray | None = None
        self._sent: np.ndarray | None = None  # the last (interpolated) command sent
        self._cmd: np.ndarray | None = None
        self._t_cmd = 0.0
        self._tick_times: deque[float] = deque(maxlen=int(max(10.0, 30.0 * self.rate_hz)))
        # lockstep bookkeeping: the tick to answer, the next control step's sim time (ns), the
        # chunks received but not yet due, and the last answer (re-sent on a repeated tick)
        # the task status is an input of every tick: an episode change is known before its
        # first tick is answered, whichever of the sim's topics arrives first
        self.gate = lockstep.TickGate([*STATE_TOPICS, topics.SIM_TASK_STATUS], self._on_tick,
                                      self._on_repeat)
        self._tick_ns: int | None = None
        self._tick_wall = 0.0
        self._answered_ns = -1
        self._next_control_ns: int | None = None
        self._deferred: list[tuple[int, np.ndarray]] = []
        self._arrived: set[int] = set()
        self._answer: list[Any] = []
        self._episode_seed = 0
        self._in_flight: tuple[int, int] | None = None  # lockstep: (observed step, due step)

        qos = graph.topic_qos
        self.pub_obs = self.create_publisher(get_message("hato_msgs/msg/PolicyObservation"),
                                             topics.POLICY_OBSERVATION,
                                             qos(topics.POLICY_OBSERVATION))
        self.pub_action = self.create_publisher(Float64MultiArray, topics.POLICY_ACTION,
                                                qos(topics.POLICY_ACTION))
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.POLICY_STATUS,
                                                qos(topics.POLICY_STATUS))
        self.pub_arm, self.pub_hand = {}, {}
        for s in rig.SIDES:
            t = topics.arm_joint_command(s)
            self.pub_arm[s] = self.create_publisher(JointState, t, qos(t))
            t = topics.hand_joint_command(s)
            self.pub_hand[s] = self.create_publisher(JointState, t, qos(t))
        for c in rig.CAMERAS:
            for kind, topic in (("rgb", topics.camera_color(c)), ("depth",
                                                                  topics.camera_depth(c))):
                self.create_subscription(Image, topic, self._on_image(f"{kind}_{c}"),
                                         qos(topic))
        self.create_subscription(ActionChunk, topics.POLICY_ACTION_CHUNK, self.on_chunk,
                                 qos(topics.POLICY_ACTION_CHUNK))
        self.create_subscription(DiagnosticStatus, topics.POLICY_SERVER_STATUS,
                                 self.on_server_status, qos(topics.POLICY_SERVER_STATUS))
        self.create_subscription(TaskStatus, topics.SIM_TASK_STATUS, self.on_task_status,
                                 qos(topics.SIM_TASK_STATUS))
        # The state topics last: a wake-up runs callbacks in subscription order, and a lockstep
        # tick is answered from the state callbacks, so a frame or an episode change taken in
        # the same wake-up is in before the tick (else the answer depends on the timing).
        for s in rig.SIDES:
            self._sub(JointState, topics.arm_joint_states(s), f"{s}_arm_joints",
                      lambda m, s=s: ob.arm_joints_piece(m, s))
            self._sub(JointState, topics.hand_joint_states(s), f"{s}_hand_joints",
                      lambda m, s=s: ob.hand_joints_piece(m, s))
            self._sub(PoseStamped, topics.arm_eef_pose(s), f"{s}_eef_pose", ob.eef_pose_piece)
            self._sub(TouchArray, topics.hand_touch(s), f"{s}_touch", ob.touch_piece)
        if not self.lockstep:
            self.create_timer(1.0 / self.rate_hz, self.control)
            self.create_timer(1.0 / command_hz, self.send_command)
        self.create_timer(1.0, self.publish_status)
        self._box_reported = (0, 0)
        self.create_timer(5.0, self.report_box)
        self.get_logger().info(
            f"{self.mode} policy, {aggregate} aggregation, {self.rate_hz:g} Hz control, "
            f"{command_hz:g} Hz commands, safety box " + (", ".join(
                f"{s} {b.lower.tolist()}..{b.upper.tolist()} m ({b.mode})"
                for s, b in boxes.items() if b is not None) or "off"))

    # --- plumbing -------------------------------------------------------------------------
    def _on_image(self, key: str) -> Any:
        def cb(msg: Any) -> None:
            self._images[key] = (self._stamp_time(msg), msg)

        return cb

    def _param(self, name: str, default: Any, text: str) -> Any:
        return self.declare_parameter(name, default, ParameterDescriptor(description=text)).value

    def _safety_boxes(self) -> dict[str, SafetyBox | None]:
        mode = str(self._param("safety_box_mode", "clip", "an arm command whose tool position "
                               f"is outside its arm's box is: {' | '.join(BOX_MODES)}"))
        boxes = {}
        for s in rig.SIDES:
            values = self.declare_parameter(f"{s}_safety_box", Parameter.Type.DOUBLE_ARRAY,
                                            ParameterDescriptor(description=(
                                                f"optional tool position bounds in the {s} "
                                                "arm's base frame: [x_min, y_min, z_min, x_max, "
                                                "y_max, z_max] (m); unset = no box"))).value
            boxes[s] = SafetyBox.from_parameter(list(values or []), mode)
        return boxes

    def report_box(self) -> None:
        """Log the safety box's counts when they changed (at most every 5 s)."""
        g = self.core.guard
        now = (g.box_clipped, g.box_refused)
        if now != self._box_reported:
            self.get_logger().warning(f"safety box: {g.box_clipped} arm commands clipped, "
                                      f"{g.box_refused} refused; last: {g.last_box_event}")
            self._box_reported = now

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _say(self, text: str, warn: bool = True) -> None:
        if text != self._warned:  # one call site per severity: rclpy's loggers demand it
            if warn:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)
            self._warned = text

    def _stamp_time(self, msg: Any) -> float:
        """When a reading counts as taken: its stamp in lockstep (simulated ticks), else now."""
        return lockstep.stamp_ns(msg) * 1e-9 if self.lockstep else self._now()

    def _sub(self, typ: Any, topic: str, key: str, convert_fn: Any) -> None:
        """Keep the newest message; it is converted only when a step uses it (the rig sends
        eight state topics at 100 Hz, the control loop reads them at 10 Hz)."""
        def cb(msg: Any) -> None:
            self._raw[key] = (self._stamp_time(msg), msg, convert_fn, topic)
            if self.lockstep:
                self.gate.feed(topic, lockstep.stamp_ns(msg))

        self.create_subscription(typ, topic, cb, graph.topic_qos(topic))

    # --- inputs ---------------------------------------------------------------------------
    def on_server_status(self, msg: Any) -> None:
        if self.mode != "async":
            return
        v = status_values(msg)
        try:
            h, w = (int(x) for x in v["image_size"].split("x"))
            spec = ob.ObservationSpec(tuple(filter(None, v["obs_fields"].split(","))), (h, w))
            horizon = int(v["horizon"])
            mode = execution_mode(self.aggregate, int(v.get("prefix_steps", 0)))
        except (KeyError, ValueError) as e:
            self._say(f"server status unreadable: {e}")
            return
        if spec != self.spec or mode != self.core.aggregate:
            self.spec = spec
            self.core.set_horizon(horizon, mode)
            self.get_logger().info(f"server {v.get('checkpoint', '?')} on "
                                   f"{v.get('device', '?')}: fields {list(spec.fields)}, images "
                                   f"{spec.image_size}, horizon {horizon}, {mode} aggregation")

    def on_chunk(self, msg: Any) -> None:
        if self.mode != "async":
            return
        data = np.asarray(msg.data, dtype=np.float64)
        n, d = int(msg.horizon), int(msg.action_dim)
        if data.size != n * d or d != rig.ACTION_DIM:
            self.core.counters.chunks += 1
            self.core.counters.refused += 1
            self.core.counters.last_refusal = (f"chunk with {data.size} values for {n} x {d}")
            self._say(self.core.counters.last_refusal)
            return
        if self.lockstep:  # used only when due (see _try_answer), so timing cannot matter
            self._deferred.append((int(msg.start_step), data.reshape(n, d)))
            self._arrived.add(int(msg.start_step))
            self._try_answer()
            return
        if not self.core.on_chunk(int(msg.start_step), data.reshape(n, d), self._now()):
            if self.core.counters.last_refusal:
                self._say(self.core.counters.last_refusal)

    def on_task_status(self, msg: Any) -> None:
        ep = int(msg.episode)
        if self.episode is not None and ep != self.episode:
            self.core.new_episode()
            self._cmd_prev = self._cmd = self._sent = None
            # readings from before the reset must not become the hold position (in lockstep,
            # the reset's first tick may have come in first: it is stamped with the reset)
            start = lockstep.stamp_ns(msg) * 1e-9 if self.lockstep else None
            self.readings.clear(before=start)
            self._images = _since(self._images, start)
            self._raw = _since(self._raw, start)
            self._deferred.clear()
            self._in_flight = None
            self._next_control_ns = None  # the episode's first tick is a control step
            self.get_logger().info(f"new episode {ep} ({msg.task}, seed {msg.seed}): holding "
                                   "until a chunk of it arrives")
        self.episode = ep
        self._episode_seed = int(msg.seed)
        if self.lockstep:
            self.gate.feed(topics.SIM_TASK_STATUS, lockstep.stamp_ns(msg))

    def _refresh(self) -> None:
        """Convert the state messages that arrived since the last step."""
        for key, (t, msg, fn, topic) in list(self._raw.items()):
            if self._converted.get(key) is msg:
                continue
            self._converted[key] = msg
            try:
                self.readings.set(key, fn(msg), t)
            except (KeyError, ValueError) as e:
                self._say(f"{topic} rejected: {e}")

    def _measured(self, now: float) -> np.ndarray | None:
        for s in rig.SIDES:
            for k in (f"{s}_arm_joints", f"{s}_hand_joints"):
                if self.readings.age(k, now) > self.state_timeout:
                    return None
        return self.readings.measured_action()

    def _observation(self, now: float) -> dict[str, np.ndarray] | None:
        assert self.spec is not None
        for f in self.spec.fields:
            if f in self._images and f not in ob.STATE_FIELDS:
                t, msg = self._images[f]
                try:
                    self.readings.set(f, convert.image_to_numpy(msg), t)
                except ValueError as e:
                    self._say(f"{f} image rejected: {e}")
        try:
            return self.readings.assemble(self.spec, now, self.max_obs_age)
        except ob.MissingObservation as e:
            self._say(str(e))
            return None

    # --- the control step -----------------------------------------------------------------
    def control(self, now: float | None = None) -> None:
        self._tick_times.append(time.monotonic())
        now = self._now() if now is None else now
        self._refresh()
        if self.mode == "sync" and self.spec is not None:
            obs = self._observation(now)
            if obs is not None:
                self._predict_here(obs, now)
        tick = self.core.tick(now, self._measured(now))
        if tick.state != self.state:
            self.state = tick.state
            self._say(f"{tick.state} (step {tick.step})",
                      warn=tick.state not in (EXECUTING, REPEATING))
            self.publish_status()
        if tick.command is not None:
            self._cmd_prev = self._cmd if self._cmd is not None else tick.command
            self._cmd, self._t_cmd = tick.command, now
            out = Float64MultiArray()
            out.data = np.asarray(tick.command, dtype=np.float64)
            self.pub_action.publish(out)
            self.send_command(now)
        else:  # no fresh measurement of the rig: stop streaming targets (the drivers hold)
            self._cmd_prev = self._cmd = self._sent = None
        if self.mode == "async" and self.spec is not None:
            # After the command: assembling and encoding the images must not delay it. Only one
            # observation in flight (the server would drop it for a newer one anyway); in
            # lockstep the next one goes once the last one's chunk has been used.
            due = self._in_flight is None if self.lockstep else self.core.observation_due(now)
            if due:
                self._send_observation(now)
        elif self.spec is None and self.mode == "async":
            self._say("no inference server status yet: waiting for the server")

    def _send_observation(self, now: float) -> None:
        obs = self._observation(now)
        if obs is None:
            return
        msg = ob.encode(self.core.step, obs, self.spec, self.core.prefix(self.core.step),
                        self.get_clock().now().to_msg())
        self.pub_obs.publish(msg)
        self.core.observation_sent(self.core.step, now)
        if self.lockstep:
            step = self.core.step
            d = self.delay.for_observation(self._episode_seed, step - self.core.episode_start)
            self._in_flight = (step, step + d)

    def _predict_here(self, obs: dict[str, np.ndarray], now: float) -> None:
        step = self.core.step + 1  # the step about to be executed
        self.core.observation_sent(step, now)
        prefix = self.core.prefix(step)
        try:
            chunk = self.runner.predict(ob.fit_observation(obs, self.spec), prefix=prefix)
        except ValueError as e:
            self._say(f"prediction failed: {e}")
            return
        self.core.on_chunk(step, np.asarray(chunk), self._now())

    def send_command(self, now: float | None = None) -> None:
        """The current step's target, interpolated from the previous step's over one period.
        In lockstep every tick is answered on every command topic (empty: nothing to send)."""
        now = self._now() if now is None else now
        stamp = (convert.ns_to_stamp(int(round(now * 1e9))) if self.lockstep
                 else self.get_clock().now().to_msg())
        if self._cmd is None or self._cmd_prev is None:
            if self.lockstep:
                self._answer = [convert.joint_state([], [], stamp=stamp)] * 4
                for pub, m in zip([*self.pub_arm.values(), *self.pub_hand.values()],
                                  self._answer, strict=True):
                    pub.publish(m)
            return
        since = now - self._t_cmd
        if self.lockstep:  # whole nanoseconds: the same fraction whatever the absolute time
            since = round(since * 1e9) * 1e-9
        alpha = min(max(since * self.rate_hz, 0.0), 1.0)
        q = self.core.guard.between(self._cmd_prev + alpha * (self._cmd - self._cmd_prev),
                                    self._sent)
        self._sent = q
        answer = []
        for s in rig.SIDES:
            arm = convert.joint_state(rig.arm_joint_names(s), q[SLICES[f"{s}_arm"]], stamp=stamp)
            deg = rig.hand_norm_to_deg(q[SLICES[f"{s}_hand"]])
            hand = convert.joint_state(rig.hand_joint_names(s), np.deg2rad(deg), stamp=stamp)
            self.pub_arm[s].publish(arm)
            self.pub_hand[s].publish(hand)
            answer += [arm, hand]
        self._answer = answer

    # --- lockstep -------------------------------------------------------------------------
    def _on_tick(self, t_ns: int) -> None:
        self._tick_ns, self._tick_wall = t_ns, time.monotonic()
        self._try_answer()

    def _on_repeat(self, t_ns: int) -> None:
        for pub, m in zip([self.pub_arm["left"], self.pub_hand["left"], self.pub_arm["right"],
                           self.pub_hand["right"]], self._answer, strict=False):
            pub.publish(m)
        self._try_answer()  # a tick still waiting for its chunk past the timeout goes on

    def _try_answer(self) -> None:
        """Answer the pending tick: on a control step once the chunk due at it has arrived (or
        the server has been silent for server_timeout wall seconds), else right away."""
        t = self._tick_ns
        if t is None or t == self._answered_ns:
            return
        period = int(round(1e9 / self.rate_hz))
        if self._next_control_ns is None or t >= self._next_control_ns:
            now = t * 1e-9
            if not self._take_due_chunk(now):
                return  # on_chunk calls again
            self._next_control_ns = t + period
            self._answered_ns = t
            self.control(now)
            if self._cmd is None:
                self.send_command(now)  # the empty answer
        else:
            self._answered_ns = t
            self.send_command(t * 1e-9)

    def _take_due_chunk(self, now: float) -> bool:
        """Lockstep: hand the core the chunk due at the step about to run. False while it is
        still being computed (the tick waits, up to server_timeout wall seconds)."""
        step = self.core.step + 1
        if self._in_flight is not None and self._in_flight[1] <= step:
            observed = self._in_flight[0]
            waited = time.monotonic() - self._tick_wall
            if observed not in self._arrived and waited < self.core.server_timeout:
                return False
            self._in_flight = None  # answered, or given up on: the next observation may go
            for start, chunk in [c for c in self._deferred if c[0] <= observed]:
                self.core.on_chunk(start, chunk, now)
            self._deferred = [c for c in self._deferred if c[0] > observed]
            self._arrived = {s for s in self._arrived if s > observed - 2 * self.core.horizon}
        return True

    def period_stats(self) -> dict[str, float]:
        """The control loop's wall-clock period over the last ~30 s: p99 deviation from nominal."""
        t = np.asarray(self._tick_times)
        if t.size < 3:
            return {"period_jitter_p99_ms": float("nan"), "period_mean_ms": float("nan")}
        dev = np.abs(np.diff(t) - 1.0 / self.rate_hz)
        return {"period_jitter_p99_ms": float(np.percentile(dev, 99) * 1e3),
                "period_mean_ms": float(np.diff(t).mean() * 1e3)}

    def publish_status(self) -> None:
        c = self.core.counters
        values = {"mode": self.mode, "aggregate": self.core.aggregate, "state": self.state,
                  "step": self.core.step, "chunks": c.chunks, "refused": c.refused,
                  "ignored": c.ignored, "hold_steps": c.holds,
                  "limited": self.core.guard.limited, "box_clipped": self.core.guard.box_clipped,
                  "box_refused": self.core.guard.box_refused,
                  "last_box_event": self.core.guard.last_box_event,
                  "latency_s": self.core.latency_s,
                  "round_trips_total": self.core.round_trips_total,
                  "round_trips_recent": ",".join(f"{r:.4f}" for r in
                                                 self.core.round_trips_recent),
                  "last_refusal": c.last_refusal, **self.period_stats()}
        level = 0 if self.state in (EXECUTING, REPEATING) else 1
        self.pub_status.publish(status_msg("policy_node", level, self.state, values))


def main(args: list[str] | None = None) -> int:
    return graph.run_node(PolicyNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
