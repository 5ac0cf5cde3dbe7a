"""Publish/subscribe in one process: delivery, QoS behaviour, raw CDR, bad input, sim time."""

from __future__ import annotations

import time

import pytest

from hato import graph
from hato.graph import msgs
from hato.graph.clock import Duration
from hato.graph.msgs import get_message
from hato.graph.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

String = get_message("std_msgs/msg/String")
JointState = get_message("sensor_msgs/msg/JointState")


def _string(text: str):
    m = String()
    m.data = text
    return m


def _wait_matched(pub, n=1, timeout=5.0):
    end = time.monotonic() + timeout
    while pub.get_subscription_count() < n and time.monotonic() < end:
        time.sleep(0.01)
    return pub.get_subscription_count() >= n


@pytest.fixture
def executor(graph_context):
    ex = graph.executors.SingleThreadedExecutor()
    yield ex
    ex.shutdown()


def test_delivery_in_order(executor):
    a, b = graph.Node("a"), graph.Node("b")
    got = []
    pub = a.create_publisher(String, "/t", 10)
    b.create_subscription(String, "/t", lambda m: got.append(m.data), 10)
    executor.add_node(b)
    assert _wait_matched(pub)
    for i in range(5):
        pub.publish(_string(str(i)))
    assert executor.spin_until(lambda: len(got) == 5, 5.0)
    assert got == ["0", "1", "2", "3", "4"]


def test_publishing_the_wrong_type_is_a_clear_error(graph_context):
    node = graph.Node("wrong")
    pub = node.create_publisher(String, "/typed", 10)
    with pytest.raises(TypeError, match="takes std_msgs/msg/String, got sensor_msgs/msg/JointState"):
        pub.publish(JointState())
    with pytest.raises(TypeError, match="not a message class"):
        node.create_publisher(str, "/x", 10)


def test_best_effort_subscriber_matches_reliable_publisher_but_not_the_reverse(executor):
    a, b = graph.Node("pubs"), graph.Node("subs")
    be = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    got_be, got_rel = [], []
    rel_pub = a.create_publisher(String, "/rel", 10)
    be_pub = a.create_publisher(String, "/be", be)
    b.create_subscription(String, "/rel", lambda m: got_be.append(m.data), be)
    b.create_subscription(String, "/be", lambda m: got_rel.append(m.data), 10)  # reliable reader
    executor.add_node(b)
    assert _wait_matched(rel_pub)
    time.sleep(0.3)
    assert be_pub.get_subscription_count() == 0  # QoS incompatible: never matched
    rel_pub.publish(_string("x"))
    be_pub.publish(_string("y"))
    executor.spin_until(lambda: bool(got_be), 3.0)
    executor.spin_until(lambda: bool(got_rel), 0.5)
    assert got_be == ["x"] and got_rel == []


def test_keep_last_depth_keeps_only_the_newest(executor):
    a, b = graph.Node("burst"), graph.Node("slow")
    got = []
    pub = a.create_publisher(String, "/burst", 50)
    b.create_subscription(String, "/burst", lambda m: got.append(int(m.data)), 3)
    assert _wait_matched(pub)
    for i in range(20):  # nobody spins while these arrive
        pub.publish(_string(str(i)))
    # every sample is in the reader's history (acknowledged) before anyone takes one
    assert pub.wait_for_all_acked(Duration(seconds=10))
    executor.add_node(b)
    executor.spin_until(lambda: len(got) >= 3, 2.0)
    executor.spin_until(lambda: False, 0.3)
    assert got == [17, 18, 19]


def test_transient_local_reaches_a_late_subscriber(executor):
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    a = graph.Node("latcher")
    pub = a.create_publisher(String, "/latched", latched)
    pub.publish(_string("old"))
    pub.publish(_string("status"))
    b = graph.Node("late")
    got = []
    b.create_subscription(String, "/latched", lambda m: got.append(m.data), latched)
    executor.add_node(b)
    assert executor.spin_until(lambda: bool(got), 3.0)
    assert got == ["status"]


def test_raw_subscription_gets_the_cdr_bytes(executor):
    a, b = graph.Node("rawpub"), graph.Node("rawsub")
    got = []
    pub = a.create_publisher(String, "/raw", 10)
    b.create_subscription(String, "/raw", got.append, 10, raw=True)
    executor.add_node(b)
    assert _wait_matched(pub)
    msg = _string("bytes please")
    pub.publish(msg)
    assert executor.spin_until(lambda: bool(got), 3.0)
    expected = msgs.serialize(msg)
    assert got[0][: len(expected)] == expected  # DDS pads to a multiple of 4


