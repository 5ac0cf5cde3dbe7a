"""The process-wide context: one DDS participant shared by every node of the process.

It also publishes what ROS 2 tools read to see the graph: ``ros_discovery_info``
(rmw_dds_common/ParticipantEntitiesInfo, so ``ros2 node list`` on a ROS 2 machine lists our
nodes) and ``hato_graph_info`` (hato_msgs/GraphInfo: every node's topics and types, for
``hato topic list``; cyclonedds 11.0.1's built-in discovery readers crash, so we share this
ourselves).
"""

from __future__ import annotations

import os
import socket
import sys
import threading
import weakref
from typing import TYPE_CHECKING, Any

from cyclonedds.core import GuardCondition, Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.topic import Topic

from hato.graph import msgs
from hato.graph.args import RosArgs, parse_ros_args, split_ros_args
from hato.graph.idl import idl_struct
from hato.graph.qos import DurabilityPolicy, QoSProfile

if TYPE_CHECKING:
    from hato.graph.node import Node

MAX_DOMAIN_ID = 232
# Ask the kernel for a larger UDP receive buffer (capped by net.core.rmem_max) so a burst of camera
# frames is not dropped while a subscriber is descheduled.
RECEIVE_BUFFER = "8MB"
DISCOVERY_TOPIC = "ros_discovery_info"
GRAPH_INFO_TOPIC = "hato_graph_info"
_LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def domain_id_from_env() -> int:
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer 0-{MAX_DOMAIN_ID}, got {raw!r}") from None
    return check_domain_id(value)


def check_domain_id(value: int) -> int:
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS domain id must be in 0-{MAX_DOMAIN_ID}, got {value}")
    return value


def discovery_config() -> str | None:
    """Cyclone configuration for ROS_AUTOMATIC_DISCOVERY_RANGE (and ROS_STATIC_PEERS)."""
    rng = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    if not rng and os.environ.get("ROS_LOCALHOST_ONLY", "") == "1":
        rng = "LOCALHOST"
    if rng in ("", "SYSTEM_DEFAULT", "SUBNET"):
        peers = [p for p in os.environ.get("ROS_STATIC_PEERS", "").replace(",", ";").split(";") if p]
        if not peers:
            return None
        multicast = "true"
    elif rng == "LOCALHOST":
        peers, multicast = ["localhost"], "false"
    elif rng == "OFF":
        peers, multicast = [], "false"
    else:
        raise ValueError(
            f"ROS_AUTOMATIC_DISCOVERY_RANGE must be SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT, "
            f"got {rng!r}"
        )
    peer_xml = "".join(f'<Peer Address="{p.strip()}"/>' for p in peers)
    iface = '<Interfaces><NetworkInterface address="127.0.0.1"/></Interfaces>' if rng == "LOCALHOST" else ""
    # On loopback (MTU 64 KiB) large datagrams cut an image into ~15 packets instead of ~700.
    sizes = ("<MaxMessageSize>65000B</MaxMessageSize><FragmentSize>60000B</FragmentSize>"
             if rng == "LOCALHOST" and os.environ.get("HATO_DDS_LARGE_DATAGRAMS", "1") == "1" else "")
    return (
        "<CycloneDDS><Domain>"
        f"<General>{iface}<AllowMulticast>{multicast}</AllowMulticast>{sizes}</General>"
        f"<Internal><SocketReceiveBufferSize min=\"default\" max=\"{RECEIVE_BUFFER}\"/></Internal>"
        "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
        "<MaxAutoParticipantIndex>120</MaxAutoParticipantIndex>"
        f"<Peers>{peer_xml}</Peers></Discovery>"
        "</Domain></CycloneDDS>"
    )


def dds_qos(profile: QoSProfile, type_name: str | None = None) -> Qos:
    """Cyclone QoS for a ROS profile: XCDR1 and the type hash in user data, as rmw does."""
    from hato.graph.qos import HistoryPolicy, ReliabilityPolicy

    policies: list[Any] = [Policy.DataRepresentation(use_cdrv0_representation=True)]
    if profile.reliability == ReliabilityPolicy.BEST_EFFORT:
        policies.append(Policy.Reliability.BestEffort)
    else:
        policies.append(Policy.Reliability.Reliable(max_blocking_time=100_000_000))
    if profile.history == HistoryPolicy.KEEP_ALL:
        policies.append(Policy.History.KeepAll)
    else:
        policies.append(Policy.History.KeepLast(max(1, profile.depth)))
    if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
        policies.append(Policy.Durability.TransientLocal)
    else:
        policies.append(Policy.Durability.Volatile)
    if type_name:
        policies.append(Policy.Userdata(f"typehash={msgs.type_hash(type_name)};".encode()))
    return Qos(*policies)


def delete_entity(entity: Any) -> None:
    """Delete a cyclonedds entity now rather than whenever Python collects it."""
    ref = getattr(entity, "_ref", None)
    if ref is not None and ref in entity._entities:
        del entity._entities[ref]
        entity._delete(ref)


