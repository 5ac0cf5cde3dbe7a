"""Recorder throughput: three 480x640 RGB-D cameras at 30 Hz plus every state topic, for 30 s.

Runs the recorder node and a publisher process on their own ROS domain, once storing raw images
and once compressed (JPEG colour, PNG depth), then builds a dataset from the raw episode.
Reports per run the camera rate achieved in the bag, messages lost (sent but not in the bag, any
cause), the offered load (bag size over the publishing time: what the graph run asked of the
recorder, not what it can do) and the drain time (from ``hato record stop`` until the bag is
complete: the backlog the writer still had to work off).

The writer's capacity is measured on its own, in process: the episode writer the recorder uses
is fed the same three RGB-D streams as fast as it takes them (its queue kept short, so nothing
is dropped) for ``--capacity-seconds``; capacity = bytes accepted / time until the bag is
complete, raw and compressed. A first 10 s run with a subscriber that only counts messages shows
what the graph transport itself delivers under the same load, so recorder losses can be told
apart from transport losses.

All rates are in MB/s with MB = 10^6 bytes. Last line: one JSON object with
record_hz_achieved, record_drops, record_offered_mb_per_s, record_drain_s,
writer_capacity_raw_mb_per_s, writer_capacity_compressed_mb_per_s (input MB/s),
compressed_drain_s, dataset_build_mb_per_s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PUBLISHER = r'''
import json, sys, time
import numpy as np
from hato import graph, rig, topics
from hato.graph import convert
from hato.graph.msgs import get_message, serialize
duration = float(sys.argv[1])
graph.init(args=[])
node = graph.Node("bench_publisher")
rng = np.random.default_rng(0)
def pub(topic):
    return node.create_publisher(get_message(topics.spec(topic).type), topic,
                                 graph.topic_qos(topic))
# A few pre-serialised frames per stream (textured, so compression does real work).
y, x = np.mgrid[0:rig.CAMERA_HEIGHT, 0:rig.CAMERA_WIDTH]
def colour(k):
    base = np.stack([(x + 3 * k) % 256, (y + k) % 256, ((x + y) // 2) % 256], -1)
    noise = rng.integers(0, 24, size=base.shape)
    return (base + noise).clip(0, 255).astype(np.uint8)
def depth(k):
    return (600 + (x * 2 + y + 5 * k) % 2000 + rng.integers(0, 4, size=x.shape)).astype(np.uint16)
frames = {}
for cam in rig.CAMERAS:
    frames[topics.camera_color(cam)] = [serialize(convert.numpy_to_image(colour(k), "rgb8"),
                                                  "sensor_msgs/msg/Image") for k in range(4)]
    frames[topics.camera_depth(cam)] = [serialize(convert.numpy_to_image(depth(k), "16UC1"),
                                                  "sensor_msgs/msg/Image") for k in range(4)]
streams = []  # (topic, period, make)
for t, f in frames.items():
    streams.append((t, 1 / 30, (lambda f: lambda i: f[i % len(f)])(f)))
for cam in rig.CAMERAS:
    info = serialize(get_message("sensor_msgs/msg/CameraInfo")(), "sensor_msgs/msg/CameraInfo")
    streams.append((topics.camera_info(cam), 1 / 30, (lambda b: lambda i: b)(info)))
def js(names, scale):
    return lambda i: serialize(convert.joint_state(names, np.full(len(names), 1e-3 * i * scale)),
                               "sensor_msgs/msg/JointState")
for s in rig.SIDES:
    streams.append((topics.arm_joint_states(s), 1 / 100, js(rig.arm_joint_names(s), 1)))
    streams.append((topics.hand_joint_states(s), 1 / 100, js(rig.hand_joint_names(s), 1)))
    streams.append((topics.arm_joint_command(s), 1 / 50, js(rig.arm_joint_names(s), 2)))
    streams.append((topics.hand_joint_command(s), 1 / 50, js(rig.hand_joint_names(s), 2)))
    def pose(i):
        m = get_message("geometry_msgs/msg/PoseStamped")()
        m.pose.position.x = 1e-3 * i
        m.pose.orientation.w = 1.0
        return serialize(m, "geometry_msgs/msg/PoseStamped")
    streams.append((topics.arm_eef_pose(s), 1 / 100, pose))
    streams.append((topics.quest_pose(s), 1 / 60, pose))
    def touch(i):
        m = get_message("hato_msgs/msg/TouchArray")()
        m.values = np.full(30, 300 + i % 100, np.uint16)
        return serialize(m, "hato_msgs/msg/TouchArray")
    streams.append((topics.hand_touch(s), 1 / 100, touch))
    def ctl(i):
        m = get_message("hato_msgs/msg/ControllerInput")()
        m.trigger = 1.0
        return serialize(m, "hato_msgs/msg/ControllerInput")
    streams.append((topics.quest_input(s), 1 / 60, ctl))
pubs = {t: pub(t) for t, _, _ in streams}
deadline = time.monotonic() + 20
while time.monotonic() < deadline and any(p.get_subscription_count() == 0 for p in pubs.values()):
    time.sleep(0.05)
print("ready", flush=True)
sys.stdin.readline()  # go
sent = {t: 0 for t in pubs}
nxt = {t: 0.0 for t in pubs}
t0 = time.monotonic()
while True:
    now = time.monotonic() - t0
    if now >= duration:
        break
    for t, period, make in streams:
        if now >= nxt[t]:
            pubs[t].publish(make(sent[t]))
            sent[t] += 1
            nxt[t] += period
    wake = min(nxt.values()) - (time.monotonic() - t0)
    if wake > 0:
        time.sleep(wake)
print(json.dumps({"sent": sent, "seconds": time.monotonic() - t0}), flush=True)
node.destroy_node()
graph.shutdown()
'''


COUNTER = r'''
import json, sys, threading, time
from hato import graph, topics
from hato.graph.msgs import get_message
from hato.recording.recorder_node import READER_DEPTH
graph.init(args=[])
node = graph.Node("bench_counter")
counts = {}
for t in topics.recorded_topics():
    base = graph.qos.profile(topics.spec(t).qos)
    q = graph.QoSProfile(depth=max(base.depth, READER_DEPTH), reliability=base.reliability,
                         durability=base.durability)
    counts[t] = 0
    def cb(data, t=t):
        counts[t] += 1
    node.create_subscription(get_message(topics.spec(t).type), t, cb, q, raw=True)
ex = graph.executors.SingleThreadedExecutor()
ex.add_node(node)
threading.Thread(target=ex.spin, daemon=True).start()
sys.stdin.readline()
print(json.dumps(counts), flush=True)
'''


def transport_baseline(duration: float) -> dict:
    """The same traffic into a subscriber that only counts: what the graph itself delivers."""
    from hato import rig, topics

    sub = subprocess.Popen([sys.executable, "-c", COUNTER], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(duration)],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert pub.stdout.readline().strip() == "ready", "publisher did not start"
        pub.stdin.write("go\n")
        pub.stdin.flush()
        sent = json.loads(pub.stdout.readline())
        time.sleep(1.0)
        sub.stdin.write("done\n")
        sub.stdin.flush()
        counts = json.loads(sub.stdout.readline())
    finally:
        pub.wait(timeout=30)
        sub.kill()
        sub.wait()
    cams = [f(c) for c in rig.CAMERAS for f in (topics.camera_color, topics.camera_depth)]
    return {"transport_only_camera_hz": round(
                sum(counts[t] for t in cams) / len(cams) / sent["seconds"], 2),
            "transport_only_lost": sum(max(0, n - counts.get(t, 0))
                                       for t, n in sent["sent"].items())}


MB = 1e6  # bytes: every rate here is in MB/s of 10^6 bytes


def _camera_frames() -> dict[str, list[bytes]]:
    """The publisher's camera frames (textured, so compression does real work), serialized."""
    import numpy as np

    from hato import rig, topics
    from hato.graph import convert
    from hato.graph.msgs import serialize

    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:rig.CAMERA_HEIGHT, 0:rig.CAMERA_WIDTH]
    out: dict[str, list[bytes]] = {}
    for cam in rig.CAMERAS:
        out[topics.camera_color(cam)] = [serialize(convert.numpy_to_image(
            (np.stack([(x + 3 * k) % 256, (y + k) % 256, ((x + y) // 2) % 256], -1)
             + rng.integers(0, 24, size=(*x.shape, 3))).clip(0, 255).astype(np.uint8),
            "rgb8"), "sensor_msgs/msg/Image") for k in range(4)]
        out[topics.camera_depth(cam)] = [serialize(convert.numpy_to_image(
            (600 + (x * 2 + y + 5 * k) % 2000 + rng.integers(0, 4, size=x.shape)
             ).astype(np.uint16), "16UC1"), "sensor_msgs/msg/Image") for k in range(4)]
    return out


def writer_capacity(out: Path, compress: str, seconds: float) -> dict:
    """How many MB/s of camera frames the recorder's episode writer sustains, by itself."""
    from hato import topics
    from hato.recording.episode import EpisodeMetadata
    from hato.recording.writer import EpisodeWriter, RecordedTopic

    frames = _camera_frames()
    recorded = [RecordedTopic(t, "sensor_msgs/msg/Image", topics.spec(t).qos) for t in frames]
    w = EpisodeWriter(out, recorded, EpisodeMetadata(name=out.name),
                      compress_images=compress).open()
    names = list(frames)
    accepted = dropped = k = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        if w.queued >= 2 * len(names):  # a short queue: the writer is never starved
            time.sleep(0.001)
            continue
        topic = names[k % len(names)]
        data = frames[topic][(k // len(names)) % 4]
        if w.put(topic, time.time_ns(), data):
            accepted += len(data)
        else:
            dropped += 1
        k += 1
    t_stop = time.monotonic()
    meta = w.close()
    t_done = time.monotonic()
    return {"compress": compress, "capacity_mb_per_s": round(accepted / MB / (t_done - t0), 1),
            "frames": meta.messages and sum(meta.messages.values()), "dropped": dropped,
            "drain_s": round(t_done - t_stop, 2), "seconds": round(t_done - t0, 2)}


def _command(text: str) -> None:
    r = subprocess.run([sys.executable, "-m", "hato.cli.main", "record", *text.split(),
                        "--timeout", "30"], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"hato record {text} failed: {r.stdout} {r.stderr}")


def _cpu_seconds(pid: int) -> float:
    """User + system CPU seconds a process used so far (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def run_once(out: Path, duration: float, compress: str) -> dict:
    from hato import rig, topics
    from hato.data import bags
    from hato.recording import read_metadata

    rec = subprocess.Popen(
        [sys.executable, "-m", "hato.recording.recorder_node", "--ros-args",
         "-p", f"output_dir:={out}", "-p", f"compress_images:={compress}"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER, str(duration)],
                           stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert pub.stdout.readline().strip() == "ready", "publisher did not start"
        _command("start")
        pub.stdin.write("go\n")
        pub.stdin.flush()
        sent = json.loads(pub.stdout.readline())
        time.sleep(1.0)  # let the last frames arrive
        t_stop = time.monotonic()
        _command("stop")
        # The recorder finishes the bag in the background (a compression backlog may remain):
        # how long that takes is the drain time.
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not list(out.glob("*/metadata.yaml")):
            time.sleep(0.05)
        drained = bool(list(out.glob("*/metadata.yaml")))
        drain_s = time.monotonic() - t_stop
        cpu = _cpu_seconds(rec.pid)
    finally:
        pub.wait(timeout=30)
        rec.terminate()
        rec.wait(timeout=60)
    [bag] = bags.find_bags([out])
    meta = read_metadata(bag)
    cams = [f(c) for c in rig.CAMERAS for f in (topics.camera_color, topics.camera_depth)]
    secs = sent["seconds"]
    cam_hz = sum(meta.messages[t] for t in cams) / len(cams) / secs
    lost = sum(max(0, n - meta.messages.get(t, 0)) for t, n in sent["sent"].items())
    size = bags.dir_size(bag)
    lost_by = {t: n - meta.messages.get(t, 0) for t, n in sent["sent"].items()
               if n > meta.messages.get(t, 0)}
    return {"compress": compress, "camera_hz": round(cam_hz, 2), "lost": lost,
            "queue_drops": meta.total_drops,
            "offered_mb_per_s": round(size / MB / secs, 1), "bag_mb": round(size / MB, 1),
            "drain_s": round(drain_s, 2) if drained else None, "drained": drained,
            "recorder_cpu_s": round(cpu, 1), "complete": meta.complete, "bag": str(bag),
            "lost_by_topic": dict(sorted(lost_by.items(), key=lambda kv: -kv[1])[:6])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--capacity-seconds", type=float, default=10.0,
                    help="how long the writer is fed as fast as it takes frames")
    ap.add_argument("--keep", action="store_true", help="keep the bags and the dataset")
    args = ap.parse_args()
    from hato.data.build import BuildConfig, build_dataset

    work = Path(tempfile.mkdtemp(prefix="hato-bench-rec-"))
    os.environ.setdefault("ROS_DOMAIN_ID", str(90 + os.getpid() % 5))  # outside the tests' 120-230
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    capacity = {c: writer_capacity(work / f"capacity_{c}", c, args.capacity_seconds)
                for c in ("none", "jpeg")}
    for c in capacity.values():
        print(json.dumps(c))
    base = transport_baseline(min(args.duration, 10.0))
    print(json.dumps(base))
    raw = run_once(work / "raw", args.duration, "none")
    print(json.dumps(raw))
    comp = run_once(work / "compressed", args.duration, "jpeg")
    print(json.dumps(comp))
    report = build_dataset([raw["bag"]], work / "dataset", BuildConfig(test_fraction=0.0),
                           progress=False)
    print(json.dumps({"dataset_steps": report.steps, "dataset_seconds": round(report.seconds, 2),
                      "bag_mb_read": round(report.bytes_read / 2**20, 1)}))
    if not args.keep:
        import shutil

        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps({
        "record_hz_achieved": raw["camera_hz"],
        "record_drops": raw["lost"],
        "record_offered_mb_per_s": raw["offered_mb_per_s"],
        "record_drain_s": raw["drain_s"],
        "writer_capacity_raw_mb_per_s": capacity["none"]["capacity_mb_per_s"],
        "writer_capacity_compressed_mb_per_s": capacity["jpeg"]["capacity_mb_per_s"],
        "compressed_hz_achieved": comp["camera_hz"],
        "compressed_drops": comp["lost"],
        "compressed_offered_mb_per_s": comp["offered_mb_per_s"],
        "compressed_drain_s": comp["drain_s"],
        "dataset_build_mb_per_s": round(report.bytes_read / MB / max(report.seconds, 1e-9), 1),
        **base,
        "unit": "MB = 10^6 bytes",
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
