"""``hato demo``: the main job in simulation, end to end, with one command.

It starts the ``record`` role (sim bridge, scripted operator through the Quest reader, IK arm and
hand controllers, recorder) on a ROS domain of its own, records a handful of episodes — for each
one: reset the sim to a new seed, start the recorder, let the scripted operator teleoperate until
the task succeeds (or times out), stop — then builds the training dataset from the bags and
writes the contact sheet of one episode. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from hato import topics


class _Operator:
    """The demo's own node: resets the sim, drives the recorder, watches task status."""

    def __init__(self) -> None:
        from hato import graph
        from hato.graph.msgs import get_message

        self.graph = graph
        self.node = graph.Node("hato_demo")
        self.String = get_message("std_msgs/msg/String")
        self.SimReset = get_message("hato_msgs/msg/SimReset")
        self.status: Any = None
        self.recorder: Any = None
        self.sim_ns = 0
        self.reset_pub = self.node.create_publisher(self.SimReset, topics.SIM_RESET,
                                                    graph.topic_qos(topics.SIM_RESET))
        self.cmd_pub = self.node.create_publisher(self.String, topics.RECORDER_COMMAND,
                                                  graph.topic_qos(topics.RECORDER_COMMAND))
        self.node.create_subscription(get_message("hato_msgs/msg/TaskStatus"),
                                      topics.SIM_TASK_STATUS, self._on_status,
                                      graph.topic_qos(topics.SIM_TASK_STATUS))
        self.node.create_subscription(get_message("hato_msgs/msg/RecorderStatus"),
                                      topics.RECORDER_STATUS, self._on_recorder,
                                      graph.topic_qos(topics.RECORDER_STATUS))
        self.node.create_subscription(get_message("rosgraph_msgs/msg/Clock"), topics.CLOCK,
                                      self._on_clock, 1)
        self.ex = graph.executors.SingleThreadedExecutor()
        self.ex.add_node(self.node)

    def _on_status(self, msg: Any) -> None:
        self.status = msg

    def _on_recorder(self, msg: Any) -> None:
        self.recorder = msg

    def _on_clock(self, msg: Any) -> None:
        self.sim_ns = int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)

    @property
    def sim_time(self) -> float:
        return self.sim_ns / 1e9

    def wait(self, predicate, timeout: float, what: str) -> None:
        if not self.graph.spin_until(self.ex, predicate, timeout):
            raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")

    def command(self, text: str) -> None:
        msg = self.String()
        msg.data = text
        self.cmd_pub.publish(msg)

    def reset(self, task: str, seed: int) -> None:
        msg = self.SimReset()
        msg.task, msg.seed, msg.init = task, seed, "default"
        self.reset_pub.publish(msg)

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()


def _free_domain() -> int:
    """A domain of the demo's own: 100-119 (the test suite takes 120-230)."""
    return 100 + os.getpid() % 20