class Context:
    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._ok = False
        self.global_args = RosArgs()
        self.domain_id = 0
        self._domain: Domain | None = None
        self._participant: DomainParticipant | None = None
        self._topics: dict[str, Topic] = {}
        self._nodes: weakref.WeakSet[Node] = weakref.WeakSet()
        self._discovery_writer: DataWriter | None = None
        self._graph_writer: DataWriter | None = None
        self._guards: weakref.WeakSet[GuardCondition] = weakref.WeakSet()
        self._shutdown_callbacks: list = []

    # --- lifecycle ---------------------------------------------------------------------------
    def init(self, args: list[str] | None = None, domain_id: int | None = None) -> None:
        with self._lock:
            if self._ok:
                raise RuntimeError("hato.graph.init() was already called (call shutdown() first)")
            argv = list(sys.argv if args is None else args)
            _plain, ros = split_ros_args(argv)
            self.global_args = parse_ros_args(ros)
            self.domain_id = check_domain_id(domain_id) if domain_id is not None else domain_id_from_env()
            if self.global_args.log_level:
                from hato.graph.logging import set_default_level

                set_default_level(self.global_args.log_level)
            self._ok = True

    def ok(self) -> bool:
        return self._ok

    def shutdown(self) -> None:
        with self._lock:
            if not self._ok:
                return
            self._ok = False
            for cb in list(self._shutdown_callbacks):
                cb()
            for node in list(self._nodes):
                node.destroy_node()
            self.wake_all()
            for w in (self._discovery_writer, self._graph_writer):
                if w is not None:
                    delete_entity(w)
            self._discovery_writer = self._graph_writer = None
            for topic in self._topics.values():
                delete_entity(topic)
            self._topics.clear()
            if self._participant is not None:
                delete_entity(self._participant)
            self._participant = None
            self._domain = None

    def on_shutdown(self, callback) -> None:
        self._shutdown_callbacks.append(callback)

    # --- DDS entities ------------------------------------------------------------------------
    @property
    def participant(self) -> DomainParticipant:
        with self._lock:
            if not self._ok:
                raise RuntimeError("hato.graph.init() must be called before creating nodes")
            if self._participant is None:
                config = discovery_config()
                if config is not None:
                    self._domain = Domain(self.domain_id, config)
                self._participant = DomainParticipant(
                    self.domain_id, qos=Qos(Policy.Userdata(b"enclave=/;"))
                )
            return self._participant

    def topic(self, dds_name: str, type_name: str) -> Topic:
        with self._lock:
            key = f"{dds_name}\0{type_name}"
            topic = self._topics.get(key)
            if topic is None:
                topic = Topic(self.participant, dds_name, idl_struct(type_name),
                              qos=dds_qos(QoSProfile()))
                self._topics[key] = topic
            return topic

    def guard_condition(self) -> GuardCondition:
        gc = GuardCondition(self.participant)
        self._guards.add(gc)
        return gc

    def wake_all(self) -> None:
        for gc in list(self._guards):
            try:
                gc.set(True)
            except Exception:  # noqa: BLE001 - deleted during shutdown
                pass

    # --- graph information -------------------------------------------------------------------
    def add_node(self, node: Node) -> None:
        with self._lock:
            self._nodes.add(node)
        self.publish_graph()

    def remove_node(self, node: Node) -> None:
        with self._lock:
            self._nodes.discard(node)
        if self._ok:
            self.publish_graph()

    def publish_graph(self) -> None:
        """Re-announce every node and endpoint of this process (after any change)."""
        with self._lock:
            if not self._ok or self._participant is None:
                return
            if self._discovery_writer is None:
                self._discovery_writer = self._latched_writer(
                    DISCOVERY_TOPIC, "rmw_dds_common/msg/ParticipantEntitiesInfo"
                )
                self._graph_writer = self._latched_writer(GRAPH_INFO_TOPIC, "hato_msgs/msg/GraphInfo")
            Gid = msgs.get_message("rmw_dds_common/msg/Gid")
            NodeInfo = msgs.get_message("rmw_dds_common/msg/NodeEntitiesInfo")
            Endpoints = msgs.get_message("hato_msgs/msg/GraphEndpoints")

            def gid(guid) -> Any:
                g = Gid()
                g.data = guid.bytes[:16]
                return g

            info = msgs.get_message("rmw_dds_common/msg/ParticipantEntitiesInfo")()
            info.gid = gid(self._participant.guid)
            graph = msgs.get_message("hato_msgs/msg/GraphInfo")()
            graph.host = socket.gethostname()
            graph.pid = os.getpid()
            nodes = sorted(self._nodes, key=lambda n: n.get_fully_qualified_name())
            for node in nodes:
                ni = NodeInfo()
                ni.node_namespace = node.get_namespace()
                ni.node_name = node.get_name()
                ni.reader_gid_seq = [gid(s.guid) for s in node.subscriptions]
                ni.writer_gid_seq = [gid(p.guid) for p in node.publishers]
                info.node_entities_info_seq.append(ni)
                ep = Endpoints()
                ep.node_namespace, ep.node_name = ni.node_namespace, ni.node_name
                ep.publisher_topics = [p.topic_name for p in node.publishers]
                ep.publisher_types = [p.type_name for p in node.publishers]
                ep.subscriber_topics = [s.topic_name for s in node.subscriptions]
                ep.subscriber_types = [s.type_name for s in node.subscriptions]
                graph.nodes.append(ep)
            from cyclonedds._clayer import ddspy_write

            for writer, msg, tname in (
                (self._discovery_writer, info, "rmw_dds_common/msg/ParticipantEntitiesInfo"),
                (self._graph_writer, graph, "hato_msgs/msg/GraphInfo"),
            ):
                ddspy_write(writer._ref, pad4(msgs.serialize(msg, tname)))

    def _latched_writer(self, dds_name: str, type_name: str) -> DataWriter:
        topic = self.topic(dds_name, type_name)
        return DataWriter(self.participant, topic, qos=dds_qos(_LATCHED, type_name))


def pad4(data: bytes) -> bytes:
    """Cyclone expects serialized samples padded to a multiple of 4 bytes."""
    extra = (-len(data)) % 4
    return data + b"\0" * extra if extra else data


default_context = Context()
