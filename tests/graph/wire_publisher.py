"""Publishes one known JointState and one known Image per 50 ms (for the wire test)."""

from __future__ import annotations

import numpy as np

from hato import graph
from hato.graph import convert
from hato.graph.msgs import get_message

IMAGE = (np.arange(48 * 64 * 3) % 251).astype(np.uint8).reshape(48, 64, 3)


class WirePublisher(graph.Node):
    def __init__(self, **kw):
        super().__init__("wire_publisher", **kw)
        self.js = self.create_publisher(get_message("sensor_msgs/msg/JointState"), "/wire/joints", 10)
        self.img = self.create_publisher(get_message("sensor_msgs/msg/Image"), "/wire/image", 10)
        self.create_timer(0.05, self.tick)

    def tick(self):
        stamp = convert.ns_to_stamp(1_700_000_000_123_456_789)
        self.js.publish(convert.joint_state(["shoulder", "elbow"], [0.25, -1.5], [0.1, 0.2],
                                            stamp=stamp, frame_id="base"))
        self.img.publish(convert.numpy_to_image(IMAGE, "rgb8", stamp=stamp, frame_id="cam"))


def main(args=None):
    graph.run_node(WirePublisher, args)


if __name__ == "__main__":
    main()