def demo(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    out = Path(args.out).resolve()
    bags_dir = out / "bags"
    if bags_dir.exists() and any(bags_dir.iterdir()) and not args.keep:
        import shutil

        shutil.rmtree(bags_dir)
    bags_dir.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ROS_DOMAIN_ID", str(_free_domain()))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    role = [sys.executable, "-m", "hato.cli.main", "up", "record", "--driver", "sim",
            "--task", args.task, "--source", "scripted", "--output-dir", str(bags_dir),
            "-p", f"sim_bridge:camera_height:={args.camera_height}",
            "-p", f"sim_bridge:camera_width:={args.camera_width}"]
    if not args.real_time:
        role.append("--fast")
    log = open(out / "role.log", "w")  # noqa: SIM115 - closed below
    print(f"hato demo: starting the record role (log: {out / 'role.log'})", flush=True)
    proc = subprocess.Popen(role, stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy())
    results: list[dict[str, Any]] = []
    from hato import graph

    graph.init(args=[])
    op = None
    try:
        op = _Operator()
        op.wait(lambda: op.status is not None and op.recorder is not None, 90.0,
                "the sim bridge and the recorder to come up")
        bar = tqdm(range(args.episodes), desc=f"recording {args.task}", unit="episode")
        for i in bar:
            if proc.poll() is not None:
                raise RuntimeError(f"the record role exited with code {proc.returncode}; "
                                   f"see {out / 'role.log'}")
            seed = args.seed + i
            before = op.status.episode
            op.reset(args.task, seed)
            op.wait(lambda b=before, s=seed: op.status.episode != b and op.status.seed == s, 30.0,
                    f"the sim to reset to seed {seed}")
            saved = op.recorder.episodes_saved
            op.command(json.dumps({"command": "start", "task": args.task, "seed": seed}))
            op.wait(lambda: op.recorder.recording, 15.0, "the recorder to start")
            start = op.sim_time
            succeeded_at = None
            while True:
                op.ex.spin_once(timeout_sec=0.05)
                st = op.status
                if st.success and succeeded_at is None:
                    succeeded_at = op.sim_time
                if succeeded_at is not None and op.sim_time - succeeded_at >= args.settle:
                    break
                if op.sim_time - start > args.episode_timeout:
                    break
                if proc.poll() is not None:
                    raise RuntimeError(f"the record role exited with code {proc.returncode}")
            op.command(json.dumps({"command": "stop", "success": bool(st.success)}))
            op.wait(lambda s=saved: op.recorder.episodes_saved > s, 60.0, "the episode bag")
            results.append({"seed": seed, "success": bool(st.success), "pickup": bool(st.pickup),
                            "sim_seconds": round(op.sim_time - start, 2)})
            bar.set_postfix(success=sum(r["success"] for r in results))
    finally:
        if op is not None:
            op.close()
        graph.shutdown()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()

    from hato.data import bags as bag_tools
    from hato.data import view
    from hato.data.build import BuildConfig, build_dataset

    paths = bag_tools.find_bags([bags_dir])
    if not paths:
        raise RuntimeError(f"no episode bags were written to {bags_dir}")
    dataset_dir = out / "dataset"
    report = build_dataset(paths, dataset_dir, BuildConfig(), overwrite=True)
    sheet = view.render(paths[0], out / "episode_sheet.png")
    ok = sum(r["success"] for r in results)
    print(f"\nrecorded {len(results)} {args.task} episodes, {ok} successful:")
    for r in results:
        print(f"  seed {r['seed']:>3}: {'success' if r['success'] else 'FAILED '}  "
              f"({r['sim_seconds']:.1f} s simulated)")
    print(f"bags:      {bags_dir}")
    print(f"dataset:   {dataset_dir} ({report.episodes} episodes, {report.steps} steps)")
    print(f"sheet:     {sheet}")
    print(json.dumps({"episodes": len(paths), "steps": report.steps, "dataset": str(dataset_dir),
                      "bags": str(bags_dir), "successes": ok}))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="record scripted teleop episodes in simulation and build a "
                                    "dataset from them (the main job, end to end)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="slippery_handover", help="sim task (default slippery_handover)")
    p.add_argument("--episodes", type=int, default=5, help="episodes to record (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--out", default="data/demo", help="output folder (default data/demo)")
    p.add_argument("--episode-timeout", type=float, default=40.0,
                   help="simulated seconds before an episode is stopped as failed")
    p.add_argument("--settle", type=float, default=1.0,
                   help="simulated seconds to keep recording after success")
    p.add_argument("--camera-height", type=int, default=240)
    p.add_argument("--camera-width", type=int, default=320)
    p.add_argument("--real-time", action="store_true",
                   help="run the sim in real time (default: as fast as it can, nodes on /clock)")
    p.add_argument("--keep", action="store_true", help="keep bags from an earlier run")
    p.set_defaults(func=demo)
