"""What ``hato node list`` and ``hato topic list`` see: the graph as the nodes announce it.

On rclpy, the graph is rclpy's own (every ROS 2 participant, with each node's topics).
On the Cyclone DDS runtime, every node announces itself on ``ros_discovery_info`` (as every
ROS 2 node does, so real rclpy nodes are listed too) and hato's runtime also shares each node's
topics and types on ``hato_graph_info``. Both are transient-local, so a fresh observer gets the
current state at once.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

from hato.graph import msgs
from hato.graph.qos import DurabilityPolicy, QoSProfile

_OBSERVER_QOS = QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass
class NodeView:
    namespace: str
    name: str
    publishers: list[tuple[str, str]] = field(default_factory=list)
    subscribers: list[tuple[str, str]] = field(default_factory=list)
    hato: bool = False  # announced by hato's runtime (topics known)

    @property
    def fqn(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.name}"


@dataclass
class GraphView:
    nodes: dict[str, NodeView] = field(default_factory=dict)

    def topics(self) -> dict[str, set[str]]:
        """Topic name -> set of types seen for it."""
        out: dict[str, set[str]] = {}
        for n in self.nodes.values():
            for topic, typ in n.publishers + n.subscribers:
                out.setdefault(topic, set()).add(typ)
        return out

    def publishers_of(self, topic: str) -> list[NodeView]:
        return [n for n in self.nodes.values() if any(t == topic for t, _ in n.publishers)]

    def subscribers_of(self, topic: str) -> list[NodeView]:
        return [n for n in self.nodes.values() if any(t == topic for t, _ in n.subscribers)]


def observe_ros(seconds: float = 1.5) -> GraphView:
    """rclpy's graph after ``seconds`` of discovery: every node of every ROS 2 participant on
    this domain, with the topics and types each publishes and subscribes to."""
    import rclpy

    own = f"hato_cli_{os.getpid()}"
    rclpy.init(args=[])
    try:
        node = rclpy.create_node(own)
        rclpy.spin_once(node, timeout_sec=0.0)
        _wait_for_discovery(node, seconds)
        view = GraphView()
        for name, namespace in node.get_node_names_and_namespaces():
            if name == own:
                continue
            view.nodes.setdefault(NodeView(namespace, name).fqn, _ros_node(node, name, namespace))
        node.destroy_node()
        return view
    finally:
        rclpy.try_shutdown()


def _wait_for_discovery(node: Any, seconds: float) -> None:
    """Spin ``seconds``, then on until two looks half a second apart see the same nodes (Fast DDS
    over UDP on a busy machine can take longer than that to report them), at most 3 x seconds."""
    import rclpy

    now = time.monotonic()
    look_at, give_up = now + seconds, now + 3 * seconds
    seen = None
    while True:
        rclpy.spin_once(node, timeout_sec=0.05)
        now = time.monotonic()
        if now < look_at:
            continue
        names = set(node.get_node_names_and_namespaces())
        if (len(names) > 1 and names == seen) or now >= give_up:  # itself, and others
            return
        seen, look_at = names, now + 0.5


def _ros_node(node: Any, name: str, namespace: str) -> NodeView:
    def flat(pairs: list[tuple[str, list[str]]]) -> list[tuple[str, str]]:
        return [(topic, typ) for topic, types in pairs for typ in types]

    try:
        pubs = node.get_publisher_names_and_types_by_node(name, namespace)
        subs = node.get_subscriber_names_and_types_by_node(name, namespace)
    except Exception:  # noqa: BLE001 - the node left while it was being listed
        pubs = subs = []
    return NodeView(namespace, name, flat(pubs), flat(subs), hato=True)


def observe(context: Any, seconds: float = 1.5) -> GraphView:
    """Collect the announcements of every live process for ``seconds`` (Cyclone DDS runtime)."""
    from cyclonedds._clayer import ddspy_take
    from cyclonedds.core import InstanceState, SampleState, ViewState
    from cyclonedds.sub import DataReader

    from hato.graph.context import DISCOVERY_TOPIC, GRAPH_INFO_TOPIC, dds_qos, delete_entity

    any_state = SampleState.Any | ViewState.Any | InstanceState.Any
    part = context.participant
    readers = {}
    for dds_name, tname in ((DISCOVERY_TOPIC, "rmw_dds_common/msg/ParticipantEntitiesInfo"),
                            (GRAPH_INFO_TOPIC, "hato_msgs/msg/GraphInfo")):
        readers[tname] = DataReader(part, context.topic(dds_name, tname),
                                    qos=dds_qos(_OBSERVER_QOS, tname))
    latest: dict[tuple[str, int], tuple[bytes, int]] = {}
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            for tname, reader in readers.items():
                got = ddspy_take(reader._ref, any_state, 256)
                if isinstance(got, int):
                    continue
                for data, info in got:
                    key = (tname, info.publication_handle)
                    if info.valid_data:
                        latest[key] = data
                    elif info.instance_state != InstanceState.Alive:
                        latest.pop(key, None)
            time.sleep(0.05)
    finally:
        for r in readers.values():
            delete_entity(r)
    own_gid = part.guid.bytes[:16]
    view = GraphView()
    for (tname, _handle), data in latest.items():
        try:
            msg = msgs.deserialize(data, tname)
        except ValueError:
            continue
        if tname.startswith("rmw"):
            if bytes(msg.gid.data) == own_gid:
                continue
            for ni in msg.node_entities_info_seq:
                node = NodeView(ni.node_namespace, ni.node_name)
                view.nodes.setdefault(node.fqn, node)
        else:
            for ep in msg.nodes:
                node = NodeView(ep.node_namespace, ep.node_name,
                                list(zip(ep.publisher_topics, ep.publisher_types, strict=False)),
                                list(zip(ep.subscriber_topics, ep.subscriber_types, strict=False)),
                                hato=True)
                view.nodes[node.fqn] = node
    return view
