"""Publishing a recorded bag back into the graph at its own rate (or scaled), with /clock.

Any node run with ``use_sim_time:=true`` then sees the recorded time, so a policy, the dataset
tools or a viewer can be fed recorded data exactly as it arrived.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from hato import topics
from hato.data import bags


def paced(messages: Iterable[tuple[Any, int, bytes]], rate: float,
          clock: Callable[[], float] = time.monotonic,
          sleep: Callable[[float], None] = time.sleep) -> Iterator[tuple[Any, int, bytes]]:
    """Yield bag messages when their (scaled) time has come: ``rate`` 2.0 plays twice as fast."""
    if not rate > 0:
        raise ValueError(f"replay rate must be positive, got {rate}")
    t0_bag: int | None = None
    t0_wall = 0.0
    for conn, stamp, raw in messages:
        if t0_bag is None:
            t0_bag, t0_wall = stamp, clock()
        due = t0_wall + (stamp - t0_bag) * 1e-9 / rate
        delay = due - clock()
        if delay > 0:
            sleep(delay)
        yield conn, stamp, raw


def replay(path: Path | str, rate: float = 1.0, loop: bool = False,
           topic_filter: list[str] | None = None, clock_topic: bool = True,
           start_delay_s: float = 1.0) -> int:
    """Publish the bag at ``path`` into the graph; returns the number of messages sent."""
    from hato import graph
    from hato.graph.convert import ns_to_stamp
    from hato.graph.msgs import get_message

    reader = bags.open_reader(path)
    graph.init(args=[])
    node = graph.Node("bag_replay")
    sent = 0
    try:
        conns = [c for c in reader.connections
                 if not topic_filter or c.topic in topic_filter]
        if not conns:
            raise ValueError(f"{path}: none of the requested topics are in the bag")
        pubs = {}
        for c in conns:
            qos = (graph.topic_qos(c.topic) if c.topic in topics.BY_NAME
                   else graph.QoSProfile(depth=10))
            pubs[c.id] = node.create_publisher(get_message(c.msgtype), c.topic, qos)
        clock_pub = (node.create_publisher(get_message("rosgraph_msgs/msg/Clock"),
                                           topics.CLOCK, graph.topic_qos(topics.CLOCK))
                     if clock_topic else None)
        clock_msg = get_message("rosgraph_msgs/msg/Clock")() if clock_pub else None
        time.sleep(start_delay_s)  # let subscribers discover the publishers
        while graph.ok():
            last_clock = 0
            for conn, stamp, raw in paced(reader.messages(connections=conns), rate):
                if not graph.ok():
                    break
                if clock_pub is not None and stamp - last_clock >= 10_000_000:
                    clock_msg.clock = ns_to_stamp(stamp)
                    clock_pub.publish(clock_msg)
                    last_clock = stamp
                pubs[conn.id].publish(raw)
                sent += 1
            if not loop:
                break
    finally:
        reader.close()
        node.destroy_node()
        if graph.ok():
            graph.shutdown()
    return sent
