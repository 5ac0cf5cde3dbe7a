"""The recorder node in a real graph: buttons and the CLI start, stop and discard episodes."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from hato import rig, topics
from hato.data import bags
from hato.recording import read_metadata

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def _wait(cond, timeout: float, spin=None) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if spin:
            spin()
        if cond():
            return True
        time.sleep(0.02)
    return False


@pytest.fixture
def recorder(graph_domain, tmp_path):
    out = tmp_path / "episodes"
    # The buttons' topic is not recorded, so that the recorder's message count tells exactly
    # which of the test's messages it has written (the buttons work all the same).
    topics_param = ",".join([topics.arm_joint_states("left"), topics.camera_depth("head"),
                             topics.SIM_TASK_STATUS])
    proc = subprocess.Popen(
        [sys.executable, "-m", "hato.recording.recorder_node", "--ros-args",
         "-p", f"output_dir:={out}", "-p", f"topics:={topics_param}",
         "-p", "operator:=tester", "-p", "compress_images:=png", "-p", "status_rate_hz:=20.0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    yield out, proc
    proc.terminate()
    try:
        proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def test_buttons_and_cli_control_episodes(recorder, typestore):
    from hato import graph
    from hato.graph import convert
    from hato.graph.msgs import get_message

    out, proc = recorder
    graph.init(args=[])
    node = graph.Node("recorder_test_driver")
    try:
        Ctl = get_message("hato_msgs/msg/ControllerInput")
        js_pub = node.create_publisher(get_message("sensor_msgs/msg/JointState"),
                                       topics.arm_joint_states("left"),
                                       graph.topic_qos(topics.arm_joint_states("left")))
        ctl_pub = node.create_publisher(Ctl, topics.quest_input("right"),
                                        graph.topic_qos(topics.quest_input("right")))
        img_pub = node.create_publisher(get_message("sensor_msgs/msg/Image"),
                                        topics.camera_depth("head"),
                                        graph.topic_qos(topics.camera_depth("head")))
        task_pub = node.create_publisher(get_message("hato_msgs/msg/TaskStatus"),
                                         topics.SIM_TASK_STATUS,
                                         graph.topic_qos(topics.SIM_TASK_STATUS))
        status: list = []
        node.create_subscription(get_message("hato_msgs/msg/RecorderStatus"),
                                 topics.RECORDER_STATUS, status.append,
                                 graph.topic_qos(topics.RECORDER_STATUS))

        def spin():
            graph.spin_once(node, timeout_sec=0.01)

        assert _wait(lambda: js_pub.get_subscription_count() > 0 and status, 30, spin), \
            "recorder did not come up"
        task = get_message("hato_msgs/msg/TaskStatus")()
        task.task, task.seed, task.init, task.success = "slippery_handover", 11, "default", False
        task_pub.publish(task)

        def buttons(primary=False, secondary=False):
            # one topic keeps its order: releases and presses need no pause between them
            m = Ctl()
            m.primary_button, m.secondary_button = primary, secondary
            ctl_pub.publish(m)

        def written():
            return status[-1].messages

        def stream(n, start, base):
            """Publish n joint states (a depth image every 5th), waiting after every few for
            the recorder to have written them: however slow the machine, nothing is published
            faster than the recorder takes it, and the episode ends only after all of it."""
            sent = 0
            for i in range(start, start + n):
                js_pub.publish(convert.joint_state(rig.arm_joint_names("left"), [float(i)] * 6))
                sent += 1
                if i % 5 == 0:
                    img_pub.publish(convert.numpy_to_image(
                        np.full((48, 64), 1000 + i, np.uint16), "16UC1"))
                    sent += 1
                if sent % 10 == 0:
                    assert _wait(lambda s=sent: written() >= base + s, 30, spin)
            assert _wait(lambda: written() == base + sent, 30, spin)
            return base + sent

        def recording(flag):
            return lambda: status and status[-1].recording == flag

        # Episode 1: A starts (held for several messages), A again stops.
        buttons()
        buttons(primary=True)
        buttons(primary=True)
        assert _wait(recording(True), 10, spin)
        count = stream(60, 0, written())
        task.success = True
        task_pub.publish(task)
        assert _wait(lambda: written() == count + 1, 30, spin)  # the success is in
        buttons()
        buttons(primary=True)
        assert _wait(recording(False), 10, spin)
        first = Path(status[-1].path)
        # saved (closed on a thread of its own): only then its messages join the count
        assert _wait(lambda: status[-1].episodes_saved == 1, 30, spin)
        # Episode 2: A starts, B discards.
        buttons()
        buttons(primary=True)
        assert _wait(recording(True), 10, spin)
        second = Path(status[-1].path)
        stream(20, 100, written())
        buttons(primary=True, secondary=True)
        assert _wait(lambda: status[-1].episodes_discarded == 1, 10, spin)
        # checked now: the next episode, started within the same second, may take its name
        assert not second.exists()
        buttons()
        assert _wait(recording(False), 10, spin)
        # Episode 3: the CLI. (A discarded episode leaves nothing behind, so an episode started
        # within the same second may take its name: wait for a newer status, not a new path.)
        seen = len(status)
        env_cli = [sys.executable, "-m", "hato.cli.main", "record"]
        r = subprocess.run(env_cli + ["start", "--meta", '{"note": "cli"}'], capture_output=True,
                           text=True, timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        assert _wait(lambda: len(status) > seen and recording(True)(), 10, spin)
        stream(30, 200, written())
        r = subprocess.run(env_cli + ["stop", "--failure"], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 0, r.stdout + r.stderr
        assert _wait(lambda: status[-1].episodes_saved == 2, 10, spin)
        third = Path(status[-1].path)
    finally:
        node.destroy_node()
        graph.shutdown()

    assert sorted(p.name for p in out.iterdir()) == sorted([first.name, third.name])
    m1 = read_metadata(first)
    assert m1.complete and m1.operator == "tester" and m1.task == "slippery_handover"
    assert m1.seed == 11 and m1.success_detected is True and m1.success_marked is None
    assert m1.messages[topics.arm_joint_states("left")] == 60 and m1.total_drops == 0
    with Reader(first) as r:
        values = [typestore.deserialize_cdr(raw, c.msgtype) for c, _, raw in r.messages()
                  if c.topic == topics.arm_joint_states("left")]
        depth = [bags.decode_image(typestore.deserialize_cdr(raw, c.msgtype), c.msgtype)
                 for c, _, raw in r.messages() if c.topic.endswith("depth/image_raw/compressed")]
    assert [int(v.position[0]) for v in values] == list(range(60))
    assert len(depth) == 12 and int(depth[3][0, 0]) == 1015
    m3 = read_metadata(third)
    assert m3.complete and m3.success_marked is False and m3.extra["note"] == "cli"
    assert m3.messages[topics.arm_joint_states("left")] == 30

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(next(third.glob("*.mcap")), "rb") as f:
        decoded = [d for _, ch, _, d in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
            if ch.topic == topics.arm_joint_states("left")]
    assert [int(d.position[0]) for d in decoded] == list(range(200, 230))
    info = json.loads(subprocess.run(
        [sys.executable, "-m", "hato.cli.main", "bag", "info", str(third), "--json"],
        capture_output=True, text=True, timeout=60).stdout)
    assert info["metadata"]["success_marked"] is False


def test_recorder_node_killed_mid_episode_is_repairable(recorder, typestore):
    import os
    import shutil
    import signal

    from hato import graph
    from hato.graph import convert
    from hato.graph.msgs import get_message

    out, proc = recorder
    graph.init(args=[])
    node = graph.Node("recorder_kill_driver")
    try:
        js_pub = node.create_publisher(get_message("sensor_msgs/msg/JointState"),
                                       topics.arm_joint_states("left"),
                                       graph.topic_qos(topics.arm_joint_states("left")))
        cmd_pub = node.create_publisher(get_message("std_msgs/msg/String"),
                                        topics.RECORDER_COMMAND,
                                        graph.topic_qos(topics.RECORDER_COMMAND))
        status: list = []
        node.create_subscription(get_message("hato_msgs/msg/RecorderStatus"),
                                 topics.RECORDER_STATUS, status.append,
                                 graph.topic_qos(topics.RECORDER_STATUS))

        def spin():
            graph.spin_once(node, timeout_sec=0.01)

        assert _wait(lambda: cmd_pub.get_subscription_count() > 0 and status, 30, spin)
        msg = get_message("std_msgs/msg/String")()
        msg.data = "start"
        cmd_pub.publish(msg)
        assert _wait(lambda: status[-1].recording, 10, spin)
        path = Path(status[-1].path)
        base = status[-1].messages
        for i in range(300):
            js_pub.publish(convert.joint_state(rig.arm_joint_names("left"), [float(i)] * 6))
            if i % 10 == 9:  # never faster than the recorder takes them, however slow it is
                assert _wait(lambda i=i: status[-1].messages >= base + i + 1, 30, spin)

        def flushed_on_disk() -> int:
            """Messages a repair would recover from the bag as it is on disk now."""
            copy = path.parent.parent / f"probe_{time.monotonic_ns()}"
            shutil.copytree(path, copy)
            try:
                return bags.repair_bag(copy, typestore)["messages"]
            except Exception:  # noqa: BLE001 - caught mid-write: not readable yet
                return 0
            finally:
                shutil.rmtree(copy, ignore_errors=True)

        # the writer flushes every second: wait until half the episode is on disk, then kill
        assert _wait(lambda: flushed_on_disk() >= 150, 30, spin)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        node.destroy_node()
        graph.shutdown()
    assert not (path / "metadata.yaml").exists()
    summary = bags.repair_bag(path, typestore)
    with Reader(path) as r:
        values = [int(typestore.deserialize_cdr(raw, c.msgtype).position[0])
                  for c, _, raw in r.messages() if c.topic == topics.arm_joint_states("left")]
    assert values == list(range(len(values)))
    assert len(values) >= 150  # what was on disk before the kill is all recovered
    assert summary["messages"] >= len(values)


@pytest.mark.parametrize("param, needle", [
    ("storage:=tape", "storage"),
    ("compress_images:=gif", "compress_images"),
    ("topics:=/no/such/topic", "/no/such/topic"),
    ("buttons:=start:right.turbo", "turbo"),
])
def test_bad_parameters_are_named(graph_domain, tmp_path, param, needle):
    r = subprocess.run([sys.executable, "-m", "hato.recording.recorder_node", "--ros-args",
                        "-p", f"output_dir:={tmp_path}", "-p", param],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert needle in r.stderr
