"""``hato node ...`` and ``hato topic ...``: the everyday ros2 introspection, on hato's runtime."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import numpy as np
import yaml

from hato import graph
from hato.graph import msgs
from hato.graph.args import parse_value
from hato.graph.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, to_backend


def _observe(args: argparse.Namespace):
    from hato.graph import introspect

    if graph.backend.name() == "rclpy":
        return introspect.observe_ros(args.spin_time)
    from hato.graph.context import default_context

    graph.init(args=[])
    try:
        return introspect.observe(default_context, args.spin_time)
    finally:
        graph.shutdown()


def _add_spin_time(p: argparse.ArgumentParser) -> None:
    p.add_argument("--spin-time", type=float, default=1.5,
                   help="seconds to listen for node announcements (default 1.5)")


# --- node -------------------------------------------------------------------------------------
def node_list(args: argparse.Namespace) -> int:
    view = _observe(args)
    for fqn in sorted(view.nodes):
        print(fqn)
    if args.count_nodes:
        print(len(view.nodes))
    return 0


def node_info(args: argparse.Namespace) -> int:
    view = _observe(args)
    node = view.nodes.get(args.node_name)
    if node is None:
        print(f"Unable to find node '{args.node_name}'", file=sys.stderr)
        return 1
    print(node.fqn)
    if not node.hato:
        print("  (not a hato-runtime node: its topics are not announced)")
    print("  Subscribers:")
    for t, ty in sorted(node.subscribers):
        print(f"    {t}: {ty}")
    print("  Publishers:")
    for t, ty in sorted(node.publishers):
        print(f"    {t}: {ty}")
    return 0


# --- topic ------------------------------------------------------------------------------------
def topic_list(args: argparse.Namespace) -> int:
    topics = _observe(args).topics()
    for name in sorted(topics):
        print(f"{name} [{', '.join(sorted(topics[name]))}]" if args.show_types else name)
    if args.count_topics:
        print(len(topics))
    return 0


def topic_info(args: argparse.Namespace) -> int:
    view = _observe(args)
    types = view.topics().get(args.topic_name)
    if not types:
        print(f"Unknown topic '{args.topic_name}'", file=sys.stderr)
        return 1
    print(f"Type: {', '.join(sorted(types))}")
    print(f"Publisher count: {len(view.publishers_of(args.topic_name))}")
    print(f"Subscription count: {len(view.subscribers_of(args.topic_name))}")
    if args.verbose:
        for n in view.publishers_of(args.topic_name):
            print(f"  publisher: {n.fqn}")
        for n in view.subscribers_of(args.topic_name):
            print(f"  subscriber: {n.fqn}")
    return 0


def _resolve_type(topic: str, given: str | None, spin_time: float) -> str:
    if given:
        return msgs.normalize_type_name(given)
    from hato import topics as table

    if topic in table.BY_NAME:
        return table.BY_NAME[topic].type
    ns = argparse.Namespace(spin_time=spin_time)
    types = _observe(ns).topics().get(topic)
    if not types:
        raise SystemExit(f"hato: could not determine the type of {topic!r}: no node announces it; "
                         "give the type as the second argument")
    if len(types) > 1:
        raise SystemExit(f"hato: {topic!r} has several types ({', '.join(sorted(types))}); give one")
    return next(iter(types))


def _echo_qos(topic: str, args: argparse.Namespace) -> QoSProfile:
    from hato import topics as table

    durability = DurabilityPolicy.VOLATILE
    reliability = ReliabilityPolicy.BEST_EFFORT
    if topic in table.BY_NAME and table.BY_NAME[topic].qos == "latched":
        durability, reliability = DurabilityPolicy.TRANSIENT_LOCAL, ReliabilityPolicy.RELIABLE
    if args.qos_durability:
        durability = DurabilityPolicy[args.qos_durability.upper()]
    if args.qos_reliability:
        reliability = ReliabilityPolicy[args.qos_reliability.upper()]
    profile = QoSProfile(depth=args.qos_depth, reliability=reliability, durability=durability)
    return to_backend(profile)  # rclpy's QoSProfile when it is the backend


def _truncate(value: Any, limit: int) -> Any:
    if isinstance(value, dict):
        return {k: _truncate(v, limit) for k, v in value.items()}
    if isinstance(value, list):
        if limit and len(value) > limit:
            return [_truncate(v, limit) for v in value[:limit]] + ["..."]
        return [_truncate(v, limit) for v in value]
    if isinstance(value, str) and limit and len(value) > limit:
        return value[:limit] + "..."
    return value


def _spin_for(node: Any, done, seconds: float | None) -> None:
    ex = graph.executors.SingleThreadedExecutor()
    ex.add_node(node)
    deadline = None if seconds is None else time.monotonic() + seconds
    try:
        while graph.ok() and not done():
            if deadline is not None and time.monotonic() >= deadline:
                break
            ex.spin_once(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        ex.shutdown()


def topic_echo(args: argparse.Namespace) -> int:
    type_name = _resolve_type(args.topic_name, args.message_type, args.spin_time)
    graph.init(args=[])
    node = graph.Node("hato_topic_echo")
    count = [0]
    limit = 0 if args.full_length else args.truncate_length

    def on_msg(msg: Any) -> None:
        data = _truncate(msgs.to_dict(msg), limit)
        if args.field:
            for part in args.field.split("."):
                data = data[part]
        sys.stdout.write(yaml.safe_dump(data, sort_keys=False, default_flow_style=args.flow_style))
        sys.stdout.write("---\n")
        sys.stdout.flush()
        count[0] += 1

    node.create_subscription(msgs.get_message(type_name), args.topic_name, on_msg,
                             _echo_qos(args.topic_name, args))
    times = 1 if args.once else args.times
    _spin_for(node, lambda: times is not None and count[0] >= times, args.timeout)
    node.destroy_node()
    graph.shutdown()
    return 0 if count[0] or times is None else 1


def topic_hz(args: argparse.Namespace) -> int:
    type_name = _resolve_type(args.topic_name, args.message_type, args.spin_time)
    graph.init(args=[])
    node = graph.Node("hato_topic_hz")
    arrivals: list[float] = []
    last_print = [time.monotonic()]
    printed = [0]

    def report() -> None:
        window = arrivals[-args.window:] if args.window else arrivals
        if len(window) < 2:
            print("no new messages")
            return
        d = np.diff(window)
        print(f"average rate: {1.0 / d.mean():.3f}\n\tmin: {d.min():.3f}s max: {d.max():.3f}s "
              f"std dev: {d.std():.5f}s window: {len(window)}", flush=True)

    def on_msg(_data: bytes) -> None:
        arrivals.append(time.monotonic())

    def done() -> bool:
        if time.monotonic() - last_print[0] >= 1.0:
            report()
            last_print[0] = time.monotonic()
            printed[0] += 1
        return False

    node.create_subscription(msgs.get_message(type_name), args.topic_name, on_msg,
                             _echo_qos(args.topic_name, args), raw=True)
    _spin_for(node, done, args.duration)
    node.destroy_node()
    graph.shutdown()
    return 0 if len(arrivals) >= 2 else 1


def topic_pub(args: argparse.Namespace) -> int:
    type_name = msgs.normalize_type_name(args.message_type)
    values = parse_value(args.values) if args.values else {}
    if values == "" or values is None:
        values = {}
    try:
        msg = msgs.from_dict(type_name, values)
    except (ValueError, msgs.MessageTypeError) as exc:
        raise SystemExit(f"hato topic pub: {exc}") from None
    graph.init(args=[])
    node = graph.Node("hato_topic_pub")
    from hato import topics as table

    qos = graph.topic_qos(args.topic_name) if args.topic_name in table.BY_NAME else 10
    pub = node.create_publisher(type(msg), args.topic_name, qos)
    times = 1 if args.once else args.times
    deadline = time.monotonic() + args.wait_matching_timeout
    while pub.get_subscription_count() < args.wait_matching_subscriptions:
        if time.monotonic() > deadline:
            break
        time.sleep(0.02)
    if args.wait_matching_subscriptions == 0:
        time.sleep(0.3)  # let discovery finish so the first message is not lost
    print("publisher: beginning loop")
    period = 1.0 / args.rate if args.rate > 0 else math.inf
    sent = 0
    try:
        while times is None or sent < times:
            if hasattr(msg, "header"):
                msg.header.stamp = node.get_clock().now().to_msg()
            pub.publish(msg)
            sent += 1
            print(f"publishing #{sent}: {msg!r}\n", flush=True)
            if times is not None and sent >= times:
                break
            time.sleep(period if math.isfinite(period) else 0)
        time.sleep(args.keep_alive)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    graph.shutdown()
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    node = sub.add_parser("node", help="list and inspect running nodes (like `ros2 node`)")
    ns = node.add_subparsers(dest="verb", required=True)
    p = ns.add_parser("list", help="list every node in the graph")
    p.add_argument("-c", "--count-nodes", action="store_true", help="also print the count")
    _add_spin_time(p)
    p.set_defaults(func=node_list)
    p = ns.add_parser("info", help="topics a node publishes and subscribes")
    p.add_argument("node_name", help="fully qualified node name, e.g. /sim_bridge")
    _add_spin_time(p)
    p.set_defaults(func=node_info)

    topic = sub.add_parser("topic", help="list, echo, measure and publish topics (like `ros2 topic`)")
    ts = topic.add_subparsers(dest="verb", required=True)
    p = ts.add_parser("list", help="list every topic in the graph")
    p.add_argument("-t", "--show-types", action="store_true", help="also print each topic's type")
    p.add_argument("-c", "--count-topics", action="store_true", help="also print the count")
    _add_spin_time(p)
    p.set_defaults(func=topic_list)
    p = ts.add_parser("info", help="type and endpoint counts of a topic")
    p.add_argument("topic_name")
    p.add_argument("-v", "--verbose", action="store_true", help="list the endpoints' nodes")
    _add_spin_time(p)
    p.set_defaults(func=topic_info)

    def qos_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--qos-depth", type=int, default=10)
        p.add_argument("--qos-reliability", choices=["reliable", "best_effort"])
        p.add_argument("--qos-durability", choices=["volatile", "transient_local"])

    p = ts.add_parser("echo", help="print messages of a topic as YAML")
    p.add_argument("topic_name")
    p.add_argument("message_type", nargs="?", help="e.g. sensor_msgs/msg/JointState (found if omitted)")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument("--times", type=int, help="exit after this many messages")
    p.add_argument("--field", help="print only this (dotted) field, e.g. header.stamp")
    p.add_argument("--truncate-length", type=int, default=128,
                   help="shorten arrays and strings longer than this (default 128)")
    p.add_argument("--full-length", action="store_true", help="never shorten")
    p.add_argument("--flow-style", action="store_true", help="print arrays on one line")
    p.add_argument("--timeout", type=float, help="give up after this many seconds")
    qos_args(p)
    _add_spin_time(p)
    p.set_defaults(func=topic_echo)

    p = ts.add_parser("hz", help="print the publishing rate of a topic every second")
    p.add_argument("topic_name")
    p.add_argument("message_type", nargs="?")
    p.add_argument("-w", "--window", type=int, default=10000, help="window size in messages")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    qos_args(p)
    _add_spin_time(p)
    p.set_defaults(func=topic_hz)

    p = ts.add_parser("pub", help="publish a message given as YAML")
    p.add_argument("topic_name")
    p.add_argument("message_type", help="e.g. std_msgs/msg/String")
    p.add_argument("values", nargs="?", default="", help="YAML, e.g. \"{data: 'hello'}\"")
    p.add_argument("-r", "--rate", type=float, default=1.0, help="publishing rate in Hz (default 1)")
    p.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    p.add_argument("-t", "--times", type=int, help="publish this many messages and exit")
    p.add_argument("-w", "--wait-matching-subscriptions", type=int, default=0,
                   help="wait for this many subscribers before publishing")
    p.add_argument("--wait-matching-timeout", type=float, default=5.0)
    p.add_argument("--keep-alive", type=float, default=0.3,
                   help="seconds to stay up after the last message so it is delivered")
    p.set_defaults(func=topic_pub)
