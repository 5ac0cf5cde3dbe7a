"""A recorder process killed with SIGKILL mid-episode leaves a bag that `repair` recovers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from rosbags.rosbag2 import Reader

from hato.data import bags
from hato.recording import read_metadata

CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from hato.data.typestore import get_typestore
    from hato.recording import EpisodeMetadata, EpisodeWriter, RecordedTopic
    ts = get_typestore(); T = ts.types
    path, storage = sys.argv[1], sys.argv[2]
    topics = [RecordedTopic("/left_arm/joint_states", "sensor_msgs/msg/JointState"),
              RecordedTopic("/cameras/head/color/image_raw", "sensor_msgs/msg/Image", "sensor")]
    w = EpisodeWriter(path, topics, EpisodeMetadata(name="crash", task="t"), typestore=ts,
                      storage=storage, flush_interval_s=0.2).open()
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                   frame_id="")
    img = bytes(ts.serialize_cdr(T["sensor_msgs/msg/Image"](
        header=hdr, height=120, width=160, encoding="rgb8", is_bigendian=0, step=480,
        data=np.zeros(120 * 480, np.uint8)), "sensor_msgs/msg/Image"))
    i = 0
    while True:
        js = T["sensor_msgs/msg/JointState"](header=hdr, name=["a"], position=np.array([i * 1.0]),
                                             velocity=np.zeros(0), effort=np.zeros(0))
        w.put("/left_arm/joint_states", time.time_ns(),
              bytes(ts.serialize_cdr(js, "sensor_msgs/msg/JointState")))
        if i % 7 == 0:
            w.put("/cameras/head/color/image_raw", time.time_ns(), img)
        print(i, time.monotonic(), flush=True)
        i += 1
        time.sleep(0.005)
""")


@pytest.mark.slow
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkill_then_repair_recovers_prefix(tmp_path, typestore, storage):
    path = tmp_path / "crash"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path), storage],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen: list[tuple[int, float]] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            i, t = line.split()
            seen.append((int(i), float(t)))
            if len(seen) > 1 and seen[-1][1] - seen[0][1] > 3.0:
                break
        assert seen, f"child produced nothing: {proc.stderr.read()}"
        os.kill(proc.pid, signal.SIGKILL)
        kill_time = time.monotonic()
    finally:
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL

    # Before repair: the bag is recognised as broken and incomplete, not silently usable.
    assert not read_metadata(path).complete
    assert bags.check_bag(path, typestore)
    summary = bags.repair_bag(path, typestore)
    assert summary["messages"] > 0, summary
    assert not list(path.glob("*-journal"))

    with Reader(path) as r:
        values = [int(typestore.deserialize_cdr(raw, c.msgtype).position[0])
                  for c, _, raw in r.messages() if c.msgtype.endswith("JointState")]
    # A contiguous prefix ...
    assert values == list(range(len(values)))
    # ... reaching to shortly before the kill (flush interval 0.2 s; allow 2 s for a loaded
    # machine).
    must_have = max(i for i, t in seen if t <= kill_time - 2.0)
    assert values[-1] >= must_have, (values[-1], must_have, seen[-1])
    meta = read_metadata(path)
    assert meta.repaired and not meta.complete
    assert meta.messages["/left_arm/joint_states"] == len(values)
    problems = bags.check_bag(path, typestore)
    assert problems == ["episode marked incomplete: recording ended without closing the bag "
                        "(repaired)"]
    assert bags.check_bag(path, typestore, require_complete=False) == []


def test_repaired_mcap_opens_in_independent_reader(tmp_path, typestore):
    """Cut a finished MCAP bag in the middle (as a crash would) and repair it."""
    from mcap.reader import make_reader

    from hato.data import synthetic

    path = tmp_path / "ep"
    synthetic.write_episode(path, typestore, synthetic.SynthSpec(duration_s=1.0))
    (path / "metadata.yaml").unlink()
    file = next(path.glob("*.mcap"))
    data = file.read_bytes()
    file.write_bytes(data[: len(data) * 2 // 3])
    assert bags.check_bag(path, typestore)
    summary = bags.repair_bag(path, typestore)
    assert 0 < summary["messages"]
    with open(next(path.glob("*.mcap")), "rb") as f:
        stats = make_reader(f).get_summary().statistics
    assert stats.message_count == summary["messages"]
