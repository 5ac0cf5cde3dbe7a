"""hand_controller node: Quest grip and thumbstick -> Ability Hand joint targets for one hand.

Wiring only; the mapping is :class:`hato_teleop.hand_mapping.HandMapper`. A timer at ``rate_hz``
maps the newest controller input (the relative thumb mapping integrates once per tick), limits
the change per tick (``max_step``, the authors' +-0.1 guard) and publishes. Without a fresh input
the last command is held and nothing integrates. With ``lockstep:=true`` (the sim bridge's
lockstep clock) it answers every sim tick with a command stamped with it, once it holds the
tick's controller input; the mapping still integrates at ``rate_hz`` of simulated time.
"""

from __future__ import annotations

import math

import numpy as np

from hato import graph, lockstep, rig, topics
from hato.graph import Node, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato_teleop.hand_mapping import MAPPINGS, HandMapper, step_limited
from hato_teleop.messages import read_input

JointState = get_message("sensor_msgs/msg/JointState")
ControllerInput = get_message("hato_msgs/msg/ControllerInput")


class HandController(Node):
    def __init__(self, **kwargs):
        super().__init__("hand_controller", **kwargs)
        d = ParameterDescriptor
        side = self.declare_parameter("side", "left", d(description="left | right")).value
        rig.check_side(side)
        mapping = self.declare_parameter("mapping", "relative", d(
            description="thumb mapping: absolute (stick = position) | relative (stick "
                        "integrates)")).value
        if mapping not in MAPPINGS:
            raise ValueError(f"parameter mapping must be one of {MAPPINGS}, got {mapping!r}")
        grip_range = float(self.declare_parameter("grip_range", 110.0, d(
            description="finger flexion at full grip (deg); 75 for pouring and serving")).value)
        rate = float(self.declare_parameter("rate_hz", 30.0, d(description="command rate")).value)
        gain = float(self.declare_parameter("relative_gain", 0.1, d(
            description="relative mode: thumb change per tick at full stick (0..1)")).value)
        self.max_step = float(self.declare_parameter("max_step", 0.1, d(
            description="largest change of a normalised command per tick")).value)
        self.input_timeout = float(self.declare_parameter("input_timeout", 0.25, d(
            description="no controller input for this long (s) -> hold")).value)
        self.lockstep = bool(self.declare_parameter("lockstep", False, d(
            description="answer each tick of the sim bridge's lockstep clock (one command "
                        "stamped with the tick) instead of publishing on a timer")).value)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"parameter rate_hz must be positive, got {rate}")
        if not (math.isfinite(self.max_step) and self.max_step > 0):
            raise ValueError(f"parameter max_step must be positive, got {self.max_step}")
        self.side = side
        self.mapper = HandMapper(mapping, grip_range, gain=gain)
        self.names = rig.hand_joint_names(side)
        self.cmd = np.array(rig.HAND_RESET_NORM, dtype=float)
        self.last_input: tuple[float, np.ndarray] | None = None
        self.t_input = -math.inf
        self.rejected = 0
        name = topics.hand_joint_command(side)
        self.pub = self.create_publisher(JointState, name, graph.topic_qos(name))
        name = topics.quest_input(side)
        self.create_subscription(ControllerInput, name, self.on_input, graph.topic_qos(name))
        self.period = 1.0 / rate
        self.gate = lockstep.TickGate([name], self._lockstep_tick, self._lockstep_repeat)
        self._next_ns = -1
        self._answer = None
        if not self.lockstep:
            self.create_timer(self.period, self.tick)
        self.get_logger().info(f"{side} hand, {mapping} thumb, grip range {grip_range} deg")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_input(self, msg) -> None:
        try:
            _trig, grip, stick = read_input(msg)
        except ValueError as e:
            self.rejected += 1
            self.get_logger().warn(f"controller input rejected: {e}")
            return
        self.last_input = (grip, stick)
        self.t_input = self._now()
        if self.lockstep:
            self.t_input = lockstep.stamp_ns(msg) * 1e-9
            self.gate.feed(topics.quest_input(self.side), lockstep.stamp_ns(msg))

    def _integrate(self, now: float) -> None:
        if self.last_input is not None and now - self.t_input <= self.input_timeout:
            grip, stick = self.last_input
            target = self.mapper.command(grip, stick)
            self.cmd = step_limited(self.cmd, target, self.max_step)

    def _command(self, stamp):
        return convert.joint_state(self.names, np.deg2rad(self.mapper.to_degrees(self.cmd)),
                                   stamp=stamp)

    def tick(self) -> None:
        self._integrate(self._now())
        self.pub.publish(self._command(self.get_clock().now().to_msg()))

    def _lockstep_tick(self, t_ns: int) -> None:
        period_ns = int(round(self.period * 1e9))
        if t_ns >= self._next_ns:  # the mapping integrates at rate_hz of simulated time
            on_time = 0 <= t_ns - self._next_ns < period_ns
            self._next_ns = (self._next_ns if on_time else t_ns) + period_ns
            self._integrate(t_ns * 1e-9)
        self._answer = self._command(convert.ns_to_stamp(t_ns))
        self.pub.publish(self._answer)

    def _lockstep_repeat(self, t_ns: int) -> None:
        if self._answer is not None:
            self.pub.publish(self._answer)


def main(args=None):
    graph.run_node(HandController, args)


if __name__ == "__main__":
    main()
