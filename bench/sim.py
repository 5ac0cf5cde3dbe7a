"""Benchmark of the sim bridge: real-time factor with both arms and hands moving, headless and
with three 240x320 RGB-D cameras at 10 Hz, and the render time per camera.

Runs the bridge node itself (physics, servos, detectors, state publishing on the graph) as fast
as it can go, feeding it arm and hand commands at 100 Hz of simulated time.
The headless run is repeated with the robot-robot collisions (hands with each other and with the
other arm) switched off, in the same process, as the baseline of what those collisions cost.
Last line: {"rtf_headless", "rtf_with_cameras", "render_ms_per_camera",
"rtf_headless_without_robot_collisions"}.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def run(task: str, sim_seconds: float, cameras: bool,
        robot_collisions: bool = True) -> tuple[float, float | None]:
    from hato_sim.sim_bridge import SimBridge

    from hato import rig
    from hato.graph import Parameter, convert
    from hato_sim import scene

    params = [Parameter("task", value=task), Parameter("real_time", value=False),
              Parameter("cameras", value=cameras), Parameter("camera_hz", value=10.0),
              Parameter("camera_height", value=rig.NETWORK_IMAGE_HEIGHT),
              Parameter("camera_width", value=rig.NETWORK_IMAGE_WIDTH)]
    node = SimBridge(parameter_overrides=params)
    sim = node.sim
    scene.set_robot_collisions(sim.model, robot_collisions)
    q0 = {s: rig.arm_reset_rad(s) for s in rig.SIDES}
    amp = 0.25 * np.array([1.0, -1.0, 1.0, 1.0, 1.0, 1.0])
    arm_cb = {s: node._arm_callback(s) for s in rig.SIDES}
    hand_cb = {s: node._hand_callback(s) for s in rig.SIDES}
    try:
        node.tick()  # warm up (renderers are created on first use)
        t_start, w_start = sim.sim_time, time.perf_counter()
        # The command messages a teleop node would send (built once, refilled each tick).
        arm_msg = {s: convert.joint_state(rig.arm_joint_names(s), q0[s]) for s in rig.SIDES}
        hand_msg = {s: convert.joint_state(rig.hand_joint_names(s), np.zeros(6))
                    for s in rig.SIDES}
        upper = np.deg2rad(rig.HAND_UPPER_DEG)
        while sim.sim_time - t_start < sim_seconds:
            t = sim.sim_time - t_start
            g = 0.5 - 0.5 * np.cos(np.pi * t)  # fingers open and close every 2 s
            for s in rig.SIDES:
                arm_msg[s].position = q0[s] + amp * np.sin(np.pi * t)
                hand_msg[s].position = upper * np.array([g, g, g, g, 0.5, 0.5])
                arm_cb[s](arm_msg[s])
                hand_cb[s](hand_msg[s])
            node.tick()  # one tick = 1 / state_hz of simulated time
        wall = time.perf_counter() - w_start
        rtf = (sim.sim_time - t_start) / wall
        render_ms = None
        if cameras:
            times = []
            for _ in range(10):
                for cam in rig.CAMERAS:
                    t0 = time.perf_counter()
                    sim.render(cam, rig.NETWORK_IMAGE_HEIGHT, rig.NETWORK_IMAGE_WIDTH)
                    times.append(time.perf_counter() - t0)
            render_ms = 1000.0 * float(np.median(times))
        return rtf, render_ms
    finally:
        node.close()
        node.destroy_node()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="block_stacking")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="headless runs of each kind")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "97")))
    args = ap.parse_args()
    from hato import graph

    graph.init(args=[], domain_id=args.domain)
    try:
        # Interleaved and repeated: on a shared machine the load changes between runs.
        with_c, without = [], []
        for _ in range(args.repeats):
            without.append(run(args.task, args.seconds, cameras=False, robot_collisions=False)[0])
            with_c.append(run(args.task, args.seconds, cameras=False)[0])
        base, rtf_headless = float(np.median(without)), float(np.median(with_c))
        print(f"headless, no robot-robot collisions: {base:.2f}x real time ({args.task})")
        print(f"headless: {rtf_headless:.2f}x real time ({args.task}, medians of "
              f"{args.repeats})")
        rtf_cam, render_ms = run(args.task, args.seconds, cameras=True)
        print(f"three 240x320 RGB-D cameras at 10 Hz: {rtf_cam:.2f}x real time, "
              f"{render_ms:.1f} ms per camera (colour + depth)")
    finally:
        graph.shutdown()
    print(json.dumps({"rtf_headless": round(rtf_headless, 3), "rtf_with_cameras": round(rtf_cam, 3),
                      "render_ms_per_camera": round(render_ms, 2),
                      "rtf_headless_without_robot_collisions": round(base, 3)}))


if __name__ == "__main__":
    main()
