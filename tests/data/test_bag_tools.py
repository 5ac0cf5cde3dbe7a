"""`hato bag info|check|view|repair|replay` and `hato dataset build` as a user runs them."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import pytest
import yaml

from hato import topics
from hato.data import bags, cli, dataset
from hato.data.replay import paced


def run_cli(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    cli.register(sub)
    args = parser.parse_args(list(argv))
    return int(args.func(args) or 0)


def test_info_check_view(make_episode, capsys, tmp_path):
    good = make_episode("good", duration_s=1.0)
    assert run_cli("bag", "info", str(good)) == 0
    text = capsys.readouterr().out
    assert "task=slippery_handover" in text and "drops:     0" in text
    line = next(x for x in text.splitlines() if x.strip().startswith(
        topics.arm_joint_states("left") + " "))
    count, rate = int(line.split()[1]), float(line.split()[2])
    assert count == 101 and 95 < rate < 105
    assert run_cli("bag", "info", str(good), "--json") == 0
    info = json.loads(capsys.readouterr().out)
    assert info["metadata"]["complete"] is True and info["duration_s"] > 0.9

    # A bag whose metadata.yaml lies about a count is inconsistent.
    bad = make_episode("bad", duration_s=1.0)
    meta = yaml.safe_load((bad / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["topics_with_message_count"][0]["message_count"] += 5
    (bad / "metadata.yaml").write_text(yaml.safe_dump(meta))
    assert run_cli("bag", "check", str(tmp_path / "bags")) == 1
    out = capsys.readouterr().out
    assert f"ok   {good}" in out and f"FAIL {bad}" in out and "1/2 episodes ok" in out
    assert "metadata.yaml says" in out

    png = tmp_path / "sheet.png"
    assert run_cli("bag", "view", str(good), "--out", str(png), "--frames", "4") == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_check_decodes_every_message_and_counts_failures_per_topic(make_episode, capsys):
    arm, depth = topics.arm_joint_states("left"), topics.camera_depth("head")
    # one bad message in the middle of a topic: decoding one message per topic misses it
    bad = make_episode("bad", duration_s=1.0, corrupt={arm: (36, 80), depth: (11,)})
    assert run_cli("bag", "check", str(bad)) == 1
    out = capsys.readouterr().out
    assert f"FAIL {bad}" in out
    assert f"{arm}: 2 of 101 decoded messages do not deserialize (first: message 36" in out
    assert f"{depth}: 1 of 31 decoded messages do not deserialize (first: message 11" in out
    n_total = int(out.split("decoded")[0].split("(")[-1].split(" of ")[1].split()[0])
    report = bags.check_bag_report(bad)
    assert report.undecodable == {arm: 2, depth: 1}
    assert sum(report.decoded.values()) == report.messages == n_total
    # --fast decodes a stated sample of each topic (every 6th of 101 here, and the last): it
    # says so, still reads every message, and finds the bad message that is in its sample
    assert run_cli("bag", "check", "--fast", str(bad)) == 1
    out = capsys.readouterr().out
    fast = bags.check_bag_report(bad, sample=20)
    assert "--fast: about 20 per topic" in out
    assert f"{arm}: 1 of {fast.decoded[arm]} decoded" in out
    assert fast.messages == report.messages
    assert fast.decoded[arm] == 18 and all(n <= 21 for n in fast.decoded.values())
    good = make_episode("good", duration_s=1.0)
    assert run_cli("bag", "check", str(good)) == 0
    assert "ok   " in capsys.readouterr().out


def test_dataset_build_names_and_skips_undecodable_messages(make_episode, capsys, tmp_path):
    arm, colour = topics.arm_joint_states("right"), topics.camera_color("head")
    # a run of frames: at least one of them is the latest frame at some 10 Hz step
    make_episode("damaged", duration_s=2.0, corrupt={arm: (50,), colour: (20, 21, 22, 23)})
    make_episode("clean", duration_s=2.0, offset=1)
    out = tmp_path / "ds"
    assert run_cli("dataset", "build", str(tmp_path / "bags"), "--out", str(out), "--size",
                   "24", "32", "--cameras", "head", "--test-fraction", "0.5") == 0
    captured = capsys.readouterr()
    data = dataset.load(out)
    assert len(data.episodes) == 2  # the damaged episode is kept, without those messages
    meta = json.loads((out / "meta.json").read_text())
    named = meta["undecodable_messages"]
    assert {u["topic"] for u in named} == {arm, colour}
    assert all(u["bag"].endswith("damaged") for u in named)
    assert "2 episodes" in captured.out
    assert f"{len(named)} undecodable messages skipped" in captured.out
    assert f"skipped {len(named)} messages that do not decode" in captured.err
    assert arm in captured.err and colour in captured.err


def test_repair_and_dataset_build_from_the_command_line(make_episode, capsys, tmp_path):
    eps = [make_episode(duration_s=2.0, offset=i) for i in range(3)]
    (eps[0] / "metadata.yaml").unlink()  # as after a crash
    assert run_cli("bag", "check", str(eps[0])) == 1
    assert run_cli("bag", "repair", str(eps[0])) == 0
    assert "messages over" in capsys.readouterr().out
    assert run_cli("bag", "check", str(eps[0])) == 1  # readable but marked incomplete
    assert run_cli("bag", "check", "--allow-incomplete", str(eps[0])) == 0
    out = tmp_path / "ds"
    assert run_cli("dataset", "build", str(tmp_path / "bags"), "--out", str(out), "--size",
                   "24", "32", "--cameras", "head", "--test-fraction", "0.5",
                   "--include-incomplete") == 0
    data = dataset.load(out)
    assert len(data.episodes) == 3 and "rgb_head" in data.arrays
    assert "rgb_left_wrist" not in data.arrays
    assert data.arrays["rgb_head"].shape[1:] == (24, 32, 3)
    with pytest.raises(ValueError, match="unknown cameras"):
        run_cli("dataset", "build", str(tmp_path / "bags"), "--out", str(tmp_path / "x"),
                "--cameras", "belly")


def test_paced_follows_bag_time_scaled():
    now = [100.0]
    slept: list[float] = []

    def sleep(d):
        slept.append(d)
        now[0] += d

    msgs = [(None, 1_000_000_000 + k * 100_000_000, b"") for k in range(5)]
    got = list(paced(msgs, 2.0, clock=lambda: now[0], sleep=sleep))
    assert len(got) == 5
    assert slept == pytest.approx([0.05] * 4)
    with pytest.raises(ValueError):
        list(paced(msgs, 0.0))


@pytest.mark.graph
@pytest.mark.slow
def test_replay_publishes_into_the_graph_with_clock(make_episode, graph_domain, typestore):
    from hato import graph
    from hato.graph.convert import stamp_to_ns
    from hato.graph.msgs import get_message

    bag = make_episode(duration_s=1.5)
    graph.init(args=[])
    node = graph.Node("replay_listener")
    got, clock = [], []
    # a history deep enough for the whole replay: a listener slowed down by a busy machine
    # takes its messages late, never loses them (what replay sends is what is tested)
    node.create_subscription(get_message("sensor_msgs/msg/JointState"),
                             topics.arm_joint_states("left"), got.append,
                             graph.QoSProfile(depth=1000))
    node.create_subscription(get_message("rosgraph_msgs/msg/Clock"), topics.CLOCK,
                             lambda m: clock.append(stamp_to_ns(m.clock)),
                             graph.topic_qos(topics.CLOCK))
    proc = subprocess.Popen([sys.executable, "-m", "hato.cli.main", "bag", "replay", str(bag),
                             "--rate", "2.0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        deadline = time.monotonic() + 40
        while proc.poll() is None and time.monotonic() < deadline:
            graph.spin_once(node, timeout_sec=0.05)
        for _ in range(20):
            graph.spin_once(node, timeout_sec=0.05)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        graph.shutdown()
    assert proc.returncode == 0, err
    assert "replayed" in out
    values = [round(float(m.position[0]) * 1000) for m in got]
    assert values == list(range(len(values))) and len(values) >= 140  # 151 sent, reliable
    assert clock and clock == sorted(clock)
    assert clock[0] >= 1_700_000_000_000_000_000  # the bag's time, not the wall clock
