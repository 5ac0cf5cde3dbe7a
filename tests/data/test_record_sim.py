"""A short sim teleop episode recorded through the real graph (`hato up record`), read back with
rosbags and with the independent mcap readers, then turned into dataset steps."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from rosbags.rosbag2 import Reader

from hato import topics
from hato.data import bags, build
from hato.recording import read_metadata

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def _hato(*argv: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hato.cli.main", *argv], capture_output=True,
                          text=True, timeout=timeout)


def test_sim_teleop_episode_round_trip(graph_domain, tmp_path, typestore):
    out = tmp_path / "bags"
    role = subprocess.Popen([sys.executable, "-m", "hato.cli.main", "up", "record",
                             "--output-dir", str(out), "--duration", "900"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        r = None
        deadline = time.monotonic() + 240  # the whole role starting on a busy machine
        while time.monotonic() < deadline and role.poll() is None:
            r = _hato("record", "start", "--timeout", "5")
            if r.returncode == 0:
                break
        assert role.poll() is None, role.stdout.read()
        assert r is not None and r.returncode == 0, r.stdout + r.stderr
        time.sleep(6.0)
        r = _hato("record", "stop", "--success", "--timeout", "60")  # discovery on a busy machine
        assert r.returncode == 0, r.stdout + r.stderr
    finally:
        if role.poll() is None:
            os.killpg(role.pid, signal.SIGTERM)
            try:
                role.wait(timeout=360)  # the recorder finishes its bag first
            except subprocess.TimeoutExpired:
                os.killpg(role.pid, signal.SIGKILL)
                role.wait()
    [bag] = bags.find_bags([out])
    meta = read_metadata(bag)
    assert meta.complete and meta.success_marked is True
    assert meta.task == "slippery_handover"
    assert bags.check_bag(bag, typestore) == []
    counts: dict[str, int] = {}
    with Reader(bag) as reader:
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            typestore.deserialize_cdr(raw, conn.msgtype)
    for t in (topics.arm_joint_states("left"), topics.hand_touch("right"),
              topics.arm_joint_command("right"), topics.quest_input("left"),
              topics.camera_color("head")):
        assert counts.get(t, 0) > 5, (t, counts)

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    seen = set()
    with open(next(bag.glob("*.mcap")), "rb") as f:
        for _, channel, _, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen.add(channel.topic)
            if channel.topic == topics.camera_depth("head"):
                assert decoded.encoding == "16UC1"
    assert topics.arm_joint_states("right") in seen

    res = build.extract_episode(bag, build.BuildConfig(engaged="all", image_size=(60, 80)),
                                typestore)
    assert res.steps_kept >= 20  # ~6 s at 10 Hz
