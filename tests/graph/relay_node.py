"""A small node for the multi-process tests: prints its parameters, relays /ping to /pong."""

from __future__ import annotations

import json
import sys

from hato import graph
from hato.graph import ParameterDescriptor
from hato.graph.msgs import get_message

String = get_message("std_msgs/msg/String")


class Relay(graph.Node):
    def __init__(self, **kwargs):
        super().__init__("relay", **kwargs)
        rate = self.declare_parameter("rate", 10.0, ParameterDescriptor(description="Hz")).value
        label = self.declare_parameter("label", "none").value
        gains = self.declare_parameter("gains", [1.0, 2.0]).value
        die_after = self.declare_parameter("die_after", 0.0).value
        print(json.dumps({"rate": rate, "label": label, "gains": gains}), flush=True)
        self.pub = self.create_publisher(String, "/pong", 10)
        self.create_subscription(String, "/ping", self.on_ping, 10)
        if die_after > 0:
            self.create_timer(die_after, lambda: sys.exit(3))

    def on_ping(self, msg) -> None:
        out = String()
        out.data = msg.data.upper()
        self.pub.publish(out)


NODE_CLASS = Relay


def main(args=None):
    graph.run_node(Relay, args)


if __name__ == "__main__":
    main()
