"""Graph runtime latency between two processes: JointState at 500 Hz and 640x480 rgb8 Image at 30 Hz.

The publisher (this process) stamps each message with the wall clock; a subscriber in a child
process measures receive time minus stamp and counts what arrived. Last line: one JSON object.

    python bench/graph.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

from hato import graph
from hato.graph import convert
from hato.graph.msgs import get_message

CASES = {
    "joint_state": ("sensor_msgs/msg/JointState", 500.0),
    "image": ("sensor_msgs/msg/Image", 30.0),
}


def subscriber(case: str, expected: int, seconds: float) -> None:
    type_name, _rate = CASES[case]
    graph.init(args=[])
    node = graph.Node("bench_sub")
    lat_ns: list[int] = []
    seen: set[int] = set()

    def on_msg(msg) -> None:
        lat_ns.append(time.time_ns() - convert.stamp_to_ns(msg.header.stamp))
        seen.add(int(msg.header.frame_id))

    node.create_subscription(get_message(type_name), f"/bench/{case}", on_msg, 10)
    ex = graph.executors.SingleThreadedExecutor()
    ex.add_node(node)
    print("ready", flush=True)
    deadline = time.monotonic() + seconds + 10.0
    while len(seen) < expected and time.monotonic() < deadline:
        ex.spin_once(0.1)
    lat = np.array(lat_ns[1:] or [0], dtype=float)  # the first sample pays for discovery
    print(json.dumps({"p50_us": float(np.percentile(lat, 50)) / 1e3,
                      "p99_us": float(np.percentile(lat, 99)) / 1e3,
                      "received": len(seen)}), flush=True)
    ex.shutdown()
    graph.shutdown()


def publish(case: str, seconds: float) -> dict:
    type_name, rate = CASES[case]
    count = int(seconds * rate)
    child = subprocess.Popen(
        [sys.executable, __file__, "--role", "sub", "--case", case, "--count", str(count),
         "--seconds", str(seconds)],
        stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    assert child.stdout.readline().strip() == "ready"
    node = graph.Node(f"bench_pub_{case}")
    pub = node.create_publisher(get_message(type_name), f"/bench/{case}", 10)
    t0 = time.monotonic()
    while pub.get_subscription_count() < 1:
        if time.monotonic() - t0 > 10:
            raise RuntimeError("subscriber never matched")
        time.sleep(0.01)
    time.sleep(0.5)
    if case == "image":
        frame = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
        msg = convert.numpy_to_image(frame, "rgb8")
    else:
        msg = convert.joint_state([f"j{i}" for i in range(12)], np.zeros(12), np.zeros(12),
                                  np.zeros(12))
    period = 1.0 / rate
    start = time.perf_counter()
    for i in range(count):
        target = start + i * period
        while (now := time.perf_counter()) < target:
            if target - now > 0.002:
                time.sleep(target - now - 0.0015)
        msg.header.frame_id = str(i)
        msg.header.stamp = convert.ns_to_stamp(time.time_ns())
        pub.publish(msg)
    out, _ = child.communicate(timeout=seconds + 30)
    result = json.loads(out.strip().splitlines()[-1])
    result["lost"] = count - result["received"]
    node.destroy_node()
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--role", choices=["pub", "sub"], default="pub")
    ap.add_argument("--case", choices=list(CASES))
    ap.add_argument("--count", type=int)
    a = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "98")  # outside the test suite's 120-230
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if a.role == "sub":
        subscriber(a.case, a.count, a.seconds)
        return
    graph.init(args=[])
    js = publish("joint_state", a.seconds)
    img = publish("image", a.seconds)
    graph.shutdown()
    print(f"joint_state 500 Hz: p50 {js['p50_us']:.0f} us, p99 {js['p99_us']:.0f} us, lost {js['lost']}")
    print(f"image 640x480 rgb8 30 Hz: p50 {img['p50_us'] / 1e3:.2f} ms, p99 {img['p99_us'] / 1e3:.2f} ms, lost {img['lost']}")
    print(json.dumps({
        "joint_state_p50_us": round(js["p50_us"], 1),
        "joint_state_p99_us": round(js["p99_us"], 1),
        "joint_state_lost": js["lost"],
        "image_p50_ms": round(img["p50_us"] / 1e3, 3),
        "image_p99_ms": round(img["p99_us"] / 1e3, 3),
        "image_lost": img["lost"],
    }))


if __name__ == "__main__":
    main()