def test_undecodable_bytes_are_logged_and_the_subscriber_keeps_running(executor, capfd):
    a, b = graph.Node("garbler"), graph.Node("victim")
    got = []
    pub = a.create_publisher(JointState, "/garbled", 10)
    sub = b.create_subscription(JointState, "/garbled", got.append, 10)
    executor.add_node(b)
    assert _wait_matched(pub)
    bad = JointState()
    bad.header.frame_id = "ab"
    data = msgs.serialize(bad).replace(b"ab\x00", b"\xff\xfe\x00")  # valid CDR, invalid UTF-8
    pub.publish(data)
    with pytest.raises(ValueError, match="not a valid sensor_msgs/msg/JointState"):
        pub.publish(b"\x00\x01\x00\x00\xff\xff\xff\x7f")  # Cyclone refuses broken CDR
    js = JointState()
    js.name = ["j"]
    js.position = [1.0]
    pub.publish(js)
    assert executor.spin_until(lambda: bool(got), 3.0)
    assert sub.decode_errors == 1 and got[0].name == ["j"]
    assert "does not decode as sensor_msgs/msg/JointState" in capfd.readouterr().err


def test_timers_fire_at_their_rate(executor):
    node = graph.Node("ticker")
    ticks = []
    node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
    executor.add_node(node)
    assert executor.spin_until(lambda: len(ticks) >= 11, 30.0)
    period = (ticks[10] - ticks[0]) / 10
    # never faster than its period (one late tick may be caught up); how much slower a busy
    # machine makes it is not this test's business (the bounds only catch a timer that fires
    # at a multiple or a fraction of its period)
    assert 0.015 < period < 0.2, period


def test_use_sim_time_follows_clock_and_drives_timers(executor):
    Clock = get_message("rosgraph_msgs/msg/Clock")
    sim = graph.Node("fake_sim")
    clock_pub = sim.create_publisher(Clock, "/clock", graph.topic_qos("/clock"))
    node = graph.Node("follower", cli_args=["--ros-args", "-p", "use_sim_time:=true"])
    fired = []
    node.create_timer(0.5, lambda: fired.append(node.get_clock().now().nanoseconds))
    executor.add_node(node)
    assert node.get_clock().now().nanoseconds == 0  # no /clock yet: time stands at zero
    assert _wait_matched(clock_pub)
    for k in range(1, 11):  # ten simulated seconds, published in a fraction of a wall second
        c = Clock()
        c.clock.sec = k
        clock_pub.publish(c)
        executor.spin_until(lambda k=k: node.get_clock().now().nanoseconds == k * 10**9, 2.0)
    executor.spin_until(lambda: len(fired) >= 10, 1.0)
    assert node.get_clock().now().nanoseconds == 10 * 10**9
    assert len(fired) == 10  # one per 0.5 s period, aligned to simulated time (k * 1 s steps)


def test_multithreaded_executor_runs_callbacks(graph_context):
    ex = graph.executors.MultiThreadedExecutor(num_threads=2)
    a, b = graph.Node("mt_pub"), graph.Node("mt_sub")
    got = []
    pub = a.create_publisher(String, "/mt", 10)
    b.create_subscription(String, "/mt", lambda m: got.append(m.data), 10)
    ex.add_node(b)
    assert _wait_matched(pub)
    for i in range(3):
        pub.publish(_string(str(i)))
    assert ex.spin_until(lambda: len(got) == 3, 3.0)
    ex.shutdown()
    assert got == ["0", "1", "2"]


def test_multithreaded_executor_does_not_spin_while_a_callback_runs(graph_context):
    ex = graph.executors.MultiThreadedExecutor(num_threads=2)
    a, b = graph.Node("slow_pub"), graph.Node("slow_sub")
    done = []

    def slow(msg):
        time.sleep(0.3)  # a long callback: its next sample waits in DDS meanwhile
        done.append(msg.data)

    pub = a.create_publisher(String, "/slow", 10)
    b.create_subscription(String, "/slow", slow, 10)
    ex.add_node(b)
    assert _wait_matched(pub)
    pub.publish(_string("1"))
    assert ex.spin_until(lambda: b.subscriptions[0].busy, 3.0)
    pub.publish(_string("2"))
    waits = 0
    cpu0 = time.process_time()
    while len(done) < 2 and waits < 10_000:
        ex.spin_once(0.05)
        waits += 1
    cpu = time.process_time() - cpu0
    ex.shutdown()
    assert done == ["1", "2"]
    assert waits < 100 and cpu < 0.3  # the waiting thread slept instead of polling


def test_a_subscription_made_after_one_is_destroyed_still_receives(executor):
    a, b = graph.Node("re_pub"), graph.Node("re_sub")
    pub = a.create_publisher(String, "/again", 10)
    executor.add_node(b)
    for round_ in range(5):  # new conditions may reuse a destroyed one's id
        got = []
        sub = b.create_subscription(String, "/again", lambda m, g=got: g.append(m.data), 10)
        assert _wait_matched(pub)
        executor.spin_once(0.01)
        pub.publish(_string(str(round_)))
        assert executor.spin_until(lambda g=got: bool(g), 3.0), round_
        b.destroy_subscription(sub)
        end = time.monotonic() + 3
        while pub.get_subscription_count() and time.monotonic() < end:
            time.sleep(0.01)
