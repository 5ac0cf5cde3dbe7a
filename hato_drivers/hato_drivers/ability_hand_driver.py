"""ability_hand_driver: one Psyonic Ability Hand over its serial port.

Run: ``python -m hato_drivers.ability_hand_driver --ros-args -p side:=left
-p port:=/dev/hato_left_hand -r __node:=left_ability_hand_driver``. Each timer tick sends the
newest target and reads the reply; a good reply is published as the hand's joint state (radians
of the hardware degrees, rotator positive; effort = motor current in A for reply variants 1 and 3)
and its 30 touch values. A bad reply is counted and dropped: nothing is published for it. When no
command arrives for ``command_timeout`` the hand holds the position it was last measured at (not
the last target) until the next command; that, and a hand that stops answering, is logged and
published on ``/diagnostics``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from hato import graph, rig, topics
from hato.graph import Node, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato_drivers import diagnostics
from hato_drivers.ability_hand import protocol
from hato_drivers.ability_hand.client import (
    HandClient,
    HandLinkError,
    command_deg_from_rad,
    open_serial,
    reorder_by_name,
    resolve_port,
)
from hato_drivers.interfaces import ability_hand_topics

REOPEN_S = 1.0  # how often a failed serial port is reopened


def _param(node: Node, name: str, default: Any, text: str) -> Any:
    return node.declare_parameter(name, default, ParameterDescriptor(description=text)).value


class AbilityHandDriver(Node):
    def __init__(self, *, serial_port: Any = None, **kwargs: Any) -> None:
        """``serial_port`` replaces opening ``port`` (tests); normally the port is opened here."""
        super().__init__(kwargs.pop("node_name", "ability_hand_driver"), **kwargs)
        side = _param(self, "side", "left", "which hand: left or right")
        rig.check_side(side)
        self.side = side
        port = _param(self, "port", "",
                      "serial device path, USB VID:PID[:serial] or part of the adapter's name; "
                      "default /dev/hato_<side>_hand (the udev link of docs/hardware.md)"
                      ) or f"/dev/hato_{side}_hand"
        baud = int(_param(self, "baud", protocol.BAUD_RATE, "serial baud rate (8N1)"))
        address = int(_param(self, "address", protocol.DEFAULT_ADDRESS, "hand address byte"))
        variant = int(_param(self, "reply_variant", 1,
                             "1: position+current+touch, 2: position+velocity+touch, "
                             "3: position+current+velocity (no touch)"))
        stuffing = bool(_param(self, "byte_stuffing", False,
                               "frames are PPP byte-stuffed (must match the hand's setting)"))
        rate = float(_param(self, "rate", 100.0, "command/reply exchanges per second"))
        timeout = float(_param(self, "reply_timeout", 0.008,
                               "wait this long for a reply (s); below 1/rate"))
        silent = float(_param(self, "unresponsive_after", 0.5,
                              "report the hand as not answering after this long (s)"))
        command_timeout = float(_param(self, "command_timeout", 0.5,
                                       "after this long without a command (s) hold the "
                                       "measured position instead of the last target"))
        start_at_reset = bool(_param(self, "start_at_reset", True,
                                     "command the reset pose until the first target arrives "
                                     "(false: send nothing, and read nothing, until then)"))
        if not math.isfinite(rate) or rate <= 0:
            raise ValueError(f"rate must be a positive rate in Hz, got {rate}")
        if not math.isfinite(timeout) or not 0 < timeout < 1.0 / rate:
            raise ValueError(f"reply_timeout must be in (0, 1/rate = {1.0 / rate:.4f}) s, "
                             f"got {timeout}")
        if variant not in protocol.REPLY_LENGTH:
            raise ValueError(f"reply_variant must be 1, 2 or 3, got {variant}")
        if not math.isfinite(command_timeout) or command_timeout <= 0:
            raise ValueError(f"command_timeout must be a positive time in s, got "
                             f"{command_timeout}")
        if not 0 <= address <= 0xFF:
            raise ValueError(f"address must be one byte (0..255), got {address}")
        if baud != protocol.BAUD_RATE:
            self.get_logger().warning(f"baud {baud} differs from the hand's {protocol.BAUD_RATE}")

        self._path: str | None = None  # set when this node opened the port (and may reopen it)
        self._baud = baud
        self._link_down_since: float | None = None
        self._last_reopen = 0.0
        if serial_port is None:
            self._path = resolve_port(port)
            serial_port = open_serial(self._path, baud)
            self.get_logger().info(f"{side} hand on {self._path}")
        initial = (rig.hand_norm_to_deg(rig.HAND_RESET_NORM) if start_at_reset else None)
        self.client = HandClient(
            serial_port, address=address, reply_variant=variant, byte_stuffing=stuffing,
            reply_timeout_s=timeout, unresponsive_after_s=silent, initial_target_deg=initial,
            command_timeout_s=command_timeout)

        self.names = rig.hand_joint_names(side)
        io = ability_hand_topics(side)
        JointState = get_message(topics.spec(io.publishes[0]).type)  # noqa: N806
        self._touch_type = get_message(topics.spec(io.publishes[1]).type)
        self.pub_state = self.create_publisher(
            JointState, io.publishes[0], graph.topic_qos(io.publishes[0]))
        self.pub_touch = self.create_publisher(
            self._touch_type, io.publishes[1], graph.topic_qos(io.publishes[1]))
        self.sub_cmd = self.create_subscription(
            JointState, io.subscribes[0], self.on_command, graph.topic_qos(io.subscribes[0]))
        self.pub_diag = self.create_publisher(
            get_message(topics.spec(topics.DIAGNOSTICS).type), topics.DIAGNOSTICS,
            graph.topic_qos(topics.DIAGNOSTICS))
        if variant == 3:
            self.get_logger().warning("reply variant 3 carries no touch: touch is not published")
        self._reported_drops = 0
        self.timer = self.create_timer(1.0 / rate, self.tick)
        self.stats_timer = self.create_timer(5.0, self.report_link)

    def on_command(self, msg: Any) -> None:
        try:
            rad = reorder_by_name(self.side, list(msg.name), msg.position)
            self.client.set_target_deg(command_deg_from_rad(rad))
        except ValueError as e:
            self.get_logger().warning(f"hand command rejected: {e}", throttle_duration_sec=1.0)

    def tick(self) -> None:
        if self._link_down_since is not None and not self._reopen():
            return
        try:
            res = self.client.step()
        except HandLinkError as e:  # the adapter was unplugged, or similar
            if self._link_down_since is None:
                self._link_down_since = time.monotonic()
                self.get_logger().error(
                    f"{self.side} hand: {e}; "
                    + (f"reopening {self._path} every {REOPEN_S:g} s" if self._path
                       else "not reopening a port this node did not open"))
            return
        if res.event == "unresponsive":
            self.get_logger().error(
                f"{self.side} hand is not answering (no good reply for "
                f"{self.client.unresponsive_after_s} s; last error: {res.error})")
        elif res.event == "recovered":
            self.get_logger().info(f"{self.side} hand is answering again")
        if res.command_event == "stale":
            self.get_logger().warning(
                f"{self.side} hand: no command for {self.client.command_timeout_s:g} s, holding "
                "the measured position")
        elif res.command_event == "resumed":
            self.get_logger().info(f"{self.side} hand: commands resumed")
        if res.event or res.command_event:
            self.publish_diagnostics()
        r = res.reading
        if r is None:
            return
        stamp = self.get_clock().now().to_msg()
        self.pub_state.publish(convert.joint_state(
            self.names, r.positions_rad, r.velocities_rad_s, r.currents_a, stamp=stamp))
        if r.touch is not None:
            msg = self._touch_type()
            msg.header.stamp = stamp
            msg.finger_names = list(rig.FINGERS)
            msg.sensors_per_finger = rig.TOUCH_PER_FINGER
            msg.values = [int(v) for v in r.touch]
            self.pub_touch.publish(msg)

    def publish_diagnostics(self) -> None:
        c, s = self.client, self.client.stats
        if not c.responsive:
            level, text = diagnostics.ERROR, "not answering"
        elif c.holding:
            level, text = diagnostics.WARN, "command stream stale: holding the measured position"
        else:
            level, text = diagnostics.OK, "ok"
        self.pub_diag.publish(diagnostics.status_array(
            f"{self.get_name()}: {self.side} Ability Hand", level, text,
            {"responsive": c.responsive, "holding": c.holding, "stale_holds": s.stale_holds,
             "sent": s.sent, "good": s.good, **{f"dropped_{k}": v for k, v in s.dropped.items()}},
            hardware_id=f"ability_hand_{self.side}", stamp=self.get_clock().now().to_msg()))

    def _reopen(self) -> bool:
        """Try to open the port again (at most every REOPEN_S); True when the link is back."""
        now = time.monotonic()
        if self._path is None or now - self._last_reopen < REOPEN_S:
            return False
        self._last_reopen = now
        try:
            port = open_serial(self._path, self._baud)
        except RuntimeError:
            return False
        self.client.replace_port(port)
        self.get_logger().info(f"{self.side} hand: serial port {self._path} reopened")
        self._link_down_since = None
        return True

    def report_link(self) -> None:
        s = self.client.stats
        if s.dropped_total > self._reported_drops:
            self.get_logger().warning(
                f"{self.side} hand link: {s.good} good replies of {s.sent} sent; dropped "
                f"{dict(s.dropped)}")
            self._reported_drops = s.dropped_total

    def close(self) -> None:
        try:
            self.client.close()
        except Exception:  # noqa: BLE001 - closing a port that is already gone
            pass

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return graph.run_node(AbilityHandDriver, args)


if __name__ == "__main__":
    raise SystemExit(main())
